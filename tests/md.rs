//! The MD engines against mechanics and kinetic theory. The cell-list engine (the one
//! production runs use) carries the physics; the reference engine, its oracle, is checked
//! for conservation here and trajectory by trajectory in `md_cells.rs`. Figures are printed.

use usf::md::{CellMd, MdParams, ReferenceMd};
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
        tc: 0.0,
        anti_drag: 0.0,
    }
}

fn cells<const D: usize>(p: MdParams, seed: (u64, u64)) -> CellMd<D> {
    CellMd::<D>::new(p, StreamId::new(seed.0, 0, seed.1).rng()).unwrap()
}

/// Runs until `collisions` have happened, in slices of `dt`.
fn run_collisions(m: &mut dyn Model, collisions: u64, dt: f64) {
    while m.diagnostics().collisions < collisions {
        let t = m.time() + dt;
        m.advance_to(t).unwrap();
    }
}

fn overlaps(m: &dyn Model) -> u64 {
    m.diagnostics()
        .guards
        .iter()
        .find(|(n, _)| n == "overlaps")
        .map_or(0, |g| g.1)
}

/// Contact value of the pair correlation: Henderson (disks), Carnahan–Starling (spheres).
fn contact_value(d: Dim, density: f64) -> f64 {
    match d {
        Dim::Two => {
            let phi = std::f64::consts::PI * density / 4.0;
            (1.0 - 7.0 * phi / 16.0) / (1.0 - phi).powi(2)
        }
        Dim::Three => {
            let phi = std::f64::consts::PI * density / 6.0;
            (1.0 - phi / 2.0) / (1.0 - phi).powi(3)
        }
    }
}

#[test]
fn elastic_conserves_energy_momentum_and_never_overlaps() {
    let mut m = cells::<2>(scene(1000, 0.05, 1.0, 0.0, 1.0), (1, 0));
    let e0 = m.energy_per_particle();
    run_collisions(&mut m, 200_000, 5.0);
    let drift = (m.energy_per_particle() / e0 - 1.0).abs();
    let direct = (m.energy_direct() / e0 - 1.0).abs();
    let p = m.peculiar_momentum();
    let dmin = m.min_distance();
    println!(
        "cells d=2: {} collisions, {} crossings, energy drift {drift:.1e} (sums), {direct:.1e} (direct), momentum {p:?}, min distance {dmin}, overlaps {}",
        m.diagnostics().collisions,
        m.crossings(),
        overlaps(&m)
    );
    assert!(drift < 1e-10 && direct < 1e-10);
    assert!(p.iter().all(|c| c.abs() < 1e-12));
    assert!(dmin > 1.0 - 1e-9);
    assert_eq!(overlaps(&m), 0);

    let mut m = cells::<3>(scene(1000, 0.1, 1.0, 0.0, 1.0), (1, 1));
    let e0 = m.energy_per_particle();
    run_collisions(&mut m, 100_000, 2.0);
    let drift = (m.energy_direct() / e0 - 1.0).abs();
    println!(
        "cells d=3: {} collisions, energy drift {drift:.1e}, min distance {}",
        m.diagnostics().collisions,
        m.min_distance()
    );
    assert!(drift < 1e-10);
    assert!(m.min_distance() > 1.0 - 1e-9);
    assert_eq!(overlaps(&m), 0);

    // The oracle, on a small box.
    let mut m = ReferenceMd::<2>::new(
        scene(150, 0.05, 1.0, 0.0, 1.0),
        StreamId::new(1, 0, 2).rng(),
    )
    .unwrap();
    let e0 = m.energy_per_particle();
    run_collisions(&mut m, 20_000, 5.0);
    let drift = (m.energy_direct() / e0 - 1.0).abs();
    println!("reference d=2: 20000 collisions, energy drift {drift:.1e}");
    assert!(drift < 1e-10);
    assert!(m.min_distance() > 1.0 - 1e-9);
}

