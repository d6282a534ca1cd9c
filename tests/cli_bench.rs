//! `usf bench` end to end: one JSON line per scene with the fields the issues ask for, one
//! scene on request, the median of several runs, and a clear refusal of a scene that does
//! not exist. (Throughput is
//! measured by the command itself, never asserted here.)

mod common;
use common::usf;

#[test]
fn one_scene_gives_one_line_with_every_field() {
    let (code, stdout, stderr) = usf(&[
        "bench",
        "md",
        "--scene",
        "paper-2d",
        "--seconds",
        "0.05",
        "--runs",
        "3",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "{stdout}");
    let v: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    println!("{v}");
    for key in [
        "scene",
        "dim",
        "particles",
        "collisions",
        "events",
        "seconds",
        "collisions_per_second",
        "events_per_collision",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["scene"], "paper-2d");
    assert_eq!(v["dim"], 2);
    assert!(v["collisions"].as_u64().unwrap() > 0);
    // The line is the median of the three runs, each listed.
    let mut rates: Vec<f64> = v["runs_collisions_per_second"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_f64().unwrap())
        .collect();
    assert_eq!(rates.len(), 3);
    rates.sort_by(f64::total_cmp);
    assert_eq!(v["collisions_per_second"].as_f64().unwrap(), rates[1]);
}

#[test]
fn an_unknown_scene_is_refused_with_the_list() {
    for model in ["md", "dsmc", "langevin"] {
        let (code, stdout, stderr) = usf(&["bench", model, "--scene", "nope", "--seconds", "0.05"]);
        assert_eq!(code, 1, "{model}: {stdout}{stderr}");
        assert!(stdout.is_empty(), "{model}: {stdout}");
        assert!(
            stderr.contains("no bench scene \"nope\"") && stderr.contains("paper-2d"),
            "{model}: {stderr}"
        );
    }
}

#[test]
fn a_fixed_number_of_collisions_is_the_same_work_every_time() {
    for model in ["md", "dsmc"] {
        let run = || {
            let (code, stdout, stderr) = usf(&[
                "bench",
                model,
                "--scene",
                "paper-2d",
                "--collisions",
                "3000",
            ]);
            assert_eq!(code, 0, "{model}: {stderr}");
            let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
            (
                v["collisions"].as_u64().unwrap(),
                v["events"].as_u64().unwrap(),
            )
        };
        let (first, second) = (run(), run());
        println!("{model}: {first:?} then {second:?}");
        // At least the collisions asked for (the run ends on a whole advance step: a tenth
        // of a free time in MD, ten in DSMC), and the same events each time.
        assert!(first.0 >= 3000, "{model}: {first:?}");
        assert_eq!(first, second, "{model}");
    }
    let (code, _, stderr) = usf(&["bench", "langevin", "--collisions", "10"]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("--collisions applies to md and dsmc"),
        "{stderr}"
    );
}

/// `usf bench md --state`: a trajectory of a real checkpoint (a run stopped by
/// --max-hours keeps its trajectories in flight) timed from where it stood, on its own grid
/// or the homogeneous one; a trajectory the file does not hold, and a file that is not a
/// checkpoint, refused in one line.
#[test]
fn a_checkpointed_trajectory_is_timed_from_its_state() {
    let dir = common::scratch("bench-state");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"st\"\nseed = 5\n[[scene]]\nmodel = \"md\"\nparticles = 2000\n\
         shear_rate = 0.0\nalpha = 0.9\ntrajectories = 2\nmeasure = 100000\n",
    )
    .unwrap();
    let out = dir.join("out");
    let (code, _, stderr) = usf(&[
        "run",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--workers",
        "2",
        "--quiet",
        "--max-hours",
        "0.0004",
    ]);
    assert_eq!(code, 75, "{stderr}");
    let file = out.join("st/checkpoint.inflight.postcard");
    let f = file.to_str().unwrap();
    for extra in [&[][..], &["--fixed-grid"][..], &["--trajectory", "0:1"][..]] {
        let mut args = vec!["bench", "md", "--state", f, "--seconds", "0.05"];
        args.extend_from_slice(extra);
        let (code, stdout, stderr) = usf(&args);
        assert_eq!(code, 0, "{extra:?}: {stderr}");
        let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        println!("{extra:?}: {v}");
        assert_eq!(v["particles"], 2000);
        assert_eq!(v["engine"], "cells");
        assert!(v["collisions"].as_u64().unwrap() > 0);
        assert!(v["collisions_per_particle"].as_f64().unwrap() > 0.0);
        assert_eq!(
            v["fixed_grid"],
            !extra.is_empty() && extra[0] == "--fixed-grid"
        );
        if extra.len() == 2 {
            assert_eq!(v["trajectory"], 1);
        }
    }
    let (code, _, stderr) = usf(&["bench", "md", "--state", f, "--trajectory", "7:0"]);
    assert_eq!(code, 1);
    assert!(
        stderr.contains("holds no such trajectory") && stderr.contains("0:0"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    let (code, _, stderr) = usf(&["bench", "md", "--state", config.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(stderr.contains("not a usf in-flight file"), "{stderr}");
}
