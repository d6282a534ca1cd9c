//! MD's error bars checked on MD itself (results/md-coverage). `configs/md-coverage.toml` ran
//! a pool of independent trajectories of quick.toml's MD scene — the paper's gas and box at
//! α = 0.9, the default run length (4232 collisions per particle, 340 correlation times),
//! each stored as 8 consecutive blocks. Here the pool is dealt into disjoint realisations of
//! the sizes the shipped configs run (8 trajectories: quick.toml and a round of
//! paper-fig1.toml; 40: paper-fig1's α = 0.9 point), each measured as `usf run` measures it
//! and set against the rest of the pool (all trajectories but the realisation's): the
//! z-scores of N⟨ε²⟩ and of the decay rate, whose interval is the image of τ ± σ_τ as the
//! summary quotes it. The same realisations are measured with the trajectories as units
//! and with each trajectory cut into 2, 4 or 8 blocks (batch means, joined exactly from the
//! stored blocks), and with shorter trajectories (their first quarter).
//!
//! Why this scene: it is the paper's box, so C*(s) keeps both features that the Langevin
//! coverage study (results/coverage.txt) cannot have — the rounded top from the stress modes
//! and the slow tail of the marginal shear-band mode, which a smaller box would damp.
//!
//!     cargo test --release --test md_coverage -- --nocapture > results/md-coverage/coverage.txt

use std::ops::Range;
use std::path::Path;
use usf::results::{Partial, ensemble};
use usf::scene::Scene;
use usf::stats::{SeriesStats, WindowRule, fit_decay};

const POOL: &str = "results/md-coverage/partial.postcard";

/// One measurement of a realisation: (N⟨ε²⟩, its error), (γ, its error), (τ, its error).
#[derive(Clone, Copy, Debug)]
struct Measured {
    n_eps2: (f64, f64),
    rate: Option<(f64, f64)>,
    time: Option<(f64, f64)>,
}

fn measure(scene: &Scene, units: &[SeriesStats]) -> Measured {
    let (e, _, _) = ensemble(scene, units).expect("a realisation has an ensemble");
    let fit = fit_decay(&e, WindowRule::default(), scene.expected_decay_rates()).ok();
    Measured {
        n_eps2: (e.n_eps2.value, e.n_eps2.error),
        rate: fit.as_ref().map(|f| (f.rate.value, f.rate.error)),
        time: fit.and_then(|f| f.time).map(|t| (t.value, t.error)),
    }
}

/// The trajectory's stored blocks `keep` joined `per_unit` at a time.
fn units_of(blocks: &[SeriesStats], keep: Range<usize>, per_unit: usize) -> Vec<SeriesStats> {
    blocks[keep]
        .chunks(per_unit)
        .map(|c| {
            c[1..]
                .iter()
                .try_fold(c[0].clone(), |a, b| a.concat(b))
                .expect("blocks of one trajectory join")
        })
        .collect()
}

/// Which stretch of each trajectory a realisation keeps.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Part {
    Whole,
    /// Each quarter of every trajectory, a realisation set of its own (85 correlation times:
    /// shorter runs than any shipped config's at this α).
    Quarters,
}

#[derive(Default)]
struct Zs(Vec<f64>);

impl Zs {
    fn push(&mut self, value: (f64, f64), reference: (f64, f64)) {
        self.0
            .push((value.0 - reference.0) / (value.1.powi(2) + reference.1.powi(2)).sqrt());
    }
    fn mean(&self) -> f64 {
        self.0.iter().sum::<f64>() / self.0.len() as f64
    }
    fn sd(&self) -> f64 {
        let m = self.mean();
        (self.0.iter().map(|z| (z - m).powi(2)).sum::<f64>() / (self.0.len() as f64 - 1.0)).sqrt()
    }
    fn largest(&self) -> f64 {
        self.0.iter().fold(0.0, |a, z| a.max(z.abs()))
    }
    fn row(&self) -> String {
        format!(
            "{:+.2}\t{:.2}\t{:.2}",
            self.mean(),
            self.sd(),
            self.largest()
        )
    }
}

struct Row {
    size: usize,
    part: Part,
    blocks: usize,
    realisations: usize,
    n_eps2: Zs,
    time: Zs,
    rate: Zs,
    /// Mean quoted error of γ over the standard deviation of the γ values.
    rate_honesty: f64,
}

/// One realisation: which trajectories, the stretch of each it keeps, and the rest of the
/// pool at that stretch (trajectories as units), the reference it is measured against.
struct Realisation {
    inside: Vec<usize>,
    keep: Range<usize>,
    reference: Measured,
}

fn trajectories(pool: &Partial) -> Vec<&Vec<SeriesStats>> {
    pool.records[0].done.values().map(|t| &t.units).collect()
}