#[test]
fn elastic_collision_frequency_is_enskog() {
    // ν = n g(σ) Ω ⟨|g|⟩ per particle, each particle meeting N − 1 others:
    // disks 2 n g(σ) (πT)^{1/2}, spheres 4 n g(σ) (πT)^{1/2}.
    for (d, n_part, density) in [(Dim::Two, 1000usize, 0.0637), (Dim::Three, 1000, 0.1)] {
        let omega = if d == Dim::Two { 2.0 } else { 4.0 };
        let nu = density * (n_part as f64 - 1.0) / n_part as f64
            * contact_value(d, density)
            * omega
            * std::f64::consts::PI.sqrt();
        let mut rates = Vec::new();
        // The error bar comes from the spread of the trajectories' rates: with 8 of them its
        // own uncertainty (Student's t, 7 degrees of freedom) made a 3σ test fail for 2% of
        // seed sets; 100 make it sharp (0.3% at 3σ).
        for k in 0..100 {
            let p = scene(n_part, density, 1.0, 0.0, 1.0);
            let mut m: Box<dyn Model> = match d {
                Dim::Two => Box::new(cells::<2>(p, (3, k))),
                Dim::Three => Box::new(cells::<3>(p, (3, k))),
            };
            let span = 50.0 / nu;
            m.advance_to(5.0 / nu).unwrap();
            let (c0, t0) = (m.diagnostics().collisions, m.time());
            m.advance_to(t0 + span).unwrap();
            rates.push(2.0 * (m.diagnostics().collisions - c0) as f64 / (n_part as f64 * span));
        }
        let mean = rates.iter().sum::<f64>() / rates.len() as f64;
        let err = (rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>()
            / (rates.len() * (rates.len() - 1)) as f64)
            .sqrt();
        println!(
            "d={}: collision frequency {mean:.5} ± {err:.5}, Enskog {nu:.5} ({:.1}σ)",
            d.get(),
            (mean - nu).abs() / err
        );
        assert!((mean - nu).abs() < 3.0 * err);
    }
}

#[test]
fn homogeneous_cooling_follows_haff() {
    let alpha = 0.9;
    for (d, n_part, density) in [(Dim::Two, 2000usize, 0.02), (Dim::Three, 2000, 0.02)] {
        // ζ0 = g(σ) ζ* n T/η0, η0 = η̄0 (2T)^{1/2} σ^{1−d}, at T(0) = 1.
        let eta0 = theory::elastic_viscosity_bar(d) * 2f64.sqrt();
        let zeta0 =
            contact_value(d, density) * theory::cooling_rate_star(alpha, d) * density / eta0;
        let horizon = 1.0 / zeta0; // T falls to about 0.44 T(0): the gas stays homogeneous
        let checkpoints: Vec<f64> = (1..=5).map(|k| horizon * k as f64 / 5.0).collect();
        let mut mean_t = vec![0.0; checkpoints.len()];
        let trajectories = 4;
        for k in 0..trajectories {
            let p = scene(n_part, density, alpha, 0.0, 1.0);
            let mut m: Box<dyn Model> = match d {
                Dim::Two => Box::new(cells::<2>(p, (4, k))),
                Dim::Three => Box::new(cells::<3>(p, (4, k))),
            };
            for (c, &t) in checkpoints.iter().enumerate() {
                m.advance_to(t).unwrap();
                mean_t[c] += 2.0 * m.energy_per_particle() / d.f() / trajectories as f64;
            }
        }
        let worst = checkpoints
            .iter()
            .zip(&mean_t)
            .map(|(t, temp)| (temp * (1.0 + zeta0 * t / 2.0).powi(2) - 1.0).abs())
            .fold(0.0, f64::max);
        println!(
            "MD d={} α={alpha}: T(t)/T_Haff(t) − 1 at most {worst:.4} down to T = {:.3} (g(σ) = {:.4})",
            d.get(),
            mean_t.last().unwrap(),
            contact_value(d, density)
        );
        assert!(worst < 0.03);
    }
}

