//! The ensemble runner: a coordinator process that spawns worker processes (the same
//! binary, `usf worker`), hands them (scene, trajectory) jobs over their stdin, and runs
//! the aggregator on the samples they stream back over iceoryx2.
//!
//! - [`protocol`]: the `#[repr(C)]` records on the sample stream.
//! - [`worker`]: runs trajectories and streams them.
//! - [`aggregator`]: checks records and keeps per-trajectory statistics.
//! - [`coordinator`]: a run's set-up, its loop and its end; [`plan`], `resume`, [`pool`]
//!   (the worker processes), `ledger` (which job runs next, what a lost one means),
//!   `dispatch` (the records acted on), `duties` and `checkpointer` (what observes each
//!   turn: the board, the progress bars, the periodic checkpoint), [`ending`] (how a run
//!   ended and what that leaves), `timing` (timing.json), [`table`] (the results table).
//! - [`board`]: what the snapshot board carries for `usf monitor`.
//! - [`progress`]: `usf run`'s progress bars (a line a minute into a log).
//! - [`registry`]: where `usf monitor` finds running runs.
//! - [`watch`]: the shards of a run in a shared folder, merged into one board.
//! - [`schedule`]: which trajectories run (fixed numbers, or rounds up to a target accuracy).
//!
//! What the coordinator tells a worker (its [`Setup`], then one [`Job`] per trajectory)
//! travels as length-prefixed postcard frames on the worker's stdin, never as text: every
//! float of a scene arrives bit for bit, so the sampling plan the worker derives from it is
//! the one the aggregator derives from its own copy, and the two can be compared exactly.

pub mod aggregator;
pub mod board;
pub mod checkpoint;
mod checkpointer;
pub mod coordinator;
mod dispatch;
mod duties;
pub mod ending;
pub mod inflight;
mod ledger;
mod live;
pub mod pause;
pub mod plan;
pub mod pool;
pub mod progress;
pub mod protocol;
pub mod registry;
mod resume;
pub mod schedule;
pub mod shard;
pub mod signals;
pub mod table;
mod timing;
pub mod watch;
pub mod worker;

use crate::scene::Scene;
use anyhow::{Context, Result, bail};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};

/// The sample stream's service name (within the run).
pub const SAMPLES: &str = "samples";
/// The snapshot board's service name.
pub const SNAPSHOTS: &str = "snapshots";

/// The acknowledgement signal of worker `k`.
pub fn ack_service(worker: u32) -> String {
    format!("ack/{worker}")
}

/// First line a worker reads: the run's physics.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Setup {
    pub seed: u64,
    /// Goes into every record the worker sends (see [`protocol::Block::token`]).
    pub token: u64,
    pub scenes: Vec<Scene>,
    /// Each scene's snapshots, and the folder they go to (OUT/NAME/snapshots).
    pub snapshots: Vec<crate::config::SnapshotRequest>,
    pub snapshot_dir: std::path::PathBuf,
    /// Where a worker leaves a trajectory's state when a checkpoint asks for it.
    pub state_dir: std::path::PathBuf,
}

/// Every frame after the [`Setup`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Order {
    /// Run this trajectory from its seed.
    Run(Job),
    /// Continue this trajectory from a saved `trajectory::InFlight` (`crate::state` bytes).
    Resume(Job, Vec<u8>),
    /// Save the running trajectory's state before its next sample (a checkpoint).
    Checkpoint,
}

/// A fresh secret for a run's records, from the OS's entropy.
pub fn run_token() -> Result<u64> {
    let mut bytes = [0u8; 8];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("cannot read /dev/urandom for the run's token")?;
    Ok(u64::from_le_bytes(bytes))
}

/// Every further line: one trajectory to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Job {
    pub scene: u32,
    pub trajectory: u64,
}

/// A frame longer than this is refused rather than allocated (a setup of 10⁴ scenes is
/// about a megabyte).
const MAX_FRAME: usize = 1 << 28;

/// `value` as one frame: its postcard length (u32, little-endian), then the bytes.
pub fn encode_frame<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let body = postcard::to_stdvec(value).context("cannot encode a frame")?;
    let len = u32::try_from(body.len()).context("frame too long")?;
    let mut frame = len.to_le_bytes().to_vec();
    frame.extend(body);
    Ok(frame)
}

