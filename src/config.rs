//! Run configuration files (TOML): a name, a master seed, scene defaults, and a list of
//! scenes in which `alpha` may be a list — each value becomes one scene of the sweep.
//! Unknown keys are rejected; every key and its unit is documented in `configs/`.

use crate::scene::{ModelKind, Scene, collisions_per_unit_s};
use crate::theory::{self, Dim, Prediction};
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::Path;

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
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum OneOrMany {
    One(f64),
    Many(Vec<f64>),
}

/// The model a scene asks for: one of the models, or `auto`, the cheapest whose expected
/// systematic on N⟨ε²⟩ at the scene is below its `target_error` ([`crate::planner`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelChoice {
    Md,
    Dsmc,
    Langevin,
    Enskog,
    Auto,
}

impl ModelChoice {
    pub fn fixed(self) -> Option<ModelKind> {
        match self {
            ModelChoice::Md => Some(ModelKind::Md),
            ModelChoice::Dsmc => Some(ModelKind::Dsmc),
            ModelChoice::Langevin => Some(ModelKind::Langevin),
            ModelChoice::Enskog => Some(ModelKind::Enskog),
            ModelChoice::Auto => None,
        }
    }
}

/// Keys of a scene; each falls back to `[defaults]`, then to the built-in default.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    pub model: Option<ModelChoice>,
    pub dim: Option<u32>,
    pub particles: Option<u64>,
    pub density: Option<f64>,
    pub alpha: Option<OneOrMany>,
    pub shear_rate: Option<f64>,
    pub steady_temperature: Option<f64>,
    pub initial_temperature: Option<f64>,
    pub trajectories: Option<u64>,
    pub warmup: Option<f64>,
    pub measure: Option<f64>,
    pub sample_every: Option<f64>,
    pub max_lag: Option<f64>,
    pub tc_guard: Option<f64>,
    pub target_error: Option<f64>,
    pub target_rate_error: Option<f64>,
    pub max_trajectories: Option<u64>,
    pub snapshots: Option<Vec<f64>>,
    pub snapshot_trajectories: Option<Vec<u64>>,
}

/// The snapshots of one scene: at each time (collisions per particle, increasing) of each
/// trajectory named. Output only: not part of the scene's physics, its hash or its partial.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SnapshotRequest {
    pub cpp: Vec<f64>,
    pub trajectories: Vec<u64>,
}

impl SceneSpec {
    fn or(&self, d: &SceneSpec) -> SceneSpec {
        SceneSpec {
            model: self.model.or(d.model),
            dim: self.dim.or(d.dim),
            particles: self.particles.or(d.particles),
            density: self.density.or(d.density),
            alpha: self.alpha.clone().or_else(|| d.alpha.clone()),
            // The two ways of giving the shear belong together: a scene that names one
            // does not inherit the other.
            shear_rate: if self.steady_temperature.is_some() {
                self.shear_rate
            } else {
                self.shear_rate.or(d.shear_rate)
            },
            steady_temperature: if self.shear_rate.is_some() {
                self.steady_temperature
            } else {
                self.steady_temperature.or(d.steady_temperature)
            },
            initial_temperature: self.initial_temperature.or(d.initial_temperature),
            trajectories: self.trajectories.or(d.trajectories),
            warmup: self.warmup.or(d.warmup),
            measure: self.measure.or(d.measure),
            sample_every: self.sample_every.or(d.sample_every),
            max_lag: self.max_lag.or(d.max_lag),
            tc_guard: self.tc_guard.or(d.tc_guard),
            target_error: self.target_error.or(d.target_error),
            target_rate_error: self.target_rate_error.or(d.target_rate_error),
            max_trajectories: self.max_trajectories.or(d.max_trajectories),
            snapshots: self.snapshots.clone().or_else(|| d.snapshots.clone()),
            snapshot_trajectories: self
                .snapshot_trajectories
                .clone()
                .or_else(|| d.snapshot_trajectories.clone()),
        }
    }
}

