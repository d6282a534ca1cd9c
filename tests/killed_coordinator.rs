//! A coordinator killed with SIGKILL leaves its run's shared memory (its iceoryx2 nodes,
//! services and segments) and its registry entry behind: the next usf command of any kind
//! frees them, through iceoryx2's list of the run's dead nodes and then whatever is left
//! under the run's prefix, and `usf monitor` says for a minute that the run was killed and
//! what was freed, whichever command freed it.

mod common;

use common::{setup, usf, usf_run, workers_of};
use std::time::{Duration, Instant};

/// Long enough (seconds of Langevin on 2 workers) to be killed while it runs.
const CONFIG: &str = "name = \"NAME\"\nseed = 5\n\
    [[scene]]\nmodel = \"langevin\"\nalpha = 0.8\nparticles = 1000\n\
    trajectories = 8\nmeasure = 400000\n";

/// The /dev/shm files of run `run`.
fn segments(run: &str) -> Vec<String> {
    let prefix = format!("usf{run}_");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

fn entry_of(pid: u32) -> Option<usf::runner::registry::Entry> {
    let dir = usf::runner::registry::dir().ok()?;
    std::fs::read_dir(dir).ok()?.flatten().find_map(|e| {
        let text = std::fs::read_to_string(e.path()).ok()?;
        let entry: usf::runner::registry::Entry = serde_json::from_str(&text).ok()?;
        (entry.pid == pid).then_some(entry)
    })
}

#[test]
fn a_sigkilled_coordinator_s_memory_and_entry_are_freed_by_the_next_command() {
    let name = format!("killed-{}", std::process::id());
    let (dir, config) = setup("killed", &CONFIG.replace("NAME", &name));
    // A registry of this test's own, which no other usf of the machine scans: the command
    // that frees the run is this test's.
    // SAFETY: the only test of this binary, before it starts any thread or process.
    unsafe { std::env::set_var("USF_PRIVATE_DIR", dir.join("private")) };
    let mut child = usf_run(&config, &dir.join("out"), 2, &[]).spawn().unwrap();
    let pid = child.id();
    let start = Instant::now();
    // Running: registered, and both workers connected to its stream (a connection
    // segment each). A worker still joining when its coordinator dies finds the dead node
    // itself, and iceoryx2 cleans it up on the spot.
    let (run, workers) = loop {
        let workers = workers_of(pid);
        if let Some(e) = entry_of(pid)
            && workers.len() == 2
            && segments(&e.run)
                .iter()
                .filter(|n| n.ends_with(".connection"))
                .count()
                == 2
        {
            break (e.run, workers);
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before it was seen running"
        );
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run not seen running in 2 minutes"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let made = segments(&run);
    // SAFETY: the coordinator this test started; its workers are left to notice.
    unsafe { libc::kill(pid as i32, libc::SIGKILL) };
    let _ = child.wait();
    let gone = Instant::now();
    while workers
        .iter()
        .any(|w| usf::runner::registry::start_time(*w).is_some())
    {
        assert!(
            gone.elapsed() < Duration::from_secs(10),
            "workers outlived their coordinator"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let root = usf::ipc::root_path(&run).unwrap();
    println!(
        "killed run {run}: {} segments left in /dev/shm, its folder {root} {}",
        made.len(),
        if std::path::Path::new(&root).exists() {
            "there"
        } else {
            "gone"
        }
    );

    // Any command frees them (here the shell completions).
    let (code, _, err) = usf(&["completions", "bash"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        segments(&run).is_empty(),
        "left in /dev/shm: {:?}",
        segments(&run)
    );
    assert!(
        !std::path::Path::new(&root).exists(),
        "{root} left: {:?}; the entry {:?}",
        std::fs::read_dir(&root)
            .map(|d| d.flatten().map(|e| e.path()).collect::<Vec<_>>())
            .unwrap_or_default(),
        entry_of(pid)
    );
    let entry = entry_of(pid).expect("the killed run's entry, kept as ended for a minute");
    let freed = entry.freed.clone().unwrap_or_default();
    println!("its entry: ended {:?}, freed {freed}", entry.ended);
    assert_eq!(entry.ended, Some(usf::runner::registry::Ending::Killed));
    assert!(
        freed.contains(&format!("{} shared-memory files", made.len()))
            && freed.contains("dead iceoryx2 nodes"),
        "{freed}"
    );

    // The monitor says how it ended and what was freed.
    let (_, _, err) = usf(&["monitor", "--once", &name]);
    println!("{err}");
    assert!(
        err.contains(&run) && err.contains("killed") && err.contains(&format!("freed {freed}")),
        "{err}"
    );
}
