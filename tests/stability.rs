//! The detectors of a failing method, each on a scene built to trip it and on one that must
//! pass: an inhomogeneous flow, inelastic collapse, a fit on noise, a warm-up too short,
//! a dilute model at a dense scene, the Langevin model where its theory is off; and the
//! paper's scene at α = 0.9, which raises no flag at all.

mod common;

use common::{scratch, usf};
use serde_json::Value;

fn summary(dir: &std::path::Path, name: &str) -> Value {
    let text = std::fs::read_to_string(dir.join(name).join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Runs the config `text` (its name is `name`) and gives each scene's flags as one string.
fn scene_flags(test: &str, name: &str, text: &str) -> Vec<String> {
    run_flags(test, name, text, 0)
        .iter()
        .map(|sc| sc["flags"].to_string())
        .collect()
}

/// Runs the config `text` (its name is `name`), expecting exit code `code` (1 where a
/// scene fails), and gives each scene's summary.
fn run_flags(test: &str, name: &str, text: &str, code: i32) -> Vec<Value> {
    let dir = scratch(test);
    let config = dir.join("c.toml");
    std::fs::write(&config, text).unwrap();
    let (status, _, err) = usf(&[
        "run",
        config.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(status, code, "{err}");
    summary(&dir, name)["scenes"].as_array().unwrap().clone()
}

/// DSMC accepts any density, but where MD's collision rate would be more than 5% above
/// the Boltzmann gas's (Enskog χ) its scene is flagged; at the paper's n = 0.02 it is not.
#[test]
fn a_dilute_model_at_a_dense_scene_is_flagged() {
    let flags = scene_flags(
        "dense-dsmc",
        "dense",
        "name = \"dense\"\nseed = 6\n[defaults]\nmodel = \"dsmc\"\nparticles = 200\n\
         trajectories = 2\nwarmup = 10\nmeasure = 200\nsample_every = 0.2\nmax_lag = 4.0\n\
         [[scene]]\ndensity = 0.1\n[[scene]]\ndensity = 0.02\n",
    );
    println!("n = 0.1: {}\nn = 0.02: {}", flags[0], flags[1]);
    assert!(flags[0].contains("dense_for_a_dilute_model: at n = 0.1 the Enskog factor χ = 1.137"));
    assert!(!flags[1].contains("dense_for_a_dilute_model"));
}

/// The Langevin model is the paper's theory: flagged where that is more than 5% from the
/// fluctuating-moment line (α = 0.8: −33%), not where it holds (α = 0.99: −4%).
#[test]
fn the_langevin_model_is_flagged_where_its_theory_is_off() {
    let flags = scene_flags(
        "langevin-range",
        "range",
        "name = \"range\"\nseed = 6\n[[scene]]\nmodel = \"langevin\"\nparticles = 500\n\
         trajectories = 8\nalpha = [0.8, 0.99]\n",
    );
    println!("α = 0.8: {}\nα = 0.99: {}", flags[0], flags[1]);
    assert!(
        flags[0].contains("model_outside_its_range: the Langevin model's N⟨ε²⟩ is Eq. (4.5), -33%")
    );
    assert!(!flags[1].contains("model_outside_its_range"));
}

/// A warm-up shorter than 5 relaxation times of the measured decay rate is flagged (here
/// 10 collisions per particle, about one relaxation time at α = 0.9); the default one
/// (10 relaxation times of the predicted rate) is not.
#[test]
fn a_warm_up_too_short_for_the_measured_relaxation_is_flagged() {
    let flags = scene_flags(
        "warmup-short",
        "warm",
        "name = \"warm\"\nseed = 6\n[defaults]\nmodel = \"dsmc\"\nparticles = 500\nalpha = 0.9\n\
         trajectories = 8\nmeasure = 3000\n[[scene]]\nwarmup = 10\n[[scene]]\n",
    );
    println!("warm-up 10: {}\ndefault warm-up: {}", flags[0], flags[1]);
    assert!(flags[0].contains("warmup_short: the warm-up of 10.0 collisions per particle"));
    assert!(!flags[1].contains("warmup_short"));
}

/// The paper's scene (N = 2000 disks, n = 0.02, a = 6.32e-3) at α = 0.9 with 16
/// trajectories and the default warm-up: a healthy scene, so no detector may fire; its
/// Fourier modes are printed beside their threshold.
#[test]
fn the_paper_scene_at_alpha_0_9_raises_no_flag() {
    let scenes = run_flags(
        "paper-healthy",
        "healthy",
        "name = \"healthy\"\nseed = 16\n[[scene]]\nmodel = \"md\"\nparticles = 2000\n\
         density = 0.02\nshear_rate = 6.32e-3\nalpha = 0.9\ntrajectories = 16\nmeasure = 400\n",
        0,
    );
    let s = &scenes[0];
    println!(
        "α = 0.9: flags {}, modes {} (threshold {}), N<eps^2> {}",
        s["flags"], s["structure"]["max_ratio"], s["structure"]["threshold"], s["N_eps2"]
    );
    assert_eq!(s["flags"], serde_json::json!([]));
    // One look every 20 collisions per particle of the 400 measured.
    assert!(s["structure"]["looks"].as_u64().unwrap() >= 16 * 20);
    assert_eq!(s["tc_guard"]["fired"], 0);
}

/// Strongly inelastic disks (α = 0.1) at φ = 0.24 collapse: every trajectory stops with
/// the collapse error, the scene is flagged and has no estimates. With the TC guard the
/// same gas runs, the guard's share of collisions is reported, and the clustered flow is
/// flagged inhomogeneous.
#[test]
fn a_collapse_prone_scene_is_flagged_and_the_guard_keeps_it_going() {
    let scenes = run_flags(
        "collapse",
        "col",
        "name = \"col\"\nseed = 3\n[defaults]\nmodel = \"md\"\nparticles = 500\n\
         density = 0.3\nalpha = 0.1\nshear_rate = 1e-3\ntrajectories = 2\nwarmup = 50\n\
         measure = 200\n[[scene]]\n[[scene]]\ntc_guard = 1e-3\n",
        1,
    );
    let flags = |k: usize| scenes[k]["flags"].to_string();
    println!("without the guard: {}\nwith it: {}", flags(0), flags(1));
    assert!(flags(0).contains("inelastic_collapse: 2 of 2 trajectories collapsed"));
    assert_eq!(scenes[0]["failed"], true);
    assert!(
        scenes[0]["failures"][0]["error"]
            .as_str()
            .unwrap()
            .contains("inelastic collapse at t = ")
    );
    assert_eq!(scenes[1]["failed"], false);
    assert!(!flags(1).contains("inelastic_collapse"));
    let share = scenes[1]["tc_guard"]["per_collision"].as_f64().unwrap();
    println!(
        "the guard made {:.2}% of the collisions elastic",
        100.0 * share
    );
    assert!(share > 0.0 && flags(1).contains("guard tc_elastic: fired"));
    assert!(flags(1).contains("inhomogeneous"));
}

/// The energy sampled every 200 s, 40 relaxation times of the Langevin model at α = 0.9:
/// the samples are pure noise to each other. No rate may come out, and the flag says why.
#[test]
fn a_decay_rate_from_uncorrelated_samples_is_refused_and_flagged() {
    let scenes = run_flags(
        "noise-fit",
        "noise",
        "name = \"noise\"\nseed = 3\n[[scene]]\nmodel = \"langevin\"\nparticles = 1000\n\
         alpha = 0.9\ntrajectories = 16\nsample_every = 200.0\nmax_lag = 2000.0\n\
         measure = 200000\n",
        0,
    );
    let s = &scenes[0];
    println!("{}", s["flags"]);
    assert!(s["decay_rate"].is_null());
    assert!(s["flags"].to_string().contains(
        "decay_fit_failed: no usable fit window: C*(s) is needed from s = 2.110 to 12.662 (for an expected rate 0.2369), but it holds fewer than 3 lags at the sample interval 200.0000"
    ));
    // N⟨ε²⟩ needs no correlation and stays good.
    assert!(s["N_eps2"]["value"].as_f64().unwrap() > 0.0);
}

/// `usf monitor` shows each scene's detectors while the run goes on: here the Fourier
/// modes of finished MD trajectories, and their halves' difference.
#[test]
fn the_monitor_shows_the_detectors_of_a_running_scene() {
    let dir = scratch("monitor-detectors");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"mondet\"\nseed = 3\n[[scene]]\nmodel = \"md\"\nparticles = 500\n\
         alpha = 0.8\ntrajectories = 60\nmeasure = 300\n",
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_usf");
    let mut child = std::process::Command::new(bin)
        .arg("run")
        .arg(&config)
        .args(["--out", dir.to_str().unwrap(), "--workers", "2", "--quiet"])
        .spawn()
        .unwrap();
    let mut seen = None;
    for _ in 0..100 {
        std::thread::sleep(std::time::Duration::from_millis(200));
        let o = std::process::Command::new(bin)
            .args(["monitor", "--once", "mondet"])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        if text.contains("[modes ") {
            seen = Some(text);
            break;
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
    }
    assert!(child.wait().unwrap().success());
    let seen = seen.expect("a monitor line with the detectors while the run went on");
    println!("{seen}");
    assert!(seen.contains("halves "));
}

/// `usf refit`: the default window reproduces the summary's decay rate exactly, every
/// other window gives a finite rate or says why not, `--units` gives the influences the
/// summary's error bars are made of, and a bad --start is refused.
#[test]
fn refit_reproduces_the_summary_and_moves_the_window() {
    let dir = scratch("refit");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"refit\"\nseed = 8\n[[scene]]\nmodel = \"langevin\"\nparticles = 1000\n\
         alpha = [0.7, 0.9]\ntrajectories = 16\n",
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
    let results = dir.join("refit");
    let (code, out, err) = usf(&["refit", results.to_str().unwrap(), "--start", "0.5,1"]);
    assert_eq!(code, 0, "{err}");
    println!("{out}");
    let s = summary(&dir, "refit");
    let rows: Vec<Vec<&str>> = out
        .lines()
        .skip(1)
        .map(|l| l.split('\t').collect())
        .collect();
    assert_eq!(rows.len(), 2 * 3);
    for (k, scene) in s["scenes"].as_array().unwrap().iter().enumerate() {
        let default = &rows[3 * k];
        assert_eq!(default[6], "default");
        let rate: f64 = default[11].parse().unwrap();
        let want = scene["decay_rate"]["value"].as_f64().unwrap();
        assert!(
            (rate / want - 1.0).abs() < 1e-4,
            "refit {rate} vs summary {want}"
        );
        for row in &rows[3 * k + 1..3 * k + 3] {
            assert_eq!(row[6], "start");
            assert!(row[11].parse::<f64>().is_ok_and(f64::is_finite), "{row:?}");
        }
    }
    // --units: the influences are what the summary's error bars are made of.
    let (code, out, err) = usf(&["refit", results.to_str().unwrap(), "--units"]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<Vec<&str>> = out
        .lines()
        .skip(1)
        .map(|l| l.split('\t').collect())
        .collect();
    for (k, scene) in s["scenes"].as_array().unwrap().iter().enumerate() {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[1] == k.to_string()).collect();
        let m = mine.len() as f64;
        assert_eq!(mine.len() as u64, scene["units"].as_u64().unwrap());
        for (column, key) in [(9, "N_eps2"), (11, "decay_rate")] {
            let sum: f64 = mine
                .iter()
                .map(|r| r[column].parse::<f64>().unwrap().powi(2))
                .sum();
            let rms = (sum / (m * (m - 1.0))).sqrt();
            let want = scene[key]["error"].as_f64().unwrap();
            println!("scene {k} {key}: influences give {rms:.6}, the summary {want:.6}");
            assert!((rms / want - 1.0).abs() < 1e-3, "{key}: {rms} vs {want}");
        }
    }
    let (code, _, err) = usf(&["refit", results.to_str().unwrap(), "--start=-1"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("--start values must be finite and ≥ 0"),
        "{err}"
    );
}

/// Disks at α = 0.7 in a box of 632σ (N = 8000 at n = 0.02), 2.4 times the cooling state's
/// critical side and 4 times the paper's box area: the shear band along the gradient is
/// many times its homogeneous value and the scene is flagged; the paper's box at α = 0.9
/// (`the_paper_scene_at_alpha_0_9_raises_no_flag`) is not.
#[test]
fn a_box_far_beyond_the_critical_size_is_flagged_inhomogeneous() {
    let scenes = run_flags(
        "big-box",
        "big",
        "name = \"big\"\nseed = 5\n[[scene]]\nmodel = \"md\"\nparticles = 8000\n\
         density = 0.02\nshear_rate = 6.32e-3\nalpha = 0.7\ntrajectories = 4\nmeasure = 200\n",
        0,
    );
    let s = &scenes[0];
    let ratio = s["structure"]["max_ratio"]["value"].as_f64().unwrap();
    println!(
        "N = 8000, α = 0.7: largest mode {} ({}), flags {}",
        s["structure"]["max_ratio"], s["structure"]["max_mode"], s["flags"]
    );
    assert!(ratio > 10.0, "largest mode ratio {ratio}");
    assert_eq!(s["structure"]["max_mode"], "velocity along y");
    assert!(
        s["flags"]
            .to_string()
            .contains("inhomogeneous: the velocity along y Fourier mode")
    );
}
