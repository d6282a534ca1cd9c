//! The ensemble runner end to end, through the `usf` binary: coordinator, worker processes,
//! iceoryx2 transport, aggregator, results. The Langevin model is the known answer.

mod common;

use common::scratch;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

const K: f64 = 3.0;

fn usf() -> Command {
    Command::new(env!("CARGO_BIN_EXE_usf"))
}

fn run(config: &Path, out: &Path, workers: usize) -> Output {
    let o = usf()
        .arg("run")
        .arg(config)
        .args([
            "--out",
            out.to_str().unwrap(),
            "--workers",
            &workers.to_string(),
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "usf run failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn summary(out: &Path, name: &str) -> Value {
    let text = std::fs::read_to_string(out.join(name).join("summary.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn estimate(v: &Value) -> (f64, f64) {
    (v["value"].as_f64().unwrap(), v["error"].as_f64().unwrap())
}

#[test]
fn langevin_ensemble_recovers_the_exact_answer_with_honest_error_bars() {
    let dir = scratch("langevin");
    // 20 independent repeats of each α: scenes differ in index, hence in seeds.
    let repeats = 20;
    let list = |a: f64| vec![format!("{a}"); repeats].join(", ");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        format!(
            "name = \"lv\"\nseed = 2026\n[defaults]\nmodel = \"langevin\"\nparticles = 2000\n\
             trajectories = 16\n[[scene]]\nalpha = [{}]\n[[scene]]\nalpha = [{}]\n",
            list(0.9),
            list(0.7)
        ),
    )
    .unwrap();
    run(&config, &dir, 2);
    let s = summary(&dir, "lv");
    let scenes = s["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 2 * repeats);
    for group in scenes.chunks(repeats) {
        let alpha = group[0]["alpha"].as_f64().unwrap();
        let exact_n = group[0]["theory"]["N_eps2_untruncated"].as_f64().unwrap();
        let exact_g = group[0]["theory"]["zeta0_bar"].as_f64().unwrap();
        for (what, exact, key) in [
            ("N<eps^2>", exact_n, "N_eps2"),
            ("gamma", exact_g, "decay_rate"),
        ] {
            let vals: Vec<(f64, f64)> = group.iter().map(|sc| estimate(&sc[key])).collect();
            let (v0, e0) = vals[0];
            let m = vals.len() as f64;
            let mean = vals.iter().map(|v| v.0).sum::<f64>() / m;
            let spread =
                (vals.iter().map(|v| (v.0 - mean).powi(2)).sum::<f64>() / (m - 1.0)).sqrt();
            let quoted = vals.iter().map(|v| v.1).sum::<f64>() / m;
            let pooled_sigmas = (mean - exact).abs() / (spread / m.sqrt());
            println!(
                "α = {alpha}: {what} = {v0:.4} ± {e0:.4} (exact {exact:.4}, {:.1}σ); {repeats} repeats: \
                 mean {mean:.4} ({pooled_sigmas:.1}σ of the mean), spread {spread:.4} vs quoted error {quoted:.4} (ratio {:.2})",
                (v0 - exact).abs() / e0,
                spread / quoted
            );
            assert!((v0 - exact).abs() < K * e0, "{what} at α = {alpha}");
            assert!(pooled_sigmas < K, "{what} pooled at α = {alpha}");
            let ratio = spread / quoted;
            assert!(
                (1.0 / 1.5..1.5).contains(&ratio),
                "{what} error bars at α = {alpha}: {ratio}"
            );
        }
        // Both fits of γ, pooled over the repeats.
        for method in ["log_linear", "gauss_newton"] {
            let vals: Vec<(f64, f64)> = group
                .iter()
                .map(|sc| estimate(&sc["decay_rate"][method]))
                .collect();
            let m = vals.len() as f64;
            let mean = vals.iter().map(|v| v.0).sum::<f64>() / m;
            let quoted = vals.iter().map(|v| v.1).sum::<f64>() / m;
            let chosen = group
                .iter()
                .filter(|sc| sc["decay_rate"]["method"] == method)
                .count();
            println!(
                "α = {alpha}: γ by {method}: mean {mean:.4} ({:.1}σ of the mean from ζ̄0 {exact_g:.4}), mean error {quoted:.4}, chosen in {chosen}/{repeats}",
                (mean - exact_g).abs() / (quoted / m.sqrt())
            );
            assert!((mean - exact_g).abs() < K * quoted / m.sqrt(), "{method}");
        }
        // No estimator or runner flag; the model's own (it is the theory, which is off the
        // gas at these α) is expected.
        for sc in group {
            let flags = sc["flags"].as_array().unwrap();
            assert!(
                flags.iter().all(|f| f
                    .as_str()
                    .is_some_and(|f| f.starts_with("model_outside_its_range"))),
                "{sc}"
            );
        }
    }
    // The outputs a physicist plots.
    let corr = std::fs::read_to_string(dir.join("lv/scene-00-correlation.csv")).unwrap();
    assert!(corr.starts_with("lag,s,C,error\n1") || corr.starts_with("lag,s,C,error\n0,0,1,"));
    let hist = std::fs::read_to_string(dir.join("lv/scene-00-histogram.csv")).unwrap();
    let rows: Vec<Vec<f64>> = hist
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let integral: f64 = rows.iter().map(|r| r[3] * (r[1] - r[0])).sum();
    println!("histogram integrates to {integral:.6}");
    assert!((integral - 1.0).abs() < 1e-9);
    let timing: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("lv/timing.json")).unwrap())
            .unwrap();
    println!(
        "transport: {} blocks, {:.3e} bytes/s; publish fraction of worker time {:.4}",
        timing["transport"]["blocks"],
        timing["transport"]["bytes_per_second"].as_f64().unwrap(),
        timing["transport"]["publish_fraction_of_worker_time"]
            .as_f64()
            .unwrap()
    );
}

#[test]
fn one_and_two_workers_give_byte_identical_summaries() {
    let dir = scratch("workers");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"w\"\nseed = 5\n\
         [[scene]]\nmodel = \"langevin\"\nalpha = [0.9, 0.8]\ntrajectories = 6\n\
         [[scene]]\nmodel = \"dsmc\"\nparticles = 200\nalpha = 0.8\ntrajectories = 4\nwarmup = 20\nmeasure = 400\nmax_lag = 40\n",
    )
    .unwrap();
    let one = dir.join("one");
    let two = dir.join("two");
    run(&config, &one, 1);
    run(&config, &two, 2);
    let a = std::fs::read(one.join("w/summary.json")).unwrap();
    let b = std::fs::read(two.join("w/summary.json")).unwrap();
    println!(
        "summary.json: {} bytes with 1 worker, {} with 2",
        a.len(),
        b.len()
    );
    assert!(a == b, "summaries differ between 1 and 2 workers");
    // timing.json and the partial name the code; summary.json does not (it must compare
    // byte for byte across builds of the same physics).
    let timing: Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("w/timing.json")).unwrap()).unwrap();
    assert_eq!(timing["code"], usf::CODE);
    let partial = usf::results::Partial::read(&one.join("w/partial.postcard")).unwrap();
    assert_eq!(partial.code, usf::CODE);
    assert!(!String::from_utf8_lossy(&a).contains("commit"));
    let s = summary(&one, "w");
    let dsmc = &s["scenes"][2];
    assert_eq!(dsmc["model"], "dsmc");
    assert!(dsmc["steady"]["a_s"]["value"].as_f64().unwrap() > 0.0);
}

