//! The reference MD engine against mechanics and kinetic theory. Figures are printed.

use usf::md::reference::{MdParams, ReferenceMd};
use usf::model::Model;
use usf::rng::StreamId;
use usf::theory::{self, Dim, Prediction};

fn scene(
    particles: usize,
    density: f64,
    alpha: f64,
    shear_rate: f64,
    temperature: f64,
) -> MdParams {
    MdParams {
        particles,
        density,
        restitution: alpha,
        shear_rate,
        temperature,
    }
}

/// Runs until `collisions` have happened, in slices of `dt`.
fn run_collisions<const D: usize>(m: &mut ReferenceMd<D>, collisions: u64, dt: f64) {
    while m.diagnostics().collisions < collisions {
        let t = m.time() + dt;
        m.advance_to(t).unwrap();
    }
}

#[test]
fn elastic_conserves_energy_momentum_and_never_overlaps() {
    let mut m = ReferenceMd::<2>::new(
        scene(200, 0.05, 1.0, 0.0, 1.0),
        StreamId::new(1, 0, 0).rng(),
    )
    .unwrap();
    let e0 = m.energy_per_particle();
    run_collisions(&mut m, 100_000, 5.0);
    let drift = (m.energy_per_particle() / e0 - 1.0).abs();
    let direct = (m.energy_direct() / e0 - 1.0).abs();
    let p = m.peculiar_momentum();
    let dmin = m.min_distance();
    println!(
        "d=2: {} collisions, energy drift {drift:.1e} (sums), {direct:.1e} (direct), momentum {p:?}, min distance {dmin}",
        m.diagnostics().collisions
    );
    assert!(drift < 1e-10 && direct < 1e-10);
    assert!(p.iter().all(|c| c.abs() < 1e-12));
    assert!(dmin > 1.0 - 1e-9);

    let mut m = ReferenceMd::<3>::new(
        scene(150, 0.02, 1.0, 0.0, 1.0),
        StreamId::new(1, 0, 1).rng(),
    )
    .unwrap();
    let e0 = m.energy_per_particle();
    run_collisions(&mut m, 20_000, 5.0);
    let drift = (m.energy_direct() / e0 - 1.0).abs();
    println!(
        "d=3: {} collisions, energy drift {drift:.1e}, min distance {}",
        m.diagnostics().collisions,
        m.min_distance()
    );
    assert!(drift < 1e-10);
    assert!(m.min_distance() > 1.0 - 1e-9);
}

#[test]
fn elastic_collision_frequency_is_enskog() {
    // Hard disks at packing fraction φ: ν = n g(σ) 2 ⟨|g|⟩, with Henderson's g(σ) = (1 − 7φ/16)/(1 − φ)²
    // and ⟨|g|⟩ = (πT)^{1/2}; each particle meets N − 1 others.
    let (n_part, density) = (200usize, 0.0637);
    let phi = std::f64::consts::PI * density / 4.0;
    let contact = (1.0 - 7.0 * phi / 16.0) / (1.0 - phi).powi(2);
    let nu = density * (n_part as f64 - 1.0) / n_part as f64
        * contact
        * 2.0
        * std::f64::consts::PI.sqrt();
    // Collision counts in blocks, over independent trajectories: the spread gives the error.
    let mut rates = Vec::new();
    for k in 0..8 {
        let mut m = ReferenceMd::<2>::new(
            scene(n_part, density, 1.0, 0.0, 1.0),
            StreamId::new(3, 0, k).rng(),
        )
        .unwrap();
        m.advance_to(20.0).unwrap();
        let (c0, t0) = (m.diagnostics().collisions, m.time());
        m.advance_to(t0 + 200.0).unwrap();
        rates.push(2.0 * (m.diagnostics().collisions - c0) as f64 / (n_part as f64 * 200.0));
    }
    let mean = rates.iter().sum::<f64>() / rates.len() as f64;
    let err = (rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>()
        / (rates.len() * (rates.len() - 1)) as f64)
        .sqrt();
    println!(
        "φ={phi:.4}: collision frequency {mean:.5} ± {err:.5}, Enskog {nu:.5} ({:.1}σ)",
        (mean - nu).abs() / err
    );
    assert!((mean - nu).abs() < 3.0 * err);
}

