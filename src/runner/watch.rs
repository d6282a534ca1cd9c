//! A run split into shards, watched as one: the shards of a Slurm array run on other nodes,
//! out of reach of this node's shared memory, but each writes its checkpoint (every
//! `checkpoint_every`) and at its end its partial into the shared results folder. Merging the
//! newest of each, exactly as `usf merge` does, gives the board the whole run would show —
//! live aggregation across nodes through the cluster's own file system.
//!
//! Per shard I of K: its finished partial `shard-I-of-K.postcard` if it is there, else its
//! checkpoint (or the one before, if the newest does not read), else nothing yet. Trajectories
//! in flight count towards progress (their sample counts from the in-flight checkpoint);
//! the estimates, as on a live board, count finished trajectories only.

use super::board::{BOARD_FORMAT, Snapshot};
use super::board::{InFlight, scene_progress};
use super::shard::Shard;
use super::{checkpoint, inflight};
use crate::results::{LiveEstimates, Partial};
use anyhow::{Result, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What one shard has left in the folder.
#[derive(Clone, Debug, PartialEq)]
pub enum ShardFile {
    Finished(PathBuf),
    Checkpoint(PathBuf),
    Missing,
}

/// The shards' files in `dir`, by shard index (1-based); the count K from their names.
pub fn shard_files(dir: &Path) -> Result<(u32, Vec<ShardFile>)> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("cannot read the shards' folder {}: {e}", dir.display()))?;
    let mut count = None;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if let Some(k) = shard_count(&name) {
            if count.is_some_and(|c| c != k) {
                bail!(
                    "{} holds shards of different splits ({} and {k}): one run's shards per folder",
                    dir.display(),
                    count.unwrap_or(0)
                );
            }
            count = Some(k);
        }
    }
    let Some(count) = count else {
        bail!(
            "{} holds no shard files (shard-I-of-K.postcard or checkpoint-shard-I-of-K.postcard): is it the shards' --out folder, and has a shard checkpointed yet?",
            dir.display()
        );
    };
    let files = (1..=count)
        .map(|index| {
            let shard = Shard { index, count };
            let finished = dir.join(format!("{}.postcard", shard.tag()));
            let newest = checkpoint::path(dir, Some(shard));
            let previous = checkpoint::previous(dir, Some(shard));
            if finished.exists() {
                ShardFile::Finished(finished)
            } else if newest.exists() {
                ShardFile::Checkpoint(newest)
            } else if previous.exists() {
                ShardFile::Checkpoint(previous)
            } else {
                ShardFile::Missing
            }
        })
        .collect();
    Ok((count, files))
}

/// K of "shard-I-of-K.postcard" or "checkpoint-shard-I-of-K(.prev).postcard".
fn shard_count(name: &str) -> Option<u32> {
    let rest = name.strip_prefix("checkpoint-").unwrap_or(name);
    let rest = rest.strip_prefix("shard-")?;
    let (_, k) = rest.split_once("-of-")?;
    let k = k
        .strip_suffix(".prev.postcard")
        .or_else(|| k.strip_suffix(".postcard"))?;
    k.parse().ok()
}

/// Follows one folder of shards: the merged board, and each scene's history as new
/// checkpoints land (from when the watch began: checkpoints keep no history).
pub struct ShardWatch {
    dir: PathBuf,
    began: Instant,
    live: BTreeMap<u32, LiveEstimates>,
    first_progress: Option<f64>,
}

impl ShardWatch {
    pub fn new(dir: &Path) -> ShardWatch {
        ShardWatch {
            dir: dir.to_path_buf(),
            began: Instant::now(),
            live: BTreeMap::new(),
            first_progress: None,
        }
    }

