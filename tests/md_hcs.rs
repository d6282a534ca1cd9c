//! MD of the unsheared inelastic gas: free cooling (Haff's law) and the homogeneous cooling
//! state held steady by the anti-drag of `md::scaled`, on both engines, d = 2 and 3.

use usf::md::{EngineKind, Md, MdParams};
use usf::model::Model;
use usf::rng::StreamId;
use usf::theory::{Dim, contact_value, cooling_rate_star, elastic_viscosity_bar};

fn params(particles: usize, density: f64, alpha: f64, anti_drag: f64) -> MdParams {
    MdParams {
        particles,
        density,
        restitution: alpha,
        shear_rate: 0.0,
        temperature: 1.0,
        tc: 0.0,
        anti_drag,
    }
}

fn md(dim: Dim, p: MdParams, kind: EngineKind, seed: u64) -> Md {
    Md::with_engine(dim, p, StreamId::new(seed, 0, 0).rng(), kind).unwrap()
}

/// ζ(T)/√T of MD's gas: the dilute cooling rate ζ* n T/η0 times Enskog's contact value.
fn cooling_coefficient(dim: Dim, p: &MdParams) -> f64 {
    let chi = contact_value(dim, p.density);
    cooling_rate_star(p.restitution, dim) * p.density * chi
        / (elastic_viscosity_bar(dim) * 2f64.sqrt())
}

/// α = 1 with b > 0: no collision changes the energy, so E(t) = E(0) e^{2bt} exactly,
/// through several rebases (each multiplies the engine's velocities by 2).
#[test]
fn an_elastic_gas_under_anti_drag_grows_as_exp_2bt() {
    let b = 0.4;
    let cases = [
        (
            "d=2 cells",
            Dim::Two,
            params(1000, 0.05, 1.0, b),
            EngineKind::Cells,
        ),
        (
            "d=2 reference",
            Dim::Two,
            params(100, 0.05, 1.0, b),
            EngineKind::Reference,
        ),
        (
            "d=3 cells",
            Dim::Three,
            params(1000, 0.02, 1.0, b),
            EngineKind::Cells,
        ),
        (
            "d=3 reference",
            Dim::Three,
            params(60, 0.05, 1.0, b),
            EngineKind::Reference,
        ),
    ];
    for (name, dim, p, kind) in cases {
        let mut m = md(dim, p, kind, 1);
        let e0 = m.energy_per_particle();
        let mut worst: f64 = 0.0;
        for k in 1..=40 {
            let t = 0.25 * k as f64;
            m.advance_to(t).unwrap();
            let want = e0 * (2.0 * b * t).exp();
            worst = worst.max((m.energy_per_particle() / want - 1.0).abs());
        }
        let collisions = m.diagnostics().collisions;
        println!(
            "{name}: {} rebases, {collisions} collisions, worst |E/(E0 e^2bt) − 1| = {worst:.1e}",
            m.rebases()
        );
        assert_eq!(m.rebases(), (b * 10.0 / std::f64::consts::LN_2) as u64);
        assert!(collisions > 0 && worst < 1e-12, "{name}: {worst:e}");
    }
}

/// The scaled-time run is the cooling run seen through t ↦ u = (e^{bt} − 1)/b, V = w e^{bt}:
/// the same positions at matching times, across rebases (until round-off, amplified by
/// each collision, separates the two: a collision per particle or so).
#[test]
fn a_rebase_does_not_change_the_trajectory() {
    let (b, dim) = (0.7, Dim::Two);
    for kind in [EngineKind::Cells, EngineKind::Reference] {
        let n = if kind == EngineKind::Cells { 800 } else { 150 };
        let mut driven = md(dim, params(n, 0.05, 0.9, b), kind, 2);
        let mut cooling = md(dim, params(n, 0.05, 0.9, 0.0), kind, 2);
        let l = (n as f64 / 0.05).sqrt();
        let mut worst: f64 = 0.0;
        let mut growth = Vec::new();
        for k in 1..=5 {
            let t = 0.5 * k as f64;
            let u = (b * t).exp_m1() / b;
            driven.advance_to(t).unwrap();
            cooling.advance_to(u).unwrap();
            let (a, c) = (
                driven.configuration().particles,
                cooling.configuration().particles,
            );
            for ((ra, va), (rc, vc)) in a.iter().zip(&c) {
                for k in 0..2 {
                    let dr = (ra[k] - rc[k] + 0.5 * l).rem_euclid(l) - 0.5 * l;
                    let dv = va[k] - vc[k] * (b * t).exp();
                    worst = worst.max(dr.abs()).max(dv.abs());
                }
            }
            growth.push(format!("{worst:.0e}"));
        }
        println!(
            "{kind:?}: {} rebases, {} collisions, worst position/velocity difference by t: {}",
            driven.rebases(),
            driven.diagnostics().collisions,
            growth.join(" ")
        );
        assert_eq!(driven.rebases(), 2);
        assert_eq!(
            driven.diagnostics().collisions,
            cooling.diagnostics().collisions
        );
        assert!(worst < 1e-9, "{kind:?}: {worst:e}");
    }
}

