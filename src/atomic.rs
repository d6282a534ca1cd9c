//! Files written so that a failure — a full disk, a kill, a crash — leaves the previous file
//! or none, never a truncated one: the bytes go to a temporary file in the same folder,
//! which is synced, then renamed over the target, and the folder is synced so that the
//! rename itself survives a power cut; a folder made for the file has its own name synced
//! in its parent, and a folder that cannot be synced is an error, not a silence
//! ([`sync_folder`]). A failed write removes its temporary file (on a full disk it holds
//! the space the next attempt needs).
//!
//! A temporary file is named `.NAME.HOST.PID.tmp` after its writer: shards on several
//! nodes may share one folder on a cluster's file system, where a pid means nothing on
//! another node, so a sweep removes only the temporaries of this host whose process is
//! gone, and any other only once it is older than any live write could be ([`STALE`]).

use anyhow::{Context, Result};
use std::io::Write as _;
use std::path::Path;
use std::time::{Duration, SystemTime};

/// Writes `bytes` to `path` atomically and durably; the error names `path`.
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_keeping(path, None, bytes)
}

/// [`write`], the file it replaces renamed to `previous` once the new one is synced (and
/// before it takes the name): a kill leaves the new file, or the old one under one of the
/// two names. A rename, not a link: the previous file is a file of its own, which nothing
/// done to the new one can touch. The older `previous` goes first, so that a full disk
/// needs room for two files, not three.
pub fn write_keeping(path: &Path, previous: Option<&Path>, bytes: &[u8]) -> Result<()> {
    replace(path, previous, false, |tmp| {
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(bytes)?;
        Ok(f.sync_all()?)
    })
}

/// [`write`] of what `fill` writes, through a buffer: a file of 10⁶ particles need not be
/// held in memory whole first.
pub fn write_streaming(
    path: &Path,
    fill: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
) -> Result<()> {
    replace(path, None, false, |tmp| {
        let mut w = std::io::BufWriter::new(std::fs::File::create(tmp)?);
        fill(&mut w)?;
        let f = w.into_inner().map_err(|e| e.into_error())?;
        Ok(f.sync_all()?)
    })
}

/// [`write`] of a file another writer makes from its path (plotters' PNG, which picks its
/// encoder by the name's extension): `make` writes the temporary path it is given, which
/// ends as `path` does; the file is then synced and renamed like any other.
pub fn write_via(path: &Path, make: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    replace(path, None, true, |tmp| {
        make(tmp)?;
        Ok(std::fs::File::open(tmp)?.sync_all()?)
    })
}

fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// `fill` writes and syncs the temporary path it is given.
fn replace(
    path: &Path,
    previous: Option<&Path>,
    keep_extension: bool,
    fill: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let dir = folder_of(path);
    create_dir(dir)?;
    let name = path
        .file_name()
        .map_or("file".into(), |n| n.to_string_lossy());
    let ext = path
        .extension()
        .filter(|_| keep_extension)
        .map(|e| e.to_string_lossy());
    let tmp = dir.join(temporary(&name, ext.as_deref()));
    if let Some(prev) = previous
        && path.exists()
    {
        let _ = std::fs::remove_file(prev);
    }
    let written = (|| -> Result<()> {
        fill(&tmp)?;
        crate::runner::pause::at(&format!("write:{name}"), || tmp.display().to_string());
        if let Some(prev) = previous
            && path.exists()
        {
            std::fs::rename(path, prev)?;
        }
        Ok(std::fs::rename(&tmp, path)?)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    sync_folder(dir).with_context(|| {
        format!(
            "{} is written, but its folder could not be synced (a power cut may lose the rename)",
            path.display()
        )
    })
}

/// Syncs a folder, so that the names created or renamed in it survive a power cut. A file
/// system that cannot sync a folder at all (EINVAL, ENOTSUP: some network and FUSE file
/// systems) leaves nothing more to do; any other failure is an error.
pub fn sync_folder(dir: &Path) -> std::io::Result<()> {
    match std::fs::File::open(dir).and_then(|d| d.sync_all()) {
        Err(e) if matches!(e.raw_os_error(), Some(libc::EINVAL | libc::ENOTSUP)) => Ok(()),
        other => other,
    }
}

/// Creates `dir` and the folders above it that are missing, each new folder's name synced
/// in its parent: a folder made for a run's files survives a power cut with them.
pub fn create_dir(dir: &Path) -> Result<()> {
    if dir.is_dir() {
        return Ok(());
    }
    let mut missing = Vec::new();
    let mut up = Some(dir);
    while let Some(d) = up.filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        missing.push(d);
        up = d.parent();
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for d in missing.iter().rev() {
        let parent = folder_of(d);
        sync_folder(parent).with_context(|| {
            format!(
                "{} is created, but {} could not be synced",
                d.display(),
                parent.display()
            )
        })?;
    }
    Ok(())
}

/// A temporary file not modified for this long belongs to no live write, wherever its
/// writer ran: a write streams its bytes as it goes (16 MB of a snapshot in under a
/// second), so a day without a change is a writer killed, or a node gone.
pub const STALE: Duration = Duration::from_secs(24 * 3600);

/// This machine's name as temporaries carry it: the kernel's host name, each character
/// other than a letter, a digit, `-` or `_` made `-`, so that the name holds no dot and
/// `.NAME.HOST.PID.tmp` parses from its end whatever NAME is.
pub fn host() -> &'static str {
    static HOST: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    HOST.get_or_init(|| {
        let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
        let tag = tag_of_host(raw.trim());
        if tag.is_empty() { "host".into() } else { tag }
    })
}

fn tag_of_host(raw: &str) -> String {
    raw.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// `.NAME.HOST.PID.tmp`: the temporary file of this process' write of NAME; with `ext`,
/// `.NAME.HOST.PID.tmp.EXT`, for a writer that reads the format from the name.
fn temporary(name: &str, ext: Option<&str>) -> String {
    let tmp = format!(".{name}.{}.{}.tmp", host(), std::process::id());
    match ext {
        Some(e) => format!("{tmp}.{e}"),
        None => tmp,
    }
}

/// Who writes a temporary file: (the file it becomes, host, pid), from its name.
pub fn writer_of(file_name: &str) -> Option<(&str, &str, u32)> {
    let stem = file_name.strip_prefix('.')?;
    let stem = match stem.strip_suffix(".tmp") {
        Some(s) => s,
        None => {
            let (s, ext) = stem.rsplit_once('.')?;
            if ext.is_empty() || ext.len() > 8 {
                return None;
            }
            s.strip_suffix(".tmp")?
        }
    };
    let (rest, pid) = stem.rsplit_once('.')?;
    let (target, host) = rest.rsplit_once('.')?;
    Some((target, host, pid.parse().ok()?))
}

/// Whether a process of this host's pid namespace has this pid.
fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Whether the temporary file `name`, last modified `age` ago, may be removed by a sweep
/// run on `host` by process `me`: its writer is a process of this host that is gone, or it
/// is [`STALE`]. A file of another host is never judged by a pid, which means nothing
/// here.
fn torn(name: &str, age: Duration, host: &str, me: u32, alive: impl Fn(u32) -> bool) -> bool {
    writer_of(name).is_some_and(|(_, h, pid)| gone(h, pid, age, host, me, alive))
}

/// Whether the writer `writer_host`/`pid` of something last modified `age` ago is gone,
/// judged on `host` by process `me` ([`torn`]'s rule).
fn gone(
    writer_host: &str,
    pid: u32,
    age: Duration,
    host: &str,
    me: u32,
    alive: impl Fn(u32) -> bool,
) -> bool {
    if writer_host == host {
        pid != me && (!alive(pid) || age > STALE)
    } else {
        age > STALE
    }
}

/// Whether the owner of `path`, named `HOST.PID` ([`owner_tag`]), is gone by the rule of
/// the temporaries; `None` for a name of another form.
pub fn owner_gone(path: &Path) -> Option<bool> {
    let name = path.file_name()?.to_string_lossy().into_owned();
    let (h, pid) = name.rsplit_once('.')?;
    let pid = pid.parse().ok()?;
    let meta = std::fs::symlink_metadata(path).ok()?;
    Some(gone(h, pid, age(&meta), host(), std::process::id(), alive))
}

/// `HOST.PID` of this process: the name of something only it may remove while it lives.
pub fn owner_tag() -> String {
    format!("{}.{}", host(), std::process::id())
}

fn age(meta: &std::fs::Metadata) -> Duration {
    meta.modified()
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .unwrap_or_default()
}

/// Removes from `dir` the temporary files of writes that never finished (by the rule of
/// [`torn`]): they hold space and nothing else. The files it removes, and those it could
/// not remove with why, are returned; a folder that does not exist holds none.
pub fn sweep(dir: &Path) -> Sweep {
    sweep_as(dir, host(), std::process::id())
}

fn sweep_as(dir: &Path, host: &str, me: u32) -> Sweep {
    let mut out = Sweep::default();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return out;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Ok(meta) = e.metadata() else { continue };
        if !meta.is_file() || !torn(&name, age(&meta), host, me, alive) {
            continue;
        }
        match std::fs::remove_file(e.path()) {
            Ok(()) => out.removed.push(e.path()),
            Err(err) if err.kind() == std::io::ErrorKind::NotFound => {}
            Err(err) => out.failed.push(format!("{}: {err}", e.path().display())),
        }
    }
    out
}

/// What a [`sweep`] did.
#[derive(Debug, Default)]
pub struct Sweep {
    pub removed: Vec<std::path::PathBuf>,
    pub failed: Vec<String>,
}

/// A live write of `target` by another process (another host's within [`STALE`], or a
/// live process of this host): "host B (pid 12, its temporary written 3 s ago)".
pub fn other_writer(target: &Path) -> Option<String> {
    let dir = match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let want = target.file_name()?.to_string_lossy().into_owned();
    for e in std::fs::read_dir(dir).ok()?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((of, h, pid)) = writer_of(&name) else {
            continue;
        };
        let Ok(meta) = e.metadata() else { continue };
        if of != want || torn(&name, age(&meta), host(), std::process::id(), alive) {
            continue;
        }
        if h == host() && pid == std::process::id() {
            continue;
        }
        let who = if h == host() {
            format!("this host ({h})")
        } else {
            format!("host {h}")
        };
        return Some(format!(
            "{who}, pid {pid} (its temporary {name} written {:.0} s ago)",
            age(&meta).as_secs_f64()
        ));
    }
    None
}

