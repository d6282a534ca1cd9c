//! Coverage of the error bars: over many independent seeds of Langevin scenes, whose answer is
//! exact, the z-scores (estimate − exact)/error of N⟨ε²⟩, of the decay rate and of the
//! skewness must look like draws of a standard normal — at the run lengths the shipped
//! configs use (a couple of dozen trajectories of 14 correlation times), not only at long ones.
//!
//! The decay rate's error bar is the interval the summary gives, the image of the
//! correlation time's τ ± σ_τ (`DecayFit::time` says why), so its z is that of τ = 1/γ. The
//! symmetric γ̂ ± σ_γ is printed beside it: its z mean runs to −0.34 where the relative error
//! is 20% and more, because σ_γ grows with the fluctuation of γ̂.
//!
//! The criteria (the estimator issue's): z mean within ±0.2, standard deviation in [0.8, 1.2],
//! no |z| > 4. With n seeds the mean is uncertain by 1/√n, so 50 seeds would test ±0.2 at
//! only 1.4σ; `error_bars_cover_at_the_run_lengths_of_the_shipped_configs` runs 400 seeds
//! per case (±0.2 is 4σ; about 8 min on one core, so it is a long validation, which CI runs:
//! `cargo test --release -- --ignored`). The longest version, whose output is committed as
//! `results/coverage.txt`, runs the same seeds over more cases:
//!
//!     cargo test --release --test coverage -- --ignored --nocapture \
//!         error_bars_cover_over_many_seeds_and_run_lengths > results/coverage.txt

use serde_json::Value;
use usf::config::RunConfig;
use usf::results::{run_in_process, scene_result};
use usf::scene::{Scene, collisions_per_unit_s};
use usf::theory::{Dim, Prediction};

/// One regime: α, trajectories, and each trajectory's length in correlation times 1/ζ̄0.
#[derive(Clone, Copy, Debug)]
struct Case {
    alpha: f64,
    dim: u32,
    trajectories: u64,
    taus: f64,
}

fn scene(case: Case, index: u32) -> Scene {
    let p = Prediction::new(case.alpha, Dim::new(case.dim).unwrap()).unwrap();
    let measure = case.taus / p.zeta0_bar * collisions_per_unit_s(Dim::new(case.dim).unwrap());
    let text = format!(
        "name = \"cov\"\nseed = 1\n[[scene]]\nmodel = \"langevin\"\ndim = {}\nparticles = 1000\n\
         alpha = {}\ntrajectories = {}\nmeasure = {measure}\n",
        case.dim, case.alpha, case.trajectories
    );
    let mut s = RunConfig::from_toml(&text)
        .unwrap()
        .scenes()
        .unwrap()
        .remove(0);
    s.index = index;
    s
}

#[derive(Default)]
struct Zs {
    values: Vec<f64>,
    /// (estimate − exact)/exact and error/exact, for the bias in units of the exact value.
    relative: Vec<(f64, f64)>,
    missing: usize,
}

impl Zs {
    fn push(&mut self, estimate: &Value, exact: f64) {
        match (estimate["value"].as_f64(), estimate["error"].as_f64()) {
            (Some(v), Some(e)) if e > 0.0 => {
                self.values.push((v - exact) / e);
                if exact != 0.0 {
                    self.relative.push(((v - exact) / exact, e / exact));
                }
            }
            _ => self.missing += 1,
        }
    }

