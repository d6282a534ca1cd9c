//! Pauses at named moments, for the tests that must stop a run at one exactly (a kill
//! during a warm-up, mid-measure, during a checkpoint write: tests/md_kill.rs) instead of
//! polling for it and racing the run to its end.
//!
//! `USF_TEST_PAUSE=MOMENT[@N]` with `USF_TEST_PAUSE_DIR=DIR` in a run's environment: the
//! first of its processes to reach MOMENT for the Nth time (N = 1 if not given; each
//! process counts its own) claims DIR/paused.claim, writes DIR/paused ("PID MOMENT
//! DETAIL", whole: renamed into place), and sleeps there until it is killed; its other
//! threads go on (a worker still leaves when its coordinator is gone). Any other process
//! reaching the moment goes on. The moments: `warm-up` and `measure` (a worker, right after
//! it sent a state saved in the warm-up or in the measure: "scene S trajectory T next K"),
//! `write:NAME` (any process, in an atomic write of a file NAME, its temporary written and
//! synced, before the rename). Without the variable (every run but a test's) a moment
//! costs one look at a value read once per process.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

struct Wanted {
    moment: String,
    nth: u64,
    dir: std::path::PathBuf,
}

fn wanted() -> Option<&'static Wanted> {
    static WANTED: OnceLock<Option<Wanted>> = OnceLock::new();
    WANTED
        .get_or_init(|| {
            let spec = std::env::var("USF_TEST_PAUSE").ok()?;
            let dir = std::env::var_os("USF_TEST_PAUSE_DIR")?;
            let (moment, nth) = match spec.rsplit_once('@') {
                Some((m, n)) => (m.to_string(), n.parse().ok()?),
                None => (spec, 1),
            };
            Some(Wanted {
                moment,
                nth,
                dir: dir.into(),
            })
        })
        .as_ref()
}

/// Moment `moment` is reached; `detail` says what was being done.
pub fn at(moment: &str, detail: impl FnOnce() -> String) {
    let Some(w) = wanted() else { return };
    if w.moment != moment {
        return;
    }
    static SEEN: AtomicU64 = AtomicU64::new(0);
    if SEEN.fetch_add(1, Ordering::SeqCst) + 1 != w.nth {
        return;
    }
    let claimed = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(w.dir.join("paused.claim"));
    if claimed.is_err() {
        return;
    }
    let text = format!("{} {moment} {}\n", std::process::id(), detail());
    let tmp = w.dir.join(format!("paused.{}.tmp", std::process::id()));
    if std::fs::write(&tmp, text).is_ok() {
        let _ = std::fs::rename(&tmp, w.dir.join("paused"));
    }
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}