/// The paper's scene (Fig. 1–3): the built-in defaults.
pub const PAPER_PARTICLES: u64 = 2000;
pub const PAPER_DENSITY: f64 = 0.02;
pub const PAPER_SHEAR_RATE: f64 = 6.32e-3;

impl RunConfig {
    pub fn from_file(path: &Path) -> Result<RunConfig> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        let mut c =
            RunConfig::from_toml(&text).with_context(|| format!("in config {}", path.display()))?;
        c.source = Some(path.to_path_buf());
        Ok(c)
    }

    pub fn from_toml(text: &str) -> Result<RunConfig> {
        let c: RunConfig = toml::from_str(text).map_err(|e| one_line(text, &e))?;
        if c.name.is_empty()
            || !c
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
        {
            bail!(
                "name {:?} must be non-empty letters, digits, '-' or '_' (it names the results folder)",
                c.name
            );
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
    pub fn plan_rows(&self) -> Result<Vec<PlanRow>> {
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
                    requested: spec.model.unwrap_or(ModelChoice::Md),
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
        self.expand().with_context(|| match &self.source {
            Some(p) => format!("in config {}", p.display()),
            None => "in the config".to_string(),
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
                    bail!(
                        "scene {}: {} has no effect on model = \"langevin\" (the paper's Langevin equation has no positions, shear or temperature of its own: it is the theory in the time unit s); remove {}",
                        k + 1,
                        ignored.join(", "),
                        if ignored.len() == 1 { "it" } else { "them" }
                    );
                }
            }
            for alpha in alphas(&spec, k)? {
                let index = out.len() as u32;
                let model = match spec.model {
                    Some(ModelChoice::Auto) => {
                        choose(&spec, alpha)
                            .with_context(|| format!("scene {} (α = {alpha})", k + 1))?
                            .choice
                    }
                    Some(m) => m.fixed().unwrap_or(ModelKind::Md),
                    None => ModelKind::Md,
                };
                let scene = resolve(&spec, alpha, index, model)
                    .with_context(|| format!("scene {} (α = {alpha})", k + 1))?;
                shots.push(
                    resolve_snapshots(&spec, &scene)
                        .with_context(|| format!("scene {} (α = {alpha})", k + 1))?,
                );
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
    pub variants: Vec<(ModelKind, Result<Scene>)>,
}

/// The α of the `k`-th scene spec.
fn alphas(spec: &SceneSpec, k: usize) -> Result<Vec<f64>> {
    Ok(match &spec.alpha {
        None => vec![0.9],
        Some(OneOrMany::One(a)) => vec![*a],
        Some(OneOrMany::Many(v)) if v.is_empty() => {
            bail!("scene {}: alpha is an empty list", k + 1)
        }
        Some(OneOrMany::Many(v)) => v.clone(),
    })
}

fn positive(what: &str, v: f64) -> Result<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        bail!("{what} must be a finite number > 0, got {v}")
    }
}

/// The plan of a scene written with `model = "auto"`: the gas as the spec gives it, judged
/// against its `target_error` (which it needs: the choice is made for an accuracy).
pub fn choose(spec: &SceneSpec, alpha: f64) -> Result<crate::planner::Plan> {
    let Some(target) = spec.target_error else {
        bail!(
            "model = \"auto\" picks the cheapest model within the accuracy asked: give target_error (e.g. 0.02 for 2% on N⟨ε²⟩)"
        );
    };
    if spec.snapshots.is_some() {
        bail!(
            "snapshots need particle positions, which only MD has: write model = \"md\" rather than \"auto\""
        );
    }
    // Resolving the scene as MD validates every key once, with the errors MD gives.
    let md = resolve(spec, alpha, 0, ModelKind::Md)?;
    let mut input = crate::planner::PlanInput::of_scene(&md);
    input.target = target;
    input.target_given = true;
    Ok(crate::planner::plan(&input))
}

/// Every model's scene for one α of `spec`, as `usf plan` compares them: the resolved scene,
/// or why that model cannot run it.
pub fn variants(spec: &SceneSpec, alpha: f64) -> Vec<(ModelKind, Result<Scene>)> {
    crate::planner::LADDER
        .iter()
        .map(|&m| (m, resolve(spec, alpha, 0, m)))
        .collect()
}

fn resolve(spec: &SceneSpec, alpha: f64, index: u32, model: ModelKind) -> Result<Scene> {
    let gas = gas(spec, alpha, model)?;
    let drive = drive(spec, alpha, model, &gas)?;
    let trajectories = spec.trajectories.unwrap_or(8);
    if trajectories < 2 {
        bail!("trajectories must be at least 2 (error bars come from their spread)");
    }
    let sampling = sampling(spec, model, &gas, drive.shear_rate)?;
    let tc_guard = spec.tc_guard.unwrap_or(0.0);
    if !(tc_guard.is_finite() && tc_guard >= 0.0) {
        bail!("tc_guard must be a finite number ≥ 0 (in s), got {tc_guard}");
    }
    if tc_guard > 0.0 && model != ModelKind::Md {
        bail!("tc_guard (the TC model against inelastic collapse) applies to model = \"md\" only");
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
    let dim = Dim::new(spec.dim.unwrap_or(2)).context("dim")?;
    theory::check_restitution(alpha).context("alpha")?;
    let prediction = Prediction::new(alpha, dim)?;
    let particles = spec.particles.unwrap_or(PAPER_PARTICLES);
    if particles < 2 {
        bail!("particles must be at least 2, got {particles}");
    }
    let density = positive("density", spec.density.unwrap_or(PAPER_DENSITY))?;
    if model == ModelKind::Md {
        crate::md::setup::check_placement(dim, particles, density)
            .map_err(|e| anyhow::anyhow!("density: {e}"))?;
    }
    // Henderson's and Carnahan–Starling's contact values describe the fluid up to its
    // freezing (φ ≈ 0.69 for disks, 0.49 for spheres); past it there is no homogeneous
    // Enskog fluid to simulate.
    if model == ModelKind::Enskog {
        let phi = theory::packing_fraction(dim, density);
        let (freezing, law) = match dim {
            Dim::Two => (0.69, "Henderson's"),
            Dim::Three => (0.49, "Carnahan–Starling's"),
        };
        if phi >= freezing {
            bail!(
                "density: n = {density} is a packing fraction φ = {phi:.3}, past the fluid's freezing at φ ≈ {freezing} where {law} contact value χ (the Enskog rate) holds: model = \"enskog\" needs a fluid"
            );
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
    let dense = matches!(model, ModelKind::Md | ModelKind::Enskog);
    let collision_density = if dense {
        density * theory::contact_value(dim, density)
    } else {
        density
    };
    let sheared =
        spec.steady_temperature.is_some() || spec.shear_rate.unwrap_or(PAPER_SHEAR_RATE) > 0.0;
    let transfer = if dense && sheared && alpha < 1.0 {
        theory::enskog::transfer_temperature_factor(alpha, dim, density)
            .with_context(|| format!("the Enskog temperature at n = {density}"))?
    } else {
        1.0
    };
    let (shear_rate, reference_temperature) = match (spec.shear_rate, spec.steady_temperature) {
        (Some(_), Some(_)) => bail!("give shear_rate or steady_temperature, not both"),
        (_, Some(t)) => {
            let t = positive("steady_temperature", t)?;
            if alpha == 1.0 {
                bail!("an elastic gas has no steady sheared state: steady_temperature needs α < 1");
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
            let a = a.unwrap_or(PAPER_SHEAR_RATE);
            if !(a.is_finite() && a >= 0.0) {
                bail!("shear_rate must be a finite number ≥ 0, got {a}");
            }
            if a > 0.0 && alpha == 1.0 {
                bail!("an elastic gas under shear heats up forever: no steady state at α = 1");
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
        bail!("the Langevin model needs α < 1 (its relaxation rate ζ̄0 vanishes at α = 1)");
    }
    let initial_temperature = positive(
        "initial_temperature",
        spec.initial_temperature.unwrap_or(reference_temperature),
    )?;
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
    let warmup = spec.warmup.unwrap_or(warmup_default);
    if !(warmup.is_finite() && warmup >= 0.0) {
        bail!("warmup must be a finite number ≥ 0 collisions per particle, got {warmup}");
    }
    let sample_every = positive("sample_every", spec.sample_every.unwrap_or(tau / 20.0))?;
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
    let max_lag = positive("max_lag", spec.max_lag.unwrap_or(max_lag_default))?;
    let measure = positive("measure", spec.measure.unwrap_or(400.0 * tau * nu).max(0.0))?;
    let measure_s = measure / nu;
    if measure_s < 2.0 * max_lag {
        bail!(
            "measure = {measure} collisions per particle ({measure_s:.3} s) is shorter than twice \
             max_lag ({max_lag:.4} s{}): the correlation at long lags would rest on almost nothing; \
             measure at least {:.0} collisions per particle",
            if spec.max_lag.is_none() {
                ", the default"
            } else {
                ""
            },
            (2.0 * max_lag * nu).ceil()
        );
    }
    let lags = (max_lag / sample_every).ceil() as usize;
    if lags > 100_000 {
        bail!("max_lag / sample_every = {lags} lags: raise sample_every or lower max_lag");
    }
    // Fewer samples than this give no N⟨ε²⟩ worth the name (and no histogram at all).
    let samples = (measure_s / sample_every).floor();
    if samples < 10.0 {
        bail!(
            "sample_every = {sample_every} s gives {samples} samples in measure = {measure} collisions \
             per particle ({measure_s:.3} s): at least 10 are needed; sample more often or measure longer"
        );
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
            bail!("snapshot_trajectories names whose snapshots are taken: give snapshots too");
        }
        return Ok(SnapshotRequest::default());
    };
    if scene.model != ModelKind::Md {
        bail!(
            "snapshots need particle positions: model = \"{}\" has none (MD only)",
            scene.model.name()
        );
    }
    let end = scene.warmup + scene.measure;
    for (k, &c) in cpp.iter().enumerate() {
        if !(c.is_finite() && (0.0..=end).contains(&c)) {
            bail!(
                "snapshots: {c} collisions per particle is outside the run (0 to {end:.1}, warm-up included)"
            );
        }
        if k > 0 && c <= cpp[k - 1] {
            bail!(
                "snapshots must be increasing times, got {} then {c}",
                cpp[k - 1]
            );
        }
    }
    let trajectories = spec.snapshot_trajectories.clone().unwrap_or(vec![0]);
    if let Some(&t) = trajectories
        .iter()
        .find(|&&t| t >= scene.max_trajectories())
    {
        bail!(
            "snapshot_trajectories: the scene runs trajectories 0 to {}, not {t}",
            scene.max_trajectories() - 1
        );
    }
    Ok(SnapshotRequest { cpp, trajectories })
}

/// Rounds are as large as `trajectories`; without `max_trajectories`, at most 50 of them.
const DEFAULT_MAX_ROUNDS: u64 = 50;

fn resolve_target(spec: &SceneSpec, trajectories: u64) -> Result<Option<crate::scene::Target>> {
    let relative = |what: &str, v: Option<f64>| -> Result<Option<f64>> {
        match v {
            Some(e) if !(e.is_finite() && e > 0.0 && e < 1.0) => {
                bail!("{what} is a relative error bar, between 0 and 1 (0.02 for 2%), got {e}")
            }
            other => Ok(other),
        }
    };
    let n_eps2 = relative("target_error", spec.target_error)?;
    let rate = relative("target_rate_error", spec.target_rate_error)?;
    if n_eps2.is_none() && rate.is_none() {
        if spec.max_trajectories.is_some() {
            bail!(
                "max_trajectories caps the rounds of target_error or target_rate_error: give one of them"
            );
        }
        return Ok(None);
    }
    let max_trajectories = spec
        .max_trajectories
        .unwrap_or(DEFAULT_MAX_ROUNDS * trajectories);
    if max_trajectories < trajectories {
        bail!(
            "max_trajectories = {max_trajectories} is below one round of trajectories = {trajectories}"
        );
    }
    Ok(Some(crate::scene::Target {
        n_eps2,
        rate,
        max_trajectories,
    }))
}

/// Every key a config may use: the top level's, then a scene's (suggestions, and the test
/// that docs/configuration.md documents each; a unit test holds it to the parser's).
pub const KEYS: [&str; 24] = [
    "name",
    "seed",
    "checkpoint_every",
    "defaults",
    "scene",
    "model",
    "dim",
    "particles",
    "density",
    "alpha",
    "shear_rate",
    "steady_temperature",
    "initial_temperature",
    "trajectories",
    "warmup",
    "measure",
    "sample_every",
    "max_lag",
    "tc_guard",
    "target_error",
    "target_rate_error",
    "max_trajectories",
    "snapshots",
    "snapshot_trajectories",
];

/// Edit distance (insertions, deletions, substitutions, adjacent swaps).
fn distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            d[i][j] = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                d[i][j] = d[i][j].min(d[i - 2][j - 2] + 1);
            }
        }
    }
    d[a.len()][b.len()]
}

/// The candidate nearest to `given`, if it is near enough to be a typo of it.
fn nearest<'a>(given: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    candidates
        .into_iter()
        .map(|k| (distance(given, k), k))
        .min()
        .filter(|(d, k)| *d <= 2.max(k.len() / 4))
        .map(|(_, k)| k)
}

/// A TOML or schema error as one line: where (line), what, and for an unknown key the
/// known key it is nearest to.
fn one_line(text: &str, e: &toml::de::Error) -> anyhow::Error {
    let line = e.span().map(|s| {
        format!(
            "line {}: ",
            text[..s.start.min(text.len())].matches('\n').count() + 1
        )
    });
    let mut msg = e.message().trim().replace('\n', " ");
    if msg.contains("untagged enum OneOrMany") {
        msg = "alpha must be a number or a list of numbers, such as 0.9 or [0.7, 0.8, 0.9]".into();
    }
    if let Some(rest) = msg.strip_prefix("unknown variant `") {
        // "unknown variant `dsnc`, expected one of `md`, `dsmc`, `langevin`"
        let given = rest.split('`').next().unwrap_or("").to_string();
        let allowed: Vec<&str> = rest.split('`').skip(2).step_by(2).collect();
        if let Some(best) = nearest(&given, allowed) {
            msg = format!("{msg}: did you mean `{best}`?");
        }
    }
    if let Some(rest) = msg.strip_prefix("unknown field `") {
        let key = rest.split('`').next().unwrap_or("").to_string();
        msg = match nearest(&key, KEYS) {
            Some(k) => format!("unknown key `{key}`: did you mean `{k}`?"),
            None => format!(
                "unknown key `{key}`; the keys are: {} (docs/configuration.md documents each)",
                KEYS.join(", ")
            ),
        };
    }
    anyhow::anyhow!("{}{msg}", line.unwrap_or_default())
}

/// FNV-1a over the postcard bytes of (seed, scenes): names a run's physics, so partials
/// of different configurations are never merged. Binary, so that two scenes whose floats
/// differ in the last bit hash apart and a scene read back from a partial hashes the same.
pub fn config_hash(seed: u64, scenes: &[Scene]) -> u64 {
    fnv1a(&postcard::to_stdvec(&(seed, scenes)).expect("scenes serialize"))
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
        assert_eq!(parsed, KEYS.map(String::from).to_vec());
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
            let err = RunConfig::from_toml(text)
                .and_then(|c| c.scenes())
                .expect_err(text);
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
