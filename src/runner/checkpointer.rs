//! The periodic checkpoint, a duty of the coordinator's loop, and the stop before
//! `--max-hours` that it also decides.

use super::duties::Duty;
use super::ending::Ending;
use super::inflight::Saved;
use super::live::Live;
use super::plan::RunPlan;
use super::shard::Shard;
use super::{Job, Order};
use crate::results::Partial;
use anyhow::Result;
use serde_json::json;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The least a checkpoint waits for the states of the trajectories in flight. It waits as
/// long as a sample takes (a state is saved before the next sample, or the next step of a
/// warm-up), up to one checkpoint interval: a state slower than that is taken at the next
/// checkpoint; one whose worker dies or is found hung is answered by its death.
const ASK_FLOOR: Duration = Duration::from_secs(2);

/// The states asked for and how long they are waited for: one checkpoint interval
/// ([`ASK_FLOOR`] at least) for a periodic checkpoint; until a stop's last moment, however
/// long a sample takes, for a `--max-hours` stop.
struct Asks {
    every: Option<Duration>,
    /// The jobs asked for their states, still to answer, and until when they are waited for.
    asked: Option<(Instant, std::collections::HashSet<Job>)>,
    /// A `--max-hours` stop's last moment to wait for states.
    stop: Option<Instant>,
}

impl Asks {
    fn new(every: Option<Duration>) -> Asks {
        Asks {
            every,
            asked: None,
            stop: None,
        }
    }

    fn asking(&self) -> bool {
        self.asked.is_some()
    }

    /// The coordinator asked these jobs for their states: they are waited for up to one
    /// checkpoint interval ([`ASK_FLOOR`] at least), or during a stop until its
    /// [`Asks::cap`], however long a sample takes.
    fn ask(&mut self, jobs: Vec<Job>) {
        let wait = self.every.map_or(ASK_FLOOR, |e| e.max(ASK_FLOOR));
        let until = self.stop.unwrap_or_else(|| Instant::now() + wait);
        self.asked = Some((until, jobs.into_iter().collect()));
    }

    /// A stop: states are waited for until `until`, the time left less the write's. A
    /// periodic ask under way is dropped (its answers still count), so that the stop asks
    /// every trajectory in flight, those started since included.
    fn cap(&mut self, until: Instant) {
        self.stop = Some(until);
        self.asked = None;
    }

    /// A job answered, or ended, or lost its worker: nothing more to wait for from it.
    fn answered(&mut self, job: Job) {
        if let Some((_, waiting)) = self.asked.as_mut() {
            waiting.remove(&job);
        }
    }

    /// Every job asked has answered (or the wait is over): time to write.
    fn answered_all(&self) -> bool {
        self.asked
            .as_ref()
            .is_some_and(|(until, waiting)| waiting.is_empty() || Instant::now() >= *until)
    }
}

/// When a `--max-hours` stop stops waiting for states: at the hours' end less the time to
/// write the checkpoint (twice the longest periodic write, at least a second), but never
/// sooner than [`ASK_FLOOR`] after the ask.
fn stop_by(wall: Instant, hours: f64, longest_write: f64) -> Instant {
    let end = wall + Duration::from_secs_f64(hours * 3600.0);
    let margin = Duration::from_secs_f64((2.0 * longest_write).max(1.0));
    end.checked_sub(margin)
        .unwrap_or(end)
        .max(Instant::now() + ASK_FLOOR)
}

/// The periodic checkpoint: every `every` of the run on the monotonic clock, each worker is
/// asked for its trajectory's state (it saves it before its next sample), and once they
/// are in, the finished trajectories and those states are written by a thread of its own,
/// so that the coordinator goes on draining the workers' streams while the files are
/// synced (a write still going when the next is due delays that one; one ending with an
/// error is reported and the run goes on).
pub struct Checkpointer {
    every: Option<Duration>,
    last: Instant,
    writing: Option<std::thread::JoinHandle<Result<(u64, f64)>>>,
    asks: Asks,
    /// Failed writes since the last that succeeded: the first is reported, then the
    /// recovery.
    failing: u32,
    /// Written checkpoints: how many, their seconds (encoding and write), the longest,
    /// the last one's bytes (timing.json's `checkpoints`).
    written: u32,
    seconds: f64,
    longest: f64,
    bytes: u64,
    /// Seconds the coordinator itself spent copying the records (what it stalls for).
    stall: f64,
    /// When the run's clock started, and how long it may last (`--max-hours` less the share
    /// left for stopping, and the hours themselves).
    wall: Instant,
    deadline: Option<Duration>,
    max_hours: f64,
    /// Where, and of which run, the checkpoints are.
    dir: PathBuf,
    shard: Option<Shard>,
    hash: u64,
    name: String,
    seed: u64,
}

impl Checkpointer {
    pub fn new(plan: &RunPlan, wall: Instant) -> Checkpointer {
        Checkpointer {
            every: plan.checkpoint_every,
            last: Instant::now(),
            writing: None,
            asks: Asks::new(plan.checkpoint_every),
            failing: 0,
            written: 0,
            seconds: 0.0,
            longest: 0.0,
            bytes: 0,
            stall: 0.0,
            wall,
            deadline: plan.deadline,
            max_hours: plan.opts.max_hours.unwrap_or_default(),
            dir: plan.out_dir.clone(),
            shard: plan.shard(),
            hash: plan.hash,
            name: plan.cfg.name.clone(),
            seed: plan.cfg.seed,
        }
    }

