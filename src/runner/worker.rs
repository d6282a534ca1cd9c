//! A worker process: reads its setup and then (scene, trajectory) jobs, one postcard frame
//! each, from stdin; runs each trajectory; streams its samples in shared-memory blocks; ends each
//! trajectory with an end record and waits for the aggregator's acknowledgement before it
//! takes the next job (or exits), so that nothing it sent can be lost at shutdown.

use super::protocol::{Block, KIND_SAMPLES, KIND_STATE};
use super::{Job, Order, Setup};
use crate::ipc::{Bus, SignalListener, StreamSender};
use crate::scene::Scene;
use crate::trajectory::{self, SampleSink};
use anyhow::{Context, Result, bail};
use iceoryx2::prelude::ipc;
use iceoryx2::sample_mut::SampleMut;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A block is sent when full or when it has waited this long (live progress).
const FLUSH_AFTER: Duration = Duration::from_millis(500);
const ACK_TIMEOUT: Duration = Duration::from_secs(60);

/// Fills loaned blocks in place and sends them.
struct BlockSink<'a> {
    stream: &'a StreamSender<Block>,
    token: u64,
    worker: u32,
    scene: u32,
    trajectory: u64,
    interval: f64,
    sequence: u64,
    next_sample: u64,
    block: Option<SampleMut<ipc::Service, Block, ()>>,
    opened: Instant,
    publish: Duration,
    /// Set by a checkpoint order (the reader thread), taken before the next sample.
    checkpoint: &'a AtomicBool,
    state_dir: &'a std::path::Path,
}

impl BlockSink<'_> {
    fn header(&self) -> Block {
        let mut b = Block::EMPTY;
        b.worker = self.worker;
        b.token = self.token;
        b.scene = self.scene;
        b.trajectory = self.trajectory;
        b.sequence = self.sequence;
        b.interval = self.interval;
        b
    }

    fn flush(&mut self) -> Result<()> {
        if let Some(block) = self.block.take() {
            let t = Instant::now();
            let len = block.payload().len as u64;
            self.stream.send(block)?;
            self.sequence += 1;
            self.next_sample += len;
            self.publish += t.elapsed();
        }
        Ok(())
    }
}

impl SampleSink for BlockSink<'_> {
    fn push(&mut self, energy: f64, collisions: u64) -> Result<()> {
        if self.block.is_none() {
            let t = Instant::now();
            let mut head = self.header();
            head.kind = KIND_SAMPLES;
            head.first_sample = self.next_sample;
            self.block = Some(self.stream.loan(head)?);
            self.opened = Instant::now();
            self.publish += t.elapsed();
        }
        let block = self.block.as_mut().expect("loaned").payload_mut();
        block.push(energy);
        block.collisions = collisions;
        if block.is_full() || (block.len.is_multiple_of(64) && self.opened.elapsed() > FLUSH_AFTER)
        {
            self.flush()?;
        }
        Ok(())
    }

    fn wants_state(&mut self) -> bool {
        self.checkpoint.swap(false, Ordering::Relaxed)
    }

    /// The samples before the state first, then the state file, then the record that
    /// says so: the aggregator pairs it with its statistics of exactly those samples.
    fn save(&mut self, state: trajectory::InFlight) -> Result<()> {
        self.flush()?;
        let bytes = crate::state::save(&state);
        let file = super::inflight::worker_file(self.state_dir, self.scene, self.trajectory);
        if let Err(e) = crate::atomic::write(&file, &bytes) {
            // The checkpoint goes without this state (its trajectory would start again
            // from its seed); the trajectory itself goes on.
            eprintln!("usf worker {}: {e:#}", self.worker);
            return Ok(());
        }
        let t = Instant::now();
        let mut head = self.header();
        head.kind = KIND_STATE;
        head.first_sample = state.next;
        head.data[..8].copy_from_slice(&crate::config::fnv1a(&bytes).to_le_bytes());
        let record = self.stream.loan(head)?;
        self.stream.send(record)?;
        self.sequence += 1;
        self.publish += t.elapsed();
        let moment = if head.first_sample == 0 {
            "warm-up"
        } else {
            "measure"
        };
        super::pause::at(moment, || {
            format!(
                "scene {} trajectory {} next {}",
                self.scene, self.trajectory, head.first_sample
            )
        });
        Ok(())
    }
}

/// A trajectory's snapshots, each written atomically into the run's snapshot folder.
struct SnapshotFiles<'a> {
    times: Vec<f64>,
    dir: &'a std::path::Path,
}

impl trajectory::SnapshotSink for SnapshotFiles<'_> {
    fn times(&self) -> &[f64] {
        &self.times
    }
    fn take(&mut self, shot: crate::snapshot::Snapshot) -> Result<()> {
        shot.write_atomic(self.dir).map(|_| ())
    }
}

