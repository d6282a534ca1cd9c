//! The records of the workers' stream, each handed to the aggregator and what it says
//! acted on: a saved state kept for checkpoints, an ended trajectory acknowledged and its
//! worker given the next, a rejected stream's worker stopped.

use super::Job;
use super::aggregator::Accepted;
use super::inflight::Saved;
use super::live::Live;
use super::pool::{Phase, Worker};
use super::protocol::Block;
use crate::ipc::{Bus, StreamReceiver};
use anyhow::{Result, bail};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The longest the coordinator receives before it looks at its workers and the clock.
const RECEIVE_SLICE: Duration = Duration::from_millis(100);

pub struct Dispatch<'a> {
    bus: &'a Bus,
    receiver: StreamReceiver<Block>,
    /// Where workers leave the states a checkpoint asks for.
    state_dir: PathBuf,
    began: Instant,
    /// Seconds from the command's start (a resume's reading of its checkpoint included) to
    /// the first sample.
    pub first_sample: Option<f64>,
}

impl<'a> Dispatch<'a> {
    pub fn new(
        bus: &'a Bus,
        receiver: StreamReceiver<Block>,
        state_dir: PathBuf,
        began: Instant,
    ) -> Dispatch<'a> {
        Dispatch {
            bus,
            receiver,
            state_dir,
            began,
            first_sample: None,
        }
    }

    /// Receives for at most a slice of time, so that under full load (the Langevin model
    /// fills the stream faster than one core drains it) snapshots, progress and the
    /// dead-worker checks keep their period. True if the stream was drained.
    pub fn slice(&mut self, live: &mut Live) -> Result<bool> {
        let slice = Instant::now();
        while slice.elapsed() < RECEIVE_SLICE {
            let Some(sample) = self.receiver.try_receive()? else {
                return Ok(true);
            };
            self.record(sample.payload(), live);
        }
        Ok(false)
    }

    fn record(&mut self, b: &Block, live: &mut Live) {
        let index = b.worker;
        match live.ledger.agg.accept(b, live.pool.sender(index)) {
            Accepted::Samples => {
                let began = self.began;
                self.first_sample
                    .get_or_insert_with(|| began.elapsed().as_secs_f64());
            }
            Accepted::Discarded => {}
            Accepted::State {
                scene,
                trajectory,
                next,
                hash: made,
                accumulator,
            } => {
                let file = super::inflight::worker_file(&self.state_dir, scene, trajectory);
                match std::fs::read(&file) {
                    Ok(state) if crate::config::fnv1a(&state) == made => {
                        let saved = Saved {
                            scene,
                            trajectory,
                            next,
                            accumulator,
                            state,
                        };
                        live.ledger.saves.insert(Job { scene, trajectory }, saved);
                    }
                    _ => live.troubles.record(&format!(
                        "the state of scene {scene} trajectory {trajectory} did not arrive whole in {}",
                        file.display()
                    )),
                }
                let _ = std::fs::remove_file(&file);
                live.settled.push(Job { scene, trajectory });
            }
            Accepted::End {
                scene, trajectory, ..
            } => {
                let job = Job { scene, trajectory };
                live.pool.job_ended(index);
                live.settled.push(job);
                let worker = live.pool.get_mut(index).expect("a running worker's record");
                if let Err(e) = acknowledge(self.bus, worker) {
                    // Its trajectory is complete and counted; only the worker is in doubt,
                    // so it goes and a new one takes its place.
                    eprintln!("usf: {e:#}; stopping it (its trajectory is complete)");
                    live.pool.stop(index, format!("{e:#}"));
                }
                live.ledger.finished(job);
                let idle = live
                    .pool
                    .get_mut(index)
                    .is_some_and(|w| matches!(w.phase, Phase::Idle { .. }));
                if idle {
                    let next = live.ledger.next(index);
                    live.pool.give(index, next);
                }
            }
            Accepted::Rejected { reason } => {
                // Its stream can no longer be trusted: stop it; its exit treats its
                // trajectory like that of a worker that died.
                live.troubles
                    .record(&format!("rejected {reason}; stopping the worker"));
                live.pool.stop(index, reason);
            }
            Accepted::Refused { reason } => live.troubles.record(&format!("refused {reason}")),
        }
    }

    /// Waits for records (after a slice that drained the stream). A signal interrupts the
    /// wait: it is the signal that ends the run, which the caller sees.
    pub fn wait(&self) -> Result<()> {
        match self.receiver.wait(Duration::from_millis(200)) {
            Err(_) if super::signals::received().is_some() => Ok(()),
            other => other,
        }
    }
}

fn acknowledge(bus: &Bus, worker: &mut Worker) -> Result<()> {
    if worker.ack.is_none() {
        worker.ack = Some(bus.signal_notifier(&super::ack_service(worker.index))?);
    }
    let ack = worker.ack.as_ref().expect("just set");
    // The worker listens before it sends, but its listener may take a moment to be
    // visible to a notifier created just now.
    for _ in 0..500 {
        if ack.ring_counted()? > 0 {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    bail!(
        "worker {} is not listening for acknowledgements",
        worker.index
    )
}