/// Writes `value` as one frame and flushes.
pub fn write_frame<T: Serialize>(out: &mut impl Write, value: &T) -> Result<()> {
    out.write_all(&encode_frame(value)?)?;
    out.flush()?;
    Ok(())
}

/// Reads one frame; `None` at a clean end of input (between frames).
pub fn read_frame<T: DeserializeOwned>(input: &mut impl Read) -> Result<Option<T>> {
    let mut len = [0u8; 4];
    match input.read_exact(&mut len) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(e.into()),
    }
    let len = u32::from_le_bytes(len) as usize;
    if len > MAX_FRAME {
        bail!("frame of {len} bytes announced: not a usf coordinator talking");
    }
    let mut bytes = vec![0u8; len];
    input
        .read_exact(&mut bytes)
        .context("input ended inside a frame")?;
    Ok(Some(
        postcard::from_bytes(&bytes).context("a frame that does not decode")?,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RunConfig;

    /// The α values that broke sweeps when scenes travelled as JSON text, and a fine grid
    /// around them: every field of every scene must arrive bit for bit.
    #[test]
    fn setup_and_jobs_cross_the_pipe_bit_exactly() {
        let alphas: Vec<String> = (50..100).map(|k| format!("{}", k as f64 / 100.0)).collect();
        let mut scenes = Vec::new();
        for model in ["langevin", "dsmc", "enskog", "md"] {
            for dim in [2, 3] {
                let text = format!(
                    "name = \"t\"\nseed = 1\n[defaults]\ndensity = 0.0137\nshear_rate = 0.00417\n\
                     [[scene]]\nmodel = \"{model}\"\ndim = {dim}\nalpha = [{}]\n",
                    alphas.join(", ")
                );
                scenes.extend(RunConfig::from_toml(&text).unwrap().scenes().unwrap());
            }
        }
        let setup = Setup {
            seed: 7,
            token: 11,
            snapshots: vec![Default::default(); scenes.len()],
            scenes,
            snapshot_dir: "/tmp/snapshots".into(),
            state_dir: "/tmp/states".into(),
        };
        let job = Job {
            scene: 3,
            trajectory: u64::MAX - 1,
        };
        let orders = [
            Order::Run(job),
            Order::Checkpoint,
            Order::Resume(job, vec![0, 255, 7]),
        ];
        let mut pipe = Vec::new();
        write_frame(&mut pipe, &setup).unwrap();
        for o in &orders {
            write_frame(&mut pipe, o).unwrap();
        }
        let mut input = pipe.as_slice();
        let back: Setup = read_frame(&mut input).unwrap().unwrap();
        for o in &orders {
            assert_eq!(read_frame::<Order>(&mut input).unwrap().as_ref(), Some(o));
        }
        assert_eq!(read_frame::<Order>(&mut input).unwrap(), None);
        let mut checked = 0;
        for (a, b) in setup.scenes.iter().zip(&back.scenes) {
            for (x, y) in [
                (a.alpha, b.alpha),
                (a.density, b.density),
                (a.shear_rate, b.shear_rate),
                (a.reference_temperature, b.reference_temperature),
                (a.initial_temperature, b.initial_temperature),
                (a.sample_every, b.sample_every),
                (a.measure, b.measure),
                (a.plan().interval, b.plan().interval),
                (a.plan().start, b.plan().start),
            ] {
                assert_eq!(x.to_bits(), y.to_bits(), "{}", a.label());
                checked += 1;
            }
        }
        println!(
            "{} scenes, {checked} floats compared bit for bit",
            back.scenes.len()
        );
        assert_eq!(back.scenes.len(), 400);
    }

    #[test]
    fn a_truncated_frame_is_an_error_not_an_end() {
        let mut pipe = Vec::new();
        write_frame(
            &mut pipe,
            &Job {
                scene: 1,
                trajectory: 2,
            },
        )
        .unwrap();
        pipe.pop();
        let err = read_frame::<Job>(&mut pipe.as_slice()).unwrap_err();
        assert!(format!("{err:#}").contains("inside a frame"), "{err:#}");
    }
}
