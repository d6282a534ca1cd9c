//! The aggregator's state: per-trajectory sufficient statistics built from the blocks as
//! they arrive, checked for gaps, duplicates, non-finite values and unknown senders. It
//! sees records, not processes: the coordinator feeds it and asks for snapshots.

use super::protocol::{Block, FORMAT_VERSION, KIND_END, KIND_SAMPLES};
use crate::results::{Partial, SceneRecord, TrajectoryAccumulator};
use crate::scene::Scene;
use crate::stats::{Ensemble, Estimate, SeriesStats};
use crate::trajectory::TrajectoryEnd;
use anyhow::{Result, bail};
use serde::Serialize;
use std::collections::BTreeMap;

/// A trajectory whose blocks are arriving.
struct Open {
    worker: u32,
    acc: TrajectoryAccumulator,
    next_sequence: u64,
    next_sample: u64,
    collisions: u64,
}

/// Everything received so far for one scene.
struct SceneState {
    scene: Scene,
    interval: f64,
    open: BTreeMap<u64, Open>,
    record: SceneRecord,
    /// Samples each trajectory delivers.
    samples_expected: u64,
}

/// What the aggregator learned from one record.
#[derive(Debug, PartialEq)]
pub enum Accepted {
    Samples,
    /// A trajectory ended (successfully or not); acknowledge it to `worker`.
    End {
        worker: u32,
        scene: u32,
        trajectory: u64,
        failed: bool,
    },
    /// The record contradicts what its trajectory must be (wrong sampling grid, a gap, a
    /// non-finite sample, a short count). What arrived of the trajectory is discarded; the
    /// coordinator stops its worker and treats the trajectory as one whose worker died.
    Rejected {
        reason: String,
    },
}

/// Transport figures, for timing.json.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Traffic {
    pub blocks: u64,
    pub bytes: u64,
    pub samples: u64,
    pub publish_seconds: f64,
    pub resends: u64,
}

pub struct Aggregator {
    scenes: Vec<SceneState>,
    pub traffic: Traffic,
}

impl Aggregator {
    pub fn new(scenes: &[Scene]) -> Aggregator {
        Aggregator {
            scenes: scenes
                .iter()
                .map(|s| SceneState {
                    scene: s.clone(),
                    interval: s.plan().interval,
                    open: BTreeMap::new(),
                    record: SceneRecord::default(),
                    samples_expected: s.plan().samples,
                })
                .collect(),
            traffic: Traffic::default(),
        }
    }

    /// Forgets a trajectory in flight (its worker died; it will be rerun from its seed).
    pub fn discard(&mut self, scene: u32, trajectory: u64) {
        if let Some(s) = self.scenes.get_mut(scene as usize) {
            s.open.remove(&trajectory);
        }
    }

