//! `usf parts CONFIG`: N⟨ε²⟩ of every scene split into one particle's part and the
//! correlations between particles ([`crate::parts`]), as a TSV on standard output.
//!
//! In process, one trajectory after another: each is built by `Scene::build` with the
//! config's seed and sampled at the scene's `plan()` times, as `usf run` builds and samples
//! it (the same trajectories, so the same N⟨ε²⟩ to round-off), with every particle's energy
//! read at each sample. Units are the trajectories, or blocks of each as `Scene::batches`
//! cuts them. No partial is written: the split needs per-particle sums that the partial
//! format does not hold, and a line per scene is flushed as soon as it is done.
//!
//! After the split's columns, in the same units: the collision rate and the collisions'
//! ⟨(g·σ̂)²⟩ against molecular chaos' ([`crate::impacts`]), and the collision count over
//! windows of 1, 10 and 100 sample intervals, its Fano factor and its correlation with the
//! energy at the window's start ([`crate::count_windows`]). A column that cannot be had
//! (⟨(g·σ̂)²⟩ at α = 1 or under the TC model, a window longer than the trajectories) is `-`.

use crate::config::RunConfig;
use crate::count_windows::{CountWindows, WindowStats};
use crate::impacts::{Gas, ImpactSplit, Impacts};
use crate::parts::Parts;
use crate::scene::Scene;
use crate::spatial::Discretization;
use crate::stats::Estimate;
use crate::theory::{contact_value, packing_fraction};
use crate::trajectory::CpuClock;
use anyhow::{Context, Result, bail};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf parts configs/parts-2d.toml > parts.tsv\n  usf parts configs/parts-2d.toml --trajectories 4 --scenes 0,3"
)]
pub struct PartsArgs {
    /// The run's configuration file (particle models only: MD, DSMC, Enskog, spatial).
    pub config: PathBuf,
    /// Trajectories per scene (default: each scene's `trajectories`; a `target_error` is
    /// not followed).
    #[arg(long)]
    pub trajectories: Option<u64>,
    /// Only these scene indices (default: all).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Option<Vec<u32>>,
    /// The spatial Enskog DSMC's particles per cell (default: a run's, 20): for its
    /// discretization study; the other models ignore it.
    #[arg(long)]
    pub cell_occupancy: Option<f64>,
}

pub fn run(args: &PartsArgs, out: &mut impl Write) -> Result<()> {
    let cfg = RunConfig::from_file(&args.config)?;
    let mut scenes = cfg.scenes()?;
    if let Some(only) = &args.scenes {
        if let Some(bad) = only.iter().find(|i| **i as usize >= scenes.len()) {
            bail!(
                "--scenes: {} has no scene {bad} (it has {})",
                args.config.display(),
                scenes.len()
            );
        }
        scenes.retain(|s| only.contains(&s.index));
    }
    if let Some(t) = args.trajectories {
        if t < 1 {
            bail!("--trajectories must be at least 1, got {t}");
        }
        scenes.iter_mut().for_each(|s| s.trajectories = t);
    }
    let mut header = String::from(
        "scene\tmodel\td\talpha\tphi\tN\tL_over_lambda\ttrajectories\tunits\tsamples\tT\tT_err\tn_eps2\tn_eps2_err\tself\tself_err\tdistinct\tdistinct_err\tgaussian\tgaussian_err\tcumulant\tcumulant_err\tcpu_s",
    );
    header.push_str(
        "\trate\trate_err\trate_over_chaos\trate_over_chaos_err\tg2_over_4T\tg2_over_4T_err\tg2_chaos_over_4T\tg2_chaos_over_4T_err",
    );
    for w in WINDOWS {
        header.push_str(&format!(
            "\tw{w}_cpp\tw{w}_fano\tw{w}_fano_err\tw{w}_corr\tw{w}_corr_err"
        ));
    }
    let discretization = Discretization {
        cell_occupancy: args
            .cell_occupancy
            .unwrap_or(Discretization::default().cell_occupancy),
        ..Discretization::default()
    };
    discretization
        .validate()
        .map_err(|e| anyhow::anyhow!("--cell-occupancy: {e}"))?;
    writeln!(out, "{header}")?;
    out.flush()?;
    for scene in &scenes {
        let clock = CpuClock::start();
        let Sampled {
            parts,
            impacts,
            windows,
        } = scene_parts(scene, cfg.seed, &discretization)
            .with_context(|| format!("scene {} ({})", scene.index, scene.label()))?;
        let cpu = clock.seconds();
        let s = parts
            .split()
            .with_context(|| format!("scene {}", scene.index))?;
        let collisions = impacts
            .split()
            .with_context(|| format!("scene {}: the collisions", scene.index))?;
        let windows = windows.split();
        let temperature = 2.0 / scene.dim.f();
        let e = |x: &crate::stats::Estimate| format!("{:.5}\t{:.5}", x.value, x.error);
        write!(
            out,
            "{}\t{}\t{}\t{}\t{:.4}\t{}\t{:.2}\t{}\t{}\t{}\t{:.5}\t{:.5}\t{}\t{}\t{}\t{}\t{}\t{:.1}",
            scene.index,
            scene.model.name(),
            scene.dim.get(),
            scene.alpha,
            packing_fraction(scene.dim, scene.density),
            scene.particles,
            scene.box_side() / scene.mean_free_path(),
            scene.trajectories,
            s.units,
            s.samples,
            temperature * s.mean_energy.value,
            temperature * s.mean_energy.error,
            e(&s.n_eps2),
            e(&s.self_part),
            e(&s.distinct),
            e(&s.gaussian),
            e(&s.cumulant),
            cpu
        )?;
        writeln!(out, "{}", collision_columns(&collisions, &windows))?;
        out.flush()?;
    }
    Ok(())
}

