//! The trajectories in flight at a checkpoint: for each, the aggregator's statistics of the
//! samples it had received and the worker's whole state ([`crate::trajectory::InFlight`])
//! at the same sample, so that `--resume` continues it where it was, bit for bit.
//!
//! They live beside the checkpoint of finished trajectories, in
//! `checkpoint.inflight.postcard` (the one before kept as `….prev`), written after it.
//! The two files need not be of the same moment: every saved state of a trajectory lies on
//! the one path its seed fixes, so a trajectory finished in the checkpoint ignores its
//! in-flight entry, one in flight continues from its entry, and one in neither starts
//! again from its seed — each gives the same results. A file that does not read costs only
//! the work since those trajectories' starts.

use super::shard::Shard;
use crate::state::State;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

const MAGIC: &[u8] = b"usf in-flight trajectories 1\n";

/// One trajectory in flight.
#[derive(Clone, Debug, PartialEq)]
pub struct Saved {
    pub scene: u32,
    pub trajectory: u64,
    /// The sample it takes next.
    pub next: u64,
    /// `crate::state` bytes of the aggregator's `TrajectoryAccumulator` after `next` samples.
    pub accumulator: Vec<u8>,
    /// `crate::state` bytes of the worker's `trajectory::InFlight` before sample `next`.
    pub state: Vec<u8>,
}

crate::state_struct!(Saved {
    scene,
    trajectory,
    next,
    accumulator,
    state
});

/// DIR/checkpoint.inflight.postcard (or DIR/checkpoint-shard-I-of-K.inflight.postcard).
pub fn path(dir: &Path, shard: Option<Shard>) -> PathBuf {
    super::checkpoint::path(dir, shard).with_extension("inflight.postcard")
}

fn previous(dir: &Path, shard: Option<Shard>) -> PathBuf {
    super::checkpoint::path(dir, shard).with_extension("inflight.prev.postcard")
}

/// DIR/.inflight: the workers' state files, in a folder per run.
pub fn states_dir(dir: &Path) -> PathBuf {
    dir.join(".inflight")
}

/// DIR/.inflight/HOST.PID, this coordinator's: where its workers leave the states a
/// checkpoint asks them for. One folder per run, since shards on several nodes may share
/// the folder: a run removes its own whole when it ends, and a dead run's by the rule of
/// the atomic writer's temporaries ([`sweep`]).
pub fn run_dir(dir: &Path) -> PathBuf {
    states_dir(dir).join(crate::atomic::owner_tag())
}

/// Removes the state folders of runs that are gone (this host's whose coordinator is dead,
/// another host's once stale), and DIR/.inflight once empty; what cannot be removed is
/// reported.
pub fn sweep(dir: &Path) {
    let states = states_dir(dir);
    let Ok(entries) = std::fs::read_dir(&states) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        if path.is_dir()
            && crate::atomic::owner_gone(&path) == Some(true)
            && let Err(err) = std::fs::remove_dir_all(&path)
        {
            eprintln!("usf: cannot remove {}: {err}", path.display());
        }
    }
    remove_if_empty(&states);
}

/// Removes this run's state folder and, if no other run's is left beside it, DIR/.inflight.
pub fn remove_run_dir(dir: &Path, run_dir: &Path) {
    match std::fs::remove_dir_all(run_dir) {
        Err(err) if err.kind() != std::io::ErrorKind::NotFound => {
            eprintln!("usf: cannot remove {}: {err}", run_dir.display());
        }
        _ => {}
    }
    sweep(dir);
}

/// A folder that other runs' state folders still fill is theirs (kept, silently); any
/// other failure is reported.
fn remove_if_empty(states: &Path) {
    match std::fs::remove_dir(states) {
        Ok(()) => {}
        Err(err)
            if matches!(
                err.kind(),
                std::io::ErrorKind::NotFound | std::io::ErrorKind::DirectoryNotEmpty
            ) =>
        {
            let other_runs = std::fs::read_dir(states)
                .into_iter()
                .flatten()
                .flatten()
                .filter(|e| e.path().is_dir())
                .count();
            let left: Vec<String> = std::fs::read_dir(states)
                .into_iter()
                .flatten()
                .flatten()
                .filter(|e| !e.path().is_dir())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect();
            if other_runs == 0 && !left.is_empty() {
                eprintln!(
                    "usf: {} is kept: it holds {} (not the state folder of a run; remove them by hand)",
                    states.display(),
                    left.join(", ")
                );
            }
        }
        Err(err) => eprintln!("usf: cannot remove {}: {err}", states.display()),
    }
}

/// Where a worker leaves the state a checkpoint asked it for, for the coordinator to read.
pub fn worker_file(dir: &Path, scene: u32, trajectory: u64) -> PathBuf {
    dir.join(format!("scene-{scene:02}-traj-{trajectory:06}.state"))
}

