//! Runs that lose nothing, whatever ends them: the periodic checkpoint survives SIGKILL of
//! the whole process group at any moment, a damaged checkpoint gives way to the one before
//! it, `--max-hours` stops a run with a status of its own, a full disk leaves whole files
//! and a message that says how to go on — and every resumed run ends with the summary of
//! an uninterrupted one, byte for byte.

mod common;

use common::{cpu_seconds_of, finish, saved, setup, usf_run};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use usf::results::Partial;

/// 30 DSMC trajectories of about 0.3 s each, with a periodic checkpoint every 0.3 s.
const CONFIG: &str = "name = \"ck\"\nseed = 3\ncheckpoint_every = 0.005\n\
    [[scene]]\nmodel = \"dsmc\"\nparticles = 200\nalpha = 0.9\ntrajectories = 30\nmeasure = 30000\n";
const KILLS: usize = 20;
/// The same gas with 80 trajectories: twenty kills that each keep what ran up to their last
/// checkpoint leave it unfinished.
const KILL_CONFIG: &str = "name = \"ck\"\nseed = 3\ncheckpoint_every = 0.005\n\
    [[scene]]\nmodel = \"dsmc\"\nparticles = 200\nalpha = 0.9\ntrajectories = 80\nmeasure = 30000\n";
const INTERVAL: f64 = 0.3;
/// From the command's start to its workers' first samples, with room for a loaded machine
/// (BENCHMARKS.md: 0.33 s to the first MD sample); and the checkpoint's own wait for the
/// states it asks for.
const STARTUP: f64 = 0.6;

/// The summary of the run uninterrupted (made once for the tests of this file).
fn reference(_: &Path, config: &Path) -> Vec<u8> {
    static MADE: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    MADE.get_or_init(|| {
        let whole = config.parent().unwrap().join("whole");
        let (code, err) = finish(usf_run(config, &whole, 2, &[]).spawn().unwrap());
        assert_eq!(code, 0, "{err}");
        // Its timings name their host.
        let timing: serde_json::Value =
            serde_json::from_slice(&std::fs::read(whole.join("ck/timing.json")).unwrap()).unwrap();
        let host = &timing["host"];
        assert!(host["cpu"]["model_name"].is_string(), "{timing}");
        assert!(
            host["date"].as_str().is_some_and(|d| d.ends_with('Z')),
            "{timing}"
        );
        assert!(host["cpu"]["caches"].is_array(), "{timing}");
        std::fs::read(whole.join("ck/summary.json")).unwrap()
    })
    .clone()
}

/// A small deterministic generator for the kill moments (the test's seed, not the run's).
struct Moments(u64);

