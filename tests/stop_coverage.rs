//! Coverage of the error bars of runs stopped at a target accuracy (`target_error`): many
//! independent realisations of a scene run in rounds until the stop rule
//! (`usf::results::target`) says the target is reached, each estimate set against the exact
//! answer (Langevin: Eq. (4.5) integrated, which the model converges to) or against the rest
//! of the pool (DSMC: the other realisations; MD: the committed pool of results/md-coverage,
//! dealt out in rounds). Beside the rule the runner uses, the rule it replaced — stop at the
//! first round whose error bar is within the target — on the same trajectories.
//!
//! The fast test checks the rule's two guards on a cheap scene. The study, whose output is
//! committed as results/stop-coverage.txt (about 10 min on one core):
//!
//!     cargo test --release --test stop_coverage -- --ignored --nocapture \
//!         stopped_runs_cover > results/stop-coverage.txt

use std::path::Path;
use usf::config::RunConfig;
use usf::results::target::{Errors, MIN_STOP_UNITS, verdict};
use usf::results::{Partial, SceneRecord, ensemble, run_in_process, target_reached};
use usf::runner::schedule::Schedule;
use usf::scene::{Scene, Target};
use usf::stats::SeriesStats;

/// The two rules compared.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rule {
    /// `usf::results::target`: at least MIN_STOP_UNITS units, the first stage's planned count.
    Runner,
    /// The first round end whose error bars are within the target.
    FirstWithin,
}

impl Rule {
    fn stops(self, scene: &Scene, rec: &SceneRecord) -> bool {
        match self {
            Rule::Runner => target_reached(scene, rec),
            Rule::FirstWithin => {
                let t = scene.target.expect("a target scene");
                Errors::of(scene, &t, rec).within(&t)
            }
        }
    }
}

fn scene_of(text: &str) -> Scene {
    RunConfig::from_toml(text)
        .unwrap()
        .scenes()
        .unwrap()
        .remove(0)
}

/// A realisation run through the runner's own schedule: rounds issued as `usf run` issues
/// them, the stop asked at each round's end.
fn run_to_target(scene: &Scene, seed: u64, rule: Rule) -> SceneRecord {
    let mut schedule = Schedule::new(std::slice::from_ref(scene));
    let mut rec = SceneRecord::default();
    while let Some(job) = schedule.next_job() {
        let k = job.trajectory;
        let one = run_in_process(scene, seed, k..k + 1).unwrap();
        rec.done.extend(one.done);
        rec.failed.extend(one.failed);
        schedule.ended(0, || rule.stops(scene, &rec));
    }
    rec
}

/// N⟨ε²⟩ and its error from a record's units.
fn n_eps2(scene: &Scene, units: &[SeriesStats]) -> (f64, f64) {
    let (e, _, _) = ensemble(scene, units).expect("an ensemble");
    (e.n_eps2.value, e.n_eps2.error)
}

#[derive(Default)]
struct Tally {
    z: Vec<f64>,
    relative: Vec<f64>,
    trajectories: Vec<u64>,
    at_first_decision: usize,
    not_reached: usize,
}

impl Tally {
    fn push(&mut self, estimate: (f64, f64), truth: (f64, f64), trajectories: u64) {
        self.z
            .push((estimate.0 - truth.0) / (estimate.1.powi(2) + truth.1.powi(2)).sqrt());
        self.relative.push(estimate.0 / truth.0 - 1.0);
        self.trajectories.push(trajectories);
    }

