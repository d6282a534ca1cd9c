//! Files written so that a failure — a full disk, a kill, a crash — leaves the previous file
//! or none, never a truncated one: the bytes go to a temporary file in the same folder,
//! which is synced, then renamed over the target, and the folder is synced so that the
//! rename itself survives a power cut. A failed write removes its temporary file (on a full
//! disk it holds the space the next attempt needs).

use anyhow::{Context, Result};
use std::io::Write as _;
use std::path::Path;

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
    replace(path, previous, |f| f.write_all(bytes))
}

/// [`write`] of what `fill` writes, through a buffer: a file of 10⁶ particles need not be
/// held in memory whole first.
pub fn write_streaming(
    path: &Path,
    fill: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
) -> Result<()> {
    replace(path, None, |f| {
        let mut w = std::io::BufWriter::new(f);
        fill(&mut w)?;
        w.flush()
    })
}

fn replace(
    path: &Path,
    previous: Option<&Path>,
    fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let name = path
        .file_name()
        .map_or("file".into(), |n| n.to_string_lossy());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    if let Some(prev) = previous
        && path.exists()
    {
        let _ = std::fs::remove_file(prev);
    }
    let written = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        fill(&mut f)?;
        f.sync_all()?;
        drop(f);
        if let Some(prev) = previous
            && path.exists()
        {
            std::fs::rename(path, prev)?;
        }
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("cannot write {}", path.display()));
    }
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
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
}
