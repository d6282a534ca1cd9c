//! A worker process: reads its setup and then (scene, trajectory) jobs, one postcard frame
//! each, from stdin; runs each trajectory; streams its samples in shared-memory blocks; ends each
//! trajectory with an end record and waits for the aggregator's acknowledgement before it
//! takes the next job (or exits), so that nothing it sent can be lost at shutdown.

use super::protocol::{Block, KIND_SAMPLES};
use super::{Job, Setup};
use crate::ipc::{Bus, SignalListener, StreamSender};
use crate::scene::Scene;
use crate::trajectory::{self, SampleSink};
use anyhow::{Context, Result, bail};
use iceoryx2::prelude::ipc;
use iceoryx2::sample_mut::SampleMut;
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
        if block.is_full() || (block.len % 64 == 0 && self.opened.elapsed() > FLUSH_AFTER) {
            self.flush()?;
        }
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

fn run_job(
    stream: &StreamSender<Block>,
    acks: &SignalListener,
    worker: u32,
    setup: &Setup,
    scene: &Scene,
    trajectory: u64,
) -> Result<()> {
    let seed = setup.seed;
    let mut sink = BlockSink {
        stream,
        token: setup.token,
        worker,
        scene: scene.index,
        trajectory,
        interval: scene.plan().interval,
        sequence: 0,
        next_sample: 0,
        block: None,
        opened: Instant::now(),
        publish: Duration::ZERO,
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
            trajectory::run_with_snapshots(scene, seed, trajectory, &mut sink, &mut files)?
        }
        None => trajectory::run(scene, seed, trajectory, &mut sink)?,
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
    while let Some(job) = super::read_frame::<Job>(&mut input).context("bad job frame")? {
        let scene = setup
            .scenes
            .get(job.scene as usize)
            .with_context(|| format!("job names unknown scene {}", job.scene))?;
        run_job(&stream, &acks, worker, &setup, scene, job.trajectory)?;
    }
    Ok(())
}