    /// Checks and absorbs one record from `worker` that the coordinator expected to run
    /// (scene, trajectory). Any inconsistency is an error: the run cannot be trusted.
    pub fn accept(&mut self, b: &Block, expected: Option<(u32, u64)>) -> Result<Accepted> {
        if b.version != FORMAT_VERSION {
            bail!(
                "record format {} from worker {}, expected {FORMAT_VERSION}",
                b.version,
                b.worker
            );
        }
        if expected != Some((b.scene, b.trajectory)) {
            bail!(
                "worker {} sent scene {} trajectory {}, but was running {:?}",
                b.worker,
                b.scene,
                b.trajectory,
                expected
            );
        }
        let s = self
            .scenes
            .get_mut(b.scene as usize)
            .ok_or_else(|| anyhow::anyhow!("record for unknown scene {}", b.scene))?;
        if b.trajectory >= s.scene.max_trajectories() {
            bail!("scene {} has no trajectory {}", s.scene.index, b.trajectory);
        }
        if s.record.done.contains_key(&b.trajectory) || s.record.failed.contains_key(&b.trajectory)
        {
            bail!(
                "duplicate records for {} trajectory {}",
                s.scene.label(),
                b.trajectory
            );
        }
        let open = s.open.entry(b.trajectory).or_insert_with(|| Open {
            worker: b.worker,
            acc: TrajectoryAccumulator::new(&s.scene),
            next_sequence: 0,
            next_sample: 0,
            collisions: 0,
        });
        if open.worker != b.worker || b.sequence != open.next_sequence {
            let reason = format!(
                "record {} from worker {} where record {} from worker {} was due (lost or duplicated data)",
                b.sequence, b.worker, open.next_sequence, open.worker
            );
            return Ok(s.reject(b.trajectory, reason));
        }
        open.next_sequence += 1;
        self.traffic.blocks += 1;
        self.traffic.bytes += std::mem::size_of::<Block>() as u64;
        match b.kind {
            KIND_SAMPLES => {
                if b.first_sample != open.next_sample
                    || b.interval.to_bits() != s.interval.to_bits()
                {
                    let reason = format!(
                        "block starts at sample {} (expected {}) with interval {:e} (expected {:e})",
                        b.first_sample, open.next_sample, b.interval, s.interval
                    );
                    return Ok(s.reject(b.trajectory, reason));
                }
                if let Some(e) = b.samples().find(|e| !e.is_finite()) {
                    return Ok(s.reject(b.trajectory, format!("non-finite energy sample {e}")));
                }
                for e in b.samples() {
                    open.acc.push(e);
                }
                open.next_sample += b.len as u64;
                open.collisions = b.collisions;
                self.traffic.samples += b.len as u64;
                Ok(Accepted::Samples)
            }
            KIND_END => {
                let end: TrajectoryEnd = b.end()?;
                self.traffic.publish_seconds += b.publish_ns as f64 * 1e-9;
                self.traffic.resends += b.resends as u64;
                let open = s.open.remove(&b.trajectory).expect("present");
                if end.scene != b.scene || end.trajectory != b.trajectory {
                    bail!("end record names another trajectory");
                }
                let failed = end.error.is_some();
                if !failed && end.samples != open.next_sample {
                    let reason = format!(
                        "{} samples announced, {} received",
                        end.samples, open.next_sample
                    );
                    return Ok(s.reject(b.trajectory, reason));
                }
                if failed {
                    s.record.failed.insert(b.trajectory, end);
                } else {
                    s.record.done.insert(b.trajectory, open.acc.finish(end));
                }
                Ok(Accepted::End {
                    worker: b.worker,
                    scene: b.scene,
                    trajectory: b.trajectory,
                    failed,
                })
            }
            other => bail!("unknown record kind {other} from worker {}", b.worker),
        }
    }

    /// Records trajectory `trajectory` of `scene` as failed without an end record of its own
    /// (its worker died too often, or kept sending what could not be accepted).
    pub fn fail(&mut self, scene: u32, trajectory: u64, reason: String) {
        if let Some(s) = self.scenes.get_mut(scene as usize) {
            s.open.remove(&trajectory);
            s.record.failed.insert(
                trajectory,
                TrajectoryEnd {
                    scene,
                    trajectory,
                    error: Some(format!(
                        "{}: trajectory {trajectory}: {reason}",
                        s.scene.label()
                    )),
                    ..TrajectoryEnd::default()
                },
            );
        }
    }

    /// Takes in what an earlier, interrupted run finished of trajectory `trajectory`.
    pub fn restore(&mut self, scene: u32, trajectory: u64, from: &SceneRecord) {
        if let Some(s) = self.scenes.get_mut(scene as usize) {
            if let Some(t) = from.done.get(&trajectory) {
                s.record.done.insert(trajectory, t.clone());
            } else if let Some(t) = from.failed.get(&trajectory) {
                s.record.failed.insert(trajectory, t.clone());
            }
        }
    }

    /// Trajectories ended for good (finished or failed), over all scenes.
    pub fn finished(&self) -> usize {
        self.scenes
            .iter()
            .map(|s| s.record.done.len() + s.record.failed.len())
            .sum()
    }

    /// Whether scene `scene`'s finished trajectories reach its target accuracy.
    pub fn target_reached(&self, scene: &Scene) -> bool {
        crate::results::target_reached(scene, &self.scenes[scene.index as usize].record)
    }