/// The realisations of `size` trajectories and their references, made once for every
/// choice of units.
fn realisations(pool: &Partial, size: usize, part: Part) -> Vec<Realisation> {
    let all = trajectories(pool);
    let stored = all[0].len();
    let stretches: Vec<Range<usize>> = match part {
        Part::Whole => std::iter::once(0..stored).collect(),
        Part::Quarters => (0..4)
            .map(|q| q * stored / 4..(q + 1) * stored / 4)
            .collect(),
    };
    let groups = all.len() / size;
    (0..groups)
        .flat_map(|g| stretches.iter().map(move |k| (g, k.clone())))
        .map(|(g, keep)| {
            let mine = g * size..(g + 1) * size;
            let (inside, outside): (Vec<_>, Vec<_>) =
                (0..all.len()).partition(|i| mine.contains(i));
            let rest: Vec<SeriesStats> = outside
                .iter()
                .flat_map(|&i| units_of(all[i], keep.clone(), keep.len()))
                .collect();
            Realisation {
                reference: measure(&pool.scenes[0], &rest),
                inside,
                keep,
            }
        })
        .collect()
}

fn study(pool: &Partial, size: usize, part: Part, blocks: usize, set: &[Realisation]) -> Row {
    let all = trajectories(pool);
    let (mut n_eps2, mut time, mut rate) = (Zs::default(), Zs::default(), Zs::default());
    let (mut rates, mut errors) = (Vec::new(), Vec::new());
    for real in set {
        let per_unit = real.keep.len() / blocks;
        let units: Vec<SeriesStats> = real
            .inside
            .iter()
            .flat_map(|&i| units_of(all[i], real.keep.clone(), per_unit))
            .collect();
        let (m, r) = (measure(&pool.scenes[0], &units), real.reference);
        n_eps2.push(m.n_eps2, r.n_eps2);
        if let (Some(t), Some(rt)) = (m.time, r.time) {
            time.push(t, rt);
        }
        if let (Some(g), Some(rg)) = (m.rate, r.rate) {
            rate.push(g, rg);
            rates.push(g.0);
            errors.push(g.1);
        }
    }
    let mean = rates.iter().sum::<f64>() / rates.len() as f64;
    let sd =
        (rates.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / (rates.len() as f64 - 1.0)).sqrt();
    Row {
        size,
        part,
        blocks,
        realisations: set.len(),
        n_eps2,
        time,
        rate,
        rate_honesty: errors.iter().sum::<f64>() / errors.len() as f64 / sd,
    }
}

#[test]
fn md_error_bars_cover_at_the_shipped_run_lengths() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let pool = Partial::read(&root.join(POOL)).expect("the committed pool");
    let scene = &pool.scenes[0];
    let n = pool.records[0].done.len();
    println!(
        "MD coverage: {} trajectories of {} (d = {}, N = {}, α = {}), {} stored blocks each",
        n,
        scene.label(),
        scene.dim.get(),
        scene.particles,
        scene.alpha,
        pool.records[0].done.values().next().unwrap().units.len()
    );
    println!(
        "z = (value − rest of the pool)/√(σ² + σ_rest²); τ's z is the decay rate's as quoted \
         (its interval is the image of τ ± σ_τ); honesty = mean quoted σ_γ / sd of γ over the \
         realisations"
    );
    println!(
        "trajectories\tlength\tunits/traj\trealisations\tN_eps2 z: mean\tsd\tmax|z|\t\
         tau z: mean\tsd\tmax|z|\tgamma z: mean\tsd\tmax|z|\thonesty"
    );
    let parts = [
        (8, Part::Whole),
        (40, Part::Whole),
        (8, Part::Quarters),
        (32, Part::Quarters),
    ];
    let mut failed = Vec::new();
    for (size, part) in parts {
        let set = realisations(&pool, size, part);
        // The units `usf run` takes for a scene of `size` trajectories of this length.
        let mut shipped = scene.clone();
        shipped.trajectories = size as u64;
        // (A quarter has room for 3 blocks of ≥ 5 × max_lag, which the stored 8 do not
        // make: it is shown with 1 and 2.)
        let policy = (part == Part::Whole).then(|| shipped.batches().0);
        for blocks in [1, 2, 4, 8] {
            if part != Part::Whole && blocks > 2 {
                continue;
            }
            let r = study(&pool, size, part, blocks, &set);
            let mark = if Some(blocks) == policy {
                "\t<- usf run"
            } else {
                ""
            };
            println!(
                "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{:.2}{mark}",
                r.size,
                match r.part {
                    Part::Whole => "4232",
                    Part::Quarters => "1058",
                },
                r.blocks,
                r.realisations,
                r.n_eps2.row(),
                r.time.row(),
                r.rate.row(),
                r.rate_honesty
            );
            // Asserted: the shipped run length, with the units `usf run` takes. With R
            // realisations the z mean is uncertain by 1/√R and the sd by about 1/√(2R):
            // 3 of those, and no |z| beyond 4.
            if Some(blocks) != policy {
                continue;
            }
            let count = r.realisations as f64;
            for (name, z) in [("N_eps2", &r.n_eps2), ("decay rate (tau)", &r.time)] {
                let ok_sd = count < 20.0 || (z.sd() - 1.0).abs() <= 3.0 / (2.0 * count).sqrt();
                if z.0.len() != r.realisations
                    || z.mean().abs() > 3.0 / count.sqrt()
                    || !ok_sd
                    || z.largest() > 4.0
                {
                    failed.push(format!(
                        "{size} trajectories, {blocks} units each: {name} {}",
                        z.row()
                    ));
                }
            }
        }
    }
    assert!(
        failed.is_empty(),
        "MD's error bars do not cover: {failed:?}"
    );
}
