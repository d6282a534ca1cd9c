//! What a run publishes on its snapshot board every second for `usf monitor`: progress, each
//! scene's live estimates with a bounded history of them, and its workers. JSON, so that
//! `usf monitor --json` passes it on as it is; versioned by [`BOARD_FORMAT`], so that a
//! monitor of another version says so instead of misreading it.
//!
//! Its size does not grow with the run: per scene C*(s) at most `CURVE_POINTS` lags and the
//! history at most `HISTORY_POINTS` points, per worker one line. [`capacity`] is what the
//! board's shared memory is sized for.

use crate::results::{History, LiveEstimates, SceneEstimates, SceneRecord};
use crate::scene::Scene;
use crate::stats::Estimate;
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
    pub state: Activity,
    /// (scene, trajectory) of its job.
    pub job: Option<(u32, u64)>,
    /// Which attempt at that trajectory this is (1 unless a worker died on it before).
    pub attempt: u32,
    pub job_seconds: f64,
    /// Collisions per wall second of its current trajectory so far.
    pub collisions_per_second: Option<f64>,
}

/// What a worker is doing, as the board carries it: "running", "idle", "stopped" (by a
/// signal), "stopping" (being replaced) or "exited".
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activity {
    Running,
    Idle,
    Stopped,
    Stopping,
    Exited,
}

impl Activity {
    pub fn as_str(self) -> &'static str {
        match self {
            Activity::Running => "running",
            Activity::Idle => "idle",
            Activity::Stopped => "stopped",
            Activity::Stopping => "stopping",
            Activity::Exited => "exited",
        }
    }

    /// Stopped by a signal or being replaced: a worker in trouble.
    pub fn in_trouble(self) -> bool {
        matches!(self, Activity::Stopped | Activity::Stopping)
    }
}

impl std::fmt::Display for Activity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // `pad`, so that the view's column widths apply.
        f.pad(self.as_str())
    }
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

/// What a scene has in flight: trajectories, the samples they delivered, their collisions.
#[derive(Clone, Copy, Debug, Default)]
pub struct InFlight {
    pub trajectories: u64,
    pub samples: u64,
    pub collisions: u64,
}

/// A scene's line of the board from its finished record, its live estimates and what it has
/// in flight.
pub fn scene_progress(
    scene: &Scene,
    record: &SceneRecord,
    live: &LiveEstimates,
    open: InFlight,
) -> SceneProgress {
    let done_samples: u64 = record.units().map(|u| u.count).sum();
    let collisions = record.done.values().map(|t| t.end.collisions).sum::<u64>()
        + record.failed.values().map(|t| t.collisions).sum::<u64>()
        + open.collisions;
    // A scene with a target plans whole rounds as far as it has got.
    let started = (record.done.len() + record.failed.len()) as u64 + open.trajectories;
    let round = scene.trajectories;
    let planned = match scene.target {
        Some(_) => started.div_ceil(round).max(1) * round,
        None => round,
    };
    SceneProgress {
        index: scene.index,
        label: scene.label(),
        trajectories: planned,
        done: record.done.len() as u64,
        failed: record.failed.len() as u64,
        running: open.trajectories,
        samples: done_samples + open.samples,
        samples_total: scene.plan().samples * planned,
        collisions,
        n_eps2: live.estimates.n_eps2,
        detectors: live.detectors.clone(),
        estimates: live.estimates.clone(),
        history: live.history.clone(),
    }
}

/// One scene's line in a snapshot.
#[derive(Clone, Debug, Serialize, serde::Deserialize)]
pub struct SceneProgress {
    pub index: u32,
    pub label: String,
    pub trajectories: u64,
    pub done: u64,
    pub failed: u64,
    pub running: u64,
    pub samples: u64,
    pub samples_total: u64,
    pub collisions: u64,
    #[serde(rename = "N_eps2")]
    pub n_eps2: Option<Estimate>,
    /// `results::live_detectors` of the finished trajectories.
    #[serde(default)]
    pub detectors: Vec<String>,
    /// What the summary would say now (finished trajectories only).
    #[serde(default)]
    pub estimates: SceneEstimates,
    /// N⟨ε²⟩ as the run went, bounded (`results::History`).
    #[serde(default)]
    pub history: History,
}