#[test]
fn monitor_attaches_and_sees_progress() {
    let dir = scratch("monitor");
    let config = dir.join("c.toml");
    // About ten seconds of DSMC on 2 workers (2.4e8 collisions at ≈ 1.2e7 per second each).
    std::fs::write(
        &config,
        "name = \"mon\"\nseed = 3\n[[scene]]\nmodel = \"dsmc\"\nparticles = 2000\nalpha = 0.9\n\
         trajectories = 8\nwarmup = 10\nmeasure = 30000\n",
    )
    .unwrap();
    let mut child = usf()
        .arg("run")
        .arg(&config)
        .args(["--out", dir.to_str().unwrap(), "--workers", "2"])
        .spawn()
        .unwrap();
    let once = || -> Option<Value> {
        let o = usf()
            .args(["monitor", "--once", "--json"])
            .arg("mon")
            .output()
            .unwrap();
        if !o.status.success() {
            return None;
        }
        let text = String::from_utf8(o.stdout).unwrap();
        serde_json::from_str(text.lines().next()?).ok()
    };
    let mut first = None;
    for _ in 0..50 {
        std::thread::sleep(Duration::from_millis(200));
        if let Some(s) = once()
            && s["progress"].as_f64().unwrap() > 0.0
        {
            first = Some(s);
            break;
        }
    }
    let first = first.expect("a snapshot with progress");
    let p1 = first["progress"].as_f64().unwrap();
    // Snapshots come once a second: poll until one shows more progress.
    let mut second = None;
    for _ in 0..25 {
        std::thread::sleep(Duration::from_millis(200));
        let s = once().expect("a second snapshot while the run is still going");
        if s["progress"].as_f64().unwrap() > p1 {
            second = Some(s);
            break;
        }
    }
    let second = second.expect("a later snapshot with more progress");
    let p2 = second["progress"].as_f64().unwrap();
    println!("monitor: progress {p1:.4} then {p2:.4}");
    assert!(p2 > p1);
    assert_eq!(second["scenes"][0]["trajectories"], 8);
    assert!(child.wait().unwrap().success());
    assert!(
        summary(&dir, "mon")["scenes"][0]["N_eps2"]["value"]
            .as_f64()
            .is_some()
    );
}

