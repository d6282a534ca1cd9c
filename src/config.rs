//! Run configuration files (TOML): a name, a master seed, scene defaults, and a list of
//! scenes in which `alpha` may be a list — each value becomes one scene of the sweep.
//! Every key is defined once in [`keys`]; unknown keys are refused, and every refusal is a
//! [`ConfigError`].

mod error;
pub mod keys;

pub use error::ConfigError;
pub use keys::SceneSpec;

use crate::scene::{ModelKind, Scene, collisions_per_unit_s};
use crate::theory::{self, Dim, Prediction};
use keys::{default, key};
use serde::{Deserialize, Serialize};
use std::path::Path;

type Result<T, E = ConfigError> = std::result::Result<T, E>;

/// A whole run as written in its file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The file it was read from, named in every error about it.
    #[serde(skip)]
    pub source: Option<std::path::PathBuf>,
    pub name: String,
    pub seed: u64,
    /// Minutes of the run's wall time between periodic checkpoints (0: none); not part of
    /// the physics, so not of the configuration's hash.
    pub checkpoint_every: Option<f64>,
    #[serde(default)]
    pub defaults: SceneSpec,
    #[serde(default, rename = "scene")]
    pub scenes: Vec<SceneSpec>,
}

/// `alpha = 0.9` or `alpha = [0.9, 0.8]`.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum OneOrMany {
    One(f64),
    Many(Vec<f64>),
}

impl<'de> Deserialize<'de> for OneOrMany {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let number = |v: &toml::Value| match v {
            toml::Value::Float(x) => Some(*x),
            toml::Value::Integer(n) => Some(*n as f64),
            _ => None,
        };
        let value = toml::Value::deserialize(d)?;
        let list = match &value {
            toml::Value::Array(a) => a.iter().map(number).collect::<Option<Vec<f64>>>(),
            _ => None,
        };
        match (number(&value), list) {
            (Some(x), _) => Ok(OneOrMany::One(x)),
            (None, Some(v)) => Ok(OneOrMany::Many(v)),
            _ => Err(serde::de::Error::custom(ConfigError::AlphaNotNumbers)),
        }
    }
}

/// The model a scene asks for: one of the models, or `auto`, the cheapest whose expected
/// systematic on N⟨ε²⟩ at the scene is below its `target_error` ([`crate::planner`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelChoice {
    Md,
    Dsmc,
    Langevin,
    Enskog,
    Spatial,
    Auto,
}

impl ModelChoice {
    /// Every choice by the name a config gives it.
    const NAMED: [(&'static str, ModelChoice); 6] = [
        ("md", ModelChoice::Md),
        ("dsmc", ModelChoice::Dsmc),
        ("langevin", ModelChoice::Langevin),
        ("enskog", ModelChoice::Enskog),
        ("spatial", ModelChoice::Spatial),
        ("auto", ModelChoice::Auto),
    ];

    /// The names, as a message lists them: "`md`, `dsmc`, …".
    pub fn listed() -> String {
        Self::NAMED
            .iter()
            .map(|(n, _)| format!("`{n}`"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    pub fn fixed(self) -> Option<ModelKind> {
        match self {
            ModelChoice::Md => Some(ModelKind::Md),
            ModelChoice::Dsmc => Some(ModelKind::Dsmc),
            ModelChoice::Langevin => Some(ModelKind::Langevin),
            ModelChoice::Enskog => Some(ModelKind::Enskog),
            ModelChoice::Spatial => Some(ModelKind::Spatial),
            ModelChoice::Auto => None,
        }
    }
}

impl<'de> Deserialize<'de> for ModelChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Name;
        impl serde::de::Visitor<'_> for Name {
            type Value = ModelChoice;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "one of {}", ModelChoice::listed())
            }
            fn visit_str<E: serde::de::Error>(self, given: &str) -> Result<ModelChoice, E> {
                let named = ModelChoice::NAMED.iter();
                match named.clone().find(|(n, _)| *n == given) {
                    Some((_, m)) => Ok(*m),
                    None => Err(E::custom(ConfigError::UnknownModel {
                        given: given.to_string(),
                        nearest: keys::nearest(given, named.map(|(n, _)| *n)),
                    })),
                }
            }
        }
        d.deserialize_str(Name)
    }
}

