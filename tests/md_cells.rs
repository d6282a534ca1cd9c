//! The cell-list MD engine against the exact reference engine (its oracle), and against
//! physics on its own in boxes the reference cannot afford.

use usf::md::{CellMd, MdParams, ReferenceMd};
use usf::model::Model;
use usf::rng::StreamId;

fn params(particles: usize, density: f64, alpha: f64, a: f64, t: f64) -> MdParams {
    MdParams {
        particles,
        density,
        restitution: alpha,
        shear_rate: a,
        temperature: t,
        tc: 0.0,
        anti_drag: 0.0,
    }
}

/// Runs both engines from the same initial state; returns the number of checkpoints at
/// which they agree to `tol` in energy and exactly in collision count.
fn agree<const D: usize>(p: MdParams, dt: f64, checkpoints: usize, tol: f64) -> (usize, u64) {
    let mut fast = CellMd::<D>::new(p, StreamId::new(9, 0, 0).rng()).unwrap();
    let mut slow = ReferenceMd::<D>::new(p, StreamId::new(9, 0, 0).rng()).unwrap();
    let mut agreed = 0;
    for k in 1..=checkpoints {
        let t = k as f64 * dt;
        fast.advance_to(t).unwrap();
        slow.advance_to(t).unwrap();
        let (ef, es) = (fast.energy_per_particle(), slow.energy_per_particle());
        let (cf, cs) = (fast.diagnostics().collisions, slow.diagnostics().collisions);
        if cf != cs || (ef / es - 1.0).abs() > tol {
            break;
        }
        agreed = k;
    }
    (agreed, fast.diagnostics().collisions)
}

#[test]
fn cells_reproduce_the_reference_trajectory() {
    // Until round-off, amplified by each collision (×λ/σ), separates the two: compare the
    // first ~collision per particle, where both must execute the same collisions.
    let cases: [(&str, MdParams, f64, usize); 3] = [
        (
            "d=2 sheared α=0.9",
            params(400, 0.02, 0.9, 6.32e-3, 0.075),
            2.5,
            40,
        ),
        ("d=2 elastic", params(400, 0.05, 1.0, 0.0, 1.0), 0.5, 40),
        (
            "d=2 strong shear α=0.7",
            params(300, 0.05, 0.7, 0.05, 1.0),
            0.5,
            40,
        ),
    ];
    for (name, p, dt, n) in cases {
        let (agreed, collisions) = agree::<2>(p, dt, n, 1e-7);
        println!(
            "{name}: identical to the reference at {agreed}/{n} checkpoints ({collisions} collisions)"
        );
        assert_eq!(agreed, n, "{name}");
    }
    let p = params(500, 0.1, 0.9, 0.1, 1.0);
    let (agreed, collisions) = agree::<3>(p, 0.25, 30, 1e-7);
    println!("d=3 sheared: identical at {agreed}/30 checkpoints ({collisions} collisions)");
    assert_eq!(agreed, 30);
}
