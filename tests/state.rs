//! A model saved mid-trajectory and restored continues bit for bit as the one that was never
//! stopped: every model (Langevin, DSMC, Enskog, MD on both engines, sheared and cooling,
//! d = 2 and 3), saved at a moment that is no sample time (between two events), then both
//! advanced over thousands of collisions per particle's worth of sample times, compared in
//! every energy's bits, in their diagnostics, and at the end in their whole saved state.
//! The MD scenes cover the cell engine and, in boxes under four cells a side, the reference
//! engine, each sheared and in the cooling state's scaled time.

use usf::config::RunConfig;
use usf::scene::Scene;

fn scenes() -> Vec<Scene> {
    let text = r#"
name = "state"
seed = 77
[defaults]
particles = 400
warmup = 5
measure = 300
alpha = 0.8
[[scene]]
model = "langevin"
[[scene]]
model = "dsmc"
[[scene]]
model = "dsmc"
dim = 3
[[scene]]
model = "dsmc"
shear_rate = 0.0
[[scene]]
model = "enskog"
density = 0.15
[[scene]]
model = "md"
particles = 2000
[[scene]]
model = "md"
dim = 3
particles = 2000
[[scene]]
model = "md"
particles = 1000
shear_rate = 0.0
[[scene]]
model = "md"
particles = 100
[[scene]]
model = "md"
particles = 60
dim = 3
shear_rate = 0.0
[[scene]]
model = "md"
particles = 12
density = 0.1
[[scene]]
model = "md"
particles = 10
dim = 3
density = 0.1
shear_rate = 0.0
"#;
    RunConfig::from_toml(text).unwrap().scenes().unwrap()
}

#[test]
fn every_model_continues_bit_for_bit_from_its_saved_state() {
    for scene in scenes() {
        let mut whole = scene.build(77, 3).unwrap();
        // A moment between samples and between events: 37.3 collisions per particle in.
        let t1 = scene.time_of_cpp(37.3);
        whole.advance_to(t1).unwrap();
        let bytes = whole.save();
        let mut resumed = scene.restore(&bytes).unwrap();
        assert_eq!(resumed.time().to_bits(), whole.time().to_bits());
        let interval = scene.plan().interval;
        let steps = 400;
        let mut compared = 0u64;
        for k in 1..=steps {
            let t = t1 + k as f64 * interval * 1.37;
            whole.advance_to(t).unwrap();
            resumed.advance_to(t).unwrap();
            let (a, b) = (whole.energy_per_particle(), resumed.energy_per_particle());
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "{}: energy at step {k}",
                scene.label()
            );
            assert_eq!(
                whole.diagnostics(),
                resumed.diagnostics(),
                "{}",
                scene.label()
            );
            assert_eq!(whole.modes(), resumed.modes(), "{}", scene.label());
            compared += 1;
        }
        let d = whole.diagnostics();
        assert!(
            whole.save() == resumed.save(),
            "{}: the states part after {compared} samples",
            scene.label()
        );
        println!(
            "{}: {} bytes saved at t = {t1:.3}; {compared} samples and {} collisions later, both states identical",
            scene.label(),
            bytes.len(),
            d.collisions
        );
        assert!(d.collisions > 0 || scene.model.name() == "langevin");
    }
}

#[test]
fn a_damaged_or_foreign_state_is_refused() {
    let scenes = scenes();
    let (langevin, md) = (&scenes[0], &scenes[5]);
    let mut m = md.build(77, 0).unwrap();
    m.advance_to(md.time_of_cpp(2.0)).unwrap();
    let bytes = m.save();
    let err = md.restore(&bytes[..bytes.len() / 2]).err().unwrap();
    assert!(format!("{err:#}").contains("saved"), "{err:#}");
    let err = langevin.restore(&bytes).err().unwrap();
    println!("{err:#}");
    assert!(format!("{err:#}").contains(&langevin.label()), "{err:#}");
}

/// Asks for the trajectory's state once, before sample `at`, and keeps it.
struct CutAt {
    at: u64,
    samples: Vec<f64>,
    saved: Option<usf::trajectory::InFlight>,
}

impl usf::trajectory::SampleSink for CutAt {
    fn push(&mut self, e: f64, _: u64) -> anyhow::Result<()> {
        self.samples.push(e);
        Ok(())
    }
    fn wants_state(&mut self) -> bool {
        self.saved.is_none() && self.samples.len() as u64 == self.at
    }
    fn save(&mut self, state: usf::trajectory::InFlight) -> anyhow::Result<()> {
        // Through bytes, as a checkpoint carries it.
        let bytes = usf::state::save(&state);
        self.saved = Some(usf::state::restore(&bytes)?);
        Ok(())
    }
}

