//! A run announces itself with a small file so that `usf monitor` can find it without being
//! told its id. When the run ends it writes how (finished or failed) into the file, which a
//! monitor reads and which is removed a minute later; a run whose coordinator died without a
//! word (SIGKILL, a crash) is recognised by its process being gone — or a zombie, or another
//! process under the same pid — and its shared memory is freed by the next scan (every usf
//! command but a worker scans), its entry then saying `Killed` and what was freed for the
//! minute an ended run is listed, so that one crash never hides the runs that follow.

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

/// The CPU seconds (user and system, every thread's) process `pid` has used, from
/// /proc/PID/stat (utime and stime, in clock ticks).
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let fields = stat_fields(pid)?;
    // SAFETY: sysconf only reads a constant of the system.
    let tick = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    // utime and stime: fields 14 and 15 of stat, 11 and 12 after the command name.
    let ticks = |k: usize| fields.get(k)?.parse::<f64>().ok();
    Some((ticks(11)? + ticks(12)?) / tick)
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
/// ended ones with how they ended. A coordinator that died silently has its run's shared
/// memory freed by the first scan that finds it, and its entry marked `Killed` with what
/// was freed, listed for a minute as any ended run; ended entries older than that are
/// removed.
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
                entry.freed = Some(free(&entry.run));
                entry.ended = Some(Ending::Killed);
                entry.ended_at = Some(boot_seconds());
                // Kept as an ended run is, so that any monitor of the next minute says how
                // it ended and what was freed, whichever usf command found it; unless
                // another scan got there first (its account, not this one's "0 files").
                let marked = std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|t| serde_json::from_str::<Entry>(&t).ok())
                    .is_some_and(|e| e.ended.is_some());
                if !marked && write(&entry).is_err() {
                    let _ = std::fs::remove_file(&path);
                }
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

/// Removes a dead run's shared memory: its dead nodes through iceoryx2 (which knows every
/// segment and connection they held), then whatever is left under the run's prefix and its
/// folder. Says what there was: "14 shared-memory files (1.3 MB), 3 dead iceoryx2 nodes
/// and its iceoryx2 folder".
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
    let nodes = crate::ipc::remove_dead_nodes(run);
    let mut what = format!("{files} shared-memory files ({:.1} MB)", bytes as f64 / 1e6);
    match &nodes {
        Ok(n) if n.removed > 0 || n.failed > 0 => {
            what += &format!(", {} dead iceoryx2 nodes", n.removed);
            if n.failed > 0 {
                what += &format!(" ({} more iceoryx2 could not clean up)", n.failed);
            }
        }
        Ok(_) => {}
        Err(e) => what += &format!(" (iceoryx2's node list: {e:#})"),
    }
    if folder {
        what += " and its iceoryx2 folder";
    }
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