#[test]
fn bad_configs_fail_with_one_line() {
    let dir = scratch("bad");
    let config = dir.join("c.toml");
    std::fs::write(&config, "name = \"b\"\nseed = 1\n[[scene]]\nalpah = 0.9\n").unwrap();
    let o = usf().arg("run").arg(&config).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    println!("{err}");
    assert_eq!(o.status.code(), Some(1));
    assert!(err.contains("alpah"));
    let o = usf()
        .arg("run")
        .arg(dir.join("missing.toml"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read config"));
}

/// Worker processes of the run named `name`, from /proc.
fn worker_pids(name: &str) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir(usf::runner::registry::dir().unwrap()) else {
        return Vec::new();
    };
    let runs: Vec<String> = entries
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path()).ok())
        .filter_map(|t| serde_json::from_str::<Value>(&t).ok())
        .filter(|v| v["name"] == name)
        .filter_map(|v| v["run"].as_str().map(String::from))
        .collect();
    let mut pids = Vec::new();
    for p in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = p.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(p.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        if args.iter().any(|a| a == "worker") && runs.iter().any(|r| args.contains(r)) {
            pids.push(pid);
        }
    }
    pids
}

#[test]
fn a_killed_workers_trajectory_is_rerun_and_counted_once() {
    let dir = scratch("kill");
    // Trajectories of about a second each (1e7 collisions at ≈ 1.2e7 per second), so that
    // the kill, 0.3 s after the first worker shows up, lands mid-trajectory.
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"kill\"\nseed = 8\n[[scene]]\nmodel = \"dsmc\"\nparticles = 1000\nalpha = 0.9\n\
         trajectories = 6\nwarmup = 10\nmeasure = 20000\n",
    )
    .unwrap();
    let calm = dir.join("calm");
    run(&config, &calm, 2);
    let hurt = dir.join("hurt");
    let child = usf()
        .arg("run")
        .arg(&config)
        .args(["--out", hurt.to_str().unwrap(), "--workers", "2"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut killed = None;
    for _ in 0..100 {
        std::thread::sleep(Duration::from_millis(100));
        if let Some(&pid) = worker_pids("kill").first() {
            std::thread::sleep(Duration::from_millis(300));
            let status = Command::new("kill")
                .args(["-9", &pid.to_string()])
                .status()
                .unwrap();
            assert!(status.success());
            killed = Some(pid);
            break;
        }
    }
    let killed = killed.expect("found a worker to kill");
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    println!("killed worker {killed}; coordinator said: {}", err.trim());
    assert!(out.status.success());
    assert!(err.contains("rerunning"));
    let a = std::fs::read(calm.join("kill/summary.json")).unwrap();
    let b = std::fs::read(hurt.join("kill/summary.json")).unwrap();
    assert!(a == b, "the rerun changed the results");
    let s = summary(&hurt, "kill");
    assert_eq!(s["scenes"][0]["trajectories"], 6);
}

#[test]
fn batch_means_give_honest_error_bars_from_two_trajectories() {
    let dir = scratch("batches");
    let repeats = 20;
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        format!(
            "name = \"bm\"\nseed = 77\n[defaults]\nmodel = \"langevin\"\ntrajectories = 2\n\
             [[scene]]\nalpha = [{}]\n",
            vec!["0.9"; repeats].join(", ")
        ),
    )
    .unwrap();
    run(&config, &dir, 2);
    let s = summary(&dir, "bm");
    let scenes = s["scenes"].as_array().unwrap();
    let exact = scenes[0]["theory"]["N_eps2_untruncated"].as_f64().unwrap();
    let vals: Vec<(f64, f64)> = scenes.iter().map(|sc| estimate(&sc["N_eps2"])).collect();
    let m = vals.len() as f64;
    let mean = vals.iter().map(|v| v.0).sum::<f64>() / m;
    let spread = (vals.iter().map(|v| (v.0 - mean).powi(2)).sum::<f64>() / (m - 1.0)).sqrt();
    let quoted = vals.iter().map(|v| v.1).sum::<f64>() / m;
    let flags = scenes[0]["flags"].as_array().unwrap();
    println!(
        "2 trajectories per scene, {repeats} repeats: N<eps^2> first {:.4} ± {:.4}, mean {mean:.4} (exact {exact:.4}, {:.1}σ of the mean); \
         spread {spread:.4} vs quoted {quoted:.4} (ratio {:.2}); flags {flags:?}",
        vals[0].0,
        vals[0].1,
        (mean - exact).abs() / (spread / m.sqrt()),
        spread / quoted
    );
    assert!(
        flags
            .iter()
            .any(|f| f.as_str().unwrap().starts_with("batch_means"))
    );
    assert!((vals[0].0 - exact).abs() < K * vals[0].1);
    assert!((mean - exact).abs() < K * spread / m.sqrt());
    assert!((1.0 / 1.5..1.5).contains(&(spread / quoted)));
}

