//! The checkpoint of a run: every trajectory finished so far, as a partial, written beside
//! where the results would go every `checkpoint_every` of the run (on the monotonic clock),
//! and when a signal, `--max-hours` or a failure stops it. `usf run --resume` reads it back,
//! refusing one made by a different configuration and naming what differs.
//!
//! Each write is atomic and durable ([`crate::atomic::write_keeping`]), and the checkpoint it
//! replaces is renamed `….prev.postcard` once the new one is synced: a kill during a
//! write, or a checkpoint damaged later, leaves the previous one, which a resume uses
//! (saying so) when the newest is missing or does not read.

use super::shard::Shard;
use crate::results::Partial;
use crate::scene::Scene;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

pub const FILE: &str = "checkpoint.postcard";

/// DIR/checkpoint.postcard, or DIR/checkpoint-shard-I-of-K.postcard for a shard (shards may
/// share one folder on a cluster's file system).
pub fn path(dir: &Path, shard: Option<Shard>) -> PathBuf {
    match shard {
        None => dir.join(FILE),
        Some(s) => dir.join(format!("checkpoint-{}.postcard", s.tag())),
    }
}

/// The checkpoint before the newest: DIR/checkpoint.prev.postcard.
pub fn previous(dir: &Path, shard: Option<Shard>) -> PathBuf {
    path(dir, shard).with_extension("prev.postcard")
}

/// Writes `partial` as the checkpoint, the one it replaces kept as [`previous`].
pub fn save(dir: &Path, shard: Option<Shard>, partial: &Partial) -> Result<PathBuf> {
    let target = path(dir, shard);
    let prev = previous(dir, shard);
    crate::atomic::write_keeping(&target, Some(&prev), &partial.encode()?)?;
    Ok(target)
}

/// Removes the checkpoints once the results they served are written, and the temporary
/// files of writes a kill interrupted.
pub fn remove(dir: &Path, shard: Option<Shard>) {
    let _ = std::fs::remove_file(path(dir, shard));
    let _ = std::fs::remove_file(previous(dir, shard));
    remove_torn(dir);
}

/// Temporary files of atomic writes that never finished (their writer was killed), by the
/// rule of [`crate::atomic::sweep`]: this host's whose process is gone, another host's only
/// once stale — never a live write of another node sharing the folder.
/// The same for the snapshots' folder, and for the workers' state folders of runs that are
/// gone ([`super::inflight::sweep`]).
pub fn remove_torn(dir: &Path) {
    for folder in [dir.to_path_buf(), dir.join("snapshots")] {
        for f in crate::atomic::sweep(&folder).failed {
            eprintln!("usf: cannot remove a torn temporary file, {f}");
        }
    }
    super::inflight::sweep(dir);
}

/// Refuses to resume a checkpoint that another process (of this host or another node
/// sharing the folder) is writing: two runs of one folder would overwrite each other's.
pub fn refuse_if_written(dir: &Path, shard: Option<Shard>) -> Result<()> {
    for file in [path(dir, shard), super::inflight::path(dir, shard)] {
        if let Some(who) = crate::atomic::other_writer(&file) {
            bail!(
                "{} is being written by {who}: another run of this folder is going; stop it first (a temporary unchanged for {} h counts as dead)",
                file.display(),
                crate::atomic::STALE.as_secs() / 3600
            );
        }
    }
    Ok(())
}

/// The checkpoint in `dir`, checked against the run about to resume.
pub fn load(
    dir: &Path,
    shard: Option<Shard>,
    seed: u64,
    scenes: &[Scene],
    hash: u64,
) -> Result<Partial> {
    refuse_if_written(dir, shard)?;
    let newest = path(dir, shard);
    let prev = previous(dir, shard);
    if !newest.exists() && !prev.exists() {
        bail!(
            "nothing to resume: no {} (a run writes one every checkpoint_every, and when it is stopped)",
            newest.display()
        );
    }
    let (file, p) = match Partial::read(&newest) {
        Ok(p) => (newest, p),
        Err(err) if prev.exists() => {
            let p = Partial::read(&prev).with_context(|| {
                format!("{err:#}; and the previous checkpoint does not read either")
            })?;
            eprintln!(
                "usf: {err:#}: refused; resuming from the previous checkpoint, {}",
                prev.display()
            );
            (prev, p)
        }
        Err(err) => return Err(err),
    };
    if p.config_hash == hash {
        return Ok(p);
    }
    let what = if p.seed != seed {
        format!("seed changed from {} to {seed}", p.seed)
    } else if p.scenes.len() != scenes.len() {
        format!("{} scenes then, {} now", p.scenes.len(), scenes.len())
    } else {
        first_difference(&p.scenes, scenes)
            .unwrap_or_else(|| "the configuration changed".to_string())
    };
    bail!(
        "{} was made by a different configuration ({what}): resume with the config that made it, or start afresh without --resume",
        file.display()
    )
}

/// "scene 2 (α = 0.9): measure 150 then, 300 now".
fn first_difference(then: &[Scene], now: &[Scene]) -> Option<String> {
    for (a, b) in then.iter().zip(now) {
        let (va, vb) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
        let (Some(ma), Some(mb)) = (va.as_object(), vb.as_object()) else {
            continue;
        };
        for (key, x) in ma {
            let y = &mb[key];
            if x != y {
                return Some(format!(
                    "scene {} (α = {}): {key} {x} then, {y} now",
                    b.index, b.alpha
                ));
            }
        }
    }
    None
}