/// The snapshots of one scene: at each time (collisions per particle, increasing) of each
/// trajectory named. Output only: not part of the scene's physics, its hash or its partial.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SnapshotRequest {
    pub cpp: Vec<f64>,
    pub trajectories: Vec<u64>,
}

/// The paper's scene (Fig. 1–3): the built-in defaults.
pub const PAPER_PARTICLES: u64 = 2000;
pub const PAPER_DENSITY: f64 = 0.02;
pub const PAPER_SHEAR_RATE: f64 = 6.32e-3;

impl RunConfig {
    pub fn from_file(path: &Path) -> Result<RunConfig> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut c = RunConfig::from_toml(&text).map_err(|e| ConfigError::InFile {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        c.source = Some(path.to_path_buf());
        Ok(c)
    }

    pub fn from_toml(text: &str) -> Result<RunConfig> {
        let line = |at: usize| text[..at.min(text.len())].matches('\n').count() + 1;
        let toml_error = |e: toml::de::Error| ConfigError::Toml {
            line: e.span().map(|s| line(s.start)),
            message: e.message().trim().replace('\n', " "),
        };
        let doc = toml::de::DeTable::parse(text).map_err(toml_error)?;
        let unknown = keys::first_unknown(doc.get_ref());
        let c = match (toml::from_str::<RunConfig>(text), unknown) {
            // Whichever mistake comes first in the file.
            (Err(e), Some((at, _))) if e.span().is_some_and(|s| s.start < at) => {
                return Err(toml_error(e));
            }
            (_, Some((at, key))) => return Err(keys::unknown_key(Some(line(at)), key)),
            (Err(e), None) => return Err(toml_error(e)),
            (Ok(c), None) => c,
        };
        if c.name.is_empty()
            || !c
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
        {
            return Err(ConfigError::BadName(c.name));
        }
        Ok(c)
    }

    /// Expands the sweep into scenes, validating every one.
    pub fn scenes(&self) -> Result<Vec<Scene>> {
        Ok(self.expand_all()?.0)
    }

    /// Each scene's snapshots (empty where none are asked for), in scene order.
    pub fn snapshots(&self) -> Result<Vec<SnapshotRequest>> {
        Ok(self.expand_all()?.1)
    }

    /// Every scene's plan ([`crate::planner`]) beside the scene each model would run, for
    /// `usf plan`: the config's scenes in order, whatever model each names.
    pub fn plan_rows(&self) -> anyhow::Result<Vec<PlanRow>> {
        let scenes = self.scenes()?;
        let mut rows = Vec::new();
        let mut index = 0;
        for own in self.specs() {
            let spec = own.or(&self.defaults);
            for alpha in alphas(&spec, 0)? {
                let scene = scenes[index].clone();
                let plan = match spec.model {
                    Some(ModelChoice::Auto) => choose(&spec, alpha)?,
                    _ => crate::planner::plan(&crate::planner::PlanInput::of_scene(&scene)),
                };
                rows.push(PlanRow {
                    requested: spec.model.unwrap_or_else(default::model),
                    variants: variants(&spec, alpha),
                    scene,
                    plan,
                });
                index += 1;
            }
        }
        Ok(rows)
    }

    fn specs(&self) -> Vec<SceneSpec> {
        if self.scenes.is_empty() {
            vec![SceneSpec::default()]
        } else {
            self.scenes.clone()
        }
    }

    fn expand_all(&self) -> Result<(Vec<Scene>, Vec<SnapshotRequest>)> {
        self.expand().map_err(|e| match &self.source {
            Some(path) => ConfigError::InFile {
                path: path.clone(),
                source: Box::new(e),
            },
            None => ConfigError::InConfig(Box::new(e)),
        })
    }

    fn expand(&self) -> Result<(Vec<Scene>, Vec<SnapshotRequest>)> {
        let specs = self.specs();
        let mut out = Vec::new();
        let mut shots = Vec::new();
        for (k, own) in specs.iter().enumerate() {
            let spec = own.or(&self.defaults);
            if spec.model == Some(ModelChoice::Langevin) {
                // The Langevin equation has no positions, shear or temperature of its own:
                // such keys written for its scene would be silently without effect. (Keys
                // of [defaults] meant for the other models' scenes are simply not used.)
                let ignored: Vec<&str> = [
                    ("density", own.density.is_some()),
                    ("shear_rate", own.shear_rate.is_some()),
                    ("steady_temperature", own.steady_temperature.is_some()),
                    ("initial_temperature", own.initial_temperature.is_some()),
                ]
                .into_iter()
                .filter_map(|(key, set)| set.then_some(key))
                .collect();
                if !ignored.is_empty() {
                    return Err(ConfigError::IgnoredByLangevin {
                        scene: k + 1,
                        keys: ignored,
                    });
                }
            }
            for alpha in alphas(&spec, k)? {
                let index = out.len() as u32;
                let in_scene = |e: ConfigError| e.in_scene(k + 1, alpha);
                let scene = match spec.model {
                    Some(ModelChoice::Auto) => {
                        let plan = choose(&spec, alpha).map_err(in_scene)?;
                        let mut scene =
                            resolve(&spec, alpha, index, plan.choice).map_err(in_scene)?;
                        split_total(&mut scene, &plan);
                        scene
                    }
                    Some(m) => resolve(&spec, alpha, index, m.fixed().unwrap_or(ModelKind::Md))
                        .map_err(in_scene)?,
                    None => resolve(&spec, alpha, index, ModelKind::Md).map_err(in_scene)?,
                };
                shots.push(resolve_snapshots(&spec, &scene).map_err(in_scene)?);
                out.push(scene);
            }
        }
        Ok((out, shots))
    }
}

/// One scene of `usf plan`: what the config asks, the scene it runs, its plan, and the
/// scene of each model of the ladder (or why that model cannot run it).
pub struct PlanRow {
    pub requested: ModelChoice,
    pub scene: Scene,
    pub plan: crate::planner::Plan,
    pub variants: Vec<(ModelKind, anyhow::Result<Scene>)>,
}

/// The α of the `k`-th scene spec.
fn alphas(spec: &SceneSpec, k: usize) -> Result<Vec<f64>> {
    match spec.alpha.clone().unwrap_or_else(default::alpha) {
        OneOrMany::One(a) => Ok(vec![a]),
        OneOrMany::Many(v) if v.is_empty() => Err(ConfigError::EmptySweep(k + 1)),
        OneOrMany::Many(v) => Ok(v),
    }
}

/// The plan of a scene written with `model = "auto"`: the gas as the spec gives it, judged
/// against its `target_error` (which it needs: the choice is made for an accuracy).
pub fn choose(spec: &SceneSpec, alpha: f64) -> Result<crate::planner::Plan> {
    let Some(target) = spec.target_error else {
        return Err(ConfigError::AutoWithoutTarget);
    };
    if spec.snapshots.is_some() {
        return Err(ConfigError::AutoWithSnapshots);
    }
    // Resolving the scene as MD validates every key once, with the errors MD gives.
    let md = resolve(spec, alpha, 0, ModelKind::Md)?;
    let mut input = crate::planner::PlanInput::of_scene(&md);
    input.target = target;
    input.target_given = true;
    crate::planner::try_plan(&input).map_err(|e| ConfigError::AutoWithoutMap(format!("{e:#}")))
}

/// A cheaper model the planner chose runs to the statistical share of the total error asked
/// (the rest is its systematic's bound); the scene keeps the total, which its plan is of.
fn split_total(scene: &mut Scene, plan: &crate::planner::Plan) {
    let (Some(share), Some(target)) = (plan.chosen_share(), scene.target.as_mut()) else {
        return;
    };
    target.total = Some(crate::scene::TotalError {
        n_eps2: plan.input.target,
        rate: plan.input.rate_target,
    });
    target.n_eps2 = Some(share.n_eps2);
    target.rate = share.rate.or(target.rate);
}

/// Every model's scene for one α of `spec`, as `usf plan` compares them: the resolved scene,
/// or why that model cannot run it.
pub fn variants(spec: &SceneSpec, alpha: f64) -> Vec<(ModelKind, anyhow::Result<Scene>)> {
    crate::planner::LADDER
        .iter()
        .map(|&m| (m, resolve(spec, alpha, 0, m).map_err(anyhow::Error::from)))
        .collect()
}

fn resolve(spec: &SceneSpec, alpha: f64, index: u32, model: ModelKind) -> Result<Scene> {
    let gas = gas(spec, alpha, model)?;
    let drive = drive(spec, alpha, model, &gas)?;
    let trajectories =
        key::trajectories.check_count(spec.trajectories.unwrap_or_else(default::trajectories))?;
    let sampling = sampling(spec, model, &gas, drive.shear_rate)?;
    let tc_guard = key::tc_guard.check(spec.tc_guard.unwrap_or_else(default::tc_guard))?;
    if tc_guard > 0.0 && model != ModelKind::Md {
        return Err(ConfigError::TcGuardNotMd);
    }
    let target = resolve_target(spec, trajectories)?;
    Ok(Scene {
        index,
        model,
        dim: gas.dim,
        particles: gas.particles,
        density: gas.density,
        alpha,
        shear_rate: drive.shear_rate,
        initial_temperature: drive.initial_temperature,
        reference_temperature: drive.reference_temperature,
        trajectories,
        warmup: sampling.warmup,
        measure: sampling.measure,
        sample_every: sampling.sample_every,
        lags: sampling.lags,
        tc_guard,
        target,
    })
}

/// What a scene simulates: its dimension, size and density (checked against what the model
/// can hold), and the theory's prediction at its α.
struct Gas {
    dim: Dim,
    prediction: Prediction,
    particles: u64,
    density: f64,
}

fn gas(spec: &SceneSpec, alpha: f64, model: ModelKind) -> Result<Gas> {
    let theory = |key: &'static str| move |source| ConfigError::Theory { key, source };
    let dim = Dim::new(spec.dim.unwrap_or_else(default::dim)).map_err(theory(key::dim.name))?;
    theory::check_restitution(alpha).map_err(theory(key::alpha.name))?;
    let prediction = Prediction::new(alpha, dim)?;
    let particles =
        key::particles.check_count(spec.particles.unwrap_or_else(default::particles))?;
    let density = key::density.check(spec.density.unwrap_or_else(default::density))?;
    if model == ModelKind::Md {
        crate::md::setup::check_placement(dim, particles, density)
            .map_err(ConfigError::Placement)?;
    }
    // Henderson's and Carnahan–Starling's contact values describe the fluid up to its
    // freezing (φ ≈ 0.69 for disks, 0.49 for spheres); past it there is no homogeneous
    // Enskog fluid to simulate.
    if matches!(model, ModelKind::Enskog | ModelKind::Spatial) {
        let phi = theory::packing_fraction(dim, density);
        let (freezing, law) = match dim {
            Dim::Two => (0.69, "Henderson's"),
            Dim::Three => (0.49, "Carnahan–Starling's"),
        };
        if phi >= freezing {
            return Err(ConfigError::PastFreezing {
                model: model.name(),
                density,
                phi,
                freezing,
                law,
            });
        }
    }
    Ok(Gas {
        dim,
        prediction,
        particles,
        density,
    })
}

/// What holds the gas in its state: the shear rate, the temperature the sampling grid is
/// scaled to (the steady one under shear) and the one it starts at.
struct Drive {
    shear_rate: f64,
    reference_temperature: f64,
    initial_temperature: f64,
}

fn drive(spec: &SceneSpec, alpha: f64, model: ModelKind, gas: &Gas) -> Result<Drive> {
    let (dim, density) = (gas.dim, gas.density);
    // MD collides χ times more often than the dilute gas of the same density (Enskog), which
    // lowers its steady temperature by χ² at a given shear: the dilute prediction at density
    // χ n. The collisional transfer (the shear carried across the contact) then raises it by
    // a factor from Grad's closure of the Enskog equation, +3% at the paper's n = 0.02 and
    // ×1.8 at φ = 0.2 (α = 0.9, d = 2). Together they set the sampling grid to within ~2% of
    // MD's and the Enskog DSMC's steady T at α = 0.9 up to φ = 0.2 (results/density). DSMC is
    // the dilute gas.
    let dense = model.is_dense();
    let collision_density = if dense {
        density * theory::contact_value(dim, density)
    } else {
        density
    };
    let sheared = spec.steady_temperature.is_some()
        || spec.shear_rate.unwrap_or_else(default::shear_rate) > 0.0;
    let transfer = if dense && sheared && alpha < 1.0 {
        theory::enskog::transfer_temperature_factor(alpha, dim, density)
            .map_err(|source| ConfigError::EnskogTemperature { density, source })?
    } else {
        1.0
    };
    let (shear_rate, reference_temperature) = match (spec.shear_rate, spec.steady_temperature) {
        (Some(_), Some(_)) => return Err(ConfigError::BothShears),
        (_, Some(t)) => {
            let t = key::steady_temperature.check(t)?;
            if alpha == 1.0 {
                return Err(ConfigError::ElasticSteadyTemperature);
            }
            (
                crate::scene::Scene::shear_for_temperature(
                    dim,
                    alpha,
                    collision_density,
                    t / transfer,
                ),
                t,
            )
        }
        (a, None) => {
            let a = key::shear_rate.check(a.unwrap_or_else(default::shear_rate))?;
            if a > 0.0 && alpha == 1.0 {
                return Err(ConfigError::ElasticSheared);
            }
            let t = if a > 0.0 {
                transfer
                    * theory::steady_temperature(a, collision_density, gas.prediction.a_s_grad)?
            } else {
                spec.initial_temperature.unwrap_or(1.0)
            };
            (a, t)
        }
    };
    let reference_temperature = if model == ModelKind::Langevin {
        1.0
    } else {
        reference_temperature
    };
    if model == ModelKind::Langevin && alpha == 1.0 {
        return Err(ConfigError::ElasticLangevin);
    }
    let initial_temperature = key::initial_temperature
        .check(spec.initial_temperature.unwrap_or(reference_temperature))?;
    Ok(Drive {
        shear_rate,
        reference_temperature,
        initial_temperature,
    })
}

/// How a scene is sampled: warm-up and measure (collisions per particle), the interval
/// between samples and the correlation's lags, by default from the theory's rates.
struct Sampling {
    warmup: f64,
    measure: f64,
    sample_every: f64,
    lags: usize,
}

fn sampling(spec: &SceneSpec, model: ModelKind, gas: &Gas, shear_rate: f64) -> Result<Sampling> {
    let prediction = &gas.prediction;
    // Correlation time ~ 1/ζ̄0 in s (at α = 1 the energy of an isolated gas is constant,
    // and its correlation time is the collision time).
    let tau = if prediction.zeta0_bar > 0.0 {
        1.0 / prediction.zeta0_bar
    } else {
        1.0
    };
    let nu = collisions_per_unit_s(gas.dim);
    // The warm-up must outlast the relaxation of the initial state: 10 relaxation times of
    // the energy leave e^-10 of the initial offset (the predicted steady temperature is a
    // few percent off), and never fewer than 50 collisions per particle (the velocity
    // distribution's own relaxation). At α = 0.99 in the paper's scene that is ~1000.
    let relaxation = crate::scene::expected_slow_rate(model, shear_rate, prediction);
    let warmup_default = if relaxation > 0.0 {
        (10.0 / relaxation * nu).max(50.0)
    } else {
        50.0
    };
    let warmup = key::warmup.check(spec.warmup.unwrap_or(warmup_default))?;
    let sample_every = key::sample_every.check(spec.sample_every.unwrap_or(tau / 20.0))?;
    // Six correlation times, and at least 10% beyond the end of the fit window the theory's
    // rates place: at small α the fast mode is close to the slow one and the window starts
    // late (d = 3, α = 0.3: it ends at 1.8/ζ̄0).
    let expected = crate::scene::expected_rates(model, shear_rate, prediction);
    let window_end = if expected.slow > 0.0 {
        crate::stats::WindowRule::default().place(expected)[1]
    } else {
        0.0
    };
    let max_lag_default = (6.0 * tau).max(1.1 * window_end);
    let max_lag = key::max_lag.check(spec.max_lag.unwrap_or(max_lag_default))?;
    let measure = key::measure.check(spec.measure.unwrap_or(400.0 * tau * nu).max(0.0))?;
    let measure_s = measure / nu;
    if measure_s < 2.0 * max_lag {
        return Err(ConfigError::MeasureShort {
            measure,
            measure_s,
            max_lag,
            default_lag: spec.max_lag.is_none(),
            nu,
        });
    }
    let lags = (max_lag / sample_every).ceil() as usize;
    if lags > 100_000 {
        return Err(ConfigError::TooManyLags(lags));
    }
    // Fewer samples than this give no N⟨ε²⟩ worth the name (and no histogram at all).
    let samples = (measure_s / sample_every).floor();
    if samples < 10.0 {
        return Err(ConfigError::TooFewSamples {
            sample_every,
            samples,
            measure,
            measure_s,
        });
    }
    Ok(Sampling {
        warmup,
        measure,
        sample_every,
        lags,
    })
}

/// `snapshots` within the run, for a model with positions, of trajectories it runs.
fn resolve_snapshots(spec: &SceneSpec, scene: &Scene) -> Result<SnapshotRequest> {
    let Some(cpp) = spec.snapshots.clone() else {
        if spec.snapshot_trajectories.is_some() {
            return Err(ConfigError::SnapshotTrajectoriesAlone);
        }
        return Ok(SnapshotRequest::default());
    };
    if scene.model != ModelKind::Md {
        return Err(ConfigError::SnapshotsWithoutPositions(scene.model));
    }
    let end = scene.warmup + scene.measure;
    for (k, &at) in cpp.iter().enumerate() {
        if !(at.is_finite() && (0.0..=end).contains(&at)) {
            return Err(ConfigError::SnapshotOutside { at, end });
        }
        if k > 0 && at <= cpp[k - 1] {
            return Err(ConfigError::SnapshotsNotIncreasing {
                before: cpp[k - 1],
                at,
            });
        }
    }
    let trajectories = spec
        .snapshot_trajectories
        .clone()
        .unwrap_or_else(default::snapshot_trajectories);
    if let Some(&asked) = trajectories
        .iter()
        .find(|&&t| t >= scene.max_trajectories())
    {
        return Err(ConfigError::SnapshotTrajectory {
            last: scene.max_trajectories() - 1,
            asked,
        });
    }
    Ok(SnapshotRequest { cpp, trajectories })
}

/// Rounds are as large as `trajectories`; without `max_trajectories`, at most 50 of them.
const DEFAULT_MAX_ROUNDS: u64 = 50;

fn resolve_target(spec: &SceneSpec, trajectories: u64) -> Result<Option<crate::scene::Target>> {
    let n_eps2 = spec
        .target_error
        .map(|e| key::target_error.check(e))
        .transpose()?;
    let rate = spec
        .target_rate_error
        .map(|e| key::target_rate_error.check(e))
        .transpose()?;
    if n_eps2.is_none() && rate.is_none() {
        if spec.max_trajectories.is_some() {
            return Err(ConfigError::CapWithoutTarget);
        }
        return Ok(None);
    }
    let max_trajectories = spec
        .max_trajectories
        .unwrap_or(DEFAULT_MAX_ROUNDS * trajectories);
    if max_trajectories < trajectories {
        return Err(ConfigError::CapBelowRound {
            max: max_trajectories,
            trajectories,
        });
    }
    Ok(Some(crate::scene::Target {
        n_eps2,
        rate,
        max_trajectories,
        total: None,
    }))
}

/// FNV-1a over the postcard bytes of (seed, scenes): names a run's physics, so partials
/// of different configurations are never merged. Binary, so that two scenes whose floats
/// differ in the last bit hash apart and a scene read back from a partial hashes the same.
///
/// The scenes hash in partial format 6's layout, and a planner's totals (format 7) only where
/// some scene has one: a config without `model = "auto"` hashes as it did before them, so
/// that its checkpoints resume.
pub fn config_hash(seed: u64, scenes: &[Scene]) -> u64 {
    use crate::results::partial::scene_v6::SceneV6;
    let layout: Vec<SceneV6> = scenes.iter().map(SceneV6::from).collect();
    let mut bytes = postcard::to_stdvec(&(seed, layout)).expect("scenes serialize");
    let totals: Vec<_> = scenes
        .iter()
        .map(|s| s.target.and_then(|t| t.total))
        .collect();
    if totals.iter().any(Option::is_some) {
        bytes.extend(postcard::to_stdvec(&totals).expect("totals serialize"));
    }
    fnv1a(&bytes)
}

/// FNV-1a, 64 bits: the config hash, and the checksum of partial files.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fields serde's derive accepts, as its unknown-field error lists them.
    fn accepted<T: serde::de::DeserializeOwned + std::fmt::Debug>(toml_text: &str) -> Vec<String> {
        let err = toml::from_str::<T>(toml_text).unwrap_err().to_string();
        let list = err
            .split("expected one of ")
            .nth(1)
            .unwrap_or_else(|| panic!("no field list in {err:?}"));
        let list = list.lines().next().unwrap();
        list.split('`')
            .skip(1)
            .step_by(2)
            .map(String::from)
            .collect()
    }

