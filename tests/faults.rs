//! Faults a production ensemble meets, end to end: a process that publishes rogue records
//! into a live run, and a worker stopped with SIGSTOP. Each run's summary must be
//! byte-identical to an unfaulted run of the same config.

mod common;

use common::{scratch, workers_of};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use usf::ipc::Bus;
use usf::runner::protocol::{Block, FORMAT_VERSION, KIND_END, KIND_SAMPLES};

/// Long enough (a few seconds with 2 workers) for the faults to land mid-run.
const CONFIG: &str = "name = \"faulted\"\nseed = 21\n\
    [[scene]]\nmodel = \"langevin\"\nalpha = [0.8, 0.9]\nparticles = 1000\n\
    trajectories = 12\nmeasure = 40000\n";

fn start(config: &Path, out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_usf"))
        .args([
            "run",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .args(["--workers", "2", "--quiet"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: Child) -> (i32, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn unfaulted(dir: &Path, config: &Path) -> Vec<u8> {
    let out = dir.join("clean");
    let (code, err) = finish(start(config, &out));
    assert_eq!(code, 0, "{err}");
    std::fs::read(out.join("faulted/summary.json")).unwrap()
}

/// The run id of the coordinator `pid`, once it has registered.
fn run_id(pid: u32) -> String {
    let start = Instant::now();
    loop {
        if let Some(e) = usf::runner::registry::running()
            .into_iter()
            .find(|e| e.pid == pid)
        {
            return e.run;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the run never registered"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn rogue_records_are_refused_counted_and_never_averaged_in() {
    let dir = scratch("rogue");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let clean = unfaulted(&dir, &config);

    let out = dir.join("rogue");
    let child = start(&config, &out);
    let run = run_id(child.id());
    let bus = Bus::join(&run).unwrap();
    let stream = bus.stream_sender::<Block>(usf::runner::SAMPLES).unwrap();
    // What a stray or hostile process could send: it cannot know the run's token, which
    // travels only on the workers' stdin.
    let mut rogue: Vec<(&str, Block)> = Vec::new();
    let base = {
        let mut b = Block::EMPTY;
        b.kind = KIND_SAMPLES;
        b.interval = 0.1;
        b.token = 0x0bad;
        b.push(1.0);
        b
    };
    let mut b = base;
    b.sequence = 5;
    rogue.push(("a gap in worker 0's sequence", b));
    rogue.push(("a duplicate of worker 0's first block", base));
    let mut b = base;
    b.push(f64::INFINITY);
    rogue.push(("a non-finite sample", b));
    let mut b = base;
    b.scene = 99;
    rogue.push(("an unknown scene", b));
    let mut b = base;
    b.trajectory = 1 << 50;
    rogue.push(("an unknown trajectory", b));
    let mut b = base;
    b.worker = 77;
    rogue.push(("an unknown sender (worker 77)", b));
    let mut b = base;
    b.kind = KIND_END;
    rogue.push(("a forged end record", b));
    let mut b = base;
    b.version = FORMAT_VERSION + 7;
    rogue.push(("a foreign format version", b));
    std::thread::sleep(Duration::from_millis(300));
    for (what, b) in &rogue {
        let sample = stream.loan(*b).unwrap();
        stream.send(sample).unwrap();
        println!("sent {what}");
    }
    drop(stream);
    drop(bus);
    let (code, err) = finish(child);
    println!("{err}");
    assert_eq!(code, 0, "{err}");
    let timing: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("faulted/timing.json")).unwrap())
            .unwrap();
    let t = &timing["transport"];
    println!(
        "timing.json: refused {}, rejected {}, discarded {}",
        t["refused"], t["rejected"], t["discarded"]
    );
    assert_eq!(t["refused"], rogue.len() as u64, "{t}");
    assert_eq!(t["rejected"], 0, "{t}");
    assert_eq!(t["reasons"].as_array().unwrap().len(), rogue.len());
    assert!(
        err.contains("refused a record without this run's token"),
        "{err}"
    );
    assert!(err.contains("refused a record of format"), "{err}");
    assert!(
        err.contains(&format!("{} records refused", rogue.len())),
        "{err}"
    );
    let faulted = std::fs::read(out.join("faulted/summary.json")).unwrap();
    assert!(faulted == clean, "the summary changed under rogue records");
    println!(
        "summary byte-identical to the unfaulted run ({} bytes)",
        clean.len()
    );
}

#[test]
fn a_stopped_worker_is_replaced_and_its_trajectory_rerun() {
    let dir = scratch("sigstop");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        CONFIG
            .replace("alpha = [0.8, 0.9]", "alpha = 0.8")
            .replace("measure = 40000", "measure = 200000")
            .replace("trajectories = 12", "trajectories = 6"),
    )
    .unwrap();
    let clean = unfaulted(&dir, &config);

    let out = dir.join("stopped");
    let started = Instant::now();
    let child = start(&config, &out);
    let coordinator = child.id();
    let worker = loop {
        if let Some(&w) = workers_of(coordinator).first() {
            break w;
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "no worker started"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: kill with a valid signal on a pid this test just found.
    assert_eq!(unsafe { libc::kill(worker as i32, libc::SIGSTOP) }, 0);
    println!("SIGSTOP sent to worker {worker} at {:?}", started.elapsed());
    let (code, err) = finish(child);
    println!("{err}");
    println!("the run ended after {:?}", started.elapsed());
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("stopped by a signal"), "{err}");
    assert!(err.contains("rerunning it"), "{err}");
    // The stopped worker is gone, not left behind.
    assert!(
        !std::path::Path::new(&format!("/proc/{worker}")).exists()
            || std::fs::read_to_string(format!("/proc/{worker}/stat"))
                .is_ok_and(|s| s.contains(") Z")),
        "the stopped worker {worker} still exists"
    );
    let faulted = std::fs::read(out.join("faulted/summary.json")).unwrap();
    assert!(
        faulted == clean,
        "the summary changed after a stopped worker"
    );
    println!("summary byte-identical to the unfaulted run");
}

#[test]
fn workers_killed_at_start_twice_mid_run_and_at_the_end_leave_the_summary_unchanged() {
    let dir = scratch("kills");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        CONFIG
            .replace("alpha = [0.8, 0.9]", "alpha = 0.8")
            .replace("measure = 40000", "measure = 200000")
            .replace("trajectories = 12", "trajectories = 16"),
    )
    .unwrap();
    let t = Instant::now();
    let clean = unfaulted(&dir, &config);
    println!("unfaulted run: {:?}", t.elapsed());
    // On a loaded machine the kills may miss their moments (the run can end first): such a
    // run proves nothing and is made again, at most three times.
    for attempt in 1..=3 {
        let out = dir.join(format!("killed-{attempt}"));
        let Some((summary, err, kills)) = killed_run(&config, &out) else {
            println!("attempt {attempt}: the kills could not be placed; again");
            continue;
        };
        // A worker killed between two trajectories holds none, and none is rerun.
        let reruns: Vec<&str> = err
            .lines()
            .filter(|l| l.contains("rerunning it"))
            .filter_map(|l| l.split(" trajectory ").nth(1)?.split(':').next())
            .collect();
        println!("{kills} kills, trajectories rerun: {reruns:?}");
        assert!(reruns.len() >= 3, "{err}");
        assert_eq!(
            reruns[0], reruns[1],
            "the start-up trajectory was not killed twice"
        );
        assert!(summary == clean, "the summary changed after the kills");
        let s: serde_json::Value = serde_json::from_slice(&summary).unwrap();
        assert_eq!(s["scenes"][0]["trajectories"], 16);
        println!("summary byte-identical to the unfaulted run");
        return;
    }
    panic!("in three runs the kills never found their moments");
}

/// One run with its workers killed: (summary, stderr, kills), or None if fewer than three
/// kills could be placed before the run ended.
fn killed_run(config: &Path, out: &Path) -> Option<(Vec<u8>, String, usize)> {
    let started = Instant::now();
    let mut child = start(config, out);
    let coordinator = child.id();
    // Workers in the order they appeared.
    let mut seen: Vec<u32> = Vec::new();
    let mut killed: Vec<(u32, &str, Duration)> = Vec::new();
    let kill = |pid: u32| {
        // SAFETY: a valid signal to a child of the run found just now.
        let r = unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        assert_eq!(r, 0, "kill {pid}: {}", std::io::Error::last_os_error());
    };
    // 1. The first worker as soon as it runs (before it can listen for anything);
    // 2. its replacement as soon as that runs: the retried trajectory, killed twice;
    // 3. the oldest live worker at 1 s (of a run of 3 s or more: 16 trajectories of about
    //    0.35 s on 2 workers);
    // 4. the oldest live worker at 2 s.
    let marks = [Duration::from_secs(1), Duration::from_secs(2)];
    while killed.len() < 4 && child.try_wait().unwrap().is_none() {
        for pid in workers_of(coordinator) {
            if !seen.contains(&pid) {
                seen.push(pid);
                // The first two workers start together; the third is the first one's
                // replacement, which takes the killed trajectory first.
                let first = killed.is_empty() && seen.len() == 1;
                let replacement = killed.len() == 1 && seen.len() == 3;
                if first || replacement {
                    kill(pid);
                    let what = if first {
                        "at start-up"
                    } else {
                        "its replacement, at once"
                    };
                    killed.push((pid, what, started.elapsed()));
                }
            }
        }
        if killed.len() >= 2
            && seen.len() >= 4
            && killed.len() < 4
            && started.elapsed() >= marks[killed.len() - 2]
        {
            // Not the fourth worker (the twice-killed trajectory's third and last try), and
            // not one killed already (it may linger unreaped for a moment).
            let live = workers_of(coordinator);
            let protected = seen[3];
            if let Some(&oldest) = seen.iter().find(|p| {
                live.contains(p) && **p != protected && !killed.iter().any(|k| k.0 == **p)
            }) {
                kill(oldest);
                let what = if killed.len() == 2 {
                    "mid-run"
                } else {
                    "near the end"
                };
                killed.push((oldest, what, started.elapsed()));
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    println!("workers seen, in order: {seen:?}");
    for (pid, what, at) in &killed {
        println!("SIGKILL worker {pid} {what} ({at:?})");
    }
    let (code, err) = finish(child);
    println!("{err}");
    assert_eq!(code, 0, "{err}");
    if killed.len() < 3 {
        return None;
    }
    let summary = std::fs::read(out.join("faulted/summary.json")).unwrap();
    Some((summary, err, killed.len()))
}

#[test]
fn the_next_start_removes_what_a_run_killed_before_registering_left() {
    let private = usf::ipc::private_dir().unwrap();
    let stale = private.join("dead0000beef");
    std::fs::create_dir_all(stale.join("nodes")).unwrap();
    let shm = Path::new("/dev/shm/usfdead0000beef_leftover.data");
    std::fs::write(shm, b"x").unwrap();
    // Older than any run in the moment between joining and registering.
    for p in [stale.as_path(), shm] {
        let ok = Command::new("touch")
            .args(["-d", "2 minutes ago"])
            .arg(p)
            .status()
            .unwrap();
        assert!(ok.success());
    }
    let dir = scratch("stale");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let (code, err) = finish(start(&config, &dir));
    assert_eq!(code, 0, "{err}");
    println!(
        "after the next run: {} exists {}, {} exists {}",
        stale.display(),
        stale.exists(),
        shm.display(),
        shm.exists()
    );
    assert!(!stale.exists() && !shm.exists(), "stale resources left");
}

/// A batch-means scene (fewer than 8 trajectories: its units are batches of each) that
/// lost one of its two trajectories: estimates from the batches of the one left, flagged,
/// and not a NaN or an infinity anywhere.
#[test]
fn a_batch_means_scene_that_lost_one_of_two_trajectories_still_gives_finite_numbers() {
    let dir = scratch("batch-loss");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"two\"\nseed = 3\n[[scene]]\nmodel = \"langevin\"\nalpha = 0.8\n\
         particles = 500\ntrajectories = 2\nmeasure = 20000\n",
    )
    .unwrap();
    let (code, err) = finish(start(&config, &dir));
    assert_eq!(code, 0, "{err}");
    let mut p = usf::results::Partial::read(&dir.join("two/partial.postcard")).unwrap();
    let lost = p.records[0].done.remove(&1).unwrap();
    let mut end = lost.end;
    end.error = Some("lost for the test".into());
    p.records[0].failed.insert(1, end);
    let out = dir.join("after-loss");
    usf::results::write(&out, &p).unwrap();
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    let scene = &s["scenes"][0];
    println!(
        "one of two trajectories lost: units {}, N_eps2 {}, decay_rate {}, flags {}",
        scene["units"], scene["N_eps2"], scene["decay_rate"]["value"], scene["flags"]
    );
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    assert!(
        scene["N_eps2"]["value"]
            .as_f64()
            .is_some_and(f64::is_finite)
    );
    assert!(
        scene["N_eps2"]["error"]
            .as_f64()
            .is_some_and(|e| e.is_finite() && e > 0.0)
    );
    let flags = scene["flags"].to_string();
    assert!(
        flags.contains("failed") && flags.contains("batch"),
        "{flags}"
    );
}

/// A run killed with SIGKILL (forged here: an entry whose coordinator is gone, and its
/// shared memory; tests/killed_coordinator.rs kills a real one): the next usf command of
/// any kind frees its memory and marks its entry killed, and `usf monitor` says what was
/// freed.
#[test]
fn any_next_command_frees_what_a_killed_run_left_and_the_monitor_says_what() {
    use std::os::unix::fs::DirBuilderExt;
    // A registry of this test's own, which no other usf of the machine scans.
    let private = scratch("forged-dead").join("private");
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&private)
        .unwrap();
    let registry = private.join("registry");
    std::fs::create_dir_all(&registry).unwrap();
    let usf = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_usf"))
            .args(args)
            .env("USF_PRIVATE_DIR", &private)
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let forge = |run: &str| {
        let entry = serde_json::json!({
            "run": run, "name": format!("forged-{run}"), "pid": u32::MAX - 11,
            "results": "/nonexistent", "started": 1,
        });
        let file = registry.join(format!("{run}.json"));
        std::fs::write(&file, entry.to_string()).unwrap();
        let shm = std::path::PathBuf::from(format!("/dev/shm/usf{run}_leftover.data"));
        std::fs::write(&shm, vec![0u8; 4096]).unwrap();
        (file, shm)
    };
    let run = format!("dead{:x}a", std::process::id());
    let (file, shm) = forge(&run);
    let (code, err) = usf(&["completions", "bash"]);
    assert_eq!(code, 0, "{err}");
    assert!(!shm.exists(), "usf completions left its shared memory");
    let said = std::fs::read_to_string(&file).unwrap();
    assert!(
        said.contains("\"killed\"") && said.contains("1 shared-memory files (0.0 MB)"),
        "{said}"
    );
    let (_, err) = usf(&["monitor", "--once", &format!("forged-{run}")]);
    println!("{err}");
    assert!(
        err.contains(&run)
            && err.contains("killed")
            && err.contains("freed 1 shared-memory files (0.0 MB)"),
        "{err}"
    );
    let _ = std::fs::remove_file(&file);

    let run = format!("dead{:x}b", std::process::id());
    let (file, shm) = forge(&run);
    let (_, err) = usf(&["monitor", "--once", &format!("forged-{run}")]);
    println!("{err}");
    assert!(!shm.exists(), "usf monitor left its shared memory");
    assert!(
        err.contains(&run)
            && err.contains("killed")
            && err.contains("freed 1 shared-memory files (0.0 MB)"),
        "{err}"
    );
    let _ = std::fs::remove_file(&file);
}