impl Moments {
    fn next(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

#[test]
fn sigkill_of_the_process_group_at_twenty_moments_loses_at_most_an_interval_each() {
    let (dir, config) = setup("ck-kill", KILL_CONFIG);
    let whole = dir.join("whole");
    let (code, err) = finish(usf_run(&config, &whole, 2, &[]).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    let want = std::fs::read(whole.join("ck/summary.json")).unwrap();
    let cut = dir.join("cut");
    let checkpoint = cut.join("ck/checkpoint.postcard");
    let mut moments = Moments(20261222);
    println!(
        "kill | workers | alive s | finished (+ in flight) before → after | CPU s spent | CPU s saved | CPU s lost | bound"
    );
    let mut kills = 0;
    for attempt in 0..KILLS {
        // Resumed with one or two workers in turn: the results do not depend on it.
        let workers = 1 + (attempt % 2) as u32;
        let resume = checkpoint.exists() || cut.join("ck/checkpoint.prev.postcard").exists();
        let extra: &[&str] = if resume { &["--resume"] } else { &[] };
        let before = saved(&checkpoint);
        let mut cmd = usf_run(&config, &cut, workers, extra);
        // Its own process group, so that one kill reaches the coordinator and its workers.
        cmd.process_group(0);
        let child = cmd.spawn().unwrap();
        let pid = child.id() as i32;
        let alive = moments.next(0.25, 1.2);
        let started = Instant::now();
        std::thread::sleep(Duration::from_secs_f64(alive));
        // Every fourth kill is of the coordinator alone (the OOM killer's choice): its
        // workers must follow it by themselves. The others are of the whole group.
        let alone = attempt % 4 == 3;
        let workers_then = common::workers_of(pid as u32);
        let spent = cpu_seconds_of(&workers_then);
        // SAFETY: a pid this test started, or (negative) the process group it made.
        unsafe { libc::kill(if alone { pid } else { -pid }, libc::SIGKILL) };
        let (code, err) = finish(child);
        assert_ne!(
            code, 0,
            "attempt {attempt} finished before its kill at {alive:.2} s"
        );
        if alone {
            let gone = Instant::now();
            // A zombie is gone too: whoever inherited it may not reap it at once.
            let running = |w: &&u32| {
                std::fs::read_to_string(format!("/proc/{w}/stat")).is_ok_and(|s| {
                    s.rsplit_once(") ")
                        .is_some_and(|(_, rest)| !rest.starts_with('Z'))
                })
            };
            while workers_then.iter().any(|w| running(&w))
                && gone.elapsed() < Duration::from_secs(3)
            {
                std::thread::sleep(Duration::from_millis(20));
            }
            let left: Vec<&u32> = workers_then.iter().filter(running).collect();
            println!(
                "     (the coordinator alone: its {} workers gone {:.2} s after it)",
                workers_then.len(),
                gone.elapsed().as_secs_f64()
            );
            assert!(
                left.is_empty(),
                "workers outlived their coordinator: {left:?}"
            );
        }
        let alive = started.elapsed().as_secs_f64();
        kills += 1;
        let after = saved(&checkpoint);
        let gained = after.cpu - before.cpu;
        // The workers' CPU time that no checkpoint kept: the work since the last checkpoint,
        // and the start-up before the first sample. (CPU, not wall: on a loaded machine the
        // workers get less than the wall time, and it is their work that counts.)
        let lost = (spent - gained).max(0.0);
        let bound = workers as f64 * (INTERVAL + STARTUP);
        println!(
            "{kills:>4} | {workers} | {alive:.2} | {} (+{}) → {} (+{}) | {spent:.2} | {gained:.2} | {lost:.2} | {bound:.2}",
            before.finished, before.continuing, after.finished, after.continuing
        );
        assert!(
            after.finished >= before.finished,
            "a kill lost saved trajectories: {err}"
        );
        assert!(
            lost <= bound,
            "kill {kills}: {lost:.2} CPU s lost, more than an interval and the start-up ({bound:.2})"
        );
        // Nothing of the run survives its kill.
        let left: Vec<u32> = common::workers_of(pid as u32);
        assert!(left.is_empty(), "workers outlived the kill: {left:?}");
    }
    assert_eq!(kills, KILLS);
    let (code, err) = finish(usf_run(&config, &cut, 2, &["--resume"]).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    let got = std::fs::read(cut.join("ck/summary.json")).unwrap();
    assert!(
        got == want,
        "the resumed summary differs from the uninterrupted one"
    );
    // Complete: the checkpoints have served, and no torn temporary file is left.
    let left: Vec<String> = std::fs::read_dir(cut.join("ck"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') || n.starts_with("checkpoint"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    println!("{kills} kills; the resumed summary is byte-identical to the uninterrupted one");
}

#[test]
fn a_damaged_checkpoint_gives_way_to_the_previous_one() {
    let (dir, config) = setup("ck-torn", CONFIG);
    let want = reference(&dir, &config);
    let cut = dir.join("cut");
    let mut cmd = usf_run(&config, &cut, 2, &[]);
    cmd.process_group(0);
    let child = cmd.spawn().unwrap();
    let checkpoint = cut.join("ck/checkpoint.postcard");
    let prev = cut.join("ck/checkpoint.prev.postcard");
    let start = Instant::now();
    while !(prev.exists() && saved(&prev).finished > 0) && start.elapsed() < Duration::from_secs(20)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: as above.
    unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
    finish(child);
    let bytes = std::fs::read(&checkpoint).unwrap();
    std::fs::write(&checkpoint, &bytes[..bytes.len() / 2]).unwrap();
    let (code, err) = finish(usf_run(&config, &cut, 2, &["--resume"]).spawn().unwrap());
    println!("{err}");
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("checkpoint.postcard") && err.contains("refused"),
        "{err}"
    );
    assert!(
        err.contains("resuming from the previous checkpoint"),
        "{err}"
    );
    assert_eq!(err.lines().filter(|l| l.contains("refused")).count(), 1);
    assert!(std::fs::read(cut.join("ck/summary.json")).unwrap() == want);

    // Both damaged: refused in one line naming the file, nothing started.
    let (dir2, _) = setup("ck-torn-both", CONFIG);
    let both = dir2.join("out/ck");
    std::fs::create_dir_all(&both).unwrap();
    std::fs::write(both.join("checkpoint.postcard"), b"USF partial\n garbage").unwrap();
    let (code, err) = finish(
        usf_run(&config, &dir2.join("out"), 1, &["--resume"])
            .spawn()
            .unwrap(),
    );
    println!("{err}");
    assert_eq!(code, 1);
    assert!(err.contains("checkpoint.postcard"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn max_hours_stops_with_a_checkpoint_and_a_status_of_its_own() {
    let (dir, config) = setup("ck-maxh", CONFIG);
    let want = reference(&dir, &config);
    let out = dir.join("out");
    // 0.0005 h = 1.8 s: the run stops itself at 99% of it.
    let started = Instant::now();
    let (code, err) = finish(
        usf_run(&config, &out, 2, &["--max-hours", "0.0005"])
            .spawn()
            .unwrap(),
    );
    let took = started.elapsed().as_secs_f64();
    println!("exit {code} after {took:.2} s: {err}");
    assert_eq!(code, 75, "{err}");
    assert!(took < 1.8 + 1.0, "{took} s");
    assert!(err.contains("stopped before --max-hours 0.0005"), "{err}");
    let continues = format!(
        "`usf run {} --out {} --resume`",
        config.display(),
        out.display()
    );
    assert!(err.contains(&continues), "{err}");
    let kept = saved(&out.join("ck/checkpoint.postcard"));
    println!(
        "kept at --max-hours: {} finished, {} in flight",
        kept.finished, kept.continuing
    );
    assert!(kept.finished > 0);
    // Stopped for time, every trajectory in flight was asked for its state first.
    assert!(
        kept.continuing > 0,
        "no trajectory in flight kept at --max-hours"
    );
    let (code, err) = finish(usf_run(&config, &out, 2, &["--resume"]).spawn().unwrap());
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read(out.join("ck/summary.json")).unwrap() == want);
}

#[test]
fn bad_clocks_are_refused_before_anything_starts() {
    let (dir, config) = setup("ck-bad", CONFIG);
    let out = dir.join("out");
    for (args, says) in [
        (
            vec!["--max-hours", "0"],
            "--max-hours must be a number of hours > 0",
        ),
        (
            vec!["--max-hours", "-2"],
            "--max-hours must be a number of hours > 0",
        ),
        (
            vec!["--max-hours", "inf"],
            "--max-hours must be a number of hours > 0",
        ),
        (
            vec!["--checkpoint-every", "-1"],
            "checkpoint_every must be a number of minutes ≥ 0",
        ),
    ] {
        let (code, err) = finish(usf_run(&config, &out, 1, &args).spawn().unwrap());
        println!("{args:?}: {err}");
        assert_eq!(code, 1);
        assert!(err.contains(says), "{err}");
        assert!(!out.exists(), "{args:?} started the run");
    }
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, CONFIG.replace("0.005", "-3")).unwrap();
    let (code, err) = finish(usf_run(&bad, &out, 1, &[]).spawn().unwrap());
    assert_eq!(code, 1);
    assert!(err.contains("checkpoint_every must be"), "{err}");
    assert!(!out.exists());
}

/// Every file left in `dir` is whole: the partials and checkpoints read back, the CSVs end
/// with their last line, summary.json parses.
fn all_whole(dir: &Path) -> Vec<String> {
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if path.is_dir() {
            // The workers' state files of a checkpoint, in their run's folder: whole too,
            // or none.
            assert_eq!(name, ".inflight");
            for run in std::fs::read_dir(&path).unwrap().flatten() {
                assert!(run.path().is_dir(), "{}", run.path().display());
                for f in std::fs::read_dir(run.path()).unwrap().flatten() {
                    let b = std::fs::read(f.path()).unwrap();
                    assert!(usf::state::restore::<usf::trajectory::InFlight>(&b).is_ok());
                }
            }
            continue;
        }
        let bytes = std::fs::read(&path).unwrap();
        if name.contains(".inflight.") {
            assert!(usf::runner::inflight::read(&path).is_ok(), "{name} is torn");
        } else if name.ends_with(".postcard") {
            assert!(Partial::read(&path).is_ok(), "{name} is torn");
        } else if name.ends_with(".csv") {
            assert!(bytes.ends_with(b"\n"), "{name} is cut");
        } else if name.ends_with(".json") {
            assert!(
                serde_json::from_slice::<serde_json::Value>(&bytes).is_ok(),
                "{name} is cut"
            );
        } else {
            panic!("{name}: not a file a run writes");
        }
        names.push(name);
    }
    names.sort();
    names
}

/// A real small file system (tmpfs, mounted as root; the test says so and passes where it
/// cannot mount one).
#[test]
fn a_full_disk_leaves_whole_files_and_says_how_to_go_on() {
    let (dir, config) = setup("ck-full", CONFIG);
    let want = reference(&dir, &config);
    for size in ["12k", "64k", "2m"] {
        let disk = dir.join(format!("disk-{size}"));
        std::fs::create_dir_all(&disk).unwrap();
        let mount = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&disk)
            .output();
        if !mount.as_ref().is_ok_and(|m| m.status.success()) {
            println!("cannot mount a tmpfs here (not root?): the full-disk test is not run");
            return;
        }
        let (code, err) = finish(usf_run(&config, &disk, 2, &[]).spawn().unwrap());
        let last = err.lines().last().unwrap_or("").to_string();
        let left = all_whole(&disk.join("ck"));
        println!("{size}: exit {code}, left {left:?}\n  {last}");
        let grow = Command::new("mount")
            .args(["-o", "remount,size=8m"])
            .arg(&disk)
            .status()
            .unwrap();
        assert!(grow.success());
        if code == 0 {
            // Everything fitted.
            assert!(left.contains(&"summary.json".to_string()), "{left:?}");
            let _ = Command::new("umount").arg(&disk).status();
            continue;
        }
        assert_eq!(code, 1, "{err}");
        assert!(
            last.contains("No space left on device") && last.contains("(the disk is full)"),
            "{last}"
        );
        assert!(
            last.contains("cannot write ") && last.contains(disk.to_str().unwrap()),
            "{last}"
        );
        // The way on, run as printed once space is freed: it completes the run.
        let go_on = last.split('`').nth(1).map(String::from);
        match go_on {
            Some(cmd) => {
                println!("  then: {cmd}");
                let words: Vec<&str> = cmd.split_whitespace().skip(1).collect();
                let status = Command::new(env!("CARGO_BIN_EXE_usf"))
                    .args(&words)
                    .output()
                    .unwrap();
                let err = String::from_utf8_lossy(&status.stderr);
                assert!(status.status.success(), "{cmd}: {err}");
                assert!(
                    std::fs::read(disk.join("ck/summary.json")).unwrap() == want,
                    "{cmd}"
                );
            }
            None => assert!(last.contains("nothing could be saved"), "{last}"),
        }
        let _ = Command::new("umount").arg(&disk).status();
    }
}

/// Shards of one run on two nodes sharing a folder: a shard that finishes here sweeps only
/// this host's torn temporaries, never another node's half-written checkpoint (whose pid,
/// gone here, means nothing on this node); a resume while another node writes the folder's
/// checkpoint is refused in one line naming that node.
#[test]
fn a_shard_never_removes_another_node_s_half_written_file() {
    let (dir, config) = setup("ck-nodes", CONFIG);
    let out = dir.join("out");
    let folder = out.join("ck");
    std::fs::create_dir_all(&folder).unwrap();
    // A pid that is no process here, on this host and on the forged one alike.
    let gone = u32::MAX - 7;
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
    let host: String = host
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect();
    let theirs = folder.join(format!(
        ".checkpoint-shard-2-of-2.postcard.node-b.{gone}.tmp"
    ));
    let mine = folder.join(format!(
        ".checkpoint-shard-1-of-2.postcard.{host}.{gone}.tmp"
    ));
    std::fs::write(&theirs, b"half of node b's checkpoint").unwrap();
    std::fs::write(&mine, b"half of a checkpoint killed here").unwrap();
    let (code, err) = finish(
        usf_run(&config, &out, 2, &["--shard", "1/2"])
            .spawn()
            .unwrap(),
    );
    assert_eq!(code, 0, "{err}");
    assert!(folder.join("shard-1-of-2.postcard").exists());
    assert!(
        theirs.exists(),
        "shard 1 removed node b's half-written checkpoint"
    );
    assert!(!mine.exists(), "this host's torn temporary is left");
    println!("shard 1 finished: node b's temporary kept, this host's torn one removed");

    // Node b is writing shard 2's checkpoint: its resume here is refused, naming node b.
    let (code, err) = finish(
        usf_run(&config, &out, 1, &["--shard", "2/2", "--resume"])
            .spawn()
            .unwrap(),
    );
    println!("{err}");
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("being written by host node-b"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(theirs.exists());
}
