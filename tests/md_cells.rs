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

/// The grid refit's rule: a homogeneous gas keeps its grid; a clustered one gets cells
/// shrunk by the d-th root of its seen occupancy over the design's, never wider than the
/// design, never narrower than the contact reach, never more than 16 a particle.
#[test]
fn the_grid_follows_the_clusters_and_only_them() {
    use usf::md::cells::{CELL_OCCUPANCY, refit_grid};
    let (design, l, n) = ([250, 250], 1581.1, 50_000);
    let reach = [1.0, 1.0];
    // Poisson scatter about the design occupancy: kept.
    for seen in [0.7, 0.8, 0.95] {
        assert_eq!(
            refit_grid(seen, design, design, l, reach, n),
            None,
            "{seen}"
        );
    }
    // The state of a clustered run (5 × 10⁴ disks at α = 0.9, 1200 collisions per
    // particle): 4.66 others in a particle's cell on the design grid.
    let fit = refit_grid(4.66, design, design, l, reach, n).unwrap();
    let want = (250.0 * (4.66 / CELL_OCCUPANCY[0]).sqrt()).round() as usize;
    assert_eq!(fit, [want, want]);
    // From there, a seen occupancy near the target keeps the fitted grid; one that fell
    // (the clusters dissolved) goes back towards the design, never past it.
    assert_eq!(refit_grid(0.7, fit, design, l, reach, n), None);
    assert_eq!(refit_grid(0.01, fit, design, l, reach, n), Some(design));
    assert_eq!(refit_grid(0.0, fit, design, l, reach, n), Some(design));
    assert_eq!(refit_grid(f64::NAN, fit, design, l, reach, n), None);
    // Bounded by the contact reach and by memory.
    assert_eq!(
        refit_grid(1e6, design, design, l, reach, 10_000_000),
        Some([1581, 1581])
    );
    let small = refit_grid(1e6, design, design, l, reach, n).unwrap();
    assert!(small[0] * small[1] <= 16 * n && small[0] > 250, "{small:?}");
    // A sheared ξ axis needs cells of 1.125σ.
    let sheared = refit_grid(1e6, design, design, l, [1.125, 1.0], 10_000_000).unwrap();
    assert_eq!(sheared, [1405, 1581]);
}

/// A clustering cooling state refits its grid on the way, and the refitted grid runs the
/// same trajectory as the homogeneous one would: from the same clustered state, the two
/// execute the same collisions until round-off separates them (≈ one collision per
/// particle), and the refitted one continues bit for bit from its saved state.
#[test]
fn a_refitted_grid_runs_the_same_trajectory() {
    use usf::md::{EngineKind, Md};
    use usf::theory::Dim;
    // Strongly inelastic disks in a box far past L_c: clusters within tens of collisions
    // per particle; the anti-drag holds T at 1.
    let mut p = params(20_000, 0.05, 0.5, 0.0, 1.0);
    p.anti_drag = usf::scene::cooling_anti_drag(
        usf::scene::ModelKind::Md,
        Dim::Two,
        p.restitution,
        p.density,
        1.0,
    );
    let mut md = Md::with_engine(
        Dim::Two,
        p,
        StreamId::new(11, 0, 0).rng(),
        EngineKind::Cells,
    )
    .unwrap();
    let design = md.grid().0;
    let mut t = 0.0;
    while md.grid().1 == 0 {
        t += 5.0;
        md.advance_to(t).unwrap();
        let per_particle = 2.0 * md.diagnostics().collisions as f64 / 20_000.0;
        assert!(
            per_particle < 2000.0,
            "no refit by {per_particle:.0} collisions per particle"
        );
    }
    let per_particle = 2.0 * md.diagnostics().collisions as f64 / 20_000.0;
    println!(
        "refitted at t = {t} ({per_particle:.0} collisions per particle): {:?} → {:?} cells",
        design,
        md.grid().0
    );
    assert!(md.grid().0[0] > design[0]);
    let mut fixed = md.clone();
    fixed.fix_grid();
    assert_eq!(fixed.grid().0, design);
    let saved = md.save();
    let mut agreed = 0;
    let c0 = md.diagnostics().collisions;
    for k in 1..=10 {
        let tk = t + 0.01 * k as f64;
        md.advance_to(tk).unwrap();
        fixed.advance_to(tk).unwrap();
        let (a, b) = (md.energy_per_particle(), fixed.energy_per_particle());
        if md.diagnostics().collisions != fixed.diagnostics().collisions
            || (a / b - 1.0).abs() > 1e-9
        {
            break;
        }
        agreed = k;
    }
    let done = md.diagnostics().collisions - c0;
    println!("refitted and design grids identical at {agreed}/10 checkpoints ({done} collisions)");
    assert_eq!(agreed, 10);
    assert!(done > 500, "{done} collisions: too short a comparison");
    let mut resumed: Md = usf::state::restore(&saved).unwrap();
    resumed.advance_to(t + 0.1).unwrap();
    assert_eq!(resumed.save(), md.save());
    // And further on, in the clusters, the refitted grid misses no contact: no two disks
    // overlap (every pair, O(N²)).
    md.advance_to(t + 20.0).unwrap();
    let c = md.configuration();
    let l = c.side;
    let mut closest = f64::INFINITY;
    for (i, (ri, _)) in c.particles.iter().enumerate() {
        for (rj, _) in &c.particles[i + 1..] {
            let d2: f64 = (0..2)
                .map(|k| {
                    let d = (ri[k] - rj[k]).abs();
                    let d = d.min(l - d);
                    d * d
                })
                .sum();
            closest = closest.min(d2);
        }
    }
    println!(
        "at t = {} ({} refits, {:?} cells): closest pair {:.12}σ",
        t + 20.0,
        md.grid().1,
        md.grid().0,
        closest.sqrt()
    );
    assert!(closest.sqrt() > 1.0 - 1e-9);
}
