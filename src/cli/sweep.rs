//! `usf sweep`: an α sweep from the command line, without writing a config file. It writes
//! the configuration it runs into the results folder (`config.toml`, the schema `usf run`
//! reads), then runs it through the same runner, so a sweep can be rerun, resumed or edited
//! as a file later.

use super::range::parse_values;
use crate::config::ModelChoice;
use crate::runner::coordinator::{self, RunOptions};
use anyhow::{Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf sweep --model dsmc --alpha 0.7:0.99:0.02 --trajectories 8 --measure 2000\n  usf sweep --model auto --alpha 0.7:0.99:0.05 --target-error 0.02"
)]
pub struct SweepArgs {
    /// Model: md, dsmc, langevin, enskog, or auto (the cheapest within --target-error, which
    /// it needs: `usf plan` shows the choice).
    #[arg(long, value_parser = ["md", "dsmc", "langevin", "enskog", "auto"], default_value = "md")]
    pub model: String,
    /// Restitution coefficients: a list and/or ranges, e.g. 0.7:0.99:0.02 or 0.8,0.9.
    #[arg(long)]
    pub alpha: String,
    /// Dimension: 2 (disks) or 3 (spheres).
    #[arg(long, default_value_t = 2)]
    pub dim: u32,
    /// Particles N [default: the paper's 2000].
    #[arg(long)]
    pub particles: Option<u64>,
    /// Number density n [default: the paper's 0.02].
    #[arg(long)]
    pub density: Option<f64>,
    /// Shear rate a [default: the paper's 6.32e-3].
    #[arg(long)]
    pub shear_rate: Option<f64>,
    /// Trajectories per α (per round with --target-error).
    #[arg(long, default_value_t = 8)]
    pub trajectories: u64,
    /// Collisions per particle sampled per trajectory [default: 400 correlation times].
    #[arg(long)]
    pub measure: Option<f64>,
    /// Run rounds until N⟨ε²⟩ has this relative error bar (0.02 for 2%).
    #[arg(long)]
    pub target_error: Option<f64>,
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Name of the results folder [default: sweep-MODEL-dD].
    #[arg(long)]
    pub name: Option<String>,
    /// Results go to OUT/NAME/.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Worker processes [default: the cores available].
    #[arg(long, short)]
    pub workers: Option<usize>,
    /// No progress display, even on a terminal.
    #[arg(long, short)]
    pub quiet: bool,
}

impl SweepArgs {
    /// The configuration file this sweep stands for.
    pub fn config_text(&self) -> Result<(String, String)> {
        let alphas = parse_values(&self.alpha).context("--alpha")?;
        let model: ModelChoice =
            serde_json::from_value(serde_json::json!(self.model)).context("--model")?;
        if model == ModelChoice::Auto && self.target_error.is_none() {
            anyhow::bail!(
                "--model auto picks the cheapest model within the accuracy asked: give --target-error (e.g. 0.02)"
            );
        }
        let name = self
            .name
            .clone()
            .unwrap_or_else(|| format!("sweep-{}-d{}", self.model, self.dim));
        let mut t = String::new();
        let _ = writeln!(t, "# Written by `usf sweep`; `usf run` reads it as it is.");
        let _ = writeln!(t, "name = {name:?}\nseed = {}\n\n[defaults]", self.seed);
        let _ = writeln!(t, "model = {:?}\ndim = {}", self.model, self.dim);
        let _ = writeln!(t, "trajectories = {}", self.trajectories);
        // f64's Display is the shortest text that reads back to the same bits.
        for (key, v) in [
            ("density", self.density),
            ("shear_rate", self.shear_rate),
            ("measure", self.measure),
            ("target_error", self.target_error),
        ] {
            if let Some(v) = v {
                let _ = writeln!(t, "{key} = {v:?}");
            }
        }
        if let Some(n) = self.particles {
            let _ = writeln!(t, "particles = {n}");
        }
        let list: Vec<String> = alphas.iter().map(|a| format!("{a:?}")).collect();
        let _ = writeln!(t, "\n[[scene]]\nalpha = [{}]", list.join(", "));
        Ok((name, t))
    }
}

pub fn run(args: &SweepArgs) -> Result<()> {
    let (name, text) = args.config_text()?;
    // Refuse a bad sweep before anything is written.
    crate::config::RunConfig::from_toml(&text)?.scenes()?;
    let dir = args.out.join(&name);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let config = dir.join("config.toml");
    std::fs::write(&config, &text).with_context(|| format!("cannot write {}", config.display()))?;
    coordinator::run(&RunOptions {
        config,
        workers: args.workers,
        out: args.out.clone(),
        progress: !args.quiet,
        resume: false,
        shard: None,
        checkpoint_every: None,
        max_hours: None,
    })
    .map(|_| ())
}
