//! The loss bound end to end on MD, where a sample takes a second or so and the set-up and
//! warm-up are the part a kill used to lose whole: a run of a cooling and a sheared box is
//! killed (SIGKILL of its process group) during a warm-up, during the measure and during a
//! checkpoint write, stopped by `--max-hours`, resumed after each, and must end with the
//! summary.json, every CSV and the partial (its CPU and wall seconds aside) of the run never
//! stopped, byte for byte; the work each interruption lost is printed against its bound.
//!
//! Each kill comes at its moment exactly: the run is started with `USF_TEST_PAUSE`
//! (src/runner/pause.rs), so that one of its processes stops there and says so in a file,
//! and the run cannot end before the kill; a moment not reached, or a run that ends first,
//! fails the test at once, saying which.
//!
//! About 2 minutes on 2 idle cores (two full runs of 4 trajectories of 20 000 disks), far
//! more on a loaded host: `cargo test --release --test md_kill -- --ignored --nocapture`.

mod common;

use common::{Saved, cpu_seconds_of, finish_within, saved, setup, usf_run, workers_of};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use usf::results::Partial;

/// 20 000 disks at n = 0.02 (α = 0.9), cooling and sheared, 2 trajectories each; a sample
/// every 10 s of the gas' time (about 25 collisions per particle: a second or so of CPU),
/// 4 warm-up steps of that length, 11 samples; a checkpoint every 1.2 s.
const CONFIG: &str = "name = \"mk\"\nseed = 11\ncheckpoint_every = 0.02\n\
    [defaults]\nmodel = \"md\"\nparticles = 20000\nalpha = 0.9\ntrajectories = 2\n\
    warmup = 100\nmeasure = 300\nsample_every = 10\nmax_lag = 30\n\
    [[scene]]\nshear_rate = 0.0\n[[scene]]\n";
const INTERVAL: f64 = 1.2;
/// How long a checkpoint waits for the states it asked for, at least (the coordinator's
/// ASK_FLOOR).
const ASK_WAIT: f64 = 2.0;
/// From the command's start to its workers' first steps (a loaded machine included), and
/// the set-up of a 20 000-disk box.
const STARTUP: f64 = 1.5;
/// The longest the test waits for the uninterrupted run before it fails; for a moment, a
/// checkpoint or a resumed run's end, three times what that run took, at least this.
const PATIENCE: Duration = Duration::from_secs(3600);
/// --max-hours of the fourth interruption: it stops itself 99% of 10.8 s in.
const MAX_HOURS: &str = "0.003";

/// The temporary files of writes under way in the run's folder and its state folders.
fn writes_under_way(dir: &Path) -> Vec<PathBuf> {
    let mut folders = vec![dir.to_path_buf()];
    if let Ok(runs) = std::fs::read_dir(dir.join(".inflight")) {
        folders.extend(runs.flatten().map(|e| e.path()));
    }
    folders
        .iter()
        .filter_map(|f| std::fs::read_dir(f).ok())
        .flat_map(|d| d.flatten().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".tmp"))
        .collect()
}

/// The partial with its CPU and wall seconds (no two runs share those) and its code set
/// aside.
fn without_timing(mut p: Partial) -> Vec<u8> {
    p.code.clear();
    for r in &mut p.records {
        let ends = r.done.values_mut().map(|t| &mut t.end);
        for end in ends.chain(r.failed.values_mut()) {
            end.cpu_seconds = 0.0;
            end.wall_seconds = 0.0;
        }
    }
    p.encode().unwrap()
}

/// Whether the checkpoint in `dir` holds the state "scene S trajectory T next K" (the
/// paused worker's, from its pause file).
fn holds_state(dir: &Path, detail: &str) -> bool {
    let words: Vec<&str> = detail.split_whitespace().collect();
    let [_, _, "scene", s, "trajectory", t, "next", k] = words[..] else {
        panic!("a pause file of another form: {detail:?}");
    };
    let (s, t, k): (u32, u64, u64) = (s.parse().unwrap(), t.parse().unwrap(), k.parse().unwrap());
    let Ok(p) = Partial::read(&dir.join("checkpoint.postcard")) else {
        return false;
    };
    usf::runner::inflight::load(dir, None, p.config_hash)
        .iter()
        .any(|x| x.scene == s && x.trajectory == t && x.next == k)
}

/// One interruption's line of the table.
struct Row {
    moment: String,
    alive: f64,
    before: Saved,
    after: Saved,
    spent: f64,
    bound: f64,
}

impl Row {
    fn lost(&self) -> f64 {
        (self.spent - (self.after.cpu - self.before.cpu)).max(0.0)
    }
}

