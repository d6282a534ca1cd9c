//! Bounded fuzzing of everything that reads bytes from outside: partial and checkpoint
//! files, the coordinator's frames, and config files. Mutations of valid inputs (bit
//! flips, byte changes, truncations, insertions, duplicated chunks) from a fixed seed;
//! every input must give a value or an error, never a panic. And the clear errors of the
//! files a user can hand to `usf merge` and `usf run --resume`.

mod common;

use common::{scratch, usf};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::panic::{AssertUnwindSafe, catch_unwind};
use usf::results::Partial;

const ROUNDS: usize = 3000;

fn mutate(rng: &mut Pcg64Mcg, input: &[u8]) -> Vec<u8> {
    let mut b = input.to_vec();
    for _ in 0..rng.random_range(1..4) {
        if b.is_empty() {
            b.push(rng.random());
            continue;
        }
        let at = rng.random_range(0..b.len());
        match rng.random_range(0..5) {
            0 => b[at] ^= 1 << rng.random_range(0..8),
            1 => b[at] = rng.random(),
            2 => b.truncate(at),
            3 => {
                let junk: Vec<u8> = (0..rng.random_range(1..9)).map(|_| rng.random()).collect();
                b.splice(at..at, junk);
            }
            _ => {
                let end = (at + rng.random_range(1..64)).min(b.len());
                let chunk = b[at..end].to_vec();
                b.splice(at..at, chunk);
            }
        }
    }
    b
}