    #[test]
    fn keys_are_the_fields_the_parser_accepts() {
        let top = accepted::<RunConfig>("name = \"t\"\nseed = 1\ncolour = 1\n");
        let scene = accepted::<SceneSpec>("colour = 1\n");
        let parsed: Vec<String> = top.into_iter().chain(scene).collect();
        println!("parser: {parsed:?}");
        assert_eq!(parsed, keys::names());
    }

    #[test]
    fn a_scene_names_one_way_of_giving_the_shear_and_inherits_neither_other() {
        let c = RunConfig::from_toml(
            "name = \"t\"\nseed = 1\n[defaults]\nshear_rate = 0.01\ndim = 3\n[[scene]]\nsteady_temperature = 1.0\n",
        )
        .unwrap();
        let spec = c.scenes[0].or(&c.defaults);
        assert_eq!(spec.shear_rate, None);
        assert_eq!(spec.steady_temperature, Some(1.0));
        assert_eq!(spec.dim, Some(3));
    }

    #[test]
    fn the_first_mistake_in_the_file_is_the_one_reported() {
        for (text, needle) in [
            (
                "name = \"t\"\nseed = 1\n[[scene]]\nalpha = \"x\"\ncolour = 1\n",
                "line 4: alpha must be a number",
            ),
            (
                "name = \"t\"\nseed = 1\n[[scene]]\ncolour = 1\nalpha = \"x\"\n",
                "line 4: unknown key `colour`",
            ),
            (
                "name = \"t\"\nseed = 1\n[defaults]\nmodle = \"md\"\n",
                "line 4: unknown key `modle`: did you mean `model`?",
            ),
            (
                "name = \"t\"\nseed = 1\n[[scene]]\nmodel = \"dsnc\"\n",
                "did you mean `dsmc`?",
            ),
        ] {
            let msg = RunConfig::from_toml(text).unwrap_err().to_string();
            assert!(msg.contains(needle), "{text}: {msg}");
        }
    }