    /// The folder's shards merged into one board now.
    pub fn snapshot(&mut self) -> Result<Snapshot> {
        let (count, files) = shard_files(&self.dir)?;
        let mut merged: Option<Partial> = None;
        let mut read = 0;
        let mut finished = 0;
        let mut paths = Vec::new();
        let mut unreadable = Vec::new();
        for f in &files {
            let path = match f {
                ShardFile::Finished(p) => {
                    finished += 1;
                    p
                }
                ShardFile::Checkpoint(p) => p,
                ShardFile::Missing => continue,
            };
            // Checkpoints are replaced by atomic renames, so one reads whole or not at all;
            // one that does not read (damaged) is left out this time, and said.
            let Ok(p) = Partial::read(path) else {
                unreadable.push(path.display().to_string());
                continue;
            };
            read += 1;
            paths.push(path.clone());
            merged = Some(match merged {
                None => p,
                Some(m) => {
                    if p.config_hash != m.config_hash || p.seed != m.seed {
                        bail!(
                            "{} belongs to another run (config hash {:016x}) than {} ({:016x})",
                            path.display(),
                            p.config_hash,
                            paths[0].display(),
                            m.config_hash
                        );
                    }
                    m.merge(p)?
                }
            });
        }
        let Some(merged) = merged else {
            bail!(
                "no shard in {} has written a checkpoint yet ({count} shards expected)",
                self.dir.display()
            );
        };
        let mut open: BTreeMap<u32, InFlight> = BTreeMap::new();
        for (k, f) in files.iter().enumerate() {
            if let ShardFile::Checkpoint(_) = f {
                let shard = Shard {
                    index: k as u32 + 1,
                    count,
                };
                let saved = inflight::read(&inflight::path(&self.dir, Some(shard)))
                    .or_else(|_| {
                        inflight::read(
                            &checkpoint::path(&self.dir, Some(shard))
                                .with_extension("inflight.prev.postcard"),
                        )
                    })
                    .unwrap_or_default();
                for s in saved {
                    let o = open.entry(s.scene).or_default();
                    o.trajectories += 1;
                    o.samples += s.next;
                }
            }
        }
        let watched = self.began.elapsed().as_secs_f64();
        let scenes: Vec<_> = merged
            .scenes
            .iter()
            .zip(&merged.records)
            .map(|(scene, rec)| {
                let live = self.live.entry(scene.index).or_default();
                live.update(scene, rec, watched);
                let o = open.get(&scene.index).copied().unwrap_or_default();
                scene_progress(scene, rec, live, o)
            })
            .collect();
        let (done, total) = scenes.iter().fold((0u64, 0u64), |(d, t), s| {
            (d + s.samples, t + s.samples_total)
        });
        let progress = if total > 0 {
            done as f64 / total as f64
        } else {
            1.0
        };
        // The rate seen while watching, the only clock the folder gives.
        let p0 = *self.first_progress.get_or_insert(progress);
        let eta =
            (progress > p0 && watched > 0.0).then(|| watched * (1.0 - progress) / (progress - p0));
        Ok(Snapshot {
            format: BOARD_FORMAT,
            usf: env!("CARGO_PKG_VERSION").into(),
            run: self.dir.display().to_string(),
            name: merged.name.clone(),
            elapsed_seconds: watched,
            workers: count as usize,
            progress,
            eta_seconds: eta,
            scenes,
            worker_states: Vec::new(),
            restarts: 0,
            source: Some(format!(
                "shards: {read} of {count} read ({finished} finished){}, watched for {watched:.0} s",
                if unreadable.is_empty() {
                    String::new()
                } else {
                    format!(", unreadable: {}", unreadable.join(", "))
                }
            )),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_file_names_give_their_count() {
        assert_eq!(shard_count("shard-2-of-4.postcard"), Some(4));
        assert_eq!(shard_count("checkpoint-shard-1-of-3.postcard"), Some(3));
        assert_eq!(
            shard_count("checkpoint-shard-1-of-3.prev.postcard"),
            Some(3)
        );
        assert_eq!(
            shard_count("checkpoint-shard-1-of-3.inflight.postcard"),
            None
        );
        assert_eq!(shard_count("partial.postcard"), None);
        assert_eq!(shard_count("checkpoint.postcard"), None);
    }
}
