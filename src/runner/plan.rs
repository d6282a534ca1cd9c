//! A run's plan: the config read, its scenes resolved, and every option that could make no
//! sense refused, before a file is read back or a process starts.

use super::shard::Shard;
use crate::config::{RunConfig, config_hash};
use crate::scene::Scene;
use anyhow::{Context, Result, bail};
use std::path::PathBuf;
use std::time::Duration;

pub struct RunOptions {
    pub config: PathBuf,
    pub workers: Option<usize>,
    pub out: PathBuf,
    /// Progress on stderr (default: when stderr is a terminal).
    pub progress: bool,
    /// Complete an interrupted run from its checkpoint.
    pub resume: bool,
    /// Run only this shard's trajectories and write its partial (for `usf merge`).
    pub shard: Option<Shard>,
    /// Minutes between periodic checkpoints (0: none), over the config's
    /// `checkpoint_every`; [`CHECKPOINT_EVERY`] when neither says.
    pub checkpoint_every: Option<f64>,
    /// Stop, with a checkpoint, before the run has lasted this many hours.
    pub max_hours: Option<f64>,
}

/// The periodic checkpoint's default interval, in minutes (GROMACS' mdrun: `-cpt 15`).
pub const CHECKPOINT_EVERY: f64 = 15.0;
/// The share of `--max-hours` after which the run stops itself (mdrun's `-maxh`: 0.99),
/// leaving the rest for the checkpoint and the workers' exit.
const MAX_HOURS_SHARE: f64 = 0.99;

pub struct RunPlan<'a> {
    pub opts: &'a RunOptions,
    pub cfg: RunConfig,
    pub scenes: Vec<Scene>,
    /// What a checkpoint must have been made by to be resumed.
    pub hash: u64,
    /// OUT/NAME.
    pub out_dir: PathBuf,
    /// Between periodic checkpoints; none when 0.
    pub checkpoint_every: Option<Duration>,
    /// When the run stops itself (`--max-hours`, less the share left for stopping).
    pub deadline: Option<Duration>,
}

impl<'a> RunPlan<'a> {
    pub fn new(opts: &'a RunOptions) -> Result<RunPlan<'a>> {
        let cfg = RunConfig::from_file(&opts.config)?;
        let scenes = cfg.scenes()?;
        let (checkpoint_every, deadline) = clocks(opts, &cfg)?;
        let hash = config_hash(cfg.seed, &scenes);
        for s in &scenes {
            // A box past the cooling state's critical side runs (its instability is a study
            // of its own), but never unannounced.
            if let Some(note) = s.cooling_note().filter(|_| s.past_critical_side()) {
                eprintln!("usf: {}: {note}", s.label());
            }
        }
        if opts.shard.is_some()
            && let Some(s) = scenes.iter().find(|s| s.target.is_some())
        {
            bail!(
                "{} has a target accuracy: its rounds are decided from all its trajectories at once, which shards cannot do; give it a fixed number of trajectories to shard it",
                s.label()
            );
        }
        if opts.workers == Some(0) {
            bail!("--workers must be at least 1");
        }
        Ok(RunPlan {
            out_dir: opts.out.join(&cfg.name),
            opts,
            cfg,
            scenes,
            hash,
            checkpoint_every,
            deadline,
        })
    }

    pub fn shard(&self) -> Option<Shard> {
        self.opts.shard
    }

    /// The workers to start, given the most trajectories the run can hold at once: those
    /// asked for (the cores available by default), no more than can be busy, and only if
    /// their scenes fit in memory together.
    pub fn workers(&self, most_parallel: usize) -> Result<usize> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let workers = self.opts.workers.unwrap_or(cores).min(most_parallel.max(1));
        crate::scene::check_memory(&self.scenes, workers)
            .with_context(|| format!("in config {}", self.opts.config.display()))?;
        Ok(workers)
    }

    /// Where this run's workers leave the states a checkpoint asks for.
    pub fn state_dir(&self) -> PathBuf {
        super::inflight::run_dir(&self.out_dir)
    }

    /// The command that continues this run from its checkpoint.
    pub fn resume_command(&self) -> String {
        let o = self.opts;
        format!(
            "`usf run {} --out {}{} --resume`",
            o.config.display(),
            o.out.display(),
            o.shard.map_or(String::new(), |s| format!(
                " --shard {}/{}",
                s.index, s.count
            ))
        )
    }
}

/// The checkpoint interval and the deadline of a run, refused before anything starts when
/// they make no sense.
fn clocks(opts: &RunOptions, cfg: &RunConfig) -> Result<(Option<Duration>, Option<Duration>)> {
    let minutes = opts
        .checkpoint_every
        .or(cfg.checkpoint_every)
        .unwrap_or(CHECKPOINT_EVERY);
    if !minutes.is_finite() || minutes < 0.0 {
        bail!(
            "checkpoint_every must be a number of minutes ≥ 0 (0: no periodic checkpoints), got {minutes}"
        );
    }
    let every = (minutes > 0.0).then(|| Duration::from_secs_f64(minutes * 60.0));
    let deadline = match opts.max_hours {
        None => None,
        Some(h) if h.is_finite() && h > 0.0 && h < 1e6 => {
            Some(Duration::from_secs_f64(h * 3600.0 * MAX_HOURS_SHARE))
        }
        Some(h) => bail!("--max-hours must be a number of hours > 0, got {h}"),
    };
    Ok((every, deadline))
}