    /// Per scene: progress and current estimates.
    pub fn snapshot(&self) -> Vec<SceneProgress> {
        self.scenes
            .iter()
            .map(|s| {
                let units: Vec<SeriesStats> = s.record.units().cloned().collect();
                let n_eps2 = Ensemble::new(&units, s.scene.particles, 1.0)
                    .ok()
                    .map(|e| e.n_eps2);
                let open_samples: u64 = s.open.values().map(|o| o.next_sample).sum();
                let done_samples: u64 = s.record.units().map(|u| u.count).sum();
                let collisions = s
                    .record
                    .done
                    .values()
                    .map(|t| t.end.collisions)
                    .sum::<u64>()
                    + s.record.failed.values().map(|t| t.collisions).sum::<u64>()
                    + s.open.values().map(|o| o.collisions).sum::<u64>();
                // A scene with a target plans whole rounds as far as it has got.
                let started = (s.record.done.len() + s.record.failed.len() + s.open.len()) as u64;
                let round = s.scene.trajectories;
                let planned = match s.scene.target {
                    Some(_) => started.div_ceil(round).max(1) * round,
                    None => round,
                };
                SceneProgress {
                    index: s.scene.index,
                    label: s.scene.label(),
                    trajectories: planned,
                    done: s.record.done.len() as u64,
                    failed: s.record.failed.len() as u64,
                    running: s.open.len() as u64,
                    samples: done_samples + open_samples,
                    samples_total: s.samples_expected * planned,
                    collisions,
                    n_eps2,
                }
            })
            .collect()
    }

    /// The mergeable record of everything finished.
    pub fn into_partial(self, name: &str, seed: u64, config_hash: u64) -> Partial {
        let (scenes, records) = self.scenes.into_iter().map(|s| (s.scene, s.record)).unzip();
        Partial::new(name, seed, config_hash, scenes, records)
    }
}

impl SceneState {
    fn reject(&mut self, trajectory: u64, reason: String) -> Accepted {
        self.open.remove(&trajectory);
        Accepted::Rejected {
            reason: format!("{} trajectory {trajectory}: {reason}", self.scene.label()),
        }
    }
}

/// One scene's line in a snapshot.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct SceneProgress {
    pub index: u32,
    pub label: String,
    pub trajectories: u64,
    pub done: u64,
    pub failed: u64,
    pub running: u64,
    pub samples: u64,
    pub samples_total: u64,
    pub collisions: u64,
    #[serde(rename = "N_eps2")]
    pub n_eps2: Option<Estimate>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RunConfig;

    fn scenes() -> Vec<Scene> {
        RunConfig::from_toml(
            "name = \"t\"\nseed = 1\n[[scene]]\nmodel = \"langevin\"\nalpha = 0.75",
        )
        .unwrap()
        .scenes()
        .unwrap()
    }

    fn block(scene: &Scene, interval: f64) -> Block {
        let mut b = Block::EMPTY;
        b.kind = KIND_SAMPLES;
        b.interval = interval;
        b.push(scene.energy_reference());
        b
    }

    /// A record that contradicts its trajectory rejects that trajectory, not the run; the
    /// interval is compared bit for bit (one ULP off is another sampling grid).
    #[test]
    fn a_wrong_interval_rejects_the_trajectory_only() {
        let s = scenes();
        let mut agg = Aggregator::new(&s);
        let good = s[0].plan().interval;
        let off = f64::from_bits(good.to_bits() - 1);
        let got = agg.accept(&block(&s[0], off), Some((0, 0))).unwrap();
        let Accepted::Rejected { reason } = got else {
            panic!("accepted a block one ULP off: {got:?}");
        };
        assert!(reason.contains("interval"), "{reason}");
        // The trajectory starts afresh from its rerun, and the scene is unharmed.
        assert_eq!(
            agg.accept(&block(&s[0], good), Some((0, 0))).unwrap(),
            Accepted::Samples
        );
        agg.fail(0, 1, "gave up".into());
        let p = agg.into_partial("t", 1, 0);
        assert!(
            p.records[0].failed[&1]
                .error
                .as_ref()
                .unwrap()
                .contains("gave up")
        );
    }
}
