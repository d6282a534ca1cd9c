//! The ensemble runner: a coordinator process that spawns worker processes (the same
//! binary, `usf worker`), hands them (scene, trajectory) jobs over their stdin, and runs
//! the aggregator on the samples they stream back over iceoryx2.
//!
//! - [`protocol`]: the `#[repr(C)]` records on the sample stream.
//! - [`worker`]: runs trajectories and streams them.
//! - [`aggregator`]: checks records and keeps per-trajectory statistics.
//! - [`coordinator`]: processes, scheduling, acknowledgements, progress, snapshots, results.
//! - [`registry`]: where `usf monitor` finds running runs.

pub mod aggregator;
pub mod coordinator;
pub mod protocol;
pub mod registry;
pub mod worker;

use crate::scene::Scene;
use serde::{Deserialize, Serialize};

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
    pub scenes: Vec<Scene>,
}

/// Every further line: one trajectory to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Job {
    pub scene: u32,
    pub trajectory: u64,
}
