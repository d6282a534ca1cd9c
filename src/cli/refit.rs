//! `usf refit RESULTS… [--start LIST] [--span S]`: the decay rate of each scene refitted on
//! other windows, from the trajectories in partial.postcard, beside the window the summary
//! used: how much the rate depends on where the fit starts (the rounded top) and how long
//! it runs (the tail). Error bars are the jackknife over units, as in the summary.

use crate::results::{Partial, ensemble};
use crate::stats::{WindowRule, fit_decay};
use anyhow::{Result, bail};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  usf refit results/quick --start 0.25,1,2")]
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
}

pub fn run(args: &RefitArgs, out: &mut impl Write) -> Result<()> {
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
    for dir in &args.results {
        let partial = Partial::read(&dir.join("partial.postcard"))?;
        for (scene, rec) in partial.scenes.iter().zip(&partial.records) {
            let units: Vec<_> = rec.units().cloned().collect();
            let Ok((e, _, _)) = ensemble(scene, &units) else {
                continue;
            };
            let expected = scene.expected_decay_rates();
            let default = fit_decay(&e, WindowRule::default(), expected).ok();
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
                let label = format!(
                    "{}\t{}\t{}\t{}\t{}\t{}\t{kind}\t{}",
                    partial.name,
                    scene.index,
                    scene.model.name(),
                    scene.dim.get(),
                    scene.particles,
                    scene.alpha,
                    if kind == "default" {
                        "-".into()
                    } else {
                        rule.start.to_string()
                    }
                );
                match fit_decay(&e, rule, expected) {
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
        }
    }
    Ok(())
}
