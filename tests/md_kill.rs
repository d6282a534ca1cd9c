//! The loss bound end to end on MD, where a sample takes a good part of a second and the
//! set-up and warm-up are the part a kill used to lose whole: a run of a cooling and a
//! sheared box is killed (SIGKILL of its process group) during a warm-up, during the
//! measure and during a checkpoint write, resumed after each, and must end with the
//! summary.json, every CSV and the partial (its CPU and wall seconds aside) of the run never
//! stopped, byte for byte; the work each kill lost is printed against its bound.
//!
//! About 2 minutes on 2 idle cores, 10 on a loaded host (two full runs of 4 trajectories of
//! 5000 disks):
//! `cargo test --release --test md_kill -- --ignored --nocapture`.

mod common;

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use usf::results::Partial;

/// 5000 disks at n = 0.02 (α = 0.9), cooling and sheared, 2 trajectories each; a sample
/// every 10 s of the gas' time (about 25 collisions per particle: 0.1–0.6 s of CPU, on an
/// idle or a loaded host), 4 warm-up steps of that length, 12 samples; a checkpoint every
/// 1.2 s.
const CONFIG: &str = "name = \"mk\"\nseed = 11\ncheckpoint_every = 0.02\n\
    [defaults]\nmodel = \"md\"\nparticles = 5000\nalpha = 0.9\ntrajectories = 2\n\
    warmup = 100\nmeasure = 300\nsample_every = 10\nmax_lag = 30\n\
    [[scene]]\nshear_rate = 0.0\n[[scene]]\n";
const INTERVAL: f64 = 1.2;
/// From the command's start to its workers' first steps (a loaded machine included), and
/// the set-up of a 5000-disk box.
const STARTUP: f64 = 1.0;

fn usf_run(config: &Path, out: &Path, extra: &[&str]) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_usf"));
    cmd.args([
        "run",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .args(["--workers", "2", "--quiet"])
    .args(extra)
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
    cmd
}

fn finish(child: Child) -> (i32, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The CPU seconds (user and system) the processes have used so far.
fn cpu_seconds_of(pids: &[u32]) -> f64 {
    // SAFETY: sysconf only reads a constant of the system.
    let tick = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    pids.iter()
        .filter_map(|&p| usf::runner::registry::stat_fields(p))
        .map(|f| {
            let ticks = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
            (ticks(11) + ticks(12)) / tick
        })
        .sum()
}

/// What a checkpoint keeps: (finished, in flight, of those in the warm-up, CPU seconds).
fn saved(dir: &Path) -> (usize, usize, usize, f64) {
    let Ok(p) = Partial::read(&dir.join("checkpoint.postcard")) else {
        return (0, 0, 0, 0.0);
    };
    let mut cpu: f64 = p
        .records
        .iter()
        .flat_map(|r| r.done.values().map(|t| t.end.cpu_seconds))
        .sum();
    let (mut continuing, mut warming) = (0, 0);
    for s in usf::runner::inflight::load(dir, None, p.config_hash) {
        let done = p.records[s.scene as usize].done.contains_key(&s.trajectory);
        if let (false, Ok(state)) = (
            done,
            usf::state::restore::<usf::trajectory::InFlight>(&s.state),
        ) {
            cpu += state.cpu_seconds();
            continuing += 1;
            warming += usize::from(s.next == 0);
        }
    }
    (
        p.records.iter().map(|r| r.done.len()).sum(),
        continuing,
        warming,
        cpu,
    )
}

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

#[test]
#[ignore = "long: 2-10 minutes (two full MD runs and three kills); run with --ignored"]
fn md_killed_in_the_warm_up_the_measure_and_a_write_resumes_to_the_same_bytes() {
    let dir = common::scratch("md-kill");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let whole = dir.join("whole");
    let (code, err) = finish(usf_run(&config, &whole, &[]).spawn().unwrap());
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
    println!(
        "uninterrupted: {} trajectories, {} samples and {steps} steps each, {per_step:.2} CPU s a step at most",
        reference
            .records
            .iter()
            .map(|r| r.done.len())
            .sum::<usize>(),
        plan.samples
    );

    let cut = dir.join("cut");
    let folder = cut.join("mk");
    println!(
        "kill | moment | alive s | kept before → after (finished, in flight, in warm-up) | CPU s spent | CPU s kept | CPU s lost | bound"
    );
    type Moment = fn(&Path) -> bool;
    let moments: [(&str, Moment); 3] = [
        ("warm-up", |d| saved(d).2 > 0),
        ("measure", |d| {
            let s = saved(d);
            s.1 > s.2
        }),
        ("a write", |d| !writes_under_way(d).is_empty()),
    ];
    for (kill, (moment, reached)) in moments.iter().enumerate() {
        let before = saved(&folder);
        let extra: &[&str] = if kill == 0 { &[] } else { &["--resume"] };
        let mut cmd = usf_run(&config, &cut, extra);
        cmd.process_group(0);
        let child = cmd.spawn().unwrap();
        let pid = child.id();
        let started = Instant::now();
        // A resumed run's own checkpoint first, then the moment's first sign, polled fast
        // for a write (it lasts milliseconds).
        let mut workers: Vec<u32> = Vec::new();
        let mut fresh = kill == 0;
        loop {
            // Both workers, whenever each starts (a kill's CPU is theirs together).
            for w in common::workers_of(pid) {
                if !workers.contains(&w) {
                    workers.push(w);
                }
            }
            if !fresh {
                fresh = saved(&folder).3 > before.3;
            } else if reached(&folder) {
                break;
            }
            assert!(
                started.elapsed() < Duration::from_secs(600),
                "kill {kill}: no {moment} within 600 s"
            );
            let fast = kill == 2 && fresh;
            std::thread::sleep(Duration::from_micros(if fast { 200 } else { 20_000 }));
        }
        let spent = cpu_seconds_of(&workers);
        // SAFETY: the process group this test made.
        unsafe { libc::kill(-(pid as i32), libc::SIGKILL) };
        let (code, err) = finish(child);
        assert_ne!(code, 0, "kill {kill} came after the run's end: {err}");
        let torn = writes_under_way(&folder);
        let alive = started.elapsed().as_secs_f64();
        let after = saved(&folder);
        let kept = after.3 - before.3;
        let lost = (spent - kept).max(0.0);
        let bound = 2.0 * (INTERVAL + per_step + STARTUP);
        println!(
            "{:>4} | {moment}{} | {alive:.2} | ({}, {}, {}) → ({}, {}, {}) | {spent:.2} | {kept:.2} | {lost:.2} | {bound:.2}",
            kill + 1,
            if kill == 2 {
                format!(" ({} torn temporaries left)", torn.len())
            } else {
                String::new()
            },
            before.0,
            before.1,
            before.2,
            after.0,
            after.1,
            after.2
        );
        if kill == 0 {
            assert!(after.2 > 0, "no state kept from a warm-up");
        }
        assert!(
            lost <= bound,
            "kill {}: {lost:.2} CPU s lost, more than an interval, a step and the start-up per worker ({bound:.2})",
            kill + 1
        );
    }
    let (code, err) = finish(usf_run(&config, &cut, &["--resume"]).spawn().unwrap());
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
        "resumed after 3 kills: {} and partial.postcard byte-identical to the uninterrupted run's",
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