#[test]
fn lees_edwards_energy_balance_and_momentum_are_exact() {
    let alpha = 0.9;
    let th = Prediction::new(alpha, Dim::Two).unwrap();
    let a = 6.32e-3;
    let t0 = theory::steady_temperature(a, 0.02, th.a_s_grad).unwrap();
    let mut m = cells::<2>(scene(1000, 0.02, alpha, a, t0), (5, 0));
    let e0 = m.energy_per_particle();
    run_collisions(&mut m, 100_000, 20.0);
    let n = 1000.0;
    let (sums, direct) = (m.energy_per_particle(), m.energy_direct());
    let balance = e0 + (m.shear_work() - m.dissipated()) / n;
    let p = m.peculiar_momentum();
    println!(
        "LE d=2: after {} collisions (t = {:.0}, strain {:.1}) E/N = {sums:.12} (sums) vs {direct:.12} (direct); \
         E(0) + (W − Q)/N = {balance:.12} with W/N = {:.6}, Q/N = {:.6}; peculiar momentum {p:?}; min distance {:.6}",
        m.diagnostics().collisions,
        m.time(),
        a * m.time(),
        m.shear_work() / n,
        m.dissipated() / n,
        m.min_distance()
    );
    assert!((sums / direct - 1.0).abs() < 1e-10);
    assert!((balance / direct - 1.0).abs() < 1e-10);
    // The stored times count from an origin that follows the run (the last re-binning).
    println!(
        "time {:.1}, stored time {:.1} (re-binning every 1/a = {:.1})",
        m.time(),
        m.internal_time(),
        1.0 / a
    );
    assert!(m.internal_time() < 2.0 / a);
    assert!(p.iter().all(|c| c.abs() < 1e-10));
    assert!(m.min_distance() > 1.0 - 1e-9);
    assert_eq!(overlaps(&m), 0);

    let mut m = cells::<3>(scene(1000, 0.05, alpha, 0.05, 1.0), (5, 1));
    let e0 = m.energy_per_particle();
    run_collisions(&mut m, 50_000, 2.0);
    let balance = e0 + (m.shear_work() - m.dissipated()) / n;
    println!(
        "LE d=3: after {} collisions E/N = {:.12} (direct) vs E(0) + (W − Q)/N = {balance:.12}",
        m.diagnostics().collisions,
        m.energy_direct()
    );
    assert!((balance / m.energy_direct() - 1.0).abs() < 1e-10);
    assert!(m.peculiar_momentum().iter().all(|c| c.abs() < 1e-10));
}

#[test]
fn shear_flow_reaches_grad_shear_rate_with_linear_profile_and_uniform_density() {
    let alpha = 0.9;
    let d = Dim::Two;
    let th = Prediction::new(alpha, d).unwrap();
    let (a, density) = (6.32e-3, 0.02);
    let t0 = theory::steady_temperature(a, density, th.a_s_grad).unwrap();
    let n_part = 2000;
    let slabs = 8;
    // Per trajectory: its mean temperature, and per slab the density relative to uniform and
    // the mean peculiar V_x in thermal speeds (a linear lab profile v_x = a y makes it vanish).
    // The slow shear modes of the sheared gas make one trajectory's slab means wander by a
    // few hundredths of v_th, so the error bars come from the spread between trajectories.
    let trajectories = 16;
    let mut temps = Vec::new();
    let mut density_dev = vec![Vec::new(); slabs];
    let mut velocity = vec![Vec::new(); slabs];
    for k in 0..trajectories {
        let mut m = cells::<2>(scene(n_part, density, alpha, a, t0), (6, k));
        // 20 collisions per particle of warm-up (several relaxation times 1/ζ̄0), then sample.
        run_collisions(&mut m, 10 * n_part as u64, 20.0);
        let mut sum = 0.0;
        let samples = 200;
        let mut counts = vec![0u64; slabs];
        let mut vx = vec![0.0; slabs];
        for _ in 0..samples {
            let t = m.time() + 10.0;
            m.advance_to(t).unwrap();
            sum += m.energy_per_particle() / samples as f64;
            for (s, (c, v)) in m.profile(slabs).into_iter().enumerate() {
                counts[s] += c;
                vx[s] += v;
            }
        }
        temps.push(sum);
        let mean_count = counts.iter().sum::<u64>() as f64 / slabs as f64;
        for s in 0..slabs {
            density_dev[s].push(counts[s] as f64 / mean_count - 1.0);
            velocity[s].push(vx[s] / counts[s] as f64 / t0.sqrt());
        }
    }
    let temperature = temps.iter().sum::<f64>() / temps.len() as f64; // T = E/N in d = 2
    let a_s = a / (density * (2.0 * temperature).sqrt());
    println!(
        "MD USF d=2 α={alpha}: a_s = {a_s:.4} (Grad {:.4}, {:+.2}%; NS {:.4}), T over {trajectories} trajectories {temperature:.5}",
        th.a_s_grad,
        100.0 * (a_s / th.a_s_grad - 1.0),
        th.a_s_ns
    );
    assert!((a_s / th.a_s_grad - 1.0).abs() < 0.05);
    // Mean and standard error over the trajectories, slab by slab: the worst slab in
    // standard errors (8 slabs, Student's t with 15 degrees of freedom: |t| > 4.5 in any of
    // them has probability 0.3%), and in absolute terms.
    let mean_err = |x: &[f64]| {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        let var = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
        (m, (var / n).sqrt())
    };
    let worst = |per_slab: &[Vec<f64>]| {
        per_slab
            .iter()
            .map(|x| mean_err(x))
            .fold((0.0f64, 0.0f64), |(t, abs), (m, e)| {
                (t.max((m / e).abs()), abs.max(m.abs()))
            })
    };
    let (density_t, density_abs) = worst(&density_dev);
    let (velocity_t, velocity_abs) = worst(&velocity);
    println!(
        "profiles over {slabs} slabs, {trajectories} trajectories of 200 snapshots: density within {:.2}% of uniform ({density_t:.1} standard errors), mean peculiar V_x within {velocity_abs:.4} v_th of zero ({velocity_t:.1} standard errors; the shear across a slab is {:.2} v_th)",
        100.0 * density_abs,
        a * (n_part as f64 / density).sqrt() / slabs as f64 / t0.sqrt()
    );
    assert!(density_t < 4.5, "density profile not uniform");
    assert!(velocity_t < 4.5, "velocity profile not linear");
}

