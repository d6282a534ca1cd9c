//! `usf run --shard I/K` and `usf merge`: the shards of a run merge into results byte-identical
//! to the single run, for 2, 3 and 4 shards; a missing or doubled shard is refused by name.

mod common;

use common::{scratch, usf};
use std::path::Path;

/// Uneven trajectory counts (10, 7, 5) so that shards differ in size, two models.
const CONFIG: &str = "name = \"sh\"\nseed = 4\n\
    [defaults]\nmodel = \"langevin\"\nmeasure = 20000\n\
    [[scene]]\nalpha = 0.8\ntrajectories = 10\n\
    [[scene]]\nalpha = 0.9\ntrajectories = 7\n\
    [[scene]]\nmodel = \"dsmc\"\nparticles = 200\nalpha = 0.9\ntrajectories = 5\nmeasure = 500\n";

fn files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".csv") || n == "summary.json")
        .collect();
    names.sort();
    names
}

#[test]
fn shards_merge_into_the_single_run_byte_for_byte() {
    let dir = scratch("shards");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let c = config.to_str().unwrap();
    let whole = dir.join("whole");
    let (code, _, err) = usf(&["run", c, "--out", whole.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{err}");
    let whole = whole.join("sh");
    let expected = files(&whole);
    assert_eq!(expected.len(), 7, "{expected:?}");

    for k in [2u32, 3, 4] {
        let out = dir.join(format!("k{k}"));
        let mut parts = Vec::new();
        for i in 1..=k {
            let shard = format!("{i}/{k}");
            let (code, stdout, err) = usf(&[
                "run",
                c,
                "--out",
                out.to_str().unwrap(),
                "--shard",
                &shard,
                "--quiet",
            ]);
            assert_eq!(code, 0, "{err}");
            print!("{stdout}");
            parts.push(out.join(format!("sh/shard-{i}-of-{k}.postcard")));
        }
        assert!(
            !out.join("sh/summary.json").exists(),
            "a shard writes no summary"
        );
        let merged = dir.join(format!("merged{k}"));
        let mut args = vec!["merge".to_string()];
        args.extend(parts.iter().map(|p| p.display().to_string()));
        args.extend(["-o".to_string(), merged.display().to_string()]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = usf(&args);
        assert_eq!(code, 0, "{err}");
        assert_eq!(files(&merged), expected);
        for name in &expected {
            assert_eq!(
                std::fs::read(merged.join(name)).unwrap(),
                std::fs::read(whole.join(name)).unwrap(),
                "{k} shards: {name} differs from the single run"
            );
        }
        println!(
            "{k} shards merged: {} files byte-identical to the single run",
            expected.len()
        );

        if k == 4 {
            // Shard 3 missing.
            let (code, _, err) = usf(&[
                "merge",
                parts[0].to_str().unwrap(),
                parts[1].to_str().unwrap(),
                parts[3].to_str().unwrap(),
                "-o",
                dir.join("bad").to_str().unwrap(),
            ]);
            println!("shard 3 of 4 left out: {err}");
            assert_eq!(code, 1);
            assert!(
                err.contains("do not cover")
                    && err.contains("α=0.8: trajectories 5–7")
                    && err.contains("α=0.9: trajectory 3"),
                "{err}"
            );
            // Shard 2 given twice.
            let (code, _, err) = usf(&[
                "merge",
                parts[0].to_str().unwrap(),
                parts[1].to_str().unwrap(),
                parts[1].to_str().unwrap(),
                parts[2].to_str().unwrap(),
                parts[3].to_str().unwrap(),
                "-o",
                dir.join("bad").to_str().unwrap(),
            ]);
            println!("shard 2 of 4 given twice: {err}");
            assert_eq!(code, 1);
            assert!(
                err.contains("shard-2-of-4.postcard") && err.contains("in both partials"),
                "{err}"
            );
        }
    }
}

#[test]
fn bad_shards_and_foreign_partials_are_refused() {
    let dir = scratch("shards-bad");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let c = config.to_str().unwrap();
    for bad in ["0/3", "4/3", "x", "1/0"] {
        let (code, _, err) = usf(&["run", c, "--shard", bad, "--out", dir.to_str().unwrap()]);
        assert_eq!(code, 1, "{bad}: {err}");
        assert!(err.contains("--shard"), "{bad}: {err}");
    }
    // Rounds to a target cannot be sharded.
    let target = dir.join("t.toml");
    std::fs::write(
        &target,
        CONFIG.replace(
            "trajectories = 10\n",
            "trajectories = 10\ntarget_error = 0.05\n",
        ),
    )
    .unwrap();
    let (code, _, err) = usf(&[
        "run",
        target.to_str().unwrap(),
        "--shard",
        "1/2",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("target accuracy"), "{err}");
    // Partials of two different configs.
    let other = dir.join("o.toml");
    std::fs::write(&other, CONFIG.replace("seed = 4", "seed = 5")).unwrap();
    for (cfg, out) in [(&config, "a"), (&other, "b")] {
        let (code, _, err) = usf(&[
            "run",
            cfg.to_str().unwrap(),
            "--shard",
            "1/2",
            "--out",
            dir.join(out).to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(code, 0, "{err}");
    }
    let (code, _, err) = usf(&[
        "merge",
        dir.join("a/sh/shard-1-of-2.postcard").to_str().unwrap(),
        dir.join("b/sh/shard-1-of-2.postcard").to_str().unwrap(),
        "-o",
        dir.join("m").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("belongs to another run"), "{err}");
    // A file that is not a partial.
    std::fs::write(dir.join("junk.postcard"), b"not a partial").unwrap();
    let (code, _, err) = usf(&[
        "merge",
        dir.join("junk.postcard").to_str().unwrap(),
        "-o",
        dir.join("m").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("junk.postcard") && !err.contains("panicked"),
        "{err}"
    );
}

/// `usf monitor --shards DIR` merges the newest file of each shard exactly: with one shard
/// finished and the other stopped with only its checkpoint, the board's N⟨ε²⟩ per scene is
/// that of the two files merged here; with both finished, that of `usf merge`'s summary.
#[test]
fn the_shards_of_a_run_are_watched_as_one() {
    let dir = scratch("shards-watch");
    let config = dir.join("c.toml");
    // Ten times the trajectories' length: shard 2 is still running at its first checkpoint.
    let slow = CONFIG
        .replace("seed = 4\n", "seed = 4\ncheckpoint_every = 0.002\n")
        .replace("measure = 20000", "measure = 200000");
    std::fs::write(&config, slow).unwrap();
    let c = config.to_str().unwrap();
    let out = dir.join("out");
    let folder = out.join("sh");
    let (code, _, err) = usf(&[
        "run",
        c,
        "--out",
        out.to_str().unwrap(),
        "--shard",
        "1/2",
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, json, err) = usf(&[
        "monitor",
        "--shards",
        folder.to_str().unwrap(),
        "--once",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    // Shard 2 has not started: one file of two.
    let v: serde_json::Value = serde_json::from_str(json.lines().next().unwrap()).unwrap();
    assert!(
        v["source"]
            .as_str()
            .unwrap()
            .starts_with("shards: 1 of 2 read (1 finished)")
    );
    let n = |json: &str, k: usize| -> Option<f64> {
        let v: serde_json::Value = serde_json::from_str(json.lines().next().unwrap()).unwrap();
        v["scenes"][k]["estimates"]["n_eps2"]["value"].as_f64()
    };
    // Shard 2, stopped by SIGKILL once its first checkpoint is written.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_usf"))
        .args([
            "run",
            c,
            "--out",
            out.to_str().unwrap(),
            "--shard",
            "2/2",
            "--quiet",
        ])
        .spawn()
        .unwrap();
    let checkpoint = folder.join("checkpoint-shard-2-of-2.postcard");
    let start = std::time::Instant::now();
    while !checkpoint.exists() && child.try_wait().unwrap().is_none() {
        assert!(start.elapsed().as_secs() < 60, "no checkpoint of shard 2");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert!(
        child.try_wait().unwrap().is_none(),
        "shard 2 ended before its first checkpoint: lengthen its trajectories"
    );
    let _ = child.kill();
    let _ = child.wait();
    {
        let (code, json, err) = usf(&[
            "monitor",
            "--shards",
            folder.to_str().unwrap(),
            "--once",
            "--json",
        ]);
        assert_eq!(code, 0, "{err}");
        let merged = usf::results::Partial::read(&folder.join("shard-1-of-2.postcard"))
            .unwrap()
            .merge(usf::results::Partial::read(&checkpoint).unwrap())
            .unwrap();
        for (k, (scene, rec)) in merged.scenes.iter().zip(&merged.records).enumerate() {
            let want = usf::results::SceneEstimates::of(scene, rec)
                .n_eps2
                .map(|e| e.value);
            assert_eq!(n(&json, k), want, "scene {k}");
        }
        let v: serde_json::Value = serde_json::from_str(json.lines().next().unwrap()).unwrap();
        assert!(
            v["source"]
                .as_str()
                .unwrap()
                .starts_with("shards: 2 of 2 read (1 finished)")
        );
    }
    // Shard 2 resumed to its end: the board is `usf merge`'s summary.
    let (code, _, err) = usf(&[
        "run",
        c,
        "--out",
        out.to_str().unwrap(),
        "--shard",
        "2/2",
        "--resume",
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, json, err) = usf(&["monitor", "--shards", folder.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let merged = dir.join("merged");
    let (code, _, err) = usf(&[
        "merge",
        folder.join("shard-1-of-2.postcard").to_str().unwrap(),
        folder.join("shard-2-of-2.postcard").to_str().unwrap(),
        "-o",
        merged.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("summary.json")).unwrap())
            .unwrap();
    for k in 0..3 {
        assert_eq!(
            n(&json, k),
            summary["scenes"][k]["N_eps2"]["value"].as_f64(),
            "scene {k}"
        );
    }
    let (code, _, err) = usf(&["monitor", "--shards", dir.to_str().unwrap(), "--once"]);
    assert_ne!(code, 0);
    assert!(err.contains("holds no shard files"), "{err}");
}
