//! `usf run CONFIG --dry-run`: what a run will do, before it does it — every scene with its
//! defaults filled in, its sampling plan in s and in model time, and an estimate of the CPU
//! time from the model's throughput measured here on the scene itself (a fraction of a
//! second per scene, in this process: no worker, no shared memory).

use crate::config::RunConfig;
use crate::scene::{Scene, collisions_per_unit_s};
use crate::stats::SeriesStats;
use crate::trajectory::CpuClock;
use anyhow::{Context, Result};
use std::io::Write;
use std::path::Path;

/// CPU time spent measuring each scene's throughput.
const PROBE_CPU_SECONDS: f64 = 0.25;

/// CPU seconds per unit of model time of `scene`, measured on its trajectory 0 (from its
/// initial state, in steps of the sample interval), each sample folded into C*(s) as the
/// aggregator folds it: for the Langevin model that fold, not the model, sets the pace (its
/// workers wait on a full stream). The estimate is then the aggregator's CPU, and an upper
/// bound on the workers' (measured: equal to it in short runs, 40–60% of it in long ones).
pub(crate) fn cpu_per_model_time(scene: &Scene, seed: u64) -> Result<f64> {
    let mut model = scene.build(seed, 0)?;
    let mut fold = SeriesStats::new(scene.energy_reference(), scene.lags);
    let step = scene.plan().interval;
    let clock = CpuClock::start();
    let mut t = 0.0;
    // The clock is read every 256 steps: a Langevin step costs less than reading it.
    while clock.seconds() < PROBE_CPU_SECONDS {
        for _ in 0..256 {
            t += step;
            model.advance_to(t)?;
            fold.push(model.energy_per_particle());
        }
    }
    Ok(clock.seconds() / t)
}

pub fn run(
    config: &Path,
    results: &Path,
    workers: Option<usize>,
    out: &mut dyn Write,
) -> Result<()> {
    let cfg = RunConfig::from_file(config)?;
    let scenes = cfg.scenes()?;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let workers = workers.unwrap_or(cores).max(1);
    crate::scene::check_memory(&scenes, workers)
        .with_context(|| format!("in config {}", config.display()))?;
    writeln!(
        out,
        "{}: {} scenes, master seed {}, results would go to {} (nothing started)",
        cfg.name,
        scenes.len(),
        cfg.seed,
        results.join(&cfg.name).display()
    )?;
    let (mut total, mut most) = (0.0, 0.0);
    for s in &scenes {
        let plan = s.plan();
        let nu = collisions_per_unit_s(s.dim);
        writeln!(out, "{}", s.label())?;
        writeln!(
            out,
            "  gas: n = {}, shear rate a = {:.6e}, T_ref = {:.6} (sets the sampling grid), initial T = {:.6}{}",
            s.density,
            s.shear_rate,
            s.reference_temperature,
            s.initial_temperature,
            if s.tc_guard > 0.0 {
                format!(", TC guard t_c = {} s", s.tc_guard)
            } else {
                String::new()
            }
        )?;
        if let Some(note) = s.cooling_note() {
            writeln!(out, "  {note}")?;
        }
        let p = crate::planner::plan(&crate::planner::PlanInput::of_scene(s));
        writeln!(
            out,
            "  plan: {} (usf plan: every model's cost and systematic)",
            p.reason
        )?;
        writeln!(
            out,
            "  warm-up: {:.1} collisions per particle = {:.3} s = {:.4e} model time",
            s.warmup,
            s.warmup / nu,
            plan.start
        )?;
        writeln!(
            out,
            "  measure: {:.1} collisions per particle = {:.3} s = {:.4e} model time; {} samples every {:.4} s ({:.4e} model time); {} lags (C*(s) to s = {:.3})",
            s.measure,
            s.measure / nu,
            plan.samples as f64 * plan.interval,
            plan.samples,
            s.sample_every,
            plan.interval,
            s.lags,
            s.lags as f64 * s.sample_every
        )?;
        let (blocks, block_len) = s.batches();
        if blocks > 1 {
            writeln!(
                out,
                "  error bars: batch means, {blocks} blocks of {block_len} samples in each trajectory ({} units{})",
                blocks as u64 * s.trajectories,
                if s.target.is_some() { " a round" } else { "" }
            )?;
        } else {
            writeln!(
                out,
                "  error bars: the spread of the trajectories, one unit each"
            )?;
        }
        let rate = cpu_per_model_time(s, cfg.seed)?;
        let per_trajectory = rate * (plan.start + plan.samples as f64 * plan.interval);
        // One round is all of a scene without a target.
        let round = per_trajectory * s.trajectories as f64;
        total += round;
        most += per_trajectory * s.max_trajectories() as f64;
        match s.target {
            None => {
                writeln!(
                    out,
                    "  {} trajectories: ≈ {per_trajectory:.2} CPU s each, ≈ {round:.1} CPU s in all",
                    s.trajectories
                )?;
            }
            Some(t) => {
                let cap = per_trajectory * t.max_trajectories as f64;
                writeln!(
                    out,
                    "  rounds of {} trajectories until N<eps^2> ±{} / rate ±{}: ≈ {per_trajectory:.2} CPU s each, ≈ {round:.1} CPU s a round, at most {} trajectories (≈ {cap:.0} CPU s)",
                    s.trajectories,
                    t.n_eps2
                        .map_or("—".into(), |e| format!("{:.1}%", 100.0 * e)),
                    t.rate.map_or("—".into(), |e| format!("{:.1}%", 100.0 * e)),
                    t.max_trajectories
                )?;
            }
        }
    }
    if most > total {
        writeln!(
            out,
            "estimate: ≈ {total:.1} CPU s for one round of each scene, ≈ {most:.0} at most; ≈ {:.1} s of wall time per round on {workers} workers",
            total / workers as f64
        )?;
    } else {
        writeln!(
            out,
            "estimate: ≈ {total:.1} CPU s, ≈ {:.1} s of wall time on {workers} workers",
            total / workers as f64
        )?;
    }
    Ok(())
}
