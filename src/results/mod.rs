//! What a run leaves behind, and how it is computed from the per-trajectory records.
//!
//! - [`partial`]: [`Partial`], every finished trajectory's sufficient statistics, its
//!   histogram and its end record, keyed by (scene, trajectory), with the config hash.
//!   Versioned postcard. Partials of the same configuration merge exactly (disjoint
//!   trajectory sets), so a Slurm shard, a whole run and a merge of shards all give the
//!   same summary.
//! - [`accumulator`]: [`TrajectoryAccumulator`], a trajectory's statistics in flight.
//! - [`format`]: summary.json as types ([`Summary`], [`SceneSummary`]), which every reader
//!   of a summary takes apart by field.
//! - [`summary`]: [`scene_result`], a scene's summary.json entry and its CSV files (C*(s),
//!   the energy distribution), reduced in trajectory order.
//! - [`target`]: when a scene with a target accuracy stops ([`target_reached`]).
//! - [`transverse`]: the slowest transverse velocity mode's time correlation and decay rate
//!   (MD without shear).
//! - [`detectors`]: the Fourier modes, collapses and halves behind the flags, and
//!   [`live_detectors`] for `usf monitor`.
//! - [`write`]: all of it into a results folder.

mod accumulator;
mod detectors;
pub mod format;
pub mod live;
pub(crate) mod partial;
mod summary;
pub mod target;
mod transverse;

pub use accumulator::{TrajectoryAccumulator, run_in_process};
pub use detectors::{ErrorFrom, ModeEstimate, Structure, live_detectors};
pub use format::{
    CollisionRate, CollisionsWithin, DecayRate, Flag, FlagKind, SceneSummary, Steady, Summary,
    TcGuard, Theory, TotalEntry, TransverseEntry,
};
pub use live::{
    Detector, Fit, History, HistoryPoint, LiveEstimates, SceneEstimates, TargetProgress,
    TheoryLines,
};
pub use partial::{Histogram, PARTIAL_VERSION, Partial, SceneRecord, TrajectoryRecord};
pub use summary::{Correlation, SceneResult, ensemble, scene_result};
pub use target::target_reached;

use anyhow::{Context, Result};
use std::path::Path;

/// Writes the partial, then what is derived from it (the CSVs, summary.json), into `dir`,
/// each file atomically: a failure (a full disk) leaves the raw record if anything, from
/// which `usf merge DIR/partial.postcard -o DIR` derives the rest.
pub fn write(dir: &Path, partial: &Partial) -> Result<Vec<SceneResult>> {
    crate::atomic::create_dir(dir)?;
    let mut results: Vec<SceneResult> = partial
        .scenes
        .iter()
        .zip(&partial.records)
        .map(|(s, r)| scene_result(s, r))
        .collect();
    // The snapshots the workers wrote beside the results: listed with their scene.
    let shots = crate::snapshot::list(dir);
    for (s, r) in partial.scenes.iter().zip(&mut results) {
        let prefix = format!("scene-{:02}-", s.index);
        let mine: Vec<String> = shots
            .iter()
            .filter_map(|p| p.file_name()?.to_str())
            .filter(|n| n.starts_with(&prefix))
            .map(|n| format!("snapshots/{n}"))
            .collect();
        r.summary.snapshots = mine;
    }
    let summary = Summary {
        name: partial.name.clone(),
        seed: partial.seed,
        config_hash: format!("{:016x}", partial.config_hash),
        format: PARTIAL_VERSION,
        scenes: results.iter().map(|r| r.summary.clone()).collect(),
    };
    partial.write_atomic(&dir.join("partial.postcard"))?;
    let mut written = Vec::new();
    for (s, r) in partial.scenes.iter().zip(&results) {
        let correlation = r.correlation.as_ref().map(Correlation::csv);
        let csvs = [
            ("correlation", &correlation),
            ("histogram", &r.histogram_csv),
            ("transverse", &r.transverse_csv),
            ("modes", &r.modes_csv),
        ];
        for (what, text) in csvs {
            if let Some(text) = text {
                let name = format!("scene-{:02}-{what}.csv", s.index);
                crate::atomic::write(&dir.join(&name), text.as_bytes())?;
                written.push(name);
            }
        }
    }
    // The CSVs of an earlier run with more scenes (or one whose scene now failed) must not
    // stand beside the new ones.
    for entry in std::fs::read_dir(dir)?.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with("scene-") && name.ends_with(".csv") && !written.contains(&name) {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("cannot remove the stale {}", entry.path().display()))?;
        }
    }
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    crate::atomic::write(&dir.join("summary.json"), text.as_bytes())?;
    Ok(results)
}
