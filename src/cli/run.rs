//! `usf run CONFIG.toml`, and the hidden `usf worker` it spawns.

use crate::runner::coordinator::{self, RunOptions};
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf run configs/quick.toml\n  usf run configs/quick.toml --dry-run\n  usf run configs/paper-fig1.toml --out results --workers 2 --quiet\n  usf run configs/quick.toml --shard 1/2\n  usf run configs/quick.toml --out results --resume"
)]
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
    /// Run only shard I of K (trajectory k of M belongs to shard ⌊kK/M⌋ + 1) and write
    /// OUT/NAME/shard-I-of-K.postcard, for `usf merge`.
    #[arg(long, value_name = "I/K", conflicts_with = "dry_run")]
    pub shard: Option<String>,
    /// Minutes between periodic checkpoints of the finished trajectories (0: none)
    /// [default: the config's checkpoint_every, else 15].
    #[arg(long, value_name = "MINUTES", allow_negative_numbers = true)]
    pub checkpoint_every: Option<f64>,
    /// Stop before this many hours with a checkpoint (at 99% of them), print the command
    /// that continues, and exit with status 75 (a batch job's time limit).
    #[arg(long, value_name = "H", allow_negative_numbers = true)]
    pub max_hours: Option<f64>,
}

/// The exit status of a run stopped by `--max-hours` (sysexits' EX_TEMPFAIL: try again).
pub const OUT_OF_TIME: u8 = 75;

pub fn run(args: &RunArgs) -> anyhow::Result<coordinator::Ended> {
    let shard = args
        .shard
        .as_deref()
        .map(crate::runner::shard::Shard::parse)
        .transpose()?;
    coordinator::run(&RunOptions {
        config: args.config.clone(),
        workers: args.workers,
        out: args.out.clone(),
        progress: !args.quiet,
        resume: args.resume,
        shard,
        checkpoint_every: args.checkpoint_every,
        max_hours: args.max_hours,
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