/// Whether `err` comes from a full disk (or a full quota).
pub fn disk_full(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        e.downcast_ref::<std::io::Error>().is_some_and(|io| {
            matches!(
                io.kind(),
                std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
            ) || io.raw_os_error() == Some(28)
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_replaces_the_file_whole_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("usf-atomic-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("a.txt");
        write(&path, b"first").unwrap();
        write(&path, b"second, longer").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"second, longer");
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["a.txt"]);
        // A target that cannot be written (a folder stands there): the error names it and
        // the temporary file is gone.
        std::fs::create_dir_all(dir.join("b")).unwrap();
        let err = write(&dir.join("b"), b"x").unwrap_err();
        assert!(format!("{err:#}").contains("cannot write"), "{err:#}");
        assert!(!disk_full(&err));
        let left = std::fs::read_dir(&dir).unwrap().flatten().count();
        assert_eq!(left, 2, "a.txt and b only");
        // The one replaced is kept, a file of its own: damage done to the new one in place
        // leaves it whole.
        let prev = dir.join("a.prev");
        write_keeping(&path, Some(&prev), b"third").unwrap();
        assert_eq!(std::fs::read(&prev).unwrap(), b"second, longer");
        std::fs::write(&path, b"th").unwrap();
        assert_eq!(std::fs::read(&prev).unwrap(), b"second, longer");
        write_keeping(&path, Some(&prev), b"fourth").unwrap();
        assert_eq!(std::fs::read(&prev).unwrap(), b"th");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A writer that makes its file from a path (plotters): its temporary ends as the
    /// target does; a drawing that fails leaves the file before and no temporary; new
    /// folders are made, nested.
    #[test]
    fn a_file_made_from_a_path_is_renamed_whole_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("usf-via-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let fig = dir.join("a/b/fig.png");
        write_via(&fig, |tmp| {
            assert!(
                tmp.to_string_lossy().ends_with(".tmp.png"),
                "{}",
                tmp.display()
            );
            Ok(std::fs::write(tmp, b"first")?)
        })
        .unwrap();
        let err = write_via(&fig, |tmp| {
            std::fs::write(tmp, b"half")?;
            anyhow::bail!("drawing failed")
        })
        .unwrap_err();
        assert!(format!("{err:#}").contains("drawing failed"), "{err:#}");
        assert_eq!(std::fs::read(&fig).unwrap(), b"first");
        let names: Vec<String> = std::fs::read_dir(dir.join("a/b"))
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["fig.png"]);
        create_dir(&dir.join("c/d")).unwrap();
        assert!(dir.join("c/d").is_dir());
        sync_folder(&dir).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn temporaries_name_their_host_and_pid_and_parse_back_whatever_the_target() {
        assert_eq!(tag_of_host("node-3.cluster.local"), "node-3-cluster-local");
        let t = temporary("checkpoint.prev.postcard", None);
        let (of, h, pid) = writer_of(&t).unwrap();
        assert_eq!(
            (of, h, pid),
            ("checkpoint.prev.postcard", host(), std::process::id())
        );
        assert!(!h.contains('.'));
        assert_eq!(writer_of("checkpoint.postcard"), None);
        assert_eq!(writer_of(".x.tmp"), None);
        let png = temporary("fig1.png", Some("png"));
        assert!(png.ends_with(".tmp.png"), "{png}");
        assert_eq!(writer_of(&png).unwrap().0, "fig1.png");
    }

    /// Two writers whose pids collide, on two hosts sharing one folder: a sweep on host A
    /// removes A's temporary whose process is gone, and never B's, though B's pid is gone
    /// on A too; B's goes only once stale.
    #[test]
    fn a_sweep_removes_only_its_own_host_s_dead_writes() {
        let dead = |_: u32| false;
        let fresh = Duration::from_secs(5);
        let old = STALE + Duration::from_secs(1);
        assert!(torn(".c.postcard.a.77.tmp", fresh, "a", 1, dead));
        assert!(!torn(".c.postcard.b.77.tmp", fresh, "a", 1, dead));
        assert!(torn(".c.postcard.b.77.tmp", old, "a", 1, dead));
        // Alive on A: kept, unless stale (a pid reused); this process' own: kept.
        assert!(!torn(".c.postcard.a.77.tmp", fresh, "a", 1, |_| true));
        assert!(torn(".c.postcard.a.77.tmp", old, "a", 1, |_| true));
        assert!(!torn(".c.postcard.a.1.tmp", old, "a", 1, dead));
        // A name without host (an older usf's `.NAME.PID.tmp`) is judged by age alone.
        assert!(!torn(".checkpoint.postcard.77.tmp", fresh, "a", 1, dead));
        assert!(!torn("c.postcard", old, "a", 1, dead));

        // The same in a folder: a forged host and this host, one pid that is gone here.
        let dir = std::env::temp_dir().join(format!("usf-sweep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let gone = u32::MAX - 3;
        assert!(!alive(gone));
        let mine = dir.join(format!(".checkpoint.postcard.{}.{gone}.tmp", host()));
        let theirs = dir.join(format!(".checkpoint.postcard.forged-node.{gone}.tmp"));
        for f in [&mine, &theirs] {
            std::fs::write(f, b"half").unwrap();
        }
        let swept = sweep(&dir);
        assert_eq!(swept.removed, std::slice::from_ref(&mine));
        assert!(swept.failed.is_empty());
        assert!(theirs.exists() && !mine.exists());
        let target = dir.join("checkpoint.postcard");
        let who = other_writer(&target).unwrap();
        assert!(who.starts_with("host forged-node, pid"), "{who}");
        // Stale: a day without a change; then swept on this host too.
        let f = std::fs::File::options().write(true).open(&theirs).unwrap();
        f.set_modified(SystemTime::now() - STALE - Duration::from_secs(60))
            .unwrap();
        drop(f);
        assert_eq!(other_writer(&target), None);
        assert_eq!(sweep(&dir).removed, std::slice::from_ref(&theirs));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