    /// A checkpoint is due: its interval is over and the one before is written.
    fn due(&self) -> bool {
        self.every.is_some_and(|every| self.last.elapsed() >= every)
            && self.writing.as_ref().is_none_or(|w| w.is_finished())
            && !self.asks.asking()
    }

    fn write(&mut self, finished: Partial, inflight: Vec<Saved>) {
        self.asks.asked = None;
        if self.writing.as_ref().is_some_and(|w| !w.is_finished()) {
            return;
        }
        self.report();
        self.last = Instant::now();
        let started = Instant::now();
        let (dir, shard, hash) = (self.dir.clone(), self.shard, self.hash);
        self.writing = Some(std::thread::spawn(move || {
            let path = super::checkpoint::save(&dir, shard, &finished)?;
            super::inflight::save(&dir, shard, hash, &inflight)?;
            let bytes = std::fs::metadata(&path).map_or(0, |m| m.len())
                + std::fs::metadata(super::inflight::path(&dir, shard)).map_or(0, |m| m.len());
            Ok((bytes, started.elapsed().as_secs_f64()))
        }));
    }

    fn report(&mut self) {
        if let Some(w) = self.writing.take() {
            let error = match w.join() {
                Ok(Ok((bytes, seconds))) => {
                    self.written += 1;
                    self.seconds += seconds;
                    self.longest = self.longest.max(seconds);
                    self.bytes = bytes;
                    None
                }
                Ok(Err(e)) => Some(format!("{e:#}")),
                Err(_) => Some("its writer panicked".into()),
            };
            match error {
                None if self.failing > 0 => {
                    eprintln!(
                        "usf: a periodic checkpoint is written again (after {} that failed)",
                        self.failing
                    );
                    self.failing = 0;
                }
                None => {}
                Some(e) => {
                    if self.failing == 0 {
                        eprintln!(
                            "usf: a periodic checkpoint failed: {e}; the run goes on (the previous checkpoint, if any, is kept)"
                        );
                    }
                    self.failing += 1;
                }
            }
        }
    }

    /// timing.json's `checkpoints`.
    pub fn timing(&self) -> serde_json::Value {
        json!({
            "interval_seconds": self.every.map(|d| d.as_secs_f64()),
            "written": self.written,
            "write_seconds": self.seconds,
            "longest_write_seconds": self.longest,
            "last_bytes": self.bytes,
            "coordinator_stall_seconds": self.stall,
        })
    }
}

impl Duty for Checkpointer {
    /// Asks for the states when a checkpoint is due, writes once they are in; before
    /// `--max-hours`, asks every trajectory in flight for its state and ends the run once
    /// they are in, or when the time left is only enough to write them ([`stop_by`]): it
    /// loses nothing a sample's time can save.
    fn turn(&mut self, live: &mut Live) -> Result<Option<Ending>> {
        for job in &live.settled {
            self.asks.answered(*job);
        }
        let out_of_time = self
            .deadline
            .is_some_and(|limit| self.wall.elapsed() >= limit);
        if out_of_time && self.asks.stop.is_none() {
            self.asks
                .cap(stop_by(self.wall, self.max_hours, self.longest));
        }
        if (self.due() || out_of_time) && !self.asks.asking() {
            let busy = live.pool.order_busy(&Order::Checkpoint);
            self.asks.ask(busy);
        }
        if self.asks.answered_all() {
            if out_of_time {
                // The run's own checkpoint follows; it must not race a periodic one.
                self.report();
                return Ok(Some(Ending::OutOfTime(self.max_hours)));
            }
            let copying = Instant::now();
            let inflight = live.ledger.inflight();
            let finished = live.ledger.agg.partial(&self.name, self.seed, self.hash);
            self.stall += copying.elapsed().as_secs_f64();
            self.write(finished, inflight);
        }
        Ok(None)
    }

    /// Waits for a write in progress: the checkpoint the run ends with must not race it.
    fn finish(&mut self, _: &mut Live) {
        self.report();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkpoint waits one interval (two seconds at least) for the states it asked for;
    /// a `--max-hours` stop waits for every trajectory in flight, those the periodic ask
    /// under way missed included, until its end less the write's time, however long a
    /// sample takes (a state that takes longer than the interval was left out before).
    #[test]
    fn a_stop_waits_for_every_state_within_the_time_left() {
        let job = |trajectory| Job {
            scene: 0,
            trajectory,
        };
        let mut a = Asks::new(Some(Duration::from_secs_f64(1.2)));
        let asked = Instant::now();
        a.ask(vec![job(0)]);
        let (at, _) = a.asked.as_ref().unwrap();
        assert!(*at >= asked + ASK_FLOOR && *at <= Instant::now() + ASK_FLOOR);
        let until = Instant::now() + Duration::from_secs(30);
        a.cap(until);
        assert!(!a.asking(), "the stop asks anew");
        a.ask(vec![job(0), job(1)]);
        let (at, waiting) = a.asked.as_ref().unwrap();
        assert_eq!(*at, until);
        assert_eq!(waiting.len(), 2);
        assert!(!a.answered_all());
        a.answered(job(0));
        assert!(!a.answered_all());
        a.answered(job(1));
        assert!(a.answered_all());
    }
}
