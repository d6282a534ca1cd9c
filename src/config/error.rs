//! Why a config is refused: one variant per mistake, each with the sentence `usf run`
//! prints. Where the mistake is (the file, the scene, the line) wraps it, so that the
//! sentence stays the same wherever it is found.

use crate::scene::ModelKind;
use crate::theory::TheoryError;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("in config {}", path.display())]
    InFile {
        path: PathBuf,
        #[source]
        source: Box<ConfigError>,
    },
    #[error("in the config")]
    InConfig(#[source] Box<ConfigError>),
    /// One α of a scene.
    #[error("scene {scene} (α = {alpha})")]
    InScene {
        scene: usize,
        alpha: f64,
        #[source]
        source: Box<ConfigError>,
    },
    /// What TOML or the layout of the file refuses, at a line of the file.
    #[error("{}{message}", line_prefix(*line))]
    Toml {
        line: Option<usize>,
        message: String,
    },
    #[error("{}unknown key `{key}`: did you mean `{nearest}`?", line_prefix(*line))]
    UnknownKeyLike {
        line: Option<usize>,
        key: String,
        nearest: &'static str,
    },
    #[error(
        "{}unknown key `{key}`; the keys are: {} (docs/configuration.md documents each)",
        line_prefix(*line),
        super::keys::names().join(", ")
    )]
    UnknownKey { line: Option<usize>, key: String },
    #[error(
        "unknown variant `{given}`, expected one of {}{}",
        super::ModelChoice::listed(),
        nearest.map(|k| format!(": did you mean `{k}`?")).unwrap_or_default()
    )]
    UnknownModel {
        given: String,
        nearest: Option<&'static str>,
    },
    #[error("alpha must be a number or a list of numbers, such as 0.9 or [0.7, 0.8, 0.9]")]
    AlphaNotNumbers,
    #[error(
        "name {0:?} must be non-empty letters, digits, '-' or '_' (it names the results folder)"
    )]
    BadName(String),
    #[error("scene {0}: alpha is an empty list")]
    EmptySweep(usize),
    #[error(
        "scene {scene}: {} has no effect on model = \"langevin\" (the paper's Langevin equation has no positions, shear or temperature of its own: it is the theory in the time unit s); remove {}",
        keys.join(", "),
        if keys.len() == 1 { "it" } else { "them" }
    )]
    IgnoredByLangevin {
        scene: usize,
        keys: Vec<&'static str>,
    },
    /// A key's value that the theory refuses (`dim`, `alpha`).
    #[error("{key}")]
    Theory {
        key: &'static str,
        #[source]
        source: TheoryError,
    },
    #[error(transparent)]
    Prediction(#[from] TheoryError),
    #[error("{key} must be a finite number > 0, got {value}")]
    NotPositive { key: &'static str, value: f64 },
    #[error("{key} must be a finite number ≥ 0{unit}, got {value}")]
    Negative {
        key: &'static str,
        value: f64,
        unit: &'static str,
    },
    #[error("{key} must be at least 2{}", why.map(|w| format!(" ({w})")).unwrap_or_else(|| format!(", got {value}")))]
    BelowTwo {
        key: &'static str,
        value: u64,
        why: Option<&'static str>,
    },
    #[error("{key} is a relative error bar, between 0 and 1 (0.02 for 2%), got {value}")]
    NotRelative { key: &'static str, value: f64 },
    #[error("density: {0}")]
    Placement(String),
    #[error(
        "density: n = {density} is a packing fraction φ = {phi:.3}, past the fluid's freezing at φ ≈ {freezing} where {law} contact value χ (the Enskog rate) holds: model = \"{model}\" needs a fluid"
    )]
    PastFreezing {
        model: &'static str,
        density: f64,
        phi: f64,
        freezing: f64,
        law: &'static str,
    },
    #[error("the Enskog temperature at n = {density}")]
    EnskogTemperature {
        density: f64,
        #[source]
        source: TheoryError,
    },
    #[error("give shear_rate or steady_temperature, not both")]
    BothShears,
    #[error("an elastic gas has no steady sheared state: steady_temperature needs α < 1")]
    ElasticSteadyTemperature,
    #[error("an elastic gas under shear heats up forever: no steady state at α = 1")]
    ElasticSheared,
    #[error("the Langevin model needs α < 1 (its relaxation rate ζ̄0 vanishes at α = 1)")]
    ElasticLangevin,
    #[error(
        "measure = {measure} collisions per particle ({measure_s:.3} s) is shorter than twice max_lag ({max_lag:.4} s{}): the correlation at long lags would rest on almost nothing; measure at least {:.0} collisions per particle",
        if *default_lag { ", the default" } else { "" },
        (2.0 * max_lag * nu).ceil()
    )]
    MeasureShort {
        measure: f64,
        measure_s: f64,
        max_lag: f64,
        default_lag: bool,
        /// Collisions per particle per unit s.
        nu: f64,
    },
    #[error("max_lag / sample_every = {0} lags: raise sample_every or lower max_lag")]
    TooManyLags(usize),
    #[error(
        "sample_every = {sample_every} s gives {samples} samples in measure = {measure} collisions per particle ({measure_s:.3} s): at least 10 are needed; sample more often or measure longer"
    )]
    TooFewSamples {
        sample_every: f64,
        samples: f64,
        measure: f64,
        measure_s: f64,
    },
    #[error("tc_guard (the TC model against inelastic collapse) applies to model = \"md\" only")]
    TcGuardNotMd,
    #[error(
        "model = \"auto\" picks the cheapest model within the accuracy asked: give target_error (e.g. 0.02 for 2% on N⟨ε²⟩)"
    )]
    AutoWithoutTarget,
    #[error(
        "snapshots need particle positions, which only MD has: write model = \"md\" rather than \"auto\""
    )]
    AutoWithSnapshots,
    /// `model = "auto"` needs the model map (`usf plan` refuses the same way): never a
    /// silent fall-back to MD.
    #[error("model = \"auto\" cannot choose: {0}")]
    AutoWithoutMap(String),
    #[error("snapshot_trajectories names whose snapshots are taken: give snapshots too")]
    SnapshotTrajectoriesAlone,
    #[error("snapshots need particle positions: model = \"{}\" has none (MD only)", .0.name())]
    SnapshotsWithoutPositions(ModelKind),
    #[error(
        "snapshots: {at} collisions per particle is outside the run (0 to {end:.1}, warm-up included)"
    )]
    SnapshotOutside { at: f64, end: f64 },
    #[error("snapshots must be increasing times, got {before} then {at}")]
    SnapshotsNotIncreasing { before: f64, at: f64 },
    #[error("snapshot_trajectories: the scene runs trajectories 0 to {last}, not {asked}")]
    SnapshotTrajectory { last: u64, asked: u64 },
    #[error(
        "max_trajectories caps the rounds of target_error or target_rate_error: give one of them"
    )]
    CapWithoutTarget,
    #[error("max_trajectories = {max} is below one round of trajectories = {trajectories}")]
    CapBelowRound { max: u64, trajectories: u64 },
}

fn line_prefix(line: Option<usize>) -> String {
    line.map(|l| format!("line {l}: ")).unwrap_or_default()
}

impl ConfigError {
    /// This error, found in scene `scene` (counted from 1) at `alpha`.
    pub fn in_scene(self, scene: usize, alpha: f64) -> ConfigError {
        ConfigError::InScene {
            scene,
            alpha,
            source: Box::new(self),
        }
    }
}