/// Both engines run the same driven trajectory, collision for collision, across rebases.
#[test]
fn cells_and_reference_agree_in_scaled_time() {
    for (dim, n, density) in [(Dim::Two, 400, 0.05), (Dim::Three, 300, 0.05)] {
        let p = params(n, density, 0.8, 0.3);
        let mut fast = md(dim, p, EngineKind::Cells, 3);
        let mut slow = md(dim, p, EngineKind::Reference, 3);
        let mut agreed = 0;
        for k in 1..=20 {
            let t = 0.25 * k as f64;
            fast.advance_to(t).unwrap();
            slow.advance_to(t).unwrap();
            let (ef, es) = (fast.energy_per_particle(), slow.energy_per_particle());
            let same = fast.diagnostics().collisions == slow.diagnostics().collisions;
            if !same || (ef / es - 1.0).abs() > 1e-9 {
                break;
            }
            agreed = k;
        }
        println!(
            "{dim:?}: agreed at {agreed} of 20 checkpoints ({} rebases, {} collisions)",
            fast.rebases(),
            fast.diagnostics().collisions
        );
        assert!(fast.rebases() >= 2 && agreed == 20, "{dim:?}: {agreed}");
    }
}

/// Without anti-drag the gas cools by Haff's law, T(t) = T0/(1 + ζ(T0) t/2)², ζ ∝ √T with
/// MD's Enskog-enhanced rate. Four trajectories to a quarter of T0: the mean of ln T against
/// the theory within 4 standard errors of the trajectories' spread, plus the first Sonine
/// cooling rate's own inaccuracy (under 1% of ζ* at these α, which the quarter of T0
/// turns into under 1% of T).
#[test]
fn without_anti_drag_the_gas_follows_haffs_law() {
    for (dim, n, density, alpha) in [
        (Dim::Two, 2000, 0.02, 0.9),
        (Dim::Two, 2000, 0.02, 0.7),
        (Dim::Three, 2000, 0.02, 0.8),
    ] {
        let p = params(n, density, alpha, 0.0);
        let c = cooling_coefficient(dim, &p);
        // T falls to T0/4 at c t/2 = 1.
        let t_end = 2.0 / c;
        let runs: Vec<Vec<f64>> = (0..4)
            .map(|seed| {
                let mut m = md(dim, p, EngineKind::Cells, 10 + seed);
                (1..=4)
                    .map(|k| {
                        m.advance_to(t_end * k as f64 / 4.0).unwrap();
                        (2.0 / dim.f() * m.energy_per_particle()).ln()
                    })
                    .collect()
            })
            .collect();
        for k in 0..4 {
            let t = t_end * (k + 1) as f64 / 4.0;
            let haff = -2.0 * (1.0 + 0.5 * c * t).ln();
            let x: Vec<f64> = runs.iter().map(|r| r[k]).collect();
            let mean = x.iter().sum::<f64>() / 4.0;
            let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 3.0).sqrt();
            let tol = 4.0 * sd / 2.0 + 0.01;
            println!(
                "{dim:?} α={alpha}: t = {t:.1}: ln T = {mean:.4} ± {:.4}, Haff {haff:.4} (T/T_Haff − 1 = {:+.4})",
                sd / 2.0,
                (mean - haff).exp() - 1.0
            );
            assert!((mean - haff).abs() < tol, "{dim:?} α={alpha} t={t}");
        }
    }
}
