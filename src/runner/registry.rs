//! A run announces itself with a small file so that `usf monitor` can find it without being
//! told its id. When the run ends it writes how (finished or failed) into the file, which a
//! monitor reads and which is removed a minute later; a run whose coordinator died without a
//! word (SIGKILL, a crash) is recognised by its process being gone — or a zombie, or another
//! process under the same pid — and its entry and its shared memory are cleaned up by the
//! next scan, so that one crash never hides the runs that follow.

use anyhow::Result;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Entry {
    pub run: String,
    pub name: String,
    pub pid: u32,
    pub results: String,
    /// The coordinator's start time in clock ticks since boot (/proc/PID/stat field 22): a
    /// pid reused by another process does not pass for the run.
    #[serde(default)]
    pub started: Option<u64>,
    /// `None` while running; how it ended otherwise.
    #[serde(default)]
    pub ended: Option<Ending>,
    /// When it ended, in seconds on the machine's boot clock (monotonic, shared by every
    /// process): how long an ended entry is kept does not depend on the wall clock.
    #[serde(default)]
    pub ended_at: Option<f64>,
    /// For a run found dead: what its cleanup freed ("3 shared-memory files, 1.2 MB").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub freed: Option<String>,
}

/// Seconds since boot (CLOCK_BOOTTIME: monotonic, counts suspend), the same in every process.
pub fn boot_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given; CLOCK_BOOTTIME exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_BOOTTIME, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Ending {
    Finished,
    Failed(String),
    /// The coordinator is gone without having said how it ended.
    Killed,
}

/// How long an ended run stays listed, for monitors that poll.
const KEEP_ENDED: Duration = Duration::from_secs(60);

/// This user's registry: only their own runs are listed.
pub fn dir() -> Result<PathBuf> {
    Ok(crate::ipc::private_dir()?.join("registry"))
}

fn path_of(run: &str) -> Result<PathBuf> {
    Ok(dir()?.join(format!("{run}.json")))
}

/// The run's entry while it lives. When dropped it records how the run ended: `Failed`
/// unless [`Registration::ending`] was set otherwise (an error return says no more).
pub struct Registration {
    entry: Entry,
    pub ending: Ending,
}

impl Drop for Registration {
    fn drop(&mut self) {
        self.entry.ended = Some(self.ending.clone());
        self.entry.ended_at = Some(boot_seconds());
        let _ = write(&self.entry);
    }
}

/// Written whole, synced and renamed ([`crate::atomic::write`]): a monitor never reads half
/// an entry, and an entry survives a crash of the machine as the run's files do.
fn write(entry: &Entry) -> Result<()> {
    let path = path_of(&entry.run)?;
    crate::atomic::write(&path, serde_json::to_string(entry)?.as_bytes())
}

pub fn register(entry: &Entry) -> Result<Registration> {
    let mut entry = entry.clone();
    entry.started = start_time(entry.pid);
    entry.ended = None;
    write(&entry)?;
    Ok(Registration {
        entry,
        ending: Ending::Failed("the run stopped with an error (see its terminal)".into()),
    })
}

/// The fields of /proc/PID/stat after the command name, from the state (field 3) on.
pub fn stat_fields(pid: u32) -> Option<Vec<String>> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: split after it.
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    Some(rest.split_whitespace().map(String::from).collect())
}

/// The start time of a live, non-zombie process, from /proc/PID/stat.
pub fn start_time(pid: u32) -> Option<u64> {
    let fields = stat_fields(pid)?;
    if matches!(fields.first().map(String::as_str), Some("Z" | "X")) {
        return None;
    }
    fields.get(19)?.parse().ok()
}

fn alive(e: &Entry) -> bool {
    match (start_time(e.pid), e.started) {
        (Some(now), Some(then)) => now == then,
        (Some(_), None) => true,
        (None, _) => false,
    }
}

