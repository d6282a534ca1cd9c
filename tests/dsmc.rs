//! DSMC against kinetic theory: Haff's law, the fluctuations of the homogeneous cooling
//! state, and Grad's rheology of the steady shear flow. Figures are printed.

use usf::dsmc::{Dsmc, DsmcParams};
use usf::model::Model;
use usf::rng::StreamId;
use usf::stats::{Ensemble, ExpectedRates, SeriesStats, WindowRule, fit_decay};
use usf::theory::{self, Dim, Prediction};

/// Tolerance in standard errors for statistical assertions.
const K: f64 = 3.0;

fn scene(
    particles: usize,
    alpha: f64,
    shear_rate: f64,
    anti_drag: f64,
    temperature: f64,
) -> DsmcParams {
    DsmcParams {
        particles,
        density: 0.02,
        restitution: alpha,
        shear_rate,
        anti_drag,
        temperature,
        enskog: false,
    }
}

/// ζ0 = ζ* p/η0 at temperature T (dilute, first Sonine), in physical time units.
fn cooling_rate(alpha: f64, d: Dim, density: f64, t: f64) -> f64 {
    // η0 = η̄0 n m λ v0 = η̄0 (2T)^{1/2} σ^{-(d-1)}.
    let eta0 = theory::elastic_viscosity_bar(d) * (2.0 * t).sqrt();
    theory::cooling_rate_star(alpha, d) * density * t / eta0
}

#[test]
fn homogeneous_cooling_follows_haff() {
    for d in [Dim::Two, Dim::Three] {
        let alpha = 0.9;
        let n = 10_000;
        let zeta0 = cooling_rate(alpha, d, 0.02, 1.0);
        let horizon = 2.0 / zeta0; // T falls to about T(0)/4
        let checkpoints: Vec<f64> = (1..=8).map(|k| horizon * k as f64 / 8.0).collect();
        let mut worst: f64 = 0.0;
        let trajectories = 8;
        let mut mean_t = vec![0.0; checkpoints.len()];
        for traj in 0..trajectories {
            let mut m = Dsmc::new(
                d,
                scene(n, alpha, 0.0, 0.0, 1.0),
                StreamId::new(1, 0, traj).rng(),
            )
            .unwrap();
            for (c, &t) in checkpoints.iter().enumerate() {
                m.advance_to(t).unwrap();
                mean_t[c] += 2.0 * m.energy_per_particle() / d.f() / trajectories as f64;
            }
        }
        for (c, &t) in checkpoints.iter().enumerate() {
            let haff = 1.0 / (1.0 + zeta0 * t / 2.0).powi(2);
            worst = worst.max((mean_t[c] / haff - 1.0).abs());
        }
        println!(
            "d={d} α={alpha}: ensemble T(t)/T_Haff(t) − 1 at most {worst:.4} down to T = {:.3} T(0) ({trajectories} × {n} particles)",
            mean_t.last().unwrap()
        );
        assert!(worst < 0.01);
    }
}

/// Energy series of one DSMC trajectory, sampled every `interval_s` (units of s).
fn energy_ensemble(
    d: Dim,
    p: DsmcParams,
    trajectories: u64,
    warmup: f64,
    length_s: f64,
    interval_s: f64,
    lags: usize,
) -> (Ensemble, f64, Vec<[f64; 6]>) {
    // s = v0 t/λ with v0 from the steady temperature (T(0) is chosen at it).
    let v0 = (2.0 * p.temperature).sqrt();
    let dt = interval_s / (v0 * p.density);
    let reference = d.f() / 2.0 * p.temperature;
    let mut stresses = Vec::new();
    let units: Vec<SeriesStats> = (0..trajectories)
        .map(|k| {
            let mut m = Dsmc::new(d, p, StreamId::new(2026, 1, k).rng()).unwrap();
            m.advance_to(warmup).unwrap();
            let mut s = SeriesStats::new(reference, lags);
            let mut sum = [0.0; 6];
            let steps = (length_s / interval_s) as usize;
            for i in 1..=steps {
                m.advance_to(warmup + i as f64 * dt).unwrap();
                s.push(m.energy_per_particle());
                let pt = m.diagnostics().pressure_over_density;
                (0..6).for_each(|c| sum[c] += pt[c] / steps as f64);
            }
            s.finish();
            stresses.push(sum);
            s
        })
        .collect();
    let e = Ensemble::new(&units, p.particles as u64, interval_s).unwrap();
    (e, dt, stresses)
}

