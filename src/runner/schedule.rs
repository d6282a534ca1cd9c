//! Which trajectories run, and in what order: every trajectory of a scene with a fixed number
//! of them, or rounds of trajectories for a scene with a target accuracy, each next round
//! issued only when the previous ones have all ended and fall short of the target. The
//! decision looks only at finished rounds, in trajectory order, so the set of trajectories a
//! scene runs — and its results — do not depend on the number of workers or their timing.

use super::Job;
use crate::scene::Scene;
use std::collections::VecDeque;

struct SceneRounds {
    round: u64,
    max: u64,
    issued: u64,
    ended: u64,
    /// More rounds may follow (a target not yet decided).
    open: bool,
}

pub struct Schedule {
    queue: VecDeque<Job>,
    scenes: Vec<SceneRounds>,
}

impl Schedule {
    /// The first round of every scene (all of a scene without a target), in scene order.
    pub fn new(scenes: &[Scene]) -> Schedule {
        let mut s = Schedule {
            queue: VecDeque::new(),
            scenes: scenes
                .iter()
                .map(|sc| SceneRounds {
                    round: sc.trajectories,
                    max: sc.max_trajectories(),
                    issued: 0,
                    ended: 0,
                    open: sc.target.is_some() && sc.trajectories < sc.max_trajectories(),
                })
                .collect(),
        };
        for k in 0..scenes.len() {
            s.issue_round(k);
        }
        s
    }

    fn issue_round(&mut self, k: usize) {
        let sc = &mut self.scenes[k];
        let next = (sc.issued + sc.round).min(sc.max);
        self.queue.extend((sc.issued..next).map(|trajectory| Job {
            scene: k as u32,
            trajectory,
        }));
        sc.issued = next;
    }

    /// Keeps only the trajectories of `shard` (for scenes without a target, all of which
    /// are issued at the start); the others count as ended.
    pub fn keep_shard(&mut self, shard: super::shard::Shard) {
        let totals: Vec<u64> = self.scenes.iter().map(|s| s.issued).collect();
        let mut dropped = vec![0u64; self.scenes.len()];
        self.queue.retain(|j| {
            let keep = shard.owns(j.trajectory, totals[j.scene as usize]);
            if !keep {
                dropped[j.scene as usize] += 1;
            }
            keep
        });
        for (s, d) in self.scenes.iter_mut().zip(dropped) {
            s.ended += d;
        }
    }

    /// The most trajectories the run can hold at once.
    pub fn most_parallel(&self) -> usize {
        self.queue.len()
    }

    pub fn next_job(&mut self) -> Option<Job> {
        self.queue.pop_front()
    }

    /// A job to run again (its worker died): first in line.
    pub fn retry(&mut self, job: Job) {
        self.queue.push_front(job);
    }

    pub fn has_queued(&self) -> bool {
        !self.queue.is_empty()
    }

    /// Trajectory of scene `scene` ended for good (finished or failed). When that completes
    /// the rounds issued for a scene with a target, `reached()` — asked of the finished
    /// records only — decides whether another round runs.
    pub fn ended(&mut self, scene: u32, reached: impl FnOnce() -> bool) {
        let k = scene as usize;
        let sc = &mut self.scenes[k];
        sc.ended += 1;
        if sc.open && sc.ended == sc.issued {
            if reached() {
                sc.open = false;
            } else {
                self.issue_round(k);
                let sc = &mut self.scenes[k];
                sc.open = sc.issued < sc.max;
            }
        }
    }

    /// A trajectory that an earlier, interrupted run of the same config finished: taken out
    /// of the queue and ended. Restored in trajectory order per scene, the rounds and the
    /// target decisions come out as in an uninterrupted run. False if it was never issued.
    pub fn restore(&mut self, job: Job, reached: impl FnOnce() -> bool) -> bool {
        let Some(pos) = self.queue.iter().position(|j| *j == job) else {
            return false;
        };
        self.queue.remove(pos);
        self.ended(job.scene, reached);
        true
    }

    /// Jobs may still be issued: a worker without one should wait rather than exit.
    pub fn may_grow(&self) -> bool {
        self.scenes.iter().any(|s| s.open)
    }

    /// Every issued trajectory has ended and no round is pending.
    pub fn is_complete(&self) -> bool {
        self.queue.is_empty() && self.scenes.iter().all(|s| s.ended == s.issued)
    }

    /// Trajectories issued but not yet ended.
    pub fn outstanding(&self) -> u64 {
        self.scenes.iter().map(|s| s.issued - s.ended).sum()
    }
}
