//! What a run knows of its trajectories: which run next ([`Schedule`]), what has arrived of
//! them ([`Aggregator`]), the states saved of those in flight, and how often each was
//! attempted. The coordinator's loop and its duties change them only through here, so that
//! a job handed out, ended or lost is decided in one place.

use super::aggregator::Aggregator;
use super::inflight::Saved;
use super::pool::Next;
use super::schedule::Schedule;
use super::{Job, Order};
use crate::scene::Scene;
use std::collections::HashMap;

/// How often a dead worker's trajectory is retried before the run gives up.
pub const MAX_ATTEMPTS: u32 = 3;

pub struct Ledger {
    pub scenes: Vec<Scene>,
    pub schedule: Schedule,
    pub agg: Aggregator,
    /// The latest saved state of each trajectory in flight (or of one whose worker died
    /// since: its rerun continues from it).
    pub saves: HashMap<Job, Saved>,
    /// Attempts at each trajectory that was lost at least once (1 for the others).
    attempts: HashMap<Job, u32>,
}

impl Ledger {
    pub fn new(scenes: &[Scene], shard: Option<super::shard::Shard>, token: u64) -> Ledger {
        let mut schedule = Schedule::new(scenes);
        if let Some(shard) = shard {
            schedule.keep_shard(shard);
        }
        Ledger {
            scenes: scenes.to_vec(),
            schedule,
            agg: Aggregator::new(scenes, token),
            saves: HashMap::new(),
            attempts: HashMap::new(),
        }
    }

    /// The next job for worker `worker`: from its saved state if a checkpoint saved it
    /// mid-way (the aggregator's view of it restored first), else from its seed; when none
    /// is left, whether one can still come.
    pub fn next(&mut self, worker: u32) -> Next {
        let Some(job) = self.schedule.next_job() else {
            return if self.schedule.may_grow() {
                Next::Wait
            } else {
                Next::Leave
            };
        };
        let order = match self.saves.get(&job) {
            Some(saved) => match self.agg.resume(
                job.scene,
                job.trajectory,
                worker,
                saved.next,
                &saved.accumulator,
            ) {
                Ok(()) => Order::Resume(job, saved.state.clone()),
                Err(e) => {
                    eprintln!(
                        "usf: scene {} trajectory {}: its saved state does not read ({e:#}); it starts again from its seed",
                        job.scene, job.trajectory
                    );
                    self.saves.remove(&job);
                    Order::Run(job)
                }
            },
            None => Order::Run(job),
        };
        Next::Run(job, order)
    }

    /// Trajectory `job` ended for good (finished or failed): the next round of its scene
    /// may be decided.
    pub fn ended(&mut self, job: Job) {
        let sc = &self.scenes[job.scene as usize];
        let agg = &self.agg;
        self.schedule.ended(job.scene, || agg.target_reached(sc));
    }

    /// Trajectory `job` finished: its saved state has served.
    pub fn finished(&mut self, job: Job) {
        self.saves.remove(&job);
        self.ended(job);
    }

    /// Trajectory `job` lost its worker, for `why`: it starts afresh from its seed (what it
    /// sent that is still queued is skipped, as coming from a dead worker), or, after
    /// [`MAX_ATTEMPTS`], is recorded as failed.
    pub fn lost(&mut self, job: Job, why: &str) {
        self.agg.discard(job.scene, job.trajectory);
        let label = self.scenes[job.scene as usize].label();
        let n = self.attempts.entry(job).or_insert(1);
        *n += 1;
        if *n > MAX_ATTEMPTS {
            eprintln!(
                "usf: {label} trajectory {}: {why}, on attempt {MAX_ATTEMPTS} of {MAX_ATTEMPTS}: recorded as failed",
                job.trajectory
            );
            self.agg.fail(
                job.scene,
                job.trajectory,
                format!("not completed in {MAX_ATTEMPTS} attempts; the last: {why}"),
            );
            self.ended(job);
        } else {
            eprintln!(
                "usf: {label} trajectory {}: {why}; rerunning it",
                job.trajectory
            );
            self.schedule.retry(job);
        }
    }

    /// Which attempt at `job` this is.
    pub fn attempt(&self, job: Job) -> u32 {
        self.attempts.get(&job).copied().unwrap_or(1)
    }

    /// The states saved of the trajectories in flight, for a checkpoint.
    pub fn inflight(&self) -> Vec<Saved> {
        self.saves.values().cloned().collect()
    }
}