#[test]
fn a_target_accuracy_stops_in_rounds_independent_of_the_workers() {
    let dir = scratch("target");
    let config = dir.join("c.toml");
    // Rounds of 4 trajectories of 60 correlation times until N⟨ε²⟩ is known to 3%
    // (≈ 6% from one round), and a scene whose 0.5% cannot be reached within 8.
    std::fs::write(
        &config,
        "name = \"tg\"\nseed = 12\n[defaults]\nmodel = \"langevin\"\ntrajectories = 4\nmeasure = 300\n\
         [[scene]]\nalpha = 0.9\ntarget_error = 0.03\n\
         [[scene]]\nalpha = 0.8\ntarget_error = 0.005\nmax_trajectories = 8\n",
    )
    .unwrap();
    let one = dir.join("one");
    let two = dir.join("two");
    run(&config, &one, 1);
    run(&config, &two, 2);
    let a = std::fs::read(one.join("tg/summary.json")).unwrap();
    let b = std::fs::read(two.join("tg/summary.json")).unwrap();
    assert!(a == b, "summaries differ between 1 and 2 workers");
    let s = summary(&one, "tg");
    let (reached, capped) = (&s["scenes"][0], &s["scenes"][1]);
    let (v, e) = estimate(&reached["N_eps2"]);
    println!(
        "target 3%: {} trajectories in {} rounds, N<eps^2> = {v:.4} ± {e:.4} ({:.2}%); target 0.5% capped at {} trajectories: {:.2}%",
        reached["trajectories"],
        reached["target"]["rounds"],
        100.0 * e / v,
        capped["trajectories"],
        100.0 * capped["N_eps2"]["error"].as_f64().unwrap()
            / capped["N_eps2"]["value"].as_f64().unwrap()
    );
    assert_eq!(reached["target"]["reached"], true);
    assert!(e / v <= 0.03);
    assert!(reached["target"]["rounds"].as_u64().unwrap() > 1);
    // Stopped at the first round that reached it: the same trajectories (seeds depend on
    // master seed, scene and trajectory only) one round fewer, run here, did not.
    let n = reached["trajectories"].as_u64().unwrap();
    assert_eq!(n % 4, 0);
    let text = std::fs::read_to_string(&config).unwrap();
    let scene = usf::config::RunConfig::from_toml(&text)
        .unwrap()
        .scenes()
        .unwrap()
        .remove(0);
    let short = usf::results::run_in_process(&scene, 12, 0..n - 4).unwrap();
    let full = usf::results::run_in_process(&scene, 12, 0..n).unwrap();
    assert!(!usf::results::target_reached(&scene, &short));
    assert!(usf::results::target_reached(&scene, &full));
    assert_eq!(capped["trajectories"], 8);
    assert_eq!(capped["target"]["reached"], false);
    let flags = capped["flags"].as_array().unwrap();
    assert!(
        flags
            .iter()
            .any(|f| f.as_str().unwrap().starts_with("target_not_reached")),
        "{flags:?}"
    );
}

