//! α sweeps end to end: every model over fine and irregular α grids finishes with finite
//! estimates (scenes cross to the workers bit for bit), and a scene that fails takes only
//! itself down.

mod common;

use common::{scratch, usf};
use serde_json::Value;

fn summary(dir: &std::path::Path, name: &str) -> Value {
    let text = std::fs::read_to_string(dir.join(name).join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn finite(v: &Value) -> bool {
    v["value"].as_f64().is_some_and(f64::is_finite)
        && v["error"].as_f64().is_some_and(f64::is_finite)
}

#[test]
fn every_model_finishes_every_alpha_of_fine_and_irregular_grids() {
    let dir = scratch("grid");
    let fine: Vec<String> = (50..100).map(|k| format!("{}", k as f64 / 100.0)).collect();
    let fine = fine.join(", ");
    // Irregular values, several of which broke sweeps when scenes travelled as text.
    let odd = "0.62, 0.71, 0.73, 0.77, 0.81, 0.83, 0.86, 0.91, 0.935, 0.955, 0.97, 0.985";
    // Particle models: short measurements (4 trajectories of 100 collisions per particle)
    // over a few densities and both ways of giving the shear.
    let short = "particles = 200\ntrajectories = 4\nwarmup = 30\nmeasure = 100\n\
                 sample_every = 0.2\nmax_lag = 8.0";
    let config = format!(
        "name = \"grid\"\nseed = 11\n\
         [[scene]]\nmodel = \"langevin\"\ndim = 2\ntrajectories = 4\nalpha = [{fine}]\n\
         [[scene]]\nmodel = \"langevin\"\ndim = 3\ntrajectories = 4\nalpha = [{fine}]\n\
         [[scene]]\nmodel = \"dsmc\"\ndim = 2\ndensity = 0.05\nsteady_temperature = 1.0\n{short}\nalpha = [{odd}]\n\
         [[scene]]\nmodel = \"dsmc\"\ndim = 3\ndensity = 0.02\nshear_rate = 0.0113\n{short}\nalpha = [{odd}]\n\
         [[scene]]\nmodel = \"md\"\ndim = 2\ndensity = 0.02\nshear_rate = 6.32e-3\n{short}\nalpha = [{odd}]\n\
         [[scene]]\nmodel = \"md\"\ndim = 2\ndensity = 0.1\nsteady_temperature = 0.7\n{short}\nalpha = [{odd}]\n\
         [[scene]]\nmodel = \"md\"\ndim = 3\ndensity = 0.01\nsteady_temperature = 1.3\n{short}\nalpha = [{odd}]\n\
         [[scene]]\nmodel = \"md\"\ndim = 3\ndensity = 0.05\nshear_rate = 0.0291\n{short}\nalpha = [{odd}]\n"
    );
    let path = dir.join("grid.toml");
    std::fs::write(&path, config).unwrap();
    let (code, _, err) = usf(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
    ]);
    assert_eq!(code, 0, "the sweep did not finish: {err}");
    let s = summary(&dir, "grid");
    let scenes = s["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 2 * 50 + 6 * 12);
    let mut per_model = std::collections::BTreeMap::<String, (usize, usize)>::new();
    for sc in scenes {
        let label = format!(
            "{} d={} n={} α={}",
            sc["model"], sc["dim"], sc["density"], sc["alpha"]
        );
        assert_eq!(sc["failed"], false, "{label}: {sc}");
        assert_eq!(sc["trajectories"], 4, "{label}");
        for key in ["N_eps2", "skewness", "excess_kurtosis"] {
            assert!(finite(&sc[key]), "{label}: {key} = {}", sc[key]);
        }
        assert!(finite(&sc["steady"]["temperature"]), "{label}");
        assert!(sc["sample_interval_s"].as_f64().is_some_and(f64::is_finite));
        // A fit may be refused on so short a run (and is then flagged), never non-finite.
        let fitted = !sc["decay_rate"].is_null();
        if fitted {
            assert!(finite(&sc["decay_rate"]), "{label}: {}", sc["decay_rate"]);
        }
        let e = per_model
            .entry(format!("{} d={}", sc["model"], sc["dim"]))
            .or_default();
        e.0 += 1;
        e.1 += fitted as usize;
    }
    for (model, (n, fitted)) in &per_model {
        println!("{model}: {n} scenes finished with finite estimates, {fitted} with a decay fit");
    }
}

#[test]
fn a_failing_scene_is_reported_and_the_others_are_written() {
    let dir = scratch("failing");
    // Scene 1 cannot be built in any trajectory (random insertion of 400 disks at a packing
    // fraction of 0.546, just below the 0.547 jamming coverage that the config refuses,
    // exhausts its attempts), which only the model finds out, in the workers; scenes 0 and
    // 2 are healthy.
    let config = "name = \"mixed\"\nseed = 4\n\
        [[scene]]\nmodel = \"langevin\"\nalpha = 0.77\ntrajectories = 4\n\
        [[scene]]\nmodel = \"md\"\nparticles = 400\ndensity = 0.695\nalpha = 0.81\ntrajectories = 3\n\
        warmup = 10\nmeasure = 50\nsample_every = 0.2\nmax_lag = 4.0\n\
        [[scene]]\nmodel = \"dsmc\"\nparticles = 200\nalpha = 0.73\ntrajectories = 4\n\
        warmup = 10\nmeasure = 100\nsample_every = 0.2\nmax_lag = 8.0\n";
    let path = dir.join("mixed.toml");
    std::fs::write(&path, config).unwrap();
    let (code, out, err) = usf(&[
        "run",
        path.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    println!("exit {code}\nstdout:\n{out}\nstderr:\n{err}");
    assert_eq!(code, 1, "a failed scene must make the exit status non-zero");
    assert!(err.contains("1 of 3 scenes failed"), "{err}");
    assert!(err.contains("#1 md"), "the failed scene is named: {err}");
    assert!(
        out.contains("scene_failed"),
        "the table shows the flag: {out}"
    );
    let s = summary(&dir, "mixed");
    let scenes = s["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 3);
    for k in [0, 2] {
        assert_eq!(scenes[k]["failed"], false);
        assert!(finite(&scenes[k]["N_eps2"]), "{}", scenes[k]);
        assert!(
            dir.join(format!("mixed/scene-0{k}-correlation.csv"))
                .exists()
        );
    }
    let bad = &scenes[1];
    assert_eq!(bad["failed"], true);
    assert!(bad["N_eps2"].is_null());
    let failures = bad["failures"].as_array().unwrap();
    assert_eq!(failures.len(), 3, "every trajectory's reason: {failures:?}");
    assert!(
        failures[0]["error"]
            .as_str()
            .unwrap()
            .contains("could not place 400")
    );
    let flags: Vec<&str> = bad["flags"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    assert!(
        flags
            .iter()
            .any(|f| f.starts_with("scene_failed") && f.contains("could not place 400")),
        "{flags:?}"
    );
    assert!(!dir.join("mixed/scene-01-correlation.csv").exists());
}

#[test]
fn usf_sweep_runs_the_config_it_writes() {
    let dir = scratch("cli-sweep");
    let out = dir.to_str().unwrap();
    let (code, stdout, err) = usf(&[
        "sweep",
        "--model",
        "langevin",
        "--alpha",
        "0.71:0.77:0.03",
        "--trajectories",
        "4",
        "--seed",
        "7",
        "--out",
        out,
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let folder = dir.join("sweep-langevin-d2");
    assert!(
        stdout.contains(folder.to_str().unwrap()),
        "it says where: {stdout}"
    );
    let s = summary(&dir, "sweep-langevin-d2");
    let alphas: Vec<f64> = s["scenes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|sc| sc["alpha"].as_f64().unwrap())
        .collect();
    println!("usf sweep: α = {alphas:?}");
    assert_eq!(alphas, vec![0.71, 0.74, 0.77]);
    // The config it wrote is one `usf run` reads, with the same result byte for byte.
    let again = dir.join("again");
    let (code, _, err) = usf(&[
        "run",
        folder.join("config.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let a = std::fs::read(folder.join("summary.json")).unwrap();
    let b = std::fs::read(again.join("sweep-langevin-d2/summary.json")).unwrap();
    assert!(a == b);
    // Bad input is refused before anything is written.
    let (code, _, err) = usf(&["sweep", "--alpha", "1.5", "--out", out, "--name", "bad"]);
    assert_eq!(code, 1);
    assert!(err.contains("restitution"), "{err}");
    assert!(!dir.join("bad").exists());
}

/// A rerun into the same folder with fewer scenes leaves no CSV of the old scenes behind.
#[test]
fn a_rerun_with_fewer_scenes_leaves_no_stale_csvs() {
    let dir = scratch("stale");
    let config = dir.join("c.toml");
    let out = dir.to_str().unwrap();
    for alphas in ["[0.8, 0.85, 0.9]", "[0.8]"] {
        std::fs::write(
            &config,
            format!(
                "name = \"st\"\nseed = 1\n[[scene]]\nmodel = \"langevin\"\nalpha = {alphas}\ntrajectories = 4\nmeasure = 20000\n"
            ),
        )
        .unwrap();
        let (code, _, err) =
            common::usf(&["run", config.to_str().unwrap(), "--out", out, "--quiet"]);
        assert_eq!(code, 0, "{err}");
    }
    let mut csvs: Vec<String> = std::fs::read_dir(dir.join("st"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".csv"))
        .collect();
    csvs.sort();
    println!("after the rerun: {csvs:?}");
    assert_eq!(csvs, ["scene-00-correlation.csv", "scene-00-histogram.csv"]);
}