#[allow(clippy::too_many_arguments)]
fn run_job(
    stream: &StreamSender<Block>,
    acks: &SignalListener,
    worker: u32,
    setup: &Setup,
    scene: &Scene,
    trajectory: u64,
    from: Option<trajectory::InFlight>,
    checkpoint: &AtomicBool,
) -> Result<()> {
    let seed = setup.seed;
    // A resumed trajectory's records continue its samples; their numbering starts anew,
    // as the aggregator's restored view of it expects.
    let first = from.as_ref().map_or(0, |f| f.next);
    let mut sink = BlockSink {
        stream,
        token: setup.token,
        worker,
        scene: scene.index,
        trajectory,
        interval: scene.plan().interval,
        sequence: 0,
        next_sample: first,
        block: None,
        opened: Instant::now(),
        publish: Duration::ZERO,
        checkpoint,
        state_dir: &setup.state_dir,
    };
    let resends = stream.resends();
    let request = setup
        .snapshots
        .get(scene.index as usize)
        .filter(|r| r.trajectories.contains(&trajectory));
    let end = match request {
        Some(r) => {
            let mut files = SnapshotFiles {
                times: r.cpp.clone(),
                dir: &setup.snapshot_dir,
            };
            trajectory::resume(scene, seed, trajectory, from, &mut sink, &mut files)?
        }
        None => trajectory::resume(
            scene,
            seed,
            trajectory,
            from,
            &mut sink,
            &mut trajectory::NoSnapshots,
        )?,
    };
    sink.flush()?;
    let t = Instant::now();
    let mut record = stream.loan(sink.header())?;
    record.payload_mut().set_end(&end)?;
    record.payload_mut().publish_ns = (sink.publish + t.elapsed()).as_nanos() as u64;
    record.payload_mut().resends = (stream.resends() - resends) as u32;
    stream.send(record)?;
    let start = Instant::now();
    while acks.wait(Duration::from_millis(500))? == 0 {
        if start.elapsed() > ACK_TIMEOUT {
            bail!(
                "worker {worker}: no acknowledgement of {} trajectory {trajectory} after {ACK_TIMEOUT:?}",
                scene.label()
            );
        }
    }
    Ok(())
}

/// How often a worker checks that its coordinator still lives.
const PARENT_CHECK: Duration = Duration::from_millis(500);

/// Ends this process when its coordinator is gone (re-parented: killed with SIGKILL, or
/// crashed): a send into a stream nobody drains would otherwise wait forever.
fn exit_with_parent() {
    // SAFETY: getppid has no preconditions and cannot fail.
    let parent = unsafe { libc::getppid() };
    std::thread::spawn(move || {
        loop {
            std::thread::sleep(PARENT_CHECK);
            // SAFETY: as above.
            if unsafe { libc::getppid() } != parent {
                eprintln!("usf worker: the coordinator is gone; exiting");
                std::process::exit(3);
            }
        }
    });
}

/// The body of `usf worker`.
pub fn main(run: &str, worker: u32) -> Result<()> {
    exit_with_parent();
    let bus = Bus::join(run)?;
    // Listen for acknowledgements before sending anything that needs one.
    let acks = bus.signal_listener(&super::ack_service(worker))?;
    let stream = bus.stream_sender::<Block>(super::SAMPLES)?;
    let mut input = std::io::stdin().lock();
    let Some(setup) = super::read_frame::<Setup>(&mut input).context("bad setup frame")? else {
        return Ok(());
    };
    drop(input);
    // Orders are read by a thread of their own, so that a checkpoint order reaches a
    // trajectory while it runs; jobs queue for the loop below.
    let checkpoint = Arc::new(AtomicBool::new(false));
    let (jobs, queued) = std::sync::mpsc::channel::<Result<(Job, Option<Vec<u8>>)>>();
    let flag = checkpoint.clone();
    std::thread::spawn(move || {
        let mut input = std::io::stdin().lock();
        loop {
            let order = match super::read_frame::<Order>(&mut input).context("bad order frame") {
                Ok(Some(o)) => o,
                Ok(None) => return,
                Err(e) => {
                    let _ = jobs.send(Err(e));
                    return;
                }
            };
            let job = match order {
                Order::Checkpoint => {
                    flag.store(true, Ordering::Relaxed);
                    continue;
                }
                Order::Run(job) => (job, None),
                Order::Resume(job, state) => (job, Some(state)),
            };
            if jobs.send(Ok(job)).is_err() {
                return;
            }
        }
    });
    while let Ok(next) = queued.recv() {
        let (job, state) = next?;
        let scene = setup
            .scenes
            .get(job.scene as usize)
            .with_context(|| format!("job names unknown scene {}", job.scene))?;
        let from = state
            .map(|b| crate::state::restore::<trajectory::InFlight>(&b))
            .transpose()
            .with_context(|| {
                format!(
                    "a bad saved state of {} trajectory {}",
                    scene.label(),
                    job.trajectory
                )
            })?;
        // An order that came while no trajectory ran is for none.
        checkpoint.store(false, Ordering::Relaxed);
        run_job(
            &stream,
            &acks,
            worker,
            &setup,
            scene,
            job.trajectory,
            from,
            &checkpoint,
        )?;
    }
    Ok(())
}
