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