/// A run whose coordinator is killed with SIGKILL and never reaped (a zombie, as under a
/// parent that does not wait) leaves its registry entry and shared memory behind.
fn leave_a_dead_run(dir: &Path, name: &str) -> (std::process::Child, Vec<u32>) {
    let config = dir.join(format!("{name}.toml"));
    std::fs::write(
        &config,
        format!(
            "name = \"{name}\"\nseed = 1\n[[scene]]\nmodel = \"dsmc\"\nparticles = 1000\nalpha = 0.9\n\
             trajectories = 4\nwarmup = 10\nmeasure = 20000\n"
        ),
    )
    .unwrap();
    let mut child = usf()
        .arg("run")
        .arg(&config)
        .args(["--out", dir.to_str().unwrap(), "--workers", "1", "--quiet"])
        .spawn()
        .unwrap();
    for _ in 0..100 {
        std::thread::sleep(Duration::from_millis(50));
        if !worker_pids(name).is_empty() {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(300));
    let workers = worker_pids(name);
    child.kill().unwrap(); // SIGKILL; not waited for
    (child, workers)
}

/// A process that exists and is not a zombie.
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit(')')
                .next()
                .map(|r| r.split_whitespace().next() != Some("Z"))
        })
        .unwrap_or(false)
}

fn registry_entries() -> Vec<Value> {
    std::fs::read_dir(usf::runner::registry::dir().unwrap())
        .map(|d| {
            d.flatten()
                .filter_map(|e| std::fs::read_to_string(e.path()).ok())
                .filter_map(|t| serde_json::from_str::<Value>(&t).ok())
                .collect()
        })
        .unwrap_or_default()
}

fn registry_names() -> Vec<String> {
    registry_entries()
        .iter()
        .filter_map(|v| v["name"].as_str().map(String::from))
        .collect()
}