/// A trajectory continued from its state mid-way pushes the samples and returns the end
/// record (modes, transverse correlation and rheology included) of the one never stopped.
#[test]
fn a_trajectory_resumed_mid_way_ends_as_the_one_never_stopped() {
    use usf::trajectory::{NoSnapshots, resume};
    for scene in scenes() {
        let samples = scene.plan().samples;
        let at = samples / 3 + 1;
        let mut whole = Vec::new();
        let mut end = usf::trajectory::run(&scene, 77, 5, &mut whole).unwrap();
        let mut cut = CutAt {
            at,
            samples: Vec::new(),
            saved: None,
        };
        let first = usf::trajectory::run(&scene, 77, 5, &mut cut).unwrap();
        let saved = cut.saved.take().expect("the state was asked for");
        assert_eq!(saved.next, at);
        assert_eq!(first.samples, samples, "saving changes nothing of the run");
        let mut rest = Vec::new();
        let mut resumed = resume(&scene, 77, 5, Some(saved), &mut rest, &mut NoSnapshots).unwrap();
        let mut joined = cut.samples[..at as usize].to_vec();
        joined.extend(rest);
        assert_eq!(joined.len(), whole.len(), "{}", scene.label());
        assert!(
            joined
                .iter()
                .zip(&whole)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{}: the samples part",
            scene.label()
        );
        for e in [&mut end, &mut resumed] {
            e.cpu_seconds = 0.0;
            e.wall_seconds = 0.0;
        }
        assert_eq!(resumed, end, "{}", scene.label());
        println!(
            "{}: cut before sample {at} of {samples}, resumed: samples and end record identical",
            scene.label()
        );
    }
}

/// Asks for the trajectory's state at the `at`-th chance (counting from 1), and keeps it.
struct CutAtChance {
    at: u32,
    chances: u32,
    samples: Vec<f64>,
    saved: Option<usf::trajectory::InFlight>,
}

impl usf::trajectory::SampleSink for CutAtChance {
    fn push(&mut self, e: f64, _: u64) -> anyhow::Result<()> {
        self.samples.push(e);
        Ok(())
    }
    fn wants_state(&mut self) -> bool {
        self.chances += 1;
        self.saved.is_none() && self.chances == self.at
    }
    fn save(&mut self, state: usf::trajectory::InFlight) -> anyhow::Result<()> {
        let bytes = usf::state::save(&state);
        self.saved = Some(usf::state::restore(&bytes)?);
        Ok(())
    }
}

/// MD's set-up and warm-up are saveable as its measure is: a state asked for right after
/// the set-up, or half-way through the warm-up (which goes in steps of one sample
/// interval), continues to the samples and end record of the trajectory never stopped.
#[test]
fn an_md_trajectory_saved_in_its_set_up_or_warm_up_ends_as_the_one_never_stopped() {
    use usf::trajectory::{NoSnapshots, resume};
    for scene in scenes()
        .into_iter()
        .filter(|s| s.model == usf::scene::ModelKind::Md)
    {
        let plan = scene.plan();
        let steps = (plan.start / plan.interval).ceil() as u32;
        assert!(steps >= 4, "{}: {steps} warm-up steps", scene.label());
        let mut whole = Vec::new();
        let mut end = usf::trajectory::run(&scene, 77, 5, &mut whole).unwrap();
        for at in [1, steps / 2] {
            let mut cut = CutAtChance {
                at,
                chances: 0,
                samples: Vec::new(),
                saved: None,
            };
            usf::trajectory::run(&scene, 77, 5, &mut cut).unwrap();
            let saved = cut.saved.take().expect("the state was asked for");
            assert_eq!(saved.next, 0, "{}: saved in the warm-up", scene.label());
            let t = scene.restore(&saved.model).unwrap().time();
            assert!(t < plan.start, "{}: at {t}", scene.label());
            let mut rest = Vec::new();
            let mut resumed =
                resume(&scene, 77, 5, Some(saved), &mut rest, &mut NoSnapshots).unwrap();
            assert!(
                rest.len() == whole.len()
                    && rest
                        .iter()
                        .zip(&whole)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{}: the samples",
                scene.label()
            );
            for e in [&mut end, &mut resumed] {
                e.cpu_seconds = 0.0;
                e.wall_seconds = 0.0;
            }
            assert_eq!(resumed, end, "{}", scene.label());
            println!(
                "{}: saved at chance {at} of {steps} warm-up steps (time {t:.3} of {:.3}), resumed: samples and end record identical",
                scene.label(),
                plan.start
            );
        }
    }
}
