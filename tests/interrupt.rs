//! A run stopped by SIGINT or SIGTERM keeps what it finished, stops its workers, and
//! `usf run --resume` completes it to the byte-identical summary of an uninterrupted run.

mod common;

use common::{finish, scratch, usf_run, workers_of};
use std::path::Path;
use std::process::Child;
use std::time::Duration;

/// Langevin scenes long enough (≈ 10 s on 2 workers) to be interrupted mid-run, one with a
/// target (rounds) so that resuming must also reproduce the round decisions.
const CONFIG: &str = "name = \"rs\"\nseed = 9\n\
    [defaults]\nmodel = \"langevin\"\ntrajectories = 24\nmeasure = 300000\n\
    [[scene]]\nalpha = [0.8, 0.9]\n\
    [[scene]]\nalpha = 0.85\ntrajectories = 8\ntarget_error = 0.01\n";

fn start(config: &Path, out: &Path, resume: bool) -> Child {
    let extra: &[&str] = if resume { &["--resume"] } else { &[] };
    usf_run(config, out, 2, extra).spawn().unwrap()
}

fn interrupt(config: &Path, out: &Path, signal: i32, name: &str) -> String {
    let child = start(config, out, false);
    let pid = child.id();
    std::thread::sleep(Duration::from_millis(1500));
    let workers = workers_of(pid);
    assert!(!workers.is_empty(), "no workers running after 1.5 s");
    unsafe { libc::kill(pid as i32, signal) };
    let (code, err) = finish(child);
    println!("{name} after 1.5 s to pid {pid} (workers {workers:?}): exit {code}\n  {err}");
    assert_eq!(code, 1, "{err}");
    assert!(err.contains(&format!("interrupted by {name}")), "{err}");
    assert!(err.contains("--resume"), "{err}");
    for w in workers {
        assert!(
            !Path::new(&format!("/proc/{w}")).exists(),
            "worker {w} outlived its coordinator"
        );
    }
    err
}

#[test]
fn an_interrupted_run_checkpoints_and_resumes_to_the_same_summary() {
    let dir = scratch("interrupt");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG).unwrap();

    let whole = dir.join("whole");
    let (code, err) = finish(start(&config, &whole, false));
    assert_eq!(code, 0, "{err}");
    let reference = std::fs::read(whole.join("rs/summary.json")).unwrap();

    let cut = dir.join("cut");
    interrupt(&config, &cut, libc::SIGINT, "SIGINT");
    let checkpoint = cut.join("rs/checkpoint.postcard");
    assert!(checkpoint.exists());
    assert!(
        !cut.join("rs/summary.json").exists(),
        "no results from a cut run"
    );
    let saved = usf::results::Partial::read(&checkpoint).unwrap();
    let finished: usize = saved.records.iter().map(|r| r.done.len()).sum();
    println!("checkpoint: {finished} finished trajectories");

    // A changed config is refused, naming the change; the checkpoint stays.
    let changed = dir.join("changed.toml");
    std::fs::write(
        &changed,
        CONFIG.replace("measure = 300000", "measure = 300001"),
    )
    .unwrap();
    let (code, err) = finish(start(&changed, &cut, true));
    println!("resume with a changed config: exit {code}\n  {err}");
    assert_eq!(code, 1);
    assert!(
        err.contains("different configuration") && err.contains("measure"),
        "{err}"
    );
    assert!(checkpoint.exists());

    // Interrupted again while resuming (SIGTERM), then resumed to the end.
    let child = start(&config, &cut, true);
    std::thread::sleep(Duration::from_millis(1500));
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let (code, err) = finish(child);
    println!("resume stopped by SIGTERM: exit {code}\n  {err}");
    if code == 1 {
        assert!(err.contains("interrupted by SIGTERM"), "{err}");
    }
    let (code, err) = finish(start(&config, &cut, true));
    println!("resume: exit {code}\n  {err}");
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("resuming rs"), "{err}");
    assert_eq!(
        std::fs::read(cut.join("rs/summary.json")).unwrap(),
        reference,
        "the resumed summary differs from the uninterrupted one"
    );
    assert!(
        !checkpoint.exists(),
        "the checkpoint of a completed run is removed"
    );
    println!("resumed summary byte-identical to the uninterrupted run");

    // Nothing to resume.
    let (code, err) = finish(start(&config, &dir.join("empty"), true));
    assert_eq!(code, 1);
    assert!(err.contains("nothing to resume"), "{err}");
}

#[test]
fn sigterm_stops_a_run_the_same_way() {
    let dir = scratch("sigterm");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG).unwrap();
    interrupt(&config, &dir.join("out"), libc::SIGTERM, "SIGTERM");
    assert!(dir.join("out/rs/checkpoint.postcard").exists());
}

/// A run whose records come rarely (MD of 20 000 disks: the coordinator sits in its wait on
/// the stream almost all the time) ends the same way when the signal interrupts that wait:
/// "interrupted by SIGTERM", not a failed wait.
#[test]
fn sigterm_during_the_wait_for_records_is_the_signal() {
    let dir = scratch("sigterm-wait");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "name = \"slow\"\nseed = 2\n[[scene]]\nmodel = \"md\"\nparticles = 20000\nalpha = 0.9\n\
         trajectories = 2\nwarmup = 10\nmeasure = 300\n",
    )
    .unwrap();
    interrupt(&config, &dir.join("out"), libc::SIGTERM, "SIGTERM");
}
