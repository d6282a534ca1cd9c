//! `usf parts CONFIG`: N⟨ε²⟩ of every scene split into one particle's part and the
//! correlations between particles ([`crate::parts`]), as a TSV on standard output.
//!
//! In process, one trajectory after another: each is built by `Scene::build` with the
//! config's seed and sampled at the scene's `plan()` times, as `usf run` builds and samples
//! it (the same trajectories, so the same N⟨ε²⟩ to round-off), with every particle's energy
//! read at each sample. Units are the trajectories, or blocks of each as `Scene::batches`
//! cuts them. No partial is written: the split needs per-particle sums that the partial
//! format does not hold, and a line per scene is flushed as soon as it is done.

use crate::config::RunConfig;
use crate::parts::Parts;
use crate::scene::Scene;
use crate::theory::packing_fraction;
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
    /// The run's configuration file (particle models only: MD, DSMC, Enskog).
    pub config: PathBuf,
    /// Trajectories per scene (default: each scene's `trajectories`; a `target_error` is
    /// not followed).
    #[arg(long)]
    pub trajectories: Option<u64>,
    /// Only these scene indices (default: all).
    #[arg(long, value_delimiter = ',')]
    pub scenes: Option<Vec<u32>>,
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
    writeln!(
        out,
        "scene\tmodel\td\talpha\tphi\tN\tL_over_lambda\ttrajectories\tunits\tsamples\tT\tT_err\tn_eps2\tn_eps2_err\tself\tself_err\tdistinct\tdistinct_err\tgaussian\tgaussian_err\tcumulant\tcumulant_err\tcpu_s"
    )?;
    out.flush()?;
    for scene in &scenes {
        let clock = CpuClock::start();
        let parts = scene_parts(scene, cfg.seed)
            .with_context(|| format!("scene {} ({})", scene.index, scene.label()))?;
        let cpu = clock.seconds();
        let s = parts
            .split()
            .with_context(|| format!("scene {}", scene.index))?;
        let temperature = 2.0 / scene.dim.f();
        let e = |x: &crate::stats::Estimate| format!("{:.5}\t{:.5}", x.value, x.error);
        writeln!(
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
        out.flush()?;
    }
    Ok(())
}

/// Every trajectory of `scene`, sampled on its plan, into one [`Parts`].
fn scene_parts(scene: &Scene, seed: u64) -> Result<Parts> {
    let particles = usize::try_from(scene.particles)?;
    let plan = scene.plan();
    let (blocks, per_block) = scene.batches();
    let per_block = per_block.max(1);
    let mut parts = Parts::new(particles);
    for trajectory in 0..scene.trajectories {
        let mut model = scene.build(seed, trajectory)?;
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
            parts.push(&energies, &model.diagnostics().pressure_over_density)?;
            // The last block takes what the others leave over.
            let done = k + 1;
            if done % per_block == 0 && done / per_block < blocks as u64 {
                parts.end_unit();
            }
        }
        parts.end_unit();
        eprintln!(
            "scene {} trajectory {}/{} done",
            scene.index,
            trajectory + 1,
            scene.trajectories
        );
    }
    Ok(parts)
}