/// Window lengths in sample intervals.
const WINDOWS: [u64; 3] = [1, 10, 100];

/// The columns after `cpu_s`, each led by a tab.
fn collision_columns(c: &ImpactSplit, windows: &[Option<WindowStats>]) -> String {
    let e = |x: &Estimate| format!("\t{:.6}\t{:.6}", x.value, x.error);
    let mut line = format!("\t{:.6}\t{:.6}", c.rate.value, c.rate.error);
    line += &e(&c.rate_over_chaos);
    line += &c.impact_over_4t.as_ref().map_or("\t-\t-".into(), e);
    line += &e(&c.chaos_impact_over_4t);
    for w in windows {
        match w {
            Some(w) => {
                line += &format!("\t{:.4}", w.per_particle.value);
                line += &format!("\t{:.4}\t{:.4}", w.fano.value, w.fano.error);
                line += &format!("\t{:.4}\t{:.4}", w.correlation.value, w.correlation.error);
            }
            None => line += "\t-\t-\t-\t-\t-",
        }
    }
    line
}

/// What a scene's trajectories leave: the split's sums, the collisions', the windows'.
struct Sampled {
    parts: Parts,
    impacts: Impacts,
    windows: CountWindows,
}

/// The molecular-chaos reference of a scene's model: MD and the Enskog DSMC collide at
/// Henderson's or Carnahan–Starling's χ with the shear offset across the contact, the
/// Boltzmann DSMC at χ = 1 without.
fn gas(scene: &Scene, particles: usize) -> Gas {
    let dense = scene.model.is_dense();
    Gas {
        dim: scene.dim,
        particles,
        density: scene.density,
        contact: if dense {
            contact_value(scene.dim, scene.density)
        } else {
            1.0
        },
        offset: if dense { scene.shear_rate } else { 0.0 },
        restitution: (scene.alpha < 1.0 && scene.tc_guard == 0.0).then_some(scene.alpha),
    }
}

/// Every trajectory of `scene`, sampled on its plan, into one [`Sampled`].
fn scene_parts(scene: &Scene, seed: u64, discretization: &Discretization) -> Result<Sampled> {
    let particles = usize::try_from(scene.particles)?;
    let plan = scene.plan();
    let (blocks, per_block) = scene.batches();
    let per_block = per_block.max(1);
    let mut parts = Parts::new(particles);
    let mut impacts = Impacts::new(gas(scene, particles));
    let mut windows = CountWindows::new(particles, &WINDOWS)?;
    for trajectory in 0..scene.trajectories {
        let mut model = scene.build_with(seed, trajectory, discretization)?;
        for k in 0..plan.samples {
            // Times from the index, as the runner's trajectories take them.
            let t = plan.start + k as f64 * plan.interval;
            model.advance_to(t)?;
            let Some(energies) = model.peculiar_energies() else {
                bail!(
                    "the {} model has no particles: its N⟨ε²⟩ cannot be split",
                    scene.model.name()
                );
            };
            let d = model.diagnostics();
            parts.push(&energies, &d.pressure_over_density)?;
            impacts.push(t, d.collisions, d.dissipated, &d.pressure_over_density)?;
            windows.push(d.collisions, model.energy_per_particle())?;
            // The last block takes what the others leave over.
            let done = k + 1;
            if done % per_block == 0 && done / per_block < blocks as u64 {
                parts.end_unit();
                impacts.end_unit();
                windows.end_unit();
            }
        }
        parts.end_unit();
        impacts.end_trajectory();
        windows.end_trajectory();
        eprintln!(
            "scene {} trajectory {}/{} done",
            scene.index,
            trajectory + 1,
            scene.trajectories
        );
    }
    Ok(Sampled {
        parts,
        impacts,
        windows,
    })
}
