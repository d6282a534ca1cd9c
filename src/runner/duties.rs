//! The duties the coordinator's loop carries out beside receiving: each observes the run
//! once a turn and may end it (the checkpoint before `--max-hours` does), and has a last
//! act when the run ends. Here the board for `usf monitor` and the progress bars, which
//! both show the run's [`Snapshot`], made once a second; the periodic checkpoint is
//! [`super::checkpointer`].

use super::board::{BOARD_FORMAT, Snapshot, WorkerState};
use super::ending::Ending;
use super::live::Live;
use super::progress::Progress;
use crate::ipc::SnapshotWriter;
use anyhow::Result;
use std::time::{Duration, Instant};

pub trait Duty {
    /// Once a turn, after the turn's records are in and its workers seen to; an ending if
    /// the duty ends the run.
    fn turn(&mut self, live: &mut Live) -> Result<Option<Ending>>;
    /// The run has ended (its workers are gone): the duty's last act.
    fn finish(&mut self, live: &mut Live);
}

const SNAPSHOT_EVERY: Duration = Duration::from_secs(1);

/// Makes the run's snapshot once a [`SNAPSHOT_EVERY`], for the duties that show it.
pub struct Snapshots {
    run: String,
    name: String,
    wall: Instant,
    last: Instant,
}

impl Snapshots {
    pub fn new(run: &str, name: &str, wall: Instant) -> Snapshots {
        Snapshots {
            run: run.into(),
            name: name.into(),
            wall,
            last: Instant::now() - SNAPSHOT_EVERY,
        }
    }

    /// Sets this turn's snapshot, if one is due.
    pub fn turn(&mut self, live: &mut Live) {
        live.snapshot = None;
        if self.last.elapsed() >= SNAPSHOT_EVERY {
            self.last = Instant::now();
            let states = worker_states(live);
            live.snapshot = Some(self.make(live, states));
        }
    }

    /// The run's last snapshot, its workers gone.
    pub fn last(&mut self, live: &mut Live) {
        live.snapshot = Some(self.make(live, Vec::new()));
    }

    fn make(&self, live: &mut Live, worker_states: Vec<WorkerState>) -> Snapshot {
        let scenes = live.ledger.agg.snapshot(self.wall.elapsed().as_secs_f64());
        let (done, total) = scenes.iter().fold((0u64, 0u64), |(d, t), s| {
            (d + s.samples, t + s.samples_total)
        });
        let elapsed = self.wall.elapsed().as_secs_f64();
        let progress = if total > 0 {
            done as f64 / total as f64
        } else {
            1.0
        };
        Snapshot {
            format: BOARD_FORMAT,
            usf: env!("CARGO_PKG_VERSION").into(),
            run: self.run.clone(),
            name: self.name.clone(),
            elapsed_seconds: elapsed,
            workers: live.pool.size(),
            progress,
            eta_seconds: (progress > 0.0).then(|| elapsed * (1.0 - progress) / progress),
            scenes,
            worker_states,
            restarts: live.pool.restarts(),
            source: None,
        }
    }
}

/// Each live worker's state for the board.
fn worker_states(live: &Live) -> Vec<WorkerState> {
    live.pool
        .live()
        .map(|w| {
            let job_seconds = w.job_seconds();
            let job = w.phase.job();
            WorkerState {
                index: w.index,
                pid: w.pid(),
                state: w.phase.activity(),
                job: job.map(|j| (j.scene, j.trajectory)),
                attempt: job.map_or(0, |j| live.ledger.attempt(j)),
                job_seconds,
                collisions_per_second: job
                    .and_then(|j| live.ledger.agg.open_collisions(j.scene, j.trajectory))
                    .filter(|_| job_seconds > 0.0)
                    .map(|c| c as f64 / job_seconds),
            }
        })
        .collect()
}

/// The snapshot board `usf monitor` reads.
pub struct Board {
    writer: Option<SnapshotWriter>,
}

impl Board {
    pub fn new(writer: SnapshotWriter) -> Board {
        Board {
            writer: Some(writer),
        }
    }
}

impl Duty for Board {
    fn turn(&mut self, live: &mut Live) -> Result<Option<Ending>> {
        if let (Some(snap), Some(writer)) = (&live.snapshot, &self.writer) {
            // Monitoring never stops a run: a board it cannot write is reported.
            if let Err(e) = writer.write(serde_json::to_string(snap)?.as_bytes()) {
                live.troubles.record(&format!("the snapshot board: {e:#}"));
            }
        }
        Ok(None)
    }

    /// The last board is the run's end, for a monitor that keeps showing the ended run;
    /// then the board goes, before the run's shared memory is removed.
    fn finish(&mut self, live: &mut Live) {
        if let (Some(snap), Some(writer)) = (&live.snapshot, self.writer.take()) {
            let _ = serde_json::to_string(snap)
                .map_err(anyhow::Error::from)
                .and_then(|b| writer.write(b.as_bytes()));
        }
    }
}

impl Duty for Progress {
    fn turn(&mut self, live: &mut Live) -> Result<Option<Ending>> {
        if let Some(snap) = &live.snapshot {
            self.show(snap);
        }
        Ok(None)
    }

    fn finish(&mut self, live: &mut Live) {
        if let Some(snap) = &live.snapshot {
            self.show(snap);
        }
        Progress::finish(self);
    }
}
