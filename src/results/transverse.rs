//! The slowest transverse velocity mode of MD without shear: its time correlation over the
//! trajectories, and its decay rate against fluctuating hydrodynamics' νk² − ζ/2 (the
//! measurement of Brey et al., EPL 84, 24002 (2008), in the cooling state; νk² in the
//! elastic gas).
//!
//! Each trajectory keeps the lag products of the mode's amplitude
//! ([`crate::trajectory::TransverseCorrelation`]); here they are pooled, weighted by the pairs
//! behind each lag, with jackknife errors over trajectories, and fitted by the same estimator
//! as the energy's C*(s) ([`crate::stats::fit_correlation`]).

use super::SceneRecord;
use super::format::{TransverseEntry, TransverseFit};
use crate::scene::Scene;
use crate::stats::{CorrelationView, ExpectedRates, WindowRule, fit_correlation, jackknife_of};
use crate::trajectory::TransverseCorrelation;

/// The scene's transverse-mode entry of summary.json and its CSV (s, C, error), if its
/// trajectories kept the mode (MD without shear, partial format 6 on).
pub(super) fn transverse(scene: &Scene, rec: &SceneRecord) -> Option<(TransverseEntry, String)> {
    let plan = scene.transverse_plan()?;
    let kept: Vec<&TransverseCorrelation> = rec
        .done
        .values()
        .filter_map(|t| t.end.transverse.as_ref())
        .filter(|t| t.stride == plan.stride && t.products.len() == plan.lags + 1)
        .collect();
    if kept.len() < 2 {
        return None;
    }
    let lags = plan.lags;
    let pooled = |skip: Option<usize>| -> Vec<f64> {
        let mean: Vec<f64> = (0..=lags)
            .map(|k| {
                let (mut num, mut den) = (0.0, 0.0);
                for (i, t) in kept.iter().enumerate() {
                    if Some(i) != skip {
                        let w = t.pairs(k) as f64;
                        num += w * t.products[k] as f64;
                        den += w;
                    }
                }
                if den > 0.0 { num / den } else { f64::NAN }
            })
            .collect();
        mean.iter().map(|m| m / mean[0]).collect()
    };
    let full = pooled(None);
    let leave_out: Vec<Vec<f64>> = (0..kept.len()).map(|i| pooled(Some(i))).collect();
    let correlation: Vec<_> = (0..=lags)
        .map(|k| {
            let loo: Vec<f64> = leave_out.iter().map(|c| c[k]).collect();
            jackknife_of(full[k], &loo)
        })
        .collect();
    let step = plan.stride as f64 * scene.sample_every;
    let view = CorrelationView {
        interval: step,
        correlation: &correlation,
        full: &full,
        jackknife: &leave_out,
    };
    let mut entry = TransverseEntry {
        k_lambda: std::f64::consts::TAU / (scene.box_side() / scene.mean_free_path()),
        theory_rate: plan.theory_rate,
        viscous_rate: plan.viscous_rate,
        anti_drag_rate: plan.anti_drag_rate,
        lag_step_s: step,
        lags,
        trajectories: kept.len(),
        rate: None,
        fit: None,
        fit_failed: None,
    };
    if plan.theory_rate > 0.0 {
        let expected = ExpectedRates {
            slow: plan.theory_rate,
            fast: scene.expected_decay_rates().fast,
        };
        match fit_correlation(view, WindowRule::default(), expected) {
            Ok(f) => {
                entry.rate = Some(f.rate);
                entry.fit = Some(TransverseFit {
                    // JSON has no ∞: an open upper end is null.
                    rate_interval: f
                        .rate_interval()
                        .map(|[lo, hi]| [Some(lo), hi.is_finite().then_some(hi)]),
                    window: f.window,
                    points: f.points,
                    curvature: f.curvature,
                    recentred: f.recentred,
                    noise_limited: f.noise_limited,
                });
            }
            Err(e) => entry.fit_failed = Some(e.to_string()),
        }
    } else {
        entry.fit_failed = Some(
            "the box is past the critical side: the theory's mode grows, no decay to fit".into(),
        );
    }
    let mut csv = String::from("s,C,error\n");
    for (k, c) in correlation.iter().enumerate() {
        csv.push_str(&format!("{},{},{}\n", k as f64 * step, c.value, c.error));
    }
    Some((entry, csv))
}
