//! `usf refit RESULTS… [--start LIST] [--span S]`: the decay rate of each scene refitted on
//! other windows, from the trajectories in partial.postcard, beside the window the summary
//! used: how much the rate depends on where the fit starts (the rounded top) and how long
//! it runs (the tail). Error bars are the jackknife over units, as in the summary.
//!
//! `--units` asks instead which unit moves the error bars: each unit's leave-one-out N⟨ε²⟩
//! and γ (default window) and its share of the jackknife. How the small error bar of
//! quick.toml's MD scene was traced (docs/study.md, "MD's error bars, checked on MD").

use crate::results::{Partial, SceneRecord, ensemble};
use crate::scene::Scene;
use crate::stats::{Ensemble, WindowRule, fit_decay};
use anyhow::{Result, bail};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf refit results/quick --start 0.25,1,2\n  usf refit results/quick --units"
)]
pub struct RefitArgs {
    /// Results folders written by `usf run` (their partial.postcard is read).
    #[arg(required = true)]
    pub results: Vec<PathBuf>,
    /// Window starts, in units of the theory's correlation time 1/γ_p (the fast mode's
    /// clearance is not imposed on these).
    #[arg(long, value_delimiter = ',', default_value = "0.25,0.5,1,1.5,2,3")]
    pub start: Vec<f64>,
    /// Window length, in units of 1/γ_p (it may end earlier, at the noise floor).
    #[arg(long, default_value_t = WindowRule::default().span)]
    pub span: f64,
    /// Instead of other windows: every unit (trajectory, or block of one) with the scene's
    /// N⟨ε²⟩ and γ left without it, and its influence (M − 1)(mean − left-out value), whose
    /// root mean square over M(M − 1) is the jackknife error: the unit that sets the error bar
    /// stands out.
    #[arg(long, conflicts_with_all = ["start", "span"])]
    pub units: bool,
}

pub fn run(args: &RefitArgs, out: &mut impl Write) -> Result<()> {
    if args.units {
        return units(args, out);
    }
    if let Some(s) = args.start.iter().find(|s| !(s.is_finite() && **s >= 0.0)) {
        bail!("--start values must be finite and ≥ 0 (in units of 1/γ), got {s}");
    }
    if !(args.span.is_finite() && args.span > 0.0) {
        bail!(
            "--span must be a finite number > 0 (in units of 1/γ), got {}",
            args.span
        );
    }
    writeln!(
        out,
        "set\tscene\tmodel\td\tN\talpha\twindow\tstart_gamma\ts_start\ts_end\tpoints\trate\terror\trate_over_default"
    )?;
    for_each_scene(&args.results, |set, scene, _, e| {
        let expected = scene.expected_decay_rates();
        let default = fit_decay(e, WindowRule::default(), expected).ok();
        let base = default.as_ref().map(|f| f.rate.value);
        let rules = std::iter::once(("default", WindowRule::default())).chain(
            args.start.iter().map(|&start| {
                let rule = WindowRule {
                    start,
                    fast_clear: 0.0,
                    span: args.span,
                    ..WindowRule::default()
                };
                ("start", rule)
            }),
        );
        for (kind, rule) in rules {
            let start = if kind == "default" {
                "-".into()
            } else {
                rule.start.to_string()
            };
            let label = format!("{}\t{kind}\t{start}", columns(set, scene));
            match fit_decay(e, rule, expected) {
                Ok(f) => writeln!(
                    out,
                    "{label}\t{:.4}\t{:.4}\t{}\t{:.5}\t{:.5}\t{}",
                    f.window[0],
                    f.window[1],
                    f.points,
                    f.rate.value,
                    f.rate.error,
                    base.map_or("-".into(), |b| format!("{:.4}", f.rate.value / b))
                )?,
                Err(err) => writeln!(out, "{label}\t-\t-\t-\t-\t-\t- ({err})")?,
            }
        }
        Ok(())
    })
}

/// Leave-one-out values and jackknife influences of every unit, scene by scene: the very
/// values the summary's error bars are computed from (same window, same weights).
fn units(args: &RefitArgs, out: &mut impl Write) -> Result<()> {
    writeln!(
        out,
        "set\tscene\tmodel\td\tN\talpha\ttrajectory\tblock\tN_eps2_without\tN_eps2_influence\trate_without\trate_influence"
    )?;
    // (M − 1)(mean − x_k): the jackknife error is their root mean square over M(M − 1).
    let influences = |v: &[f64]| -> Vec<f64> {
        let m = v.len() as f64;
        let mean = v.iter().sum::<f64>() / m;
        v.iter().map(|x| (m - 1.0) * (mean - x)).collect()
    };
    for_each_scene(&args.results, |set, scene, rec, e| {
        let n_without = e.leave_one_out_n_eps2();
        let n_influence = influences(n_without);
        let fit = fit_decay(e, WindowRule::default(), scene.expected_decay_rates()).ok();
        let r_without = fit.as_ref().map(|f| f.leave_one_out.as_slice());
        let r_influence = r_without.map(influences);
        let rate =
            |v: Option<&[f64]>, u: usize| v.map_or("-".to_string(), |x| format!("{:.6}", x[u]));
        let labels = rec
            .done
            .iter()
            .flat_map(|(&k, t)| (0..t.units.len()).map(move |b| (k, b)));
        for (u, (trajectory, block)) in labels.enumerate() {
            writeln!(
                out,
                "{}\t{trajectory}\t{block}\t{:.6}\t{:.6}\t{}\t{}",
                columns(set, scene),
                n_without[u],
                n_influence[u],
                rate(r_without, u),
                rate(r_influence.as_deref(), u),
            )?;
        }
        Ok(())
    })
}

/// Calls `each` with every scene of every results folder that has an ensemble (a scene
/// with fewer than 2 units is left out, as the summary leaves it without estimates).
fn for_each_scene(
    dirs: &[PathBuf],
    mut each: impl FnMut(&str, &Scene, &SceneRecord, &Ensemble) -> Result<()>,
) -> Result<()> {
    for dir in dirs {
        let partial = Partial::read(&dir.join("partial.postcard"))?;
        for (scene, rec) in partial.scenes.iter().zip(&partial.records) {
            let units: Vec<_> = rec.units().cloned().collect();
            if let Ok((e, _, _)) = ensemble(scene, &units) {
                each(&partial.name, scene, rec, &e)?;
            }
        }
    }
    Ok(())
}

/// The columns that name a scene: set, scene, model, d, N, alpha.
fn columns(set: &str, scene: &Scene) -> String {
    format!(
        "{set}\t{}\t{}\t{}\t{}\t{}",
        scene.index,
        scene.model.name(),
        scene.dim.get(),
        scene.particles,
        scene.alpha
    )
}