#[test]
fn homogeneous_cooling_state_fluctuations() {
    let d = Dim::Two;
    for alpha in [0.97, 0.9, 0.7] {
        let th = Prediction::new(alpha, d).unwrap();
        let b = cooling_rate(alpha, d, 0.02, 1.0) / 2.0;
        let p = scene(100, alpha, 0.0, b, 1.0);
        let tau = 1.0 / th.hcs_decay_rate; // correlation time in s
        let (e, _, _) = energy_ensemble(
            d,
            p,
            20,
            10.0 * tau / (2f64.sqrt() * 0.02),
            300.0 * tau,
            tau / 20.0,
            100,
        );
        let expected = ExpectedRates {
            slow: th.hcs_decay_rate,
            fast: Some(-th.lambda4_bar),
        };
        let fit = fit_decay(&e, WindowRule::default(), expected).unwrap();
        println!(
            "HCS d=2 α={alpha}: N<eps^2> = {:.4} ± {:.4} (4 a33 = {:.4}, {:+.1}%); decay {:.4} ± {:.4} (ζ̄0/2 = {:.4}, {:+.1}%)",
            e.n_eps2.value,
            e.n_eps2.error,
            th.hcs_n_eps2,
            100.0 * (e.n_eps2.value / th.hcs_n_eps2 - 1.0),
            fit.rate.value,
            fit.rate.error,
            th.hcs_decay_rate,
            100.0 * (fit.rate.value / th.hcs_decay_rate - 1.0),
        );
        if alpha == 0.97 {
            // Near the elastic limit the theory must hold: the decay rate within K σ, and
            // N⟨ε²⟩ within the first-Sonine theory's own accuracy. Measured here: −6 ± 2 %
            // (N = 50, 100, 400 alike), so 10% is the theory's error, not the noise's.
            assert!(fit.rate.sigmas_from(th.hcs_decay_rate) < K);
            assert!((e.n_eps2.value / th.hcs_n_eps2 - 1.0).abs() < 0.10);
            // The misprinted b(α) of Eq. (3.16) (α² for α³) predicts 42% more: DSMC rules it out.
            let misprint = 4.0 * (th.a33 + misprint_shift(alpha));
            println!(
                "  misprinted Eq. (3.16) would give {misprint:.4}: {:.0}σ away",
                e.n_eps2.sigmas_from(misprint)
            );
            assert!(e.n_eps2.sigmas_from(misprint) > 5.0 * K);
        }
    }
}

/// b(α) with the misprinted α² minus the corrected one, d = 2.
fn misprint_shift(alpha: f64) -> f64 {
    let d = 2.0;
    let den = 6.0 * d * (2.0 * d + 1.0) - 2.0 * d * (11.0 - 2.0 * d) * alpha
        + 12.0 * d * alpha.powi(2)
        - 12.0 * d * alpha.powi(3);
    2.0 * (10.0 - d) * (alpha.powi(2) - alpha.powi(3)) / den
}

