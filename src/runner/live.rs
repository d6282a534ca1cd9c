//! The parts of a running run that the coordinator's loop and its duties share: the worker
//! pool, the ledger of trajectories, the report of troubles, and what the current turn of
//! the loop brought.

use super::Job;
use super::board::Snapshot;
use super::ledger::Ledger;
use super::pool::Pool;

pub struct Live {
    pub pool: Pool,
    pub ledger: Ledger,
    pub troubles: Troubles,
    /// Jobs that answered a checkpoint's ask, ended or lost their worker in this turn.
    pub settled: Vec<Job>,
    /// The run as the board shows it, made once a period (and at the end, without workers).
    pub snapshot: Option<Snapshot>,
}

impl Live {
    pub fn new(pool: Pool, ledger: Ledger) -> Live {
        Live {
            pool,
            ledger,
            troubles: Troubles::default(),
            settled: Vec::new(),
            snapshot: None,
        }
    }

    /// Gives every idle worker its next job, or leave to go once no round can come.
    pub fn assign_idle(&mut self) {
        for index in self.pool.idle() {
            let next = self.ledger.next(index);
            self.pool.give(index, next);
        }
    }

    /// Starts the pool's workers, each given its first job.
    pub fn start(&mut self) -> anyhow::Result<()> {
        for _ in 0..self.pool.size() {
            self.start_one()?;
        }
        Ok(())
    }

    fn start_one(&mut self) -> anyhow::Result<()> {
        let index = self.pool.spawn()?;
        let next = self.ledger.next(index);
        self.pool.give(index, next);
        Ok(())
    }

    /// Starts workers while jobs wait and the pool has room, each given its first job.
    pub fn fill(&mut self) -> anyhow::Result<()> {
        while self.ledger.schedule.has_queued() && self.pool.has_room() {
            self.start_one()?;
        }
        Ok(())
    }
}

/// Refused and rejected records on stderr: every one up to a limit, then a count.
#[derive(Default)]
pub struct Troubles {
    shown: usize,
}

impl Troubles {
    const SHOWN: usize = 20;

    pub fn record(&mut self, what: &str) {
        self.shown += 1;
        if self.shown <= Self::SHOWN {
            eprintln!("usf: {what}");
        } else if self.shown == Self::SHOWN + 1 {
            eprintln!("usf: more records refused or rejected; timing.json counts them all");
        }
    }
}