#[test]
fn a_dead_run_does_not_hide_a_live_one_from_the_monitor() {
    let dir = scratch("stale");
    let dead_name = format!("dead{}", std::process::id());
    let (mut dead, orphans) = leave_a_dead_run(&dir, &dead_name);
    assert!(!orphans.is_empty());
    assert!(
        registry_names().contains(&dead_name),
        "the dead run left its entry"
    );
    let live_name = format!("live{}", std::process::id());
    let config = dir.join("live.toml");
    std::fs::write(
        &config,
        format!(
            "name = \"{live_name}\"\nseed = 2\n[[scene]]\nmodel = \"dsmc\"\nparticles = 1000\nalpha = 0.9\n\
             trajectories = 4\nwarmup = 10\nmeasure = 20000\n"
        ),
    )
    .unwrap();
    let mut live = usf()
        .arg("run")
        .arg(&config)
        .args(["--out", dir.to_str().unwrap(), "--workers", "1", "--quiet"])
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let o = usf()
        .args(["monitor", "--once", "--json"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    println!(
        "monitor exit {:?}\nstdout: {stdout}\nstderr: {stderr}",
        o.status.code()
    );
    assert!(o.status.success());
    let names: Vec<String> = stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| v["name"].as_str().map(String::from))
        .collect();
    assert!(
        names.contains(&live_name),
        "the live run is reported: {names:?}"
    );
    assert!(
        !names.contains(&dead_name),
        "the dead run is not: {names:?}"
    );
    // Freed by the first scan that finds it dead (this monitor's, or that of a test
    // running beside this one), its entry kept for a minute as killed with what was freed.
    if stderr.contains(&dead_name) {
        assert!(stderr.contains("killed"), "{stderr}");
    }
    let entry = registry_entries()
        .into_iter()
        .find(|v| v["name"] == dead_name.as_str())
        .expect("its entry, kept a minute as an ended run's");
    assert_eq!(entry["ended"], "killed", "{entry}");
    assert!(
        entry["freed"]
            .as_str()
            .is_some_and(|f| f.contains("shared-memory files")),
        "{entry}"
    );
    // Its orphaned worker noticed and left (it checks its parent every 0.5 s).
    let gone = std::time::Instant::now();
    while orphans.iter().any(|&p| running(p)) {
        assert!(
            gone.elapsed() < Duration::from_secs(3),
            "orphaned workers {orphans:?} still run"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = dead.wait();
    let _ = live.kill();
    let _ = live.wait();
}

#[test]
fn at_full_load_snapshots_keep_their_period_and_a_dead_worker_is_noticed() {
    use std::io::BufRead;
    let dir = scratch("load");
    let name = format!("load{}", std::process::id());
    let config = dir.join("c.toml");
    // The Langevin model at full speed: two workers fill the stream faster than the
    // aggregator's core drains it (about 8 s, 3e7 samples).
    std::fs::write(
        &config,
        format!(
            "name = \"{name}\"\nseed = 5\n[[scene]]\nmodel = \"langevin\"\nalpha = 0.9\ntrajectories = 16\n\
             measure = 1000000\n"
        ),
    )
    .unwrap();
    let start = std::time::Instant::now();
    let mut child = usf()
        .arg("run")
        .arg(&config)
        .args(["--out", dir.to_str().unwrap(), "--workers", "2", "--quiet"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stderr)
            .lines()
            .map_while(Result::ok)
        {
            let _ = tx.send((std::time::Instant::now(), line));
        }
    });
    // Snapshots over three seconds of full load.
    std::thread::sleep(Duration::from_millis(1500));
    let mut stamps = Vec::new();
    let watch = std::time::Instant::now();
    while watch.elapsed() < Duration::from_secs(3) {
        let o = usf()
            .args(["monitor", "--once", "--json", &name])
            .output()
            .unwrap();
        if let Some(v) = String::from_utf8_lossy(&o.stdout)
            .lines()
            .next()
            .and_then(|l| serde_json::from_str::<Value>(l).ok())
        {
            let t = v["elapsed_seconds"].as_f64().unwrap();
            if stamps.last() != Some(&t) {
                stamps.push(t);
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let gaps: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    println!("snapshots at {stamps:.2?} s (gaps {gaps:.2?})");
    assert!(stamps.len() >= 3, "snapshots kept coming under load");
    assert!(gaps.iter().all(|g| *g < 1.6), "their period held: {gaps:?}");
    // Kill a worker mid-trajectory: its trajectory is rerun within two seconds.
    let pid = *worker_pids(&name).first().expect("a worker to kill");
    let killed = std::time::Instant::now();
    assert!(
        Command::new("kill")
            .args(["-9", &pid.to_string()])
            .status()
            .unwrap()
            .success()
    );
    let noticed = loop {
        match rx.recv_timeout(Duration::from_secs(5)) {
            Ok((t, line)) if line.contains("rerunning") => break t,
            Ok(_) => continue,
            Err(e) => panic!("the dead worker was not noticed: {e}"),
        }
    };
    let delay = noticed.duration_since(killed).as_secs_f64();
    println!("worker {pid} killed; rerun announced after {delay:.3} s");
    assert!(delay < 2.0);
    assert!(child.wait().unwrap().success());
    println!("run took {:.1} s", start.elapsed().as_secs_f64());
}

/// The CPU seconds `usf run --dry-run` predicts.
fn dry_run_estimate(config: &Path, out: &Path) -> (f64, String) {
    let o = usf()
        .arg("run")
        .arg(config)
        .args(["--dry-run", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let cpu = text
        .lines()
        .find_map(|l| l.strip_prefix("estimate: ≈ "))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("an estimate line");
    (cpu, text)
}

#[test]
fn a_dry_run_prints_the_plan_starts_nothing_and_estimates_the_cpu() {
    let dir = scratch("dry");
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    for file in ["configs/quick.toml", "configs/paper-scene.toml"] {
        let (cpu, text) = dry_run_estimate(&repo.join(file), &dir);
        println!("{file}: ≈ {cpu} CPU s\n{text}");
        assert!(
            text.contains("nothing started")
                && text.contains("warm-up:")
                && text.contains("lags")
                && text.contains("error bars:")
        );
        // quick's MD scene has 8 trajectories: batch means, 32 units (results/md-coverage).
        if file.ends_with("quick.toml") {
            assert!(
                text.contains(
                    "batch means, 4 blocks of 2000 samples in each trajectory (32 units)"
                )
            );
        }
        assert!(cpu > 0.0);
    }
    assert!(
        std::fs::read_dir(&dir).unwrap().next().is_none(),
        "a dry run writes no results"
    );
    // Estimate against a real run of a small sweep of each model.
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"dry\"\nseed = 3\n\
         [[scene]]\nmodel = \"md\"\nparticles = 1000\nalpha = 0.9\ntrajectories = 4\nmeasure = 300\n\
         [[scene]]\nmodel = \"dsmc\"\nparticles = 2000\nalpha = 0.8\ntrajectories = 4\nmeasure = 3000\n\
         [[scene]]\nmodel = \"langevin\"\nalpha = 0.8\ntrajectories = 4\nmeasure = 400000\n",
    )
    .unwrap();
    let (estimate, _) = dry_run_estimate(&config, &dir);
    run(&config, &dir, 2);
    let timing: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("dry/timing.json")).unwrap())
            .unwrap();
    let real: f64 = timing["scenes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["cpu_seconds"].as_f64().unwrap())
        .sum();
    println!(
        "dry run estimated {estimate} CPU s; the run took {real:.2} CPU s (ratio {:.2})",
        real / estimate
    );
    assert!((0.5..=2.0).contains(&(real / estimate)));
}