    #[test]
    fn sweep_expands_in_order_and_defaults_apply() {
        let c = RunConfig::from_toml(
            r#"
            name = "t"
            seed = 1
            [defaults]
            model = "langevin"
            trajectories = 4
            [[scene]]
            alpha = [0.9, 0.7]
            [[scene]]
            model = "dsmc"
            alpha = 0.8
            steady_temperature = 1.0
            "#,
        )
        .unwrap();
        let s = c.scenes().unwrap();
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].alpha, s[1].alpha, s[2].alpha), (0.9, 0.7, 0.8));
        assert_eq!(s[2].index, 2);
        assert_eq!(s[2].model, ModelKind::Dsmc);
        assert!((s[2].reference_temperature - 1.0).abs() < 1e-12);
        assert!(s.iter().all(|s| s.trajectories == 4));
    }

    #[test]
    fn bad_configs_are_refused_with_reasons() {
        for (text, needle) in [
            ("name = \"t\"\nseed = 1\ncolour = 3", "unknown key `colour`"),
            ("name = \"t\"\nseed = 1\n[[scene]]\nalpha = 1.5", "α"),
            ("name = \"a b\"\nseed = 1", "name"),
            (
                "name = \"t\"\nseed = 1\n[[scene]]\nmodel = \"langevin\"\nmeasure = 1000.0\nsample_every = 1000.0\nmax_lag = 1.0",
                "at least 10 are needed",
            ),
            (
                "name = \"t\"\nseed = 1\n[[scene]]\ntrajectories = 1",
                "at least 2",
            ),
            (
                "name = \"t\"\nseed = 1\n[[scene]]\nmeasure = 10.0\nmax_lag = 100.0",
                "shorter than twice",
            ),
        ] {
            let err = anyhow::Error::from(
                RunConfig::from_toml(text)
                    .and_then(|c| c.scenes())
                    .expect_err(text),
            );
            let msg = format!("{err:#}");
            assert!(msg.contains(needle), "{text}: {msg}");
        }
    }

    #[test]
    fn hash_changes_with_the_physics() {
        let c = RunConfig::from_toml("name = \"t\"\nseed = 1").unwrap();
        let s = c.scenes().unwrap();
        let h = config_hash(1, &s);
        assert_eq!(h, config_hash(1, &s));
        assert_ne!(h, config_hash(2, &s));
        // One unit in the last place of one float is another physics.
        let mut t = s.clone();
        t[0].shear_rate = f64::from_bits(t[0].shear_rate.to_bits() + 1);
        assert_ne!(h, config_hash(1, &t));
    }
}