    fn sd(&self) -> f64 {
        let n = self.z.len() as f64;
        let m = self.z.iter().sum::<f64>() / n;
        (self.z.iter().map(|z| (z - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    }

    fn line(&self, label: &str, rule: Rule, target: f64) -> String {
        let n = self.z.len() as f64;
        let mean = self.z.iter().sum::<f64>() / n;
        let sd = self.sd();
        let outside2 = self.z.iter().filter(|z| z.abs() > 2.0).count() as f64 / n;
        let worst = self.z.iter().fold(0f64, |w, z| w.max(z.abs()));
        let bias = self.relative.iter().sum::<f64>() / n;
        let bias_sd = (self
            .relative
            .iter()
            .map(|r| (r - bias).powi(2))
            .sum::<f64>()
            / (n - 1.0))
            .sqrt()
            / n.sqrt();
        let mut ts = self.trajectories.clone();
        ts.sort_unstable();
        format!(
            "{label}\t{rule:?}\t{:.1}%\t{}\t{:.1}\t{}-{}\t{:.0}%\t{}\t{mean:+.2}\t{sd:.2}\t{:.1}%\t{worst:.1}\t{:+.2}% ± {:.2}%",
            100.0 * target,
            self.z.len(),
            ts.iter().sum::<u64>() as f64 / n,
            ts[0],
            ts[ts.len() - 1],
            100.0 * self.at_first_decision as f64 / n,
            self.not_reached,
            100.0 * outside2,
            100.0 * bias,
            100.0 * bias_sd
        )
    }
}

const HEADER: &str = "scene\trule\ttarget\trealisations\tmean trajectories\trange\tstopped at the first decision\tnot reached\tz mean\tz sd\t|z| > 2\tmax |z|\tbias (relative, ± its error)";

/// Realisations of a model scene (each its own master seed) under `rule`; the truth is the
/// exact value, or (None) the pool of every realisation but the one measured.
fn model_study(scene: &Scene, rule: Rule, seeds: u64, exact: Option<f64>) -> Tally {
    let round = scene.trajectories;
    let records: Vec<SceneRecord> = (0..seeds)
        .map(|s| run_to_target(scene, 7_000_000 + s, rule))
        .collect();
    let mut tally = Tally::default();
    for (i, rec) in records.iter().enumerate() {
        let units: Vec<SeriesStats> = rec.units().cloned().collect();
        let truth = match exact {
            Some(x) => (x, 0.0),
            None => {
                let rest: Vec<SeriesStats> = records
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .flat_map(|(_, r)| r.units().cloned())
                    .collect();
                n_eps2(scene, &rest)
            }
        };
        let ran = (rec.done.len() + rec.failed.len()) as u64;
        tally.push(n_eps2(scene, &units), truth, ran);
        let v = verdict(scene, rec).unwrap();
        let first = match rule {
            Rule::Runner => v.first_stage.map_or(u64::MAX, |f| f.0),
            Rule::FirstWithin => round,
        };
        tally.at_first_decision += usize::from(ran == first);
        tally.not_reached += usize::from(!rule.stops(scene, rec));
    }
    tally
}

/// The committed MD pool dealt out in rounds: each realisation takes the next trajectories
/// of the pool (8 stored blocks each, the units) until the rule stops it, and is set against
/// the rest of the pool.
fn md_study(rule: Rule, target: f64, round: u64) -> Tally {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let pool = Partial::read(&root.join("results/md-coverage/partial.postcard")).unwrap();
    let mut scene = pool.scenes[0].clone();
    scene.trajectories = round;
    scene.target = Some(Target {
        n_eps2: Some(target),
        rate: None,
        max_trajectories: 8 * round,
        total: None,
    });
    let all: Vec<_> = pool.records[0].done.iter().collect();
    let mut tally = Tally::default();
    let mut next = 0usize;
    let mut realisations = Vec::new();
    while next < all.len() {
        let mut rec = SceneRecord::default();
        let start = next;
        loop {
            for _ in 0..round {
                if next < all.len() {
                    let (_, t) = all[next];
                    rec.done.insert((next - start) as u64, t.clone());
                    next += 1;
                }
            }
            let ran = rec.done.len() as u64;
            if next >= all.len() && !ran.is_multiple_of(round) {
                break;
            }
            if rule.stops(&scene, &rec) || ran >= 8 * round {
                realisations.push((start..next, rec));
                break;
            }
            if next >= all.len() {
                break;
            }
        }
    }
    for (range, rec) in &realisations {
        let units: Vec<SeriesStats> = rec.units().cloned().collect();
        let rest: Vec<SeriesStats> = all
            .iter()
            .enumerate()
            .filter(|(i, _)| !range.contains(i))
            .flat_map(|(_, (_, t))| t.units.iter().cloned())
            .collect();
        let ran = rec.done.len() as u64;
        tally.push(n_eps2(&scene, &units), n_eps2(&scene, &rest), ran);
        let v = verdict(&scene, rec).unwrap();
        let first = match rule {
            Rule::Runner => v.first_stage.map_or(u64::MAX, |f| f.0),
            Rule::FirstWithin => round,
        };
        tally.at_first_decision += usize::from(ran == first);
        tally.not_reached += usize::from(!rule.stops(&scene, rec));
    }
    tally
}

fn langevin(round: u64, taus: f64, target: f64) -> Scene {
    let d2 = usf::theory::Dim::new(2).unwrap();
    let p = usf::theory::Prediction::new(0.9, d2).unwrap();
    let measure = taus / p.zeta0_bar * usf::scene::collisions_per_unit_s(d2);
    scene_of(&format!(
        "name = \"stop\"\nseed = 1\n[[scene]]\nmodel = \"langevin\"\ndim = 2\nparticles = 1000\n\
         alpha = 0.9\ntrajectories = {round}\nmeasure = {measure}\ntarget_error = {target}\n\
         max_trajectories = {}\n",
        64 * round
    ))
}

fn dsmc(round: u64, target: f64) -> Scene {
    scene_of(&format!(
        "name = \"stop\"\nseed = 1\n[[scene]]\nmodel = \"dsmc\"\ndim = 2\nparticles = 200\n\
         density = 0.02\nshear_rate = 6.32e-3\nalpha = 0.9\ntrajectories = {round}\n\
         measure = 600\ntarget_error = {target}\nmax_trajectories = {}\n",
        16 * round
    ))
}

/// The rule's guards: a round whose error bar is already within the target but whose units
/// are fewer than MIN_STOP_UNITS does not stop the scene, and once the first stage has
/// planned a count, no stop comes before it.
#[test]
fn no_stop_before_the_minimum_units_nor_before_the_planned_count() {
    // Rounds of 2 trajectories of 60 correlation times, a target the first round meets.
    let scene = langevin(2, 60.0, 0.5);
    let (per, _) = scene.batches();
    let first = run_in_process(&scene, 11, 0..2).unwrap();
    let units = first.units().count();
    println!("{units} units in the first round ({per} a trajectory); minimum {MIN_STOP_UNITS}");
    assert!(units < MIN_STOP_UNITS);
    let t = scene.target.unwrap();
    assert!(
        Errors::of(&scene, &t, &first).within(&t),
        "the target is loose"
    );
    assert!(!target_reached(&scene, &first));
    let rec = run_to_target(&scene, 11, Rule::Runner);
    let v = verdict(&scene, &rec).unwrap();
    let (n1, u1, e1) = v.first_stage.expect("a first stage");
    println!(
        "stopped after {} trajectories; first stage {n1} trajectories, {u1} units, error {:.3}; planned {:?}",
        rec.done.len(),
        e1.n_eps2.unwrap(),
        v.planned
    );
    assert!(u1 >= MIN_STOP_UNITS && n1.is_multiple_of(2));
    assert!(rec.done.len() as u64 >= v.planned.unwrap());
    assert!(v.reached);
    // A tight target: the first stage plans more than it ran, and the scene runs them.
    let tight = langevin(2, 60.0, 0.03);
    let rec = run_to_target(&tight, 11, Rule::Runner);
    let v = verdict(&tight, &rec).unwrap();
    let (n1, _, e1) = v.first_stage.unwrap();
    let expected =
        ((n1 as f64 * (e1.n_eps2.unwrap() / 0.03).powi(2)).ceil() as u64).div_ceil(2) * 2;
    println!(
        "tight: first stage {n1}, error {:.4}, planned {:?} (expected {expected}), ran {}",
        e1.n_eps2.unwrap(),
        v.planned,
        rec.done.len()
    );
    assert!(expected > n1 && expected < tight.max_trajectories());
    assert_eq!(v.planned, Some(expected));
    assert!(rec.done.len() as u64 >= expected);
}

#[test]
#[ignore = "long: the stop rule's coverage over hundreds of realisations (results/stop-coverage.txt)"]
fn stopped_runs_cover() {
    println!("{HEADER}");
    let mut failures = Vec::new();
    let mut check = |label: &str, rule: Rule, target: f64, t: &Tally| {
        println!("{}", t.line(label, rule, target));
        let sd = t.sd();
        if rule == Rule::Runner && !(0.9..=1.15).contains(&sd) {
            failures.push(format!("{label} {target}: z sd {sd:.2}"));
        }
    };
    // Rounds of 2 trajectories of 60 correlation times (2 blocks each) to a loose target,
    // and of 4 to a tighter one.
    for (round, target, seeds) in [(2u64, 0.04, 300u64), (4, 0.025, 200)] {
        let scene = langevin(round, 60.0, target);
        let exact = scene.prediction().n_eps2_untruncated;
        let label = format!("langevin α=0.9 round {round}");
        for rule in [Rule::FirstWithin, Rule::Runner] {
            check(
                &label,
                rule,
                target,
                &model_study(&scene, rule, seeds, Some(exact)),
            );
        }
    }
    {
        let (round, target) = (4u64, 0.04);
        let scene = dsmc(round, target);
        let label = format!("dsmc N=200 α=0.9 round {round}");
        for rule in [Rule::FirstWithin, Rule::Runner] {
            check(&label, rule, target, &model_study(&scene, rule, 200, None));
        }
    }
    for rule in [Rule::FirstWithin, Rule::Runner] {
        check(
            "md (md-coverage pool) round 2",
            rule,
            0.032,
            &md_study(rule, 0.032, 2),
        );
    }
    assert!(failures.is_empty(), "{failures:?}");
}
