//! The aggregator's state: per-trajectory sufficient statistics built from the blocks as
//! they arrive, checked for gaps, duplicates, non-finite values and unknown senders. It
//! sees records, not processes: the coordinator feeds it and asks for snapshots.

use super::board::{InFlight, SceneProgress, scene_progress};
use super::protocol::{BLOCK_SAMPLES, Block, FORMAT_VERSION, KIND_END, KIND_SAMPLES, KIND_STATE};
use crate::results::{
    LiveEstimates, Partial, SceneRecord, TrajectoryAccumulator, TrajectoryRecord,
};
use crate::scene::Scene;
use crate::trajectory::TrajectoryEnd;
use anyhow::Result;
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
    /// Wall seconds of the longest finished trajectory (the scale a hung one is judged by).
    longest_wall: Option<f64>,
    /// CPU seconds of the costliest finished trajectory (the same, in its worker's CPU).
    longest_cpu: Option<f64>,
    live: LiveEstimates,
}

impl SceneState {
    fn finished(&mut self, trajectory: u64, t: TrajectoryRecord) {
        self.longest_wall = Some(
            self.longest_wall
                .map_or(t.end.wall_seconds, |w| w.max(t.end.wall_seconds)),
        );
        self.longest_cpu = Some(
            self.longest_cpu
                .map_or(t.end.cpu_seconds, |c| c.max(t.end.cpu_seconds)),
        );
        self.record.done.insert(trajectory, t);
    }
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
    /// The record contradicts what its sender's trajectory must be (wrong sampling grid, a
    /// gap, a non-finite sample, a short count, another scene or trajectory than its job,
    /// an end record that does not decode). What arrived of the trajectory is discarded;
    /// the coordinator stops that worker and treats the trajectory as one whose worker died.
    Rejected {
        reason: String,
    },
    /// The record is not from this run's workers (another format version, no token of the
    /// run, a worker index the run never started): dropped, counted, nobody stopped.
    Refused {
        reason: String,
    },
    /// Still queued from a worker the coordinator has stopped or seen die: its trajectory
    /// is being rerun, so this is dropped (counted, not an error).
    Discarded,
    /// The worker saved its trajectory's state before sample `next`, the file's bytes
    /// hashing to `hash`; `accumulator` is the aggregator's statistics of the samples
    /// before it (`crate::state` bytes): the two together continue it.
    State {
        scene: u32,
        trajectory: u64,
        next: u64,
        hash: u64,
        accumulator: Vec<u8>,
    },
}

/// What the coordinator knows of a record's sender.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sender {
    /// No worker of this index was started.
    Unknown,
    /// Its worker died or was stopped.
    Stopped,
    /// A live worker, running (scene, trajectory) or idle.
    Running(Option<(u32, u64)>),
}

/// How many refusal and rejection reasons timing.json keeps (the counts are complete).
const KEEP_REASONS: usize = 50;

/// Transport figures, for timing.json.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Traffic {
    pub blocks: u64,
    pub bytes: u64,
    pub samples: u64,
    pub publish_seconds: f64,
    pub resends: u64,
    /// Records not from this run's workers.
    pub refused: u64,
    /// Records that stopped their worker.
    pub rejected: u64,
    /// Records of stopped workers dropped.
    pub discarded: u64,
    /// The first reasons for refusals and rejections.
    pub reasons: Vec<String>,
}

pub struct Aggregator {
    scenes: Vec<SceneState>,
    token: u64,
    pub traffic: Traffic,
}

