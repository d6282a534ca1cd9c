//! What a run publishes on its snapshot board every second for `usf monitor`: progress, each
//! scene's live estimates with a bounded history of them, and its workers. JSON, so that
//! `usf monitor --json` passes it on as it is; versioned by [`BOARD_FORMAT`], so that a
//! monitor of another version says so instead of misreading it.
//!
//! Its size does not grow with the run: per scene C*(s) at most `CURVE_POINTS` lags and the
//! history at most `HISTORY_POINTS` points, per worker one line. [`capacity`] is what the
//! board's shared memory is sized for.

use super::aggregator::SceneProgress;
use serde::{Deserialize, Serialize};

/// The board's layout. 0: before it was versioned (no estimates, no workers).
pub const BOARD_FORMAT: u32 = 2;

/// What `usf monitor` receives every second.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Snapshot {
    #[serde(default)]
    pub format: u32,
    /// The usf version that wrote it.
    #[serde(default)]
    pub usf: String,
    pub run: String,
    pub name: String,
    pub elapsed_seconds: f64,
    pub workers: usize,
    /// Fraction of all samples delivered (trajectories in flight included).
    pub progress: f64,
    pub eta_seconds: Option<f64>,
    pub scenes: Vec<SceneProgress>,
    #[serde(default)]
    pub worker_states: Vec<WorkerState>,
    /// Worker processes started beyond the first `workers` (replacements).
    #[serde(default)]
    pub restarts: u64,
    /// Where the numbers come from, when not a live board ("shards: 3 of 4 checkpoints").
    #[serde(default)]
    pub source: Option<String>,
}

/// One worker process as the coordinator sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorkerState {
    pub index: u32,
    pub pid: u32,
    /// "running", "idle", "stopped" (by a signal), "stopping" (being replaced) or "exited".
    pub state: String,
    /// (scene, trajectory) of its job.
    pub job: Option<(u32, u64)>,
    /// Which attempt at that trajectory this is (1 unless a worker died on it before).
    pub attempt: u32,
    pub job_seconds: f64,
    /// Collisions per wall second of its current trajectory so far.
    pub collisions_per_second: Option<f64>,
}

/// Bytes the board is sized for with `scenes` scenes and `workers` workers: the measured
/// worst case per scene (a full history and curve, long flags) with a factor of two.
pub fn capacity(scenes: usize, workers: usize) -> usize {
    64 * 1024 + scenes * 32 * 1024 + workers * 512
}

/// A board that does not read as this monitor's: one line naming both versions.
pub fn incompatible(bytes: &[u8]) -> Option<String> {
    let v: serde_json::Value = match serde_json::from_slice(bytes) {
        Ok(v) => v,
        Err(e) => return Some(format!("the board does not read as JSON: {e}")),
    };
    let format = v["format"].as_u64().unwrap_or(0);
    (format != u64::from(BOARD_FORMAT)).then(|| {
        let theirs = v["usf"].as_str().unwrap_or("older than 0.1.0's board format 2");
        format!(
            "this run's board is format {format} (usf {theirs}); this monitor reads format {BOARD_FORMAT} (usf {}): watch it with the usf that runs it",
            env!("CARGO_PKG_VERSION")
        )
    })
}