/// A run of `folder`'s config resumed (or started) with `env`, until `until` says its
/// moment has come (given the pause file's line, once there is one) and then killed with
/// its process group — or, with `until` None, until it ends by itself (a --max-hours stop).
fn interrupt(
    config: &Path,
    cut: &Path,
    extra: &[&str],
    pause: Option<&str>,
    until: Option<&dyn Fn(&str) -> bool>,
    hook: &Path,
    patience: Duration,
) -> (f64, f64, i32, String) {
    let folder = cut.join("mk");
    let _ = std::fs::remove_dir_all(hook);
    std::fs::create_dir_all(hook).unwrap();
    let mut cmd = usf_run(config, cut, 2, extra);
    if let Some(p) = pause {
        cmd.env("USF_TEST_PAUSE", p).env("USF_TEST_PAUSE_DIR", hook);
    }
    cmd.process_group(0);
    let mut child = cmd.spawn().unwrap();
    let pid = child.id();
    let started = Instant::now();
    let mut workers: Vec<u32> = Vec::new();
    let mut spent = 0.0;
    let what = pause.unwrap_or("the --max-hours stop");
    loop {
        // Both workers, whenever each starts (the work lost is theirs together).
        for w in workers_of(pid) {
            if !workers.contains(&w) {
                workers.push(w);
            }
        }
        let now = cpu_seconds_of(&workers);
        // Gone workers count nothing: keep the most seen (they end with the run).
        spent = f64::max(spent, now);
        if let Some(until) = until
            && let Ok(line) = std::fs::read_to_string(hook.join("paused"))
            && until(line.trim())
        {
            break;
        }
        if child.try_wait().unwrap().is_some() {
            let (code, err) = finish_within(child, patience, what);
            if until.is_some() {
                panic!("the run ended (exit {code}) before {what} was reached: {err}");
            }
            return (started.elapsed().as_secs_f64(), spent, code, err);
        }
        assert!(
            started.elapsed() < patience,
            "{what}: not reached in {patience:?} (pause file: {:?}; checkpoint: {:?})",
            std::fs::read_to_string(hook.join("paused")).ok(),
            saved(&folder.join("checkpoint.postcard"))
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let spent = spent.max(cpu_seconds_of(&workers));
    // SAFETY: the process group this test made.
    unsafe { libc::kill(-(pid as i32), libc::SIGKILL) };
    let (code, err) = finish_within(child, patience, what);
    assert_ne!(code, 0, "{what}: the kill came after the run's end: {err}");
    (started.elapsed().as_secs_f64(), spent, code, err)
}

#[test]
#[ignore = "long: 2 minutes on idle cores, more when loaded (two full MD runs, three kills and a stop); run with --ignored"]
fn md_killed_in_the_warm_up_the_measure_and_a_write_resumes_to_the_same_bytes() {
    let (dir, config) = setup("md-kill", CONFIG);
    let whole = dir.join("whole");
    let took = Instant::now();
    let (code, err) = finish_within(
        usf_run(&config, &whole, 2, &[]).spawn().unwrap(),
        PATIENCE,
        "the uninterrupted run",
    );
    assert_eq!(code, 0, "{err}");
    let reference = Partial::read(&whole.join("mk/partial.postcard")).unwrap();
    // One sample's (or warm-up step's) CPU: a trajectory's over its steps.
    let plan = reference.scenes[0].plan();
    let steps = plan.samples as f64 + (plan.start / plan.interval).ceil();
    let per_step = reference
        .records
        .iter()
        .flat_map(|r| r.done.values())
        .map(|t| t.end.cpu_seconds / steps)
        .fold(0.0, f64::max);
    let cpu = &usf::host::describe()["cpu"];
    println!(
        "uninterrupted: {} trajectories, {} samples and {steps} steps each, {per_step:.2} CPU s a step at most, {:.1} s of wall time ({}, family {}, model {})",
        reference
            .records
            .iter()
            .map(|r| r.done.len())
            .sum::<usize>(),
        plan.samples,
        took.elapsed().as_secs_f64(),
        cpu["model_name"].as_str().unwrap_or("?"),
        cpu["family"].as_str().unwrap_or("?"),
        cpu["model"].as_str().unwrap_or("?"),
    );

    let patience = took.elapsed().mul_f64(3.0).max(Duration::from_secs(900));
    let cut = dir.join("cut");
    let folder = cut.join("mk");
    let checkpoint = folder.join("checkpoint.postcard");
    let hook = dir.join("hook");
    // A state is asked for every interval (and waited for up to ASK_WAIT), is taken at the
    // next step, and the kill loses what each of the two workers did since, and the start.
    let bound = 2.0 * (INTERVAL + ASK_WAIT + per_step + STARTUP);
    let mut rows = Vec::new();

    // 1. A worker stops right after it sent a warm-up state; killed once a checkpoint
    //    holds that state.
    let in_checkpoint = |line: &str| holds_state(&folder, line);
    let before = saved(&checkpoint);
    let (alive, spent, ..) = interrupt(
        &config,
        &cut,
        &[],
        Some("warm-up"),
        Some(&in_checkpoint),
        &hook,
        patience,
    );
    let after = saved(&checkpoint);
    assert!(after.warming > 0, "no state kept from a warm-up: {after:?}");
    rows.push(Row {
        moment: "warm-up".into(),
        alive,
        before,
        after,
        spent,
        bound,
    });

    // 2. The same mid-measure, at a worker's second measured state.
    let before = saved(&checkpoint);
    let (alive, spent, ..) = interrupt(
        &config,
        &cut,
        &["--resume"],
        Some("measure@2"),
        Some(&in_checkpoint),
        &hook,
        patience,
    );
    let after = saved(&checkpoint);
    assert!(
        after.continuing > after.warming,
        "no measured state kept: {after:?}"
    );
    rows.push(Row {
        moment: "measure".into(),
        alive,
        before,
        after,
        spent,
        bound,
    });

    // 3. The coordinator stops in its third checkpoint write, its temporary written and
    //    synced, not yet renamed: the kill leaves it torn, and the checkpoint before.
    let before = saved(&checkpoint);
    let (alive, spent, ..) = interrupt(
        &config,
        &cut,
        &["--resume"],
        Some("write:checkpoint.postcard@3"),
        Some(&|_: &str| true),
        &hook,
        patience,
    );
    let torn = writes_under_way(&folder);
    assert!(
        torn.iter()
            .any(|t| t.to_string_lossy().contains(".checkpoint.postcard.")),
        "no torn checkpoint left by a kill during its write: {torn:?}"
    );
    let after = saved(&checkpoint);
    rows.push(Row {
        moment: format!("a write ({} torn temporary left)", torn.len()),
        alive,
        before,
        after,
        spent,
        bound,
    });

    // 4. --max-hours: the stop asks every trajectory in flight for its state and waits for
    //    them, so that it loses next to nothing.
    let before = saved(&checkpoint);
    let (alive, spent, code, err) = interrupt(
        &config,
        &cut,
        &["--resume", "--max-hours", MAX_HOURS],
        None,
        None,
        &hook,
        patience,
    );
    assert_eq!(code, 75, "the --max-hours stop: {err}");
    assert!(
        writes_under_way(&folder).is_empty(),
        "the torn temporary outlived a resume"
    );
    let after = saved(&checkpoint);
    assert!(
        after.continuing > 0,
        "no trajectory in flight kept at the stop: {after:?}"
    );
    rows.push(Row {
        moment: format!("--max-hours {MAX_HOURS}"),
        alive,
        before,
        after,
        spent,
        bound,
    });

    println!(
        "interruption | moment | alive s | kept before → after (finished, in flight, in warm-up) | CPU s spent | CPU s kept | CPU s lost | bound"
    );
    for (k, r) in rows.iter().enumerate() {
        println!(
            "{:>4} | {} | {:.2} | ({}, {}, {}) → ({}, {}, {}) | {:.2} | {:.2} | {:.2} | {:.2}",
            k + 1,
            r.moment,
            r.alive,
            r.before.finished,
            r.before.continuing,
            r.before.warming,
            r.after.finished,
            r.after.continuing,
            r.after.warming,
            r.spent,
            r.after.cpu - r.before.cpu,
            r.lost(),
            r.bound
        );
    }
    for (k, r) in rows.iter().enumerate() {
        assert!(
            r.lost() <= r.bound,
            "interruption {} ({}): {:.2} CPU s lost, more than an interval, the wait for the states, a step and the start-up per worker ({:.2})",
            k + 1,
            r.moment,
            r.lost(),
            r.bound
        );
    }

    let (code, err) = finish_within(
        usf_run(&config, &cut, 2, &["--resume"]).spawn().unwrap(),
        patience,
        "the last resume",
    );
    assert_eq!(code, 0, "{err}");
    let mut compared = Vec::new();
    for e in std::fs::read_dir(whole.join("mk")).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name == "summary.json" || name.ends_with(".csv") {
            let got = std::fs::read(folder.join(&name)).unwrap();
            assert!(got == std::fs::read(e.path()).unwrap(), "{name} differs");
            compared.push(name);
        }
    }
    let resumed = Partial::read(&folder.join("partial.postcard")).unwrap();
    assert!(
        without_timing(resumed) == without_timing(reference),
        "the partial differs (its timing aside)"
    );
    compared.sort();
    println!(
        "resumed after 3 kills and a stop: {} and partial.postcard byte-identical to the uninterrupted run's",
        compared.join(", ")
    );
    let left: Vec<String> = std::fs::read_dir(&folder)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') || n.starts_with("checkpoint"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