impl Aggregator {
    /// The aggregator of a run whose workers sign their records with `token`.
    pub fn new(scenes: &[Scene], token: u64) -> Aggregator {
        Aggregator {
            token,
            scenes: scenes
                .iter()
                .map(|s| SceneState {
                    scene: s.clone(),
                    interval: s.plan().interval,
                    open: BTreeMap::new(),
                    record: SceneRecord::default(),
                    longest_wall: None,
                    longest_cpu: None,
                    live: LiveEstimates::default(),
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

    /// Checks and absorbs one record. Nothing a record says can stop the run: what is not
    /// from this run's workers is refused, what contradicts its sender's trajectory
    /// rejects that trajectory (to be rerun), and both are counted with their reasons.
    pub fn accept(&mut self, b: &Block, sender: Sender) -> Accepted {
        let got = self.check(b, sender);
        match &got {
            Accepted::Refused { reason } => {
                self.traffic.refused += 1;
                self.note(reason);
            }
            Accepted::Rejected { reason } => {
                self.traffic.rejected += 1;
                self.note(reason);
            }
            Accepted::Discarded => self.traffic.discarded += 1,
            _ => {}
        }
        got
    }

    fn note(&mut self, reason: &str) {
        if self.traffic.reasons.len() < KEEP_REASONS {
            self.traffic.reasons.push(reason.to_string());
        }
    }

    fn check(&mut self, b: &Block, sender: Sender) -> Accepted {
        let refuse = |reason: String| Accepted::Refused { reason };
        // The version first: another version may lay the rest out differently.
        if b.version != FORMAT_VERSION {
            return refuse(format!(
                "a record of format {} (this run speaks {FORMAT_VERSION}), claiming worker {}",
                b.version, b.worker
            ));
        }
        if b.token != self.token {
            return refuse(format!(
                "a record without this run's token, claiming worker {}: from a process the run did not start",
                b.worker
            ));
        }
        let expected = match sender {
            Sender::Unknown => {
                return refuse(format!(
                    "a record from worker {}, which this run never started",
                    b.worker
                ));
            }
            Sender::Stopped => return Accepted::Discarded,
            Sender::Running(expected) => expected,
        };
        let reject = |reason: String| Accepted::Rejected {
            reason: format!("worker {}: {reason}", b.worker),
        };
        if expected != Some((b.scene, b.trajectory)) {
            return reject(format!(
                "a record of scene {} trajectory {} while running {}",
                b.scene,
                b.trajectory,
                expected.map_or("nothing".to_string(), |(s, t)| format!(
                    "scene {s} trajectory {t}"
                ))
            ));
        }
        let Some(s) = self.scenes.get_mut(b.scene as usize) else {
            return reject(format!("a record of unknown scene {}", b.scene));
        };
        if b.trajectory >= s.scene.max_trajectories() {
            return reject(format!(
                "scene {} has no trajectory {}",
                s.scene.index, b.trajectory
            ));
        }
        if s.record.done.contains_key(&b.trajectory) || s.record.failed.contains_key(&b.trajectory)
        {
            return reject(format!(
                "a second record set for {} trajectory {}, which has ended",
                s.scene.label(),
                b.trajectory
            ));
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
            return s.reject(b.worker, b.trajectory, reason);
        }
        open.next_sequence += 1;
        self.traffic.blocks += 1;
        self.traffic.bytes += std::mem::size_of::<Block>() as u64;
        match b.kind {
            KIND_SAMPLES => {
                if b.len as usize > BLOCK_SAMPLES {
                    let reason = format!("a block of {} samples (at most {BLOCK_SAMPLES})", b.len);
                    return s.reject(b.worker, b.trajectory, reason);
                }
                if b.first_sample != open.next_sample
                    || b.interval.to_bits() != s.interval.to_bits()
                {
                    let reason = format!(
                        "block starts at sample {} (expected {}) with interval {:e} (expected {:e})",
                        b.first_sample, open.next_sample, b.interval, s.interval
                    );
                    return s.reject(b.worker, b.trajectory, reason);
                }
                if let Some(e) = b.samples().find(|e| !e.is_finite()) {
                    return s.reject(
                        b.worker,
                        b.trajectory,
                        format!("non-finite energy sample {e}"),
                    );
                }
                for e in b.samples() {
                    open.acc.push(e);
                }
                open.next_sample += b.len as u64;
                open.collisions = b.collisions;
                self.traffic.samples += b.len as u64;
                Accepted::Samples
            }
            KIND_END => {
                let end: TrajectoryEnd = match b.end() {
                    Ok(end) => end,
                    Err(e) => {
                        return s.reject(
                            b.worker,
                            b.trajectory,
                            format!("an end record that does not decode: {e:#}"),
                        );
                    }
                };
                if end.scene != b.scene || end.trajectory != b.trajectory {
                    let reason = format!(
                        "an end record naming scene {} trajectory {}",
                        end.scene, end.trajectory
                    );
                    return s.reject(b.worker, b.trajectory, reason);
                }
                let open = s.open.remove(&b.trajectory).expect("present");
                let failed = end.error.is_some();
                if !failed && end.samples != open.next_sample {
                    let reason = format!(
                        "{} samples announced, {} received",
                        end.samples, open.next_sample
                    );
                    return s.reject(b.worker, b.trajectory, reason);
                }
                self.traffic.publish_seconds += b.publish_ns as f64 * 1e-9;
                self.traffic.resends += b.resends as u64;
                if failed {
                    s.record.failed.insert(b.trajectory, end);
                } else {
                    s.finished(b.trajectory, open.acc.finish(end));
                }
                Accepted::End {
                    worker: b.worker,
                    scene: b.scene,
                    trajectory: b.trajectory,
                    failed,
                }
            }
            KIND_STATE => {
                if b.first_sample != open.next_sample {
                    let reason = format!(
                        "a state before sample {} after {} samples",
                        b.first_sample, open.next_sample
                    );
                    return s.reject(b.worker, b.trajectory, reason);
                }
                Accepted::State {
                    scene: b.scene,
                    trajectory: b.trajectory,
                    next: b.first_sample,
                    hash: u64::from_le_bytes(b.data[..8].try_into().expect("8 bytes")),
                    accumulator: crate::state::save(&open.acc),
                }
            }
            other => s.reject(
                b.worker,
                b.trajectory,
                format!("a record of unknown kind {other}"),
            ),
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
                s.finished(trajectory, t.clone());
            } else if let Some(t) = from.failed.get(&trajectory) {
                s.record.failed.insert(trajectory, t.clone());
            }
        }
    }

    /// Opens trajectory `trajectory` of `scene` where a checkpoint left it: `next` samples
    /// received, their statistics `accumulator`; its worker's records continue from there,
    /// numbered from 0.
    pub fn resume(
        &mut self,
        scene: u32,
        trajectory: u64,
        worker: u32,
        next: u64,
        accumulator: &[u8],
    ) -> Result<()> {
        let Some(s) = self.scenes.get_mut(scene as usize) else {
            anyhow::bail!("a saved trajectory of unknown scene {scene}");
        };
        let acc: TrajectoryAccumulator = crate::state::restore(accumulator)?;
        s.open.insert(
            trajectory,
            Open {
                worker,
                acc,
                next_sequence: 0,
                next_sample: next,
                collisions: 0,
            },
        );
        Ok(())
    }

    /// Wall seconds of the longest finished trajectory of `scene`, if any finished.
    pub fn longest_wall(&self, scene: u32) -> Option<f64> {
        self.scenes.get(scene as usize)?.longest_wall
    }

    /// CPU seconds of the costliest finished trajectory of `scene`, if any finished.
    pub fn longest_cpu(&self, scene: u32) -> Option<f64> {
        self.scenes.get(scene as usize)?.longest_cpu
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

    /// Collisions so far of a trajectory in flight.
    pub fn open_collisions(&self, scene: u32, trajectory: u64) -> Option<u64> {
        Some(
            self.scenes
                .get(scene as usize)?
                .open
                .get(&trajectory)?
                .collisions,
        )
    }

    /// Per scene: progress and current estimates, `elapsed` wall seconds into the run (the
    /// time a new point of the history is marked with).
    pub fn snapshot(&mut self, elapsed: f64) -> Vec<SceneProgress> {
        self.scenes
            .iter_mut()
            .map(|s| {
                s.live.update(&s.scene, &s.record, elapsed);
                let open = InFlight {
                    trajectories: s.open.len() as u64,
                    samples: s.open.values().map(|o| o.next_sample).sum(),
                    collisions: s.open.values().map(|o| o.collisions).sum(),
                };
                scene_progress(&s.scene, &s.record, &s.live, open)
            })
            .collect()
    }

    /// The mergeable record of everything finished.
    /// The finished trajectories so far, as a partial (a periodic checkpoint), leaving the
    /// aggregator as it is.
    pub fn partial(&self, name: &str, seed: u64, config_hash: u64) -> Partial {
        let scenes = self.scenes.iter().map(|s| s.scene.clone()).collect();
        let records = self.scenes.iter().map(|s| s.record.clone()).collect();
        Partial::new(name, seed, config_hash, scenes, records)
    }

    pub fn into_partial(self, name: &str, seed: u64, config_hash: u64) -> Partial {
        let (scenes, records) = self.scenes.into_iter().map(|s| (s.scene, s.record)).unzip();
        Partial::new(name, seed, config_hash, scenes, records)
    }
}

impl SceneState {
    fn reject(&mut self, worker: u32, trajectory: u64, reason: String) -> Accepted {
        self.open.remove(&trajectory);
        Accepted::Rejected {
            reason: format!(
                "worker {worker}: {} trajectory {trajectory}: {reason}",
                self.scene.label()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RunConfig;

    const TOKEN: u64 = 0x5eed;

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
        b.token = TOKEN;
        b.kind = KIND_SAMPLES;
        b.interval = interval;
        b.push(scene.energy_reference());
        b
    }

    const RUNNING: Sender = Sender::Running(Some((0, 0)));

    /// A record that contradicts its trajectory rejects that trajectory, not the run; the
    /// interval is compared bit for bit (one ULP off is another sampling grid).
    #[test]
    fn a_wrong_interval_rejects_the_trajectory_only() {
        let s = scenes();
        let mut agg = Aggregator::new(&s, TOKEN);
        let good = s[0].plan().interval;
        let off = f64::from_bits(good.to_bits() - 1);
        let got = agg.accept(&block(&s[0], off), RUNNING);
        let Accepted::Rejected { reason } = got else {
            panic!("accepted a block one ULP off: {got:?}");
        };
        assert!(reason.contains("interval"), "{reason}");
        // The trajectory starts afresh from its rerun, and the scene is unharmed.
        assert_eq!(agg.accept(&block(&s[0], good), RUNNING), Accepted::Samples);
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

    /// Every kind of rogue record: refused (not from the run) or rejected (its sender's
    /// trajectory discarded), counted with its reason, and never averaged in.
    #[test]
    fn rogue_records_are_refused_or_rejected_and_counted() {
        let s = scenes();
        let good = s[0].plan().interval;
        let valid = block(&s[0], good);
        type Case = (&'static str, Block, Sender, &'static str);
        let mut cases: Vec<Case> = Vec::new();
        let mut b = valid;
        b.version = FORMAT_VERSION + 1;
        cases.push(("foreign format version", b, RUNNING, "refused"));
        let mut b = valid;
        b.token ^= 1;
        cases.push(("no run token", b, RUNNING, "refused"));
        cases.push(("unknown worker", valid, Sender::Unknown, "refused"));
        cases.push((
            "left by a stopped worker",
            valid,
            Sender::Stopped,
            "discarded",
        ));
        cases.push((
            "from an idle worker",
            valid,
            Sender::Running(None),
            "rejected",
        ));
        let mut b = valid;
        b.scene = 7;
        cases.push((
            "unknown scene",
            b,
            Sender::Running(Some((7, 0))),
            "rejected",
        ));
        let mut b = valid;
        b.trajectory = 1 << 40;
        cases.push((
            "unknown trajectory",
            b,
            Sender::Running(Some((0, 1 << 40))),
            "rejected",
        ));
        let mut b = valid;
        b.sequence = 1;
        cases.push(("a gap in the sequence", b, RUNNING, "rejected"));
        let mut b = valid;
        b.push(f64::NAN);
        cases.push(("a non-finite sample", b, RUNNING, "rejected"));
        let mut b = valid;
        b.kind = 9;
        cases.push(("an unknown kind", b, RUNNING, "rejected"));
        let mut b = valid;
        b.kind = KIND_END;
        b.len = 3;
        b.data[..3].copy_from_slice(&[0xff, 0xff, 0xff]);
        cases.push(("an end record that does not decode", b, RUNNING, "rejected"));
        let mut agg = Aggregator::new(&s, TOKEN);
        let (mut refused, mut rejected, mut discarded) = (0, 0, 0);
        for (what, b, sender, want) in &cases {
            let got = agg.accept(b, *sender);
            let kind = match &got {
                Accepted::Refused { .. } => "refused",
                Accepted::Rejected { .. } => "rejected",
                Accepted::Discarded => "discarded",
                other => panic!("{what}: accepted as {other:?}"),
            };
            println!("{what}: {kind} ({got:?})");
            assert_eq!(kind, *want, "{what}");
            match kind {
                "refused" => refused += 1,
                "rejected" => rejected += 1,
                _ => discarded += 1,
            }
        }
        // A duplicate: the same first block twice.
        assert_eq!(agg.accept(&valid, RUNNING), Accepted::Samples);
        let dup = agg.accept(&valid, RUNNING);
        println!("a duplicated block: {dup:?}");
        assert!(matches!(dup, Accepted::Rejected { .. }));
        rejected += 1;
        let t = &agg.traffic;
        println!(
            "counted: {} refused, {} rejected, {} discarded; {} samples averaged",
            t.refused, t.rejected, t.discarded, t.samples
        );
        assert_eq!(
            (t.refused, t.rejected, t.discarded),
            (refused, rejected, discarded)
        );
        assert_eq!(t.reasons.len() as u64, refused + rejected);
        // Only the one valid block reached a trajectory, and that trajectory was then
        // discarded by the duplicate: nothing is averaged in.
        assert_eq!(t.samples, 1);
        let p = agg.into_partial("t", 1, 0);
        assert!(p.records[0].done.is_empty() && p.records[0].failed.is_empty());
    }
}