    fn summary(&self) -> (f64, f64, f64) {
        let n = self.values.len() as f64;
        let mean = self.values.iter().sum::<f64>() / n;
        let sd = (self.values.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let worst = self.values.iter().fold(0f64, |w, z| w.max(z.abs()));
        (mean, sd, worst)
    }
}

/// Runs `seeds` independent scenes of `case`; returns the z-scores of N⟨ε²⟩, γ, skewness
/// and how many fits carried flags.
fn coverage(case: Case, seeds: u32) -> [Zs; 3] {
    let mut zs: [Zs; 3] = Default::default();
    let mut symmetric = Zs::default();
    let mut flagged = std::collections::BTreeMap::<String, usize>::new();
    let mut windows = Vec::new();
    for k in 0..seeds {
        let sc = scene(case, k);
        let p = sc.prediction();
        let rec = run_in_process(&sc, 20261216, 0..sc.trajectories).unwrap();
        let r = serde_json::to_value(scene_result(&sc, &rec).summary).unwrap();
        zs[0].push(&r["N_eps2"], p.n_eps2_untruncated);
        zs[1].push(&r["decay_rate"]["correlation_time"], 1.0 / p.zeta0_bar);
        zs[2].push(&r["skewness"], 0.0);
        symmetric.push(&r["decay_rate"], p.zeta0_bar);
        if let Some(w) = r["decay_rate"]["window"].as_array() {
            windows.push(w[1].as_f64().unwrap() * p.zeta0_bar);
        }
        for f in r["flags"].as_array().unwrap() {
            let name = f.as_str().unwrap().split(':').next().unwrap().to_string();
            *flagged.entry(name).or_default() += 1;
        }
    }
    let mean_end = windows.iter().sum::<f64>() / windows.len().max(1) as f64;
    println!(
        "α = {}, d = {}, {} trajectories × {} correlation times, {seeds} seeds; window ends at {mean_end:.2}/ζ̄0 on average; flags {flagged:?}",
        case.alpha, case.dim, case.trajectories, case.taus
    );
    for (name, z) in NAMES
        .iter()
        .chain(["γ ± σ_γ"].iter())
        .zip(zs.iter().chain([&symmetric]))
    {
        let (mean, sd, worst) = z.summary();
        let n = z.relative.len().max(1) as f64;
        let bias = z.relative.iter().map(|r| r.0).sum::<f64>() / n;
        let err = z.relative.iter().map(|r| r.1).sum::<f64>() / n;
        println!(
            "  {name:>12}: z mean {mean:+.3} (± {:.3}), sd {sd:.3}, max |z| {worst:.2}, {} without an estimate; mean deviation {:+.2}% (± {:.2}%), mean error {:.2}%",
            sd / (z.values.len() as f64).sqrt(),
            z.missing,
            100.0 * bias,
            100.0 * err / n.sqrt(),
            100.0 * err
        );
    }
    zs
}

/// The criteria: mean within ±0.2, standard deviation in [0.8, 1.2], no |z| > 4,
/// and an estimate for every seed — for the quantities named in `asserted`.
fn check(case: Case, zs: &[Zs; 3], asserted: &[&str]) {
    for (name, z) in NAMES.iter().zip(zs) {
        if !asserted.contains(name) {
            continue;
        }
        let (mean, sd, worst) = z.summary();
        assert_eq!(z.missing, 0, "{case:?}: {name} missing for some seeds");
        assert!(mean.abs() <= 0.2, "{case:?}: {name} z mean {mean}");
        assert!((0.8..=1.2).contains(&sd), "{case:?}: {name} z sd {sd}");
        assert!(worst <= 4.0, "{case:?}: {name} max |z| {worst}");
    }
}

/// With n seeds the z mean is uncertain by 1/√n: 400 test ±0.2 at 4σ.
const SEEDS: u32 = 400;

/// What is asserted: N⟨ε²⟩, the decay rate's interval (τ = 1/γ) and the skewness.
const NAMES: [&str; 3] = ["N<eps^2>", "decay rate", "skewness"];

/// Long trajectories (100 correlation times), many short ones (14, the length
/// `configs/quick.toml` once used) and α = 0.6, where the fast mode is close to the slow one
/// and the window starts late (2.3/ζ̄0): every criterion holds for every quantity. (The
/// symmetric γ ± σ_γ missed at α = 0.6: z mean −0.26 and one |z| of 5.3 in 400 seeds.)
const CASES: [(Case, &[&str]); 5] = [
    (
        Case {
            alpha: 0.95,
            dim: 2,
            trajectories: 40,
            taus: 100.0,
        },
        &NAMES,
    ),
    (
        Case {
            alpha: 0.8,
            dim: 2,
            trajectories: 40,
            taus: 100.0,
        },
        &NAMES,
    ),
    (
        Case {
            alpha: 0.95,
            dim: 2,
            trajectories: 400,
            taus: 14.0,
        },
        &NAMES,
    ),
    (
        Case {
            alpha: 0.8,
            dim: 2,
            trajectories: 400,
            taus: 14.0,
        },
        &NAMES,
    ),
    (
        Case {
            alpha: 0.6,
            dim: 2,
            trajectories: 40,
            taus: 400.0,
        },
        &NAMES,
    ),
];

#[test]
#[ignore = "long: about 8 min on one core; CI runs it (cargo test --release -- --ignored)"]
fn error_bars_cover_at_the_run_lengths_of_the_shipped_configs() {
    for (case, asserted) in CASES {
        check(case, &coverage(case, SEEDS), asserted);
    }
}

#[test]
#[ignore = "the longest version (about 10 min): run by hand, its output committed as results/coverage.txt"]
fn error_bars_cover_over_many_seeds_and_run_lengths() {
    let mut cases: Vec<Case> = CASES.iter().map(|c| c.0).collect();
    for alpha in [0.95, 0.8] {
        cases.push(Case {
            alpha,
            dim: 2,
            trajectories: 24,
            taus: 14.0,
        });
        cases.push(Case {
            alpha,
            dim: 2,
            trajectories: 200,
            taus: 12.0,
        });
        cases.push(Case {
            alpha,
            dim: 3,
            trajectories: 40,
            taus: 100.0,
        });
        // Fewer than 8 trajectories: error bars from batch means within them.
        cases.push(Case {
            alpha,
            dim: 2,
            trajectories: 4,
            taus: 1000.0,
        });
    }
    let mut failed = Vec::new();
    // What "no |z| > 4" allows at all: even exact error bars from m units make z a Student t
    // with m − 1 degrees of freedom, whose tail past 4 is not negligible over 400 seeds.
    let (mut expected, mut expected_50, mut checks) = (0.0, 0.0, 0);
    for case in cases {
        let sc = scene(case, 0);
        let units = sc.trajectories * sc.batches().0 as u64;
        let p = student_t_tail(4.0, (units - 1) as u32);
        expected += 3.0 * (1.0 - (1.0 - p).powi(SEEDS as i32));
        expected_50 += 3.0 * (1.0 - (1.0 - p).powi(50));
        checks += 3;
        let zs = coverage(case, SEEDS);
        for (name, z) in NAMES.iter().zip(&zs) {
            let (mean, sd, worst) = z.summary();
            if z.missing > 0 || mean.abs() > 0.2 || !(0.8..=1.2).contains(&sd) || worst > 4.0 {
                failed.push(format!("{case:?} {name}"));
            }
        }
    }
    println!("outside the criteria ({}):", failed.len());
    for f in &failed {
        println!("  {f}");
    }
    println!(
        "with exact error bars (z a Student t with units − 1 degrees of freedom), some |z| > 4 \
         among {SEEDS} seeds is expected in {expected:.1} of these {checks} checks (among 50 seeds: {expected_50:.1})"
    );
}

/// P(|t| > a) for a Student t with ν degrees of freedom, by the midpoint rule on [a, a + 200].
fn student_t_tail(a: f64, nu: u32) -> f64 {
    let ln_norm =
        ln_gamma_half(nu + 1) - ln_gamma_half(nu) - 0.5 * (nu as f64 * std::f64::consts::PI).ln();
    let (n, h, nu) = (200_000, 200.0 / 200_000.0, nu as f64);
    let sum: f64 = (0..n)
        .map(|i| {
            let x = a + (i as f64 + 0.5) * h;
            (ln_norm - (nu + 1.0) / 2.0 * (1.0 + x * x / nu).ln()).exp()
        })
        .sum();
    2.0 * sum * h
}

/// ln Γ(k/2) for a positive integer k, down the recursion Γ(x + 1) = x Γ(x) to Γ(1) = 1 or
/// Γ(1/2) = √π (in logarithms: Γ of a few hundred overflows).
fn ln_gamma_half(k: u32) -> f64 {
    let (mut x, mut sum) = (k as f64 / 2.0, 0.0);
    while x > 1.0 {
        x -= 1.0;
        sum += x.ln();
    }
    if x == 1.0 {
        sum
    } else {
        sum + 0.5 * std::f64::consts::PI.ln()
    }
}

#[test]
fn the_student_t_tail_is_right() {
    // ν = 1 is the Cauchy: P(|t| > 4) = 1 − 2 atan(4)/π, minus the tail past 204 (≈ 0.0031).
    let cauchy =
        1.0 - 2.0 * 4f64.atan() / std::f64::consts::PI - 2.0 / (std::f64::consts::PI * 204.0);
    assert!((student_t_tail(4.0, 1) - cauchy).abs() < 1e-6);
    // Large ν is the normal: P(|z| > 4) = 6.334e-5.
    assert!((student_t_tail(4.0, 1_000_000) / 6.334e-5 - 1.0).abs() < 1e-3);
    assert!((ln_gamma_half(10) - 24f64.ln()).abs() < 1e-12);
    assert!((ln_gamma_half(5) - (0.75 * std::f64::consts::PI.sqrt()).ln()).abs() < 1e-12);
}
