//! `usf run CONFIG.toml`, and the hidden `usf worker` it spawns.

use crate::runner::coordinator::{self, RunOptions};
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Run configuration (TOML; see configs/).
    pub config: PathBuf,
    /// Worker processes [default: the cores available].
    #[arg(long, short)]
    pub workers: Option<usize>,
    /// Results go to OUT/NAME/.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// No progress display, even on a terminal.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the resolved scenes, the sampling plan and a CPU estimate; start nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Complete an interrupted run from OUT/NAME/checkpoint.postcard (the same config).
    #[arg(long, conflicts_with = "dry_run")]
    pub resume: bool,
}

pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    coordinator::run(&RunOptions {
        config: args.config.clone(),
        workers: args.workers,
        out: args.out.clone(),
        progress: !args.quiet,
        resume: args.resume,
    })
}

#[derive(Debug, Args)]
pub struct WorkerArgs {
    #[arg(long)]
    pub run: String,
    #[arg(long)]
    pub index: u32,
}

pub fn worker(args: &WorkerArgs) -> anyhow::Result<()> {
    crate::runner::worker::main(&args.run, args.index)
}