/// How long ago an entry ended: on the boot clock, or for an entry written before it was
/// recorded, from its file's modification time (the wall clock).
fn ended_age(entry: &Entry, path: &Path) -> Duration {
    match entry.ended_at {
        Some(at) => Duration::from_secs_f64((boot_seconds() - at).max(0.0)),
        None => age(path),
    }
}

/// The age of a file or folder by its modification time: only a grace period for runs that
/// are starting (their shared memory before their entry), where a wrong wall clock makes a
/// cleanup early or late, never a result wrong.
fn age(path: &Path) -> Duration {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .unwrap_or_default()
}

/// Every run of this machine's registry, oldest id first: running ones with `ended: None`,
/// ended ones with how they ended. Entries of coordinators that died silently are reported
/// once as `Killed` and removed with the run's shared memory; ended entries older than a
/// minute are removed.
pub fn scan() -> Vec<Entry> {
    let Ok(read) = dir().and_then(|d| Ok(std::fs::read_dir(d)?)) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in read.filter_map(|e| e.ok()) {
        let path = e.path();
        if path.extension().is_none_or(|x| x != "json") {
            continue;
        }
        let Some(mut entry) = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str::<Entry>(&t).ok())
        else {
            continue;
        };
        match &entry.ended {
            None if !alive(&entry) => {
                let _ = std::fs::remove_file(&path);
                entry.freed = Some(free(&entry.run));
                entry.ended = Some(Ending::Killed);
            }
            Some(_) if ended_age(&entry, &path) > KEEP_ENDED => {
                let _ = std::fs::remove_file(&path);
                continue;
            }
            _ => {}
        }
        out.push(entry);
    }
    out.sort_by(|a, b| a.run.cmp(&b.run));
    remove_unregistered(&out);
    if let Ok(dir) = dir() {
        remove_torn(&dir);
    }
    out
}

/// Removes a dead run's shared memory: "2 shared-memory files (1.3 MB) and its iceoryx2
/// folder", what was there.
fn free(run: &str) -> String {
    let prefix = format!("usf{run}_");
    let (mut files, mut bytes) = (0u64, 0u64);
    for e in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            files += 1;
            bytes += e.metadata().map_or(0, |m| m.len());
        }
    }
    let folder = crate::ipc::root_path(run).is_ok_and(|r| Path::new(&r).exists());
    let what = format!(
        "{files} shared-memory files ({:.1} MB){}",
        bytes as f64 / 1e6,
        if folder {
            " and its iceoryx2 folder"
        } else {
            ""
        }
    );
    match crate::ipc::remove_run(run) {
        Ok(()) => what,
        Err(e) => format!("{what}, not all: {e:#}"),
    }
}

/// The registry's temporary files of writes that never finished, by the atomic writer's
/// rule, and those of an older usf (`RUN.tmp`, renamed within a millisecond of their
/// writing) once older than an ended entry is kept.
fn remove_torn(dir: &Path) {
    let _ = crate::atomic::sweep(dir);
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with('.') && name.ends_with(".tmp") && age(&path) > KEEP_ENDED {
            let _ = std::fs::remove_file(&path);
        }
    }
}

/// Shared memory of runs that never registered (their coordinator died between joining
/// the transport and registering): removed once older than an entry is kept, so that a
/// run in that moment is never touched.
fn remove_unregistered(known: &[Entry]) {
    let Ok(base) = crate::ipc::private_dir() else {
        return;
    };
    let Ok(read) = std::fs::read_dir(&base) else {
        return;
    };
    for e in read.flatten() {
        let run = e.file_name().to_string_lossy().into_owned();
        if run == "registry" || known.iter().any(|k| k.run == run) || age(&e.path()) < KEEP_ENDED {
            continue;
        }
        let _ = crate::ipc::remove_run(&run);
    }
}

/// Runs whose coordinator is alive, oldest id first.
pub fn running() -> Vec<Entry> {
    scan().into_iter().filter(|e| e.ended.is_none()).collect()
}