#[test]
fn homogeneous_cooling_follows_haff() {
    let (alpha, density, n_part) = (0.9, 0.02, 400usize);
    let d = Dim::Two;
    let phi = std::f64::consts::PI * density / 4.0;
    let contact = (1.0 - 7.0 * phi / 16.0) / (1.0 - phi).powi(2);
    let eta0 = theory::elastic_viscosity_bar(d) * 2f64.sqrt();
    let zeta0 = contact * theory::cooling_rate_star(alpha, d) * density / eta0;
    let horizon = 1.0 / zeta0; // T falls to about 0.44 T(0): the gas stays homogeneous
    let checkpoints: Vec<f64> = (1..=5).map(|k| horizon * k as f64 / 5.0).collect();
    let mut mean_t = vec![0.0; checkpoints.len()];
    let trajectories = 6;
    for k in 0..trajectories {
        let mut m = ReferenceMd::<2>::new(
            scene(n_part, density, alpha, 0.0, 1.0),
            StreamId::new(4, 0, k).rng(),
        )
        .unwrap();
        for (c, &t) in checkpoints.iter().enumerate() {
            m.advance_to(t).unwrap();
            mean_t[c] += m.energy_per_particle() / trajectories as f64; // T = E/N in d = 2
        }
    }
    let worst = checkpoints
        .iter()
        .zip(&mean_t)
        .map(|(t, temp)| (temp * (1.0 + zeta0 * t / 2.0).powi(2) - 1.0).abs())
        .fold(0.0, f64::max);
    println!(
        "MD d=2 α={alpha}: T(t)/T_Haff(t) − 1 at most {worst:.4} down to T = {:.3} (Enskog g(σ) = {contact:.4})",
        mean_t.last().unwrap()
    );
    assert!(worst < 0.03);
}

#[test]
fn lees_edwards_sums_and_momentum_stay_exact() {
    let alpha = 0.9;
    let th = Prediction::new(alpha, Dim::Two).unwrap();
    let a = 6.32e-3;
    let t0 = theory::steady_temperature(a, 0.02, th.a_s_grad).unwrap();
    let mut m = ReferenceMd::<2>::new(scene(300, 0.02, alpha, a, t0), StreamId::new(5, 0, 0).rng())
        .unwrap();
    run_collisions(&mut m, 30_000, 20.0);
    let (sums, direct) = (m.energy_per_particle(), m.energy_direct());
    let p = m.peculiar_momentum();
    println!(
        "LE: after {} collisions E/N = {sums:.6} (sums) vs {direct:.6} (direct), peculiar momentum {p:?}, min distance {:.6}",
        m.diagnostics().collisions,
        m.min_distance()
    );
    assert!((sums / direct - 1.0).abs() < 1e-10);
    assert!(p.iter().all(|c| c.abs() < 1e-10));
    assert!(m.min_distance() > 1.0 - 1e-9);
}

#[test]
fn shear_flow_reaches_grad_shear_rate() {
    let alpha = 0.9;
    let d = Dim::Two;
    let th = Prediction::new(alpha, d).unwrap();
    let (a, density) = (6.32e-3, 0.02);
    let t0 = theory::steady_temperature(a, density, th.a_s_grad).unwrap();
    let n_part = 400;
    let mut temps = Vec::new();
    for k in 0..4 {
        let mut m = ReferenceMd::<2>::new(
            scene(n_part, density, alpha, a, t0),
            StreamId::new(6, 0, k).rng(),
        )
        .unwrap();
        // ~40 collisions per particle of warm-up (5 relaxation times 1/ζ̄0), then sample.
        run_collisions(&mut m, 20 * n_part as u64, 20.0);
        let mut sum = 0.0;
        let samples = 200;
        for _ in 0..samples {
            let t = m.time() + 10.0;
            m.advance_to(t).unwrap();
            sum += m.energy_per_particle() / samples as f64;
        }
        temps.push(sum);
    }
    let temperature = temps.iter().sum::<f64>() / temps.len() as f64; // T = E/N in d = 2
    let a_s = a / (density * (2.0 * temperature).sqrt());
    println!(
        "MD USF d=2 α={alpha}: a_s = {a_s:.4} (Grad {:.4}, {:+.2}%; NS {:.4}), T = {temperature:.5} per trajectory {temps:?}",
        th.a_s_grad,
        100.0 * (a_s / th.a_s_grad - 1.0),
        th.a_s_ns
    );
    assert!((a_s / th.a_s_grad - 1.0).abs() < 0.05);
}