fn encode(hash: u64, saved: &[Saved]) -> Vec<u8> {
    let mut body = Vec::new();
    hash.put(&mut body);
    saved.to_vec().put(&mut body);
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&body);
    out.extend_from_slice(&crate::config::fnv1a(&body).to_le_bytes());
    out
}

/// The trajectories of an in-flight file, whatever configuration made it: whether it is
/// whole.
pub fn read(file: &Path) -> Result<Vec<Saved>> {
    let bytes = std::fs::read(file)?;
    let hash = bytes
        .get(MAGIC.len()..MAGIC.len() + 8)
        .map_or(0, |b| u64::from_le_bytes(b.try_into().expect("8 bytes")));
    decode(&bytes, hash)
}

fn decode(bytes: &[u8], hash: u64) -> Result<Vec<Saved>> {
    let Some(rest) = bytes.strip_prefix(MAGIC) else {
        bail!("not a usf in-flight file");
    };
    if rest.len() < 8 {
        bail!("truncated: {} bytes", bytes.len());
    }
    let (body, sum) = rest.split_at(rest.len() - 8);
    if crate::config::fnv1a(body).to_le_bytes() != sum {
        bail!(
            "truncated or corrupt: its checksum does not match its {} bytes",
            bytes.len()
        );
    }
    let mut input = body;
    let made_by = u64::take(&mut input)?;
    if made_by != hash {
        bail!("made by a different configuration");
    }
    let saved = Vec::<Saved>::take(&mut input)?;
    if !input.is_empty() {
        bail!("{} bytes left over", input.len());
    }
    Ok(saved)
}

/// Writes the in-flight trajectories, the file they replace kept as the previous one.
pub fn save(dir: &Path, shard: Option<Shard>, hash: u64, saved: &[Saved]) -> Result<()> {
    crate::atomic::write_keeping(
        &path(dir, shard),
        Some(&previous(dir, shard)),
        &encode(hash, saved),
    )
}

/// The in-flight trajectories of the checkpoint in `dir`: none if there is no such file; a
/// file that does not read is named and set aside for the previous one, or for none.
pub fn load(dir: &Path, shard: Option<Shard>, hash: u64) -> Vec<Saved> {
    for file in [path(dir, shard), previous(dir, shard)] {
        let Ok(bytes) = std::fs::read(&file) else {
            continue;
        };
        match decode(&bytes, hash) {
            Ok(saved) => return saved,
            Err(e) => eprintln!(
                "usf: {}: {e:#}: refused; its trajectories start again from their seeds",
                file.display()
            ),
        }
    }
    Vec::new()
}

/// Removes the in-flight files once the results are written.
pub fn remove(dir: &Path, shard: Option<Shard>) {
    let _ = std::fs::remove_file(path(dir, shard));
    let _ = std::fs::remove_file(previous(dir, shard));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs on two hosts share a folder: a sweep removes the state folder of this host's
    /// dead run, keeps another host's (its pid means nothing here) and a live one's, and
    /// keeps .inflight while they are there.
    #[test]
    fn a_sweep_removes_only_dead_runs_state_folders() {
        let dir = std::env::temp_dir().join(format!("usf-inflight-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let gone = u32::MAX - 5;
        let dead = states_dir(&dir).join(format!("{}.{gone}", crate::atomic::host()));
        let other = states_dir(&dir).join(format!("node-b.{gone}"));
        let mine = run_dir(&dir);
        for d in [&dead, &other, &mine] {
            std::fs::create_dir_all(d).unwrap();
            std::fs::write(d.join("scene-00-traj-000001.state"), b"x").unwrap();
        }
        sweep(&dir);
        assert!(!dead.exists() && other.exists() && mine.exists());
        remove_run_dir(&dir, &mine);
        assert!(!mine.exists() && other.exists());
        std::fs::remove_dir_all(&other).unwrap();
        remove_run_dir(&dir, &mine);
        assert!(!states_dir(&dir).exists(), ".inflight left empty");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn in_flight_files_read_back_and_refuse_damage_and_other_configs() {
        let saved = vec![Saved {
            scene: 2,
            trajectory: 7,
            next: 1234,
            accumulator: vec![1, 2, 3],
            state: vec![9; 40],
        }];
        let bytes = encode(99, &saved);
        assert_eq!(decode(&bytes, 99).unwrap(), saved);
        assert!(decode(&bytes, 98).is_err());
        assert!(decode(&bytes[..bytes.len() - 3], 99).is_err());
        let mut flipped = bytes.clone();
        flipped[MAGIC.len() + 3] ^= 1;
        assert!(decode(&flipped, 99).is_err());
    }
}