#[test]
fn inelastic_collapse_stops_the_trajectory_with_an_error() {
    // Strongly inelastic, dense disks without shear: clusters form and the collision rate
    // diverges. The engine must stop with a clear error rather than hang.
    let mut m = cells::<2>(scene(500, 0.3, 0.1, 0.0, 1.0), (7, 0));
    let mut result = Ok(());
    for k in 1..=2000 {
        result = m.advance_to(k as f64);
        if result.is_err() {
            break;
        }
    }
    let err = result.expect_err("collapse detected");
    println!(
        "α = 0.1, φ = 0.24: {err} (after {} collisions)",
        m.diagnostics().collisions
    );
    assert!(matches!(err, usf::model::ModelError::Collapse { .. }));
    // The TC model (a collision within t_c of a particle's previous one is elastic) keeps
    // the same gas going.
    let mut p = scene(500, 0.3, 0.1, 0.0, 1.0);
    p.tc = 1e-4;
    let mut m = cells::<2>(p, (7, 0));
    m.advance_to(200.0).unwrap();
    let tc = m
        .diagnostics()
        .guards
        .iter()
        .find(|g| g.0 == "tc_elastic")
        .unwrap()
        .1;
    println!(
        "with t_c = 1e-4: {} collisions to t = 200, {tc} of them made elastic, T = {:.3e}",
        m.diagnostics().collisions,
        m.energy_per_particle()
    );
    assert!(tc > 0);
    // A dilute, mildly inelastic gas is never flagged.
    let mut m = cells::<2>(scene(1000, 0.02, 0.9, 0.0, 1.0), (7, 1));
    m.advance_to(2000.0).unwrap();
}

#[test]
fn a_density_random_insertion_cannot_reach_is_refused_clearly() {
    // Disks at packing fraction 0.75: beyond the jamming of random insertion (≈ 0.55).
    let p = scene(400, 0.75 * 4.0 / std::f64::consts::PI, 1.0, 0.0, 1.0);
    let err = CellMd::<2>::new(p, StreamId::new(8, 0, 0).rng()).expect_err("too dense");
    println!("{err}");
    assert!(err.to_string().contains("could not place 400"));
    assert!(err.to_string().contains("packing fraction 0.750"));
}