/// A partial of a small real run.
fn valid_partial(name: &str) -> (Vec<u8>, std::path::PathBuf) {
    let dir = scratch(name);
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"fz\"\nseed = 2\n[[scene]]\nmodel = \"langevin\"\nalpha = [0.8, 0.9]\n\
         particles = 500\ntrajectories = 4\nmeasure = 2000\n",
    )
    .unwrap();
    let (code, _, err) = usf(&[
        "run",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    (std::fs::read(dir.join("fz/partial.postcard")).unwrap(), dir)
}

/// Counts panics instead of printing them.
fn quietly<T>(f: impl FnOnce() -> T) -> Option<T> {
    catch_unwind(AssertUnwindSafe(f)).ok()
}

#[test]
fn damaged_partials_are_refused_and_repaired_checksums_never_panic() {
    let (bytes, dir) = valid_partial("fuzz-partials");
    assert!(Partial::decode(&bytes).is_ok());
    let body = &bytes[b"usf-partial\n".len()..bytes.len() - 8];
    std::panic::set_hook(Box::new(|_| {}));
    let mut rng = Pcg64Mcg::seed_from_u64(14);
    let (mut refused, mut caught, mut decoded, mut panics) = (0, 0, 0, Vec::new());
    for round in 0..ROUNDS {
        // As damaged on disk: the checksum must catch it.
        let damaged = mutate(&mut rng, &bytes);
        if damaged != bytes {
            match quietly(|| Partial::decode(&damaged)) {
                Some(Err(_)) => refused += 1,
                Some(Ok(_)) => panic!("round {round}: a damaged file was accepted"),
                None => panics.push(format!("round {round}: decode of a damaged file panicked")),
            }
        }
        // As written wrongly with a valid checksum: decoding and everything after it must
        // refuse or cope, never panic.
        let forged = Partial::seal(&mutate(&mut rng, body));
        match quietly(|| Partial::decode(&forged)) {
            Some(Err(_)) => caught += 1,
            Some(Ok(p)) => {
                decoded += 1;
                let out = dir.join("decoded");
                if quietly(|| usf::results::write(&out, &p)).is_none() {
                    panics.push(format!("round {round}: results::write panicked"));
                }
            }
            None => panics.push(format!(
                "round {round}: decode of a sealed mutation panicked"
            )),
        }
    }
    let _ = std::panic::take_hook();
    println!(
        "{ROUNDS} rounds: {refused} damaged files refused by the checksum; of the resealed mutations {caught} refused by decoding or validation, {decoded} decoded and written; {} panics",
        panics.len()
    );
    assert!(panics.is_empty(), "{panics:#?}");
}

#[test]
fn damaged_frames_and_configs_never_panic() {
    use usf::runner::{Order, Setup, encode_frame, read_frame};
    let config_texts: Vec<String> =
        std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/configs"))
            .unwrap()
            .flatten()
            .filter(|e| e.path().extension().is_some_and(|x| x == "toml"))
            .map(|e| std::fs::read_to_string(e.path()).unwrap())
            .collect();
    assert!(config_texts.len() >= 4);
    let scenes = usf::config::RunConfig::from_toml(&config_texts[0])
        .unwrap()
        .scenes()
        .unwrap();
    let frame = encode_frame(&Setup {
        seed: 1,
        token: 2,
        snapshots: vec![Default::default(); scenes.len()],
        scenes,
        snapshot_dir: "/tmp/snapshots".into(),
        state_dir: "/tmp/states".into(),
    })
    .unwrap();
    std::panic::set_hook(Box::new(|_| {}));
    let mut rng = Pcg64Mcg::seed_from_u64(15);
    let (mut frames_ok, mut configs_ok, mut panics) = (0, 0, Vec::new());
    for round in 0..ROUNDS {
        let f = mutate(&mut rng, &frame);
        match quietly(|| {
            let mut input = f.as_slice();
            let setup = read_frame::<Setup>(&mut input);
            let job = read_frame::<Order>(&mut input);
            (setup.is_ok(), job.is_ok())
        }) {
            Some((true, _)) => frames_ok += 1,
            Some(_) => {}
            None => panics.push(format!("round {round}: read_frame panicked")),
        }
        let text = &config_texts[rng.random_range(0..config_texts.len())];
        let bytes = mutate(&mut rng, text.as_bytes());
        let mutated = String::from_utf8_lossy(&bytes).into_owned();
        match quietly(|| usf::config::RunConfig::from_toml(&mutated).and_then(|c| c.scenes())) {
            Some(Ok(_)) => configs_ok += 1,
            Some(Err(_)) => {}
            None => panics.push(format!(
                "round {round}: config parsing panicked on {mutated:?}"
            )),
        }
    }
    let _ = std::panic::take_hook();
    println!(
        "{ROUNDS} damaged frames ({frames_ok} still decoded) and {ROUNDS} damaged configs ({configs_ok} still valid): {} panics",
        panics.len()
    );
    assert!(panics.is_empty(), "{panics:#?}");
}

/// Damaged saved states of every model (a checkpoint's trajectories in flight) are refused
/// or restored, never a panic: the restore reads lengths against the bytes it has.
#[test]
fn damaged_saved_states_never_panic() {
    let text = "name = \"fz\"\nseed = 1\n[defaults]\nparticles = 200\n\
        [[scene]]\nmodel = \"langevin\"\n[[scene]]\nmodel = \"dsmc\"\n\
        [[scene]]\nmodel = \"md\"\n[[scene]]\nmodel = \"md\"\ndim = 3\nshear_rate = 0.0\n";
    let scenes = usf::config::RunConfig::from_toml(text)
        .unwrap()
        .scenes()
        .unwrap();
    let states: Vec<Vec<u8>> = scenes
        .iter()
        .map(|s| {
            let mut m = s.build(1, 0).unwrap();
            m.advance_to(s.time_of_cpp(3.0)).unwrap();
            m.save()
        })
        .collect();
    std::panic::set_hook(Box::new(|_| {}));
    let mut rng = Pcg64Mcg::seed_from_u64(16);
    let (mut restored, mut panics) = (0, Vec::new());
    for round in 0..ROUNDS {
        let k = rng.random_range(0..scenes.len());
        let bytes = mutate(&mut rng, &states[k]);
        match quietly(|| scenes[k].restore(&bytes).is_ok()) {
            Some(true) => restored += 1,
            Some(false) => {}
            None => panics.push(format!(
                "round {round}: restoring {} panicked",
                scenes[k].label()
            )),
        }
    }
    let _ = std::panic::take_hook();
    println!(
        "{ROUNDS} damaged states ({restored} still restored: a flipped float is a state too): {} panics",
        panics.len()
    );
    assert!(panics.is_empty(), "{panics:#?}");
}

#[test]
fn merge_and_resume_name_the_bad_file_and_what_is_wrong() {
    let (bytes, dir) = valid_partial("fuzz-files");
    let truncated = dir.join("truncated.postcard");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let foreign = dir.join("foreign.postcard");
    let mut p = Partial::decode(&bytes).unwrap();
    p.version = 99;
    std::fs::write(&foreign, p.encode().unwrap()).unwrap();
    let text = dir.join("text.postcard");
    std::fs::write(&text, "name = \"x\"\n").unwrap();
    for (file, needle) in [
        (&truncated, "truncated or corrupt"),
        (&foreign, "partial format 99, this usf reads"),
        (&text, "not a usf partial"),
    ] {
        let (code, _, err) = usf(&[
            "merge",
            file.to_str().unwrap(),
            "-o",
            dir.join("m").to_str().unwrap(),
        ]);
        println!("usf merge {}: {}", file.display(), err.trim());
        assert_eq!(code, 1);
        assert!(
            err.contains(&file.display().to_string()) && err.contains(needle),
            "{err}"
        );
        assert!(!err.contains("panicked"));
    }
    // A damaged checkpoint: `usf run --resume` says which file and what, and starts nothing.
    let config = dir.join("c.toml");
    let checkpoint = dir.join("fz/checkpoint.postcard");
    std::fs::write(&checkpoint, &bytes[..bytes.len() - 3]).unwrap();
    let (code, _, err) = usf(&[
        "run",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--resume",
    ]);
    println!("usf run --resume with a damaged checkpoint: {}", err.trim());
    assert_eq!(code, 1);
    assert!(
        err.contains(&checkpoint.display().to_string()) && err.contains("truncated or corrupt"),
        "{err}"
    );
}