#[test]
fn shear_flow_matches_grad_rheology() {
    let d = Dim::Two;
    let alpha = 0.9;
    let th = Prediction::new(alpha, d).unwrap();
    let a = 6.32e-3;
    let t_grad = theory::steady_temperature(a, 0.02, th.a_s_grad).unwrap();
    let p = scene(1000, alpha, a, 0.0, t_grad);
    let tau = 1.0 / th.zeta0_bar;
    let warmup = 20.0 * tau / ((2.0 * t_grad).sqrt() * 0.02);
    let (e, _, stresses) = energy_ensemble(d, p, 8, warmup, 100.0 * tau, tau / 10.0, 40);
    let mean = |c: usize| stresses.iter().map(|s| s[c]).sum::<f64>() / stresses.len() as f64;
    let pressure = (mean(0) + mean(1)) / 2.0;
    let temperature = pressure;
    let a_s = a / (0.02 * (2.0 * temperature).sqrt());
    for (name, got, grad) in [
        ("P_xx/p", mean(0) / pressure, th.p_xx),
        ("P_yy/p", mean(1) / pressure, th.p_yy),
        ("P_xy/p", mean(3) / pressure, th.p_xy),
        ("a_s", a_s, th.a_s_grad),
    ] {
        println!(
            "USF d=2 α={alpha}: {name} = {got:.4} (Grad {grad:.4}, {:+.2}%)",
            100.0 * (got / grad - 1.0)
        );
        assert!((got / grad - 1.0).abs() < 0.03, "{name}");
    }
    println!(
        "USF N<eps^2> = {:.4} ± {:.4}",
        e.n_eps2.value, e.n_eps2.error
    );
}

/// A configuration without shear runs DSMC in the homogeneous cooling state's scaled
/// variables: steady at the requested temperature, fluctuating as the HCS theory says.
#[test]
fn an_unsheared_dsmc_scene_samples_the_homogeneous_cooling_state() {
    let config = usf::config::RunConfig::from_toml(
        "name = \"h\"\nseed = 3\n[[scene]]\nmodel = \"dsmc\"\nshear_rate = 0.0\n\
         particles = 500\nalpha = 0.9\ntrajectories = 16\ninitial_temperature = 2.0\n",
    )
    .unwrap();
    let scene = &config.scenes().unwrap()[0];
    let th = Prediction::new(0.9, Dim::Two).unwrap();
    assert!(
        (scene.anti_drag() / (cooling_rate(0.9, Dim::Two, 0.02, 2.0) / 2.0) - 1.0).abs() < 1e-12
    );
    let rec = usf::results::run_in_process(scene, 3, 0..scene.trajectories).unwrap();
    let s = serde_json::to_value(usf::results::scene_result(scene, &rec).summary).unwrap();
    let t = (
        s["steady"]["temperature"]["value"].as_f64().unwrap(),
        s["steady"]["temperature"]["error"].as_f64().unwrap(),
    );
    let n = (
        s["N_eps2"]["value"].as_f64().unwrap(),
        s["N_eps2"]["error"].as_f64().unwrap(),
    );
    let g = (
        s["decay_rate"]["value"].as_f64().unwrap(),
        s["decay_rate"]["error"].as_f64().unwrap(),
    );
    println!(
        "HCS config α=0.9: T = {:.4} ± {:.4} (2); N<eps^2> = {:.4} ± {:.4} (4 a33 = {:.4}); γ = {:.4} ± {:.4} (ζ̄0/2 = {:.4}); flags {}",
        t.0, t.1, n.0, n.1, th.hcs_n_eps2, g.0, g.1, th.hcs_decay_rate, s["flags"]
    );
    // The anti-drag is set from the first-Sonine ζ0, so T is steady at 2 to the Sonine
    // theory's accuracy; the rate within K σ; N⟨ε²⟩ within the theory's own −6 ± 2%
    // (homogeneous_cooling_state_fluctuations) and K σ.
    assert!((t.0 / 2.0 - 1.0).abs() < 0.01, "T = {}", t.0);
    assert!((g.0 - th.hcs_decay_rate).abs() < K * g.1);
    assert!((n.0 / th.hcs_n_eps2 - 1.0).abs() < 0.10 + K * n.1 / n.0);
    assert_eq!(s["theory"]["hcs_N_eps2"].as_f64(), Some(th.hcs_n_eps2));
    assert!(s["flags"].as_array().unwrap().is_empty(), "{}", s["flags"]);
}
