//! The Langevin model is the known answer: its N⟨ε²⟩ is the untruncated Eq. (4.5) and its
//! correlation decays at ζ̄0. These tests check the model and the estimators together.

use usf::langevin::{Langevin, LangevinParams};
use usf::rng::StreamId;
use usf::stats::{Ensemble, ExpectedRates, SeriesStats, WindowRule, fit_decay};
use usf::theory::{Dim, Prediction};

/// Tolerance in standard errors for every statistical assertion here.
const K: f64 = 3.0;

fn ensemble(
    alpha: f64,
    trajectories: u64,
    length: f64,
    interval: f64,
    lags: usize,
    seed: u64,
) -> Ensemble {
    let particles = 2000;
    let params = LangevinParams::new(alpha, Dim::Two, particles).unwrap();
    let reference = 1.0; // (d/2) T with T = 1
    let units: Vec<SeriesStats> = (0..trajectories)
        .map(|k| {
            let mut m = Langevin::new(params, StreamId::new(seed, 0, k).rng());
            let mut s = SeriesStats::new(reference, lags);
            let steps = (length / interval) as usize;
            for _ in 0..steps {
                m.step(interval);
                s.push(1.0 + m.epsilon());
            }
            s.finish();
            s
        })
        .collect();
    Ensemble::new(&units, particles, interval).unwrap()
}

#[test]
fn langevin_recovers_variance_and_decay_rate() {
    for alpha in [0.9, 0.7] {
        let theory = Prediction::new(alpha, Dim::Two).unwrap();
        let e = ensemble(alpha, 64, 2000.0, 0.1, 250, 20261213);
        let expected = ExpectedRates {
            slow: theory.zeta0_bar,
            fast: Some(-theory.lambda4_bar),
        };
        let fit = fit_decay(&e, WindowRule::default(), expected).unwrap();
        println!(
            "α={alpha}: N<eps^2> = {:.4} ± {:.4} (exact {:.4}, {:.1}σ); γ = {:.4} ± {:.4} over s∈[{:.1},{:.1}] (ζ̄0 = {:.4}, {:.1}σ), χ²/dof {:.2}",
            e.n_eps2.value,
            e.n_eps2.error,
            theory.n_eps2_untruncated,
            e.n_eps2.sigmas_from(theory.n_eps2_untruncated),
            fit.rate.value,
            fit.rate.error,
            fit.window[0],
            fit.window[1],
            theory.zeta0_bar,
            fit.rate.sigmas_from(theory.zeta0_bar),
            fit.chi2_per_dof,
        );
        assert!(e.n_eps2.sigmas_from(theory.n_eps2_untruncated) < K);
        assert!(fit.rate.sigmas_from(theory.zeta0_bar) < K);
        // Gaussian noise in, Gaussian energy out.
        assert!(e.skewness.sigmas_from(0.0) < K, "skewness {:?}", e.skewness);
        assert!(
            e.excess_kurtosis.sigmas_from(0.0) < K,
            "kurtosis {:?}",
            e.excess_kurtosis
        );
    }
}

#[test]
fn langevin_correlation_matches_exact_curve() {
    let alpha = 0.8;
    let params = LangevinParams::new(alpha, Dim::Two, 2000).unwrap();
    let e = ensemble(alpha, 32, 2000.0, 0.25, 40, 7);
    let mut worst: f64 = 0.0;
    for (k, c) in e.correlation.iter().enumerate() {
        worst = worst.max(c.sigmas_from(params.correlation(k as f64 * 0.25)));
    }
    println!("C*(s) for s ≤ 10 at α={alpha}: worst deviation {worst:.2}σ over 41 lags");
    // 41 correlated lags: allow the 4σ that the largest of ~41 draws can reach.
    assert!(worst < 4.0);
}
