//! `usf plan CONFIG`: for every scene, each model of the ladder with its CPU to the scene's
//! accuracy and its expected systematic there (and where that comes from), the one
//! `model = "auto"` would run marked, with its reason. Nothing starts.
//!
//! The CPU is measured as `usf run --dry-run` measures it (each model's throughput probed on
//! the scene itself, a quarter of a CPU second each) times the trajectories the accuracy
//! needs by the Gaussian estimate of [`crate::planner::trajectories_to`]; `--nominal` takes
//! the nominal throughputs a summary records instead, and probes nothing.

use crate::config::{ModelChoice, RunConfig};
use crate::planner::{Systematic, nominal_cpu_per_trajectory, trajectories_to};
use crate::scene::Scene;
use anyhow::Result;
use clap::{Args, ValueEnum};
use serde_json::{Value, json};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf plan configs/paper-target.toml\n  usf plan configs/auto-sweep.toml --nominal --format json"
)]
pub struct PlanArgs {
    /// The run's configuration file.
    pub config: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
    /// Costs from nominal throughputs (BENCHMARKS.md) instead of probing each model here.
    #[arg(long)]
    pub nominal: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// A table per scene, for reading.
    Table,
    /// An array of objects, one per scene, for scripts.
    Json,
}

/// CPU seconds of one trajectory of `scene`: probed, or nominal.
fn per_trajectory(scene: &Scene, seed: u64, nominal: bool) -> Result<f64> {
    if nominal {
        return Ok(nominal_cpu_per_trajectory(scene, scene.model));
    }
    let plan = scene.plan();
    Ok(super::dry_run::cpu_per_model_time(scene, seed)?
        * (plan.start + plan.samples as f64 * plan.interval))
}

pub fn run(args: &PlanArgs, out: &mut dyn Write) -> Result<()> {
    let cfg = RunConfig::from_file(&args.config)?;
    // The map first: a plan without it would call every cheaper model unknown.
    let map = crate::planner::map::global().map_err(|e| anyhow::anyhow!(e))?;
    let rows = cfg.plan_rows()?;
    let basis = if args.nominal {
        "nominal throughput (BENCHMARKS.md, AMD EPYC)"
    } else {
        "throughput probed here on the scene"
    };
    let mut all = Vec::new();
    if args.format == Format::Table {
        writeln!(
            out,
            "{}: {} scenes; CPU to each scene's accuracy from the {basis} (nothing started)",
            cfg.name,
            rows.len()
        )?;
        writeln!(
            out,
            "model map: {} (format {}, {} points in {} fits, from {} studies{})",
            crate::planner::map::path().display(),
            map.format,
            map.points.len(),
            map.fits.len(),
            map.inputs.len(),
            match map.stale_inputs() {
                v if v.is_empty() => String::new(),
                v => format!("; flagged: {}", v.join(", ")),
            }
        )?;
    }
    for row in &rows {
        let p = &row.plan;
        let target = p.input.target;
        let mut cands = Vec::new();
        for c in &p.candidates {
            let scene = row.variants.iter().find(|v| v.0 == c.model).map(|v| &v.1);
            let (trajectories, cpu, why_not) = match (scene, &c.systematic) {
                (_, Systematic::CannotRun(_)) => (None, None, None),
                (Some(Ok(s)), _) => {
                    // A cheaper model runs to its statistical share of the target.
                    let t = trajectories_to(s, c.share(&p.input).map_or(target, |sh| sh.n_eps2));
                    (
                        Some(t),
                        Some(t as f64 * per_trajectory(s, cfg.seed, args.nominal)?),
                        None,
                    )
                }
                (Some(Err(e)), _) => (None, None, Some(format!("{e:#}"))),
                (None, _) => (None, None, None),
            };
            cands.push((c, trajectories, cpu, why_not));
        }
        let s = &row.scene;
        let phi = crate::theory::packing_fraction(s.dim, s.density);
        let requested = match row.requested {
            ModelChoice::Auto => "auto".to_string(),
            m => m.fixed().map_or("md", |k| k.name()).to_string(),
        };
        match args.format {
            Format::Table => {
                writeln!(
                    out,
                    "#{} d={} N={} n={} (φ = {phi:.3}) α={} {}; model = {requested} (runs {}); target {:.1}% on N⟨ε²⟩{}",
                    s.index,
                    s.dim,
                    s.particles,
                    s.density,
                    s.alpha,
                    if s.shear_rate > 0.0 {
                        "sheared"
                    } else {
                        "cooling"
                    },
                    s.model.name(),
                    100.0 * target,
                    if p.input.target_given {
                        ""
                    } else {
                        " (no target_error: the error its planned trajectories give)"
                    }
                )?;
                for (c, t, cpu, why_not) in &cands {
                    let mark = if c.model == p.choice { "→" } else { " " };
                    let cost = match (t, cpu) {
                        (Some(t), Some(cpu)) => format!("{cpu:>9.0} CPU s ({t} traj.)"),
                        _ => format!("{:>25}", "—"),
                    };
                    let why = why_not.as_deref().unwrap_or(c.systematic.why());
                    writeln!(
                        out,
                        "  {mark} {:8} {cost}  {:>16}  {why}",
                        c.model.name(),
                        c.systematic.short()
                    )?;
                }
                writeln!(out, "    plan: {}", p.reason)?;
            }
            Format::Json => {
                let candidates: Vec<Value> = cands
                    .iter()
                    .map(|(c, t, cpu, why_not)| {
                        json!({
                            "model": c.model.name(),
                            "systematic": c.systematic.short(),
                            "source": why_not.as_deref().unwrap_or(c.systematic.why()),
                            "trajectories": t,
                            "cpu_seconds": cpu,
                        })
                    })
                    .collect();
                all.push(json!({
                    "index": s.index,
                    "dim": s.dim.get(),
                    "particles": s.particles,
                    "density": s.density,
                    "alpha": s.alpha,
                    "sheared": s.shear_rate > 0.0,
                    "requested": requested,
                    "runs": s.model.name(),
                    "target": target,
                    "target_given": p.input.target_given,
                    "choice": p.choice.name(),
                    "reason": p.reason,
                    "cpu_basis": basis,
                    "candidates": candidates,
                }));
            }
        }
    }
    if args.format == Format::Json {
        writeln!(out, "{}", serde_json::to_string_pretty(&all)?)?;
    }
    Ok(())
}
