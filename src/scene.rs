//! A scene: one point of a sweep, fully resolved — the model, the gas, the shear, the
//! durations — and everything derived from it that every process must agree on: the
//! sampling times, the reference energy of the statistics, the theory to compare with.
//!
//! Time conventions. Durations are given as the paper counts them: `warmup` and `measure`
//! in collisions per particle, `sample_every` and lags in the paper's s = v0 t/λ. Both are
//! turned into model time with the dilute (Boltzmann) collision rate of the *predicted*
//! steady temperature T_ref (Grad's a_s for a sheared scene — for MD and the Enskog DSMC at
//! collision density χn and with the collisional transfer of `theory::enskog` — the initial
//! temperature otherwise): ν λ/v0 = 2^{d−1} (π/2)^{1/2}, that is 2.507 collisions per particle per unit
//! s for disks and 5.013 for spheres. The sampling grid is therefore fixed before the run;
//! the aggregator reports the interval in s of the *measured* steady temperature.

use crate::dsmc::{Dsmc, DsmcParams};
use crate::langevin::{Langevin, LangevinParams};
use crate::md::{Md, MdParams};
use crate::model::{Model, ModelError};
use crate::rng::StreamId;
use crate::spatial::{Discretization, Spatial, SpatialParams};
use crate::stats::ExpectedRates;
use crate::theory::{Dim, Prediction};
use anyhow::Context as _;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// With fewer trajectories than this, the pressure tensor's error bars (from the trajectories
/// alone) are themselves too uncertain, and the summary flags the batch means.
pub const MIN_TRAJECTORIES_FOR_SPREAD: u64 = 8;

/// Units of statistics a scene aims at: with fewer trajectories, each is cut into consecutive
/// blocks (batch means). A jackknife error from m units makes z a Student t with m − 1
/// degrees of freedom: with 16 units (the first choice) its standard deviation is 1.07 and
/// |z| > 4 comes once in 900 — on 400 seeds of 4 long Langevin trajectories, N⟨ε²⟩, γ and
/// the skewness each showed one (4.4–4.7). 32 units (t₃₁: 1.03, once in 2800) keep blocks
/// of 125 correlation times at 4 × 1000. The trajectories alone were the units from 8 up
/// until MD's own coverage study (results/md-coverage) measured what 8 give at quick.toml's
/// MD scene: over 40 realisations the z of N⟨ε²⟩ had sd 1.55 and one |z| of 6.6, the
/// decay rate's 1.21 (largest 3.2); cut into 4 blocks each, 1.06 (largest 2.5) and 1.09
/// (2.6).
pub const BATCH_UNITS: u64 = 32;

/// Which model runs a scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    Md,
    Dsmc,
    Langevin,
    /// DSMC of the Enskog equation: the dense rung between DSMC and MD. After the first
    /// three: a partial stores the variant by its position, and the older ones must keep
    /// theirs.
    Enskog,
    /// DSMC of the Enskog equation with positions in the Lees–Edwards box
    /// ([`crate::spatial`]): the Enskog gas with the box's long waves. Last, as above.
    Spatial,
}

impl ModelKind {
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Md => "md",
            ModelKind::Dsmc => "dsmc",
            ModelKind::Enskog => "enskog",
            ModelKind::Spatial => "spatial",
            ModelKind::Langevin => "langevin",
        }
    }

    /// Whether the model has positions (MD and the spatial Enskog DSMC): the box's long
    /// waves, its bands and clusters, and the cooling state's shear mode.
    pub fn has_positions(self) -> bool {
        matches!(self, ModelKind::Md | ModelKind::Spatial)
    }

    /// Whether the model collides at Enskog's contact value χ with the collisional transfer
    /// (MD and both Enskog DSMCs), rather than as the dilute gas.
    pub fn is_dense(self) -> bool {
        matches!(self, ModelKind::Md | ModelKind::Enskog | ModelKind::Spatial)
    }
}

/// The side (σ) of the cubic box that holds `particles` at number density `density`.
pub fn box_side(dim: Dim, particles: u64, density: f64) -> f64 {
    (particles as f64 / density).powf(1.0 / dim.f())
}

/// One resolved scene of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Position in the run's sweep; part of every trajectory's seed.
    pub index: u32,
    pub model: ModelKind,
    pub dim: Dim,
    pub particles: u64,
    /// Number density n (σ^{-d}).
    pub density: f64,
    pub alpha: f64,
    /// Shear rate a in the paper's units ((T(0)/m)^{1/2}/σ).
    pub shear_rate: f64,
    pub initial_temperature: f64,
    /// The predicted steady temperature that converts s into model time.
    pub reference_temperature: f64,
    pub trajectories: u64,
    /// Collisions per particle before sampling starts.
    pub warmup: f64,
    /// Collisions per particle sampled.
    pub measure: f64,
    /// Sample interval in s.
    pub sample_every: f64,
    /// Lags of C*(s) kept, in samples.
    pub lags: usize,
    /// MD only: TC-model time t_c in s (0: off).
    pub tc_guard: f64,
    /// Run rounds of `trajectories` until these accuracies are reached; `None`: exactly
    /// `trajectories`.
    pub target: Option<Target>,
}

/// The accuracy a scene runs to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Relative error bar of N⟨ε²⟩ to reach.
    pub n_eps2: Option<f64>,
    /// Relative error bar of the decay rate to reach.
    pub rate: Option<f64>,
    /// Never more trajectories than this (a whole number of rounds or fewer).
    pub max_trajectories: u64,
    /// Where the planner chose the model (`model = "auto"`) and it is not MD: the total
    /// errors the config asked, of which `n_eps2` and `rate` are the statistical shares
    /// left beside the model's systematic ([`crate::planner`]).
    pub total: Option<TotalError>,
}

/// The total relative errors a config asked of a scene whose model the planner chose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TotalError {
    pub n_eps2: f64,
    pub rate: Option<f64>,
}

/// Sampling times of a trajectory, in model time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    /// Time of the first sample.
    pub start: f64,
    pub interval: f64,
    pub samples: u64,
}

/// Lags of the transverse velocity mode's correlation that a trajectory keeps.
pub const TRANSVERSE_LAGS: usize = 64;

/// Where a trajectory looks at the slowest transverse velocity mode ([`Scene::transverse_plan`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransversePlan {
    /// Samples between looks: the lag step is `stride × sample_every` in s.
    pub stride: u64,
    pub lags: usize,
    /// νk² per unit s (`theory::stability::shear_viscous_rate`).
    pub viscous_rate: f64,
    /// The scene's anti-drag b per unit s (0 in the elastic gas).
    pub anti_drag_rate: f64,
    /// νk² − b: fluctuating hydrodynamics' decay rate of the mode.
    pub theory_rate: f64,
}

/// Refuses, before anything starts, a run whose largest scene would take more memory in
/// `workers` workers than the machine has available (/proc/meminfo's MemAvailable).
pub fn check_memory(scenes: &[Scene], workers: usize) -> anyhow::Result<()> {
    let Some(largest) = scenes.iter().max_by_key(|s| s.bytes_per_worker()) else {
        return Ok(());
    };
    let Some(available) = available_memory() else {
        return Ok(());
    };
    let per_worker = largest.bytes_per_worker();
    let need = per_worker.saturating_mul(workers as u64);
    if need > available {
        let gb = |b: u64| b as f64 / 1e9;
        anyhow::bail!(
            "{} needs about {:.1} GB in each of {workers} workers ({} bytes per particle × {} particles, a checkpoint's copies included), {:.1} GB in all, more than the {:.1} GB this machine has available: run fewer workers (--workers) or a smaller box",
            largest.label(),
            gb(per_worker),
            per_worker.saturating_sub(PROCESS_BYTES) / largest.particles.max(1),
            largest.particles,
            gb(need),
            gb(available)
        );
    }
    Ok(())
}

/// MemAvailable of /proc/meminfo, bytes, where it can be read.
fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A worker process before its model.
const PROCESS_BYTES: u64 = 16 << 20;

/// Collisions per particle per unit s in the dilute gas: ν λ / v0 = 2^{d−1} (π/2)^{1/2}.
pub fn collisions_per_unit_s(dim: Dim) -> f64 {
    2f64.powi(dim.get() as i32 - 1) * (PI / 2.0).sqrt()
}

/// The slow decay rate of C*(s) the theory expects, per unit s (see
/// [`Scene::expected_decay_rates`]); 0 where the energy does not relax (α = 1).
pub fn expected_slow_rate(model: ModelKind, shear_rate: f64, p: &Prediction) -> f64 {
    match model {
        ModelKind::Langevin => p.zeta0_bar,
        _ if shear_rate > 0.0 => p.moment_rate,
        _ => p.hcs_decay_rate,
    }
}

/// The rates the theory expects for C*(s) of a scene (see [`Scene::expected_decay_rates`]).
pub fn expected_rates(model: ModelKind, shear_rate: f64, p: &Prediction) -> ExpectedRates {
    ExpectedRates {
        slow: expected_slow_rate(model, shear_rate, p),
        fast: Some(-p.lambda4_bar),
    }
}

/// The anti-drag rate b = ζ(T)/2 that holds an unsheared gas of `model` at temperature `t`
/// (see [`Scene::anti_drag`]).
pub fn cooling_anti_drag(model: ModelKind, dim: Dim, alpha: f64, density: f64, t: f64) -> f64 {
    let collision_density = match model {
        m if m.is_dense() => density * crate::theory::contact_value(dim, density),
        _ => density,
    };
    // ζ0 = ζ* p/η0 with p = n T and η0 = η̄0 (2T)^{1/2} σ^{-(d-1)} (dilute, first Sonine).
    let eta0 = crate::theory::elastic_viscosity_bar(dim) * (2.0 * t).sqrt();
    crate::theory::cooling_rate_star(alpha, dim) * collision_density * t / eta0 / 2.0
}

impl Scene {
    /// The most trajectories the scene may run.
    pub fn max_trajectories(&self) -> u64 {
        self.target
            .map_or(self.trajectories, |t| t.max_trajectories)
    }

    /// Mean free path λ = 1/(n σ^{d−1}).
    pub fn mean_free_path(&self) -> f64 {
        1.0 / self.density
    }

    /// Model time per unit s at the reference temperature.
    pub fn time_per_s(&self) -> f64 {
        match self.model {
            ModelKind::Langevin => 1.0,
            _ => self.mean_free_path() / (2.0 * self.reference_temperature).sqrt(),
        }
    }

    /// Model time at `cpp` collisions per particle on the scene's grid (the nominal
    /// collision rate at T_ref, as `warmup` and `measure` are counted).
    pub fn time_of_cpp(&self, cpp: f64) -> f64 {
        cpp / collisions_per_unit_s(self.dim) * self.time_per_s()
    }

    pub fn plan(&self) -> Plan {
        let nu = collisions_per_unit_s(self.dim);
        let per_s = self.time_per_s();
        Plan {
            start: self.warmup / nu * per_s,
            interval: self.sample_every * per_s,
            samples: (self.measure / nu / self.sample_every).floor() as u64,
        }
    }

    /// Units of statistics per trajectory: 1 when there are `BATCH_UNITS` trajectories or
    /// more, otherwise batch means — blocks of at least 5 × the longest lag (≈ 30
    /// correlation times with the default lags), aiming at `BATCH_UNITS` units in all.
    /// A scene of `target_error` rounds decides by the trajectories of one round.
    pub fn batches(&self) -> (usize, u64) {
        let samples = self.plan().samples;
        if self.trajectories >= BATCH_UNITS {
            return (1, samples);
        }
        let wanted = BATCH_UNITS.div_ceil(self.trajectories);
        let longest = samples / (5 * self.lags.max(1) as u64).max(1);
        let blocks = wanted.min(longest).max(1);
        (blocks as usize, samples / blocks)
    }

    /// The energy per particle the statistics are accumulated about.
    pub fn energy_reference(&self) -> f64 {
        self.dim.f() / 2.0 * self.reference_temperature
    }

    pub fn prediction(&self) -> Prediction {
        Prediction::new(self.alpha, self.dim).expect("validated at resolution")
    }

    /// The decay rate of C*(s) the theory expects (per unit s): where a fit window is placed.
    /// ζ̄0 for the Langevin model (its exact slow rate); for a sheared gas the slowest rate
    /// of the linearized moment equations (closer to MD and DSMC than ζ̄0); the homogeneous
    /// cooling state's ζ̄0/2 without shear.
    /// The fast rate is the pressure tensor's relaxation |λ̄4| (Eq. 3.12), which rounds the
    /// top of C*.
    pub fn expected_decay_rates(&self) -> ExpectedRates {
        expected_rates(self.model, self.shear_rate, &self.prediction())
    }

    /// A short human label: "md d=2 N=2000 α=0.9".
    pub fn label(&self) -> String {
        format!(
            "#{} {} d={} N={} α={}",
            self.index,
            self.model.name(),
            self.dim.get(),
            self.particles,
            self.alpha
        )
    }

    /// Trajectory `trajectory` of this scene, seeded by (master, scene, trajectory) only.
    pub fn build(&self, master_seed: u64, trajectory: u64) -> Result<Box<dyn Model>, ModelError> {
        self.build_with(master_seed, trajectory, &Discretization::default())
    }

    /// [`Scene::build`] with the spatial Enskog DSMC cut as `discretization` says (its
    /// default is what a run uses; `usf parts --cell-occupancy` studies the others).
    pub fn build_with(
        &self,
        master_seed: u64,
        trajectory: u64,
        discretization: &Discretization,
    ) -> Result<Box<dyn Model>, ModelError> {
        discretization.validate()?;
        let rng = StreamId::new(master_seed, self.index, trajectory).rng();
        let particles = usize::try_from(self.particles)
            .map_err(|_| ModelError::InvalidScene("too many particles".into()))?;
        Ok(match self.model {
            ModelKind::Langevin => Box::new(Langevin::new(
                LangevinParams::new(self.alpha, self.dim, self.particles)?,
                rng,
            )),
            ModelKind::Dsmc | ModelKind::Enskog => Box::new(Dsmc::new(
                self.dim,
                DsmcParams {
                    particles,
                    density: self.density,
                    restitution: self.alpha,
                    shear_rate: self.shear_rate,
                    anti_drag: self.anti_drag(),
                    temperature: self.initial_temperature,
                    enskog: self.model == ModelKind::Enskog,
                },
                rng,
            )?),
            ModelKind::Spatial => {
                let (time_step, cell_side) =
                    discretization.of(self.dim, self.density, self.reference_temperature);
                Box::new(Spatial::new(
                    self.dim,
                    SpatialParams {
                        particles,
                        density: self.density,
                        restitution: self.alpha,
                        shear_rate: self.shear_rate,
                        anti_drag: self.anti_drag(),
                        temperature: self.initial_temperature,
                        time_step,
                        cell_side,
                    },
                    rng,
                )?)
            }
            ModelKind::Md => Box::new(Md::new(
                self.dim,
                MdParams {
                    particles,
                    density: self.density,
                    restitution: self.alpha,
                    shear_rate: self.shear_rate,
                    temperature: self.initial_temperature,
                    tc: self.tc_guard * self.time_per_s(),
                    anti_drag: self.anti_drag(),
                },
                rng,
            )?),
        })
    }

    /// Resident bytes a worker needs to run a trajectory of this scene, about: MD's
    /// engine, measured by `usf bench md --particles` (195 bytes per disk, 242 per sphere
    /// at N = 2 × 10⁵, BENCHMARKS.md; taken as 200 and 250) and twice that for a saved state
    /// at a checkpoint, DSMC's velocities and weights, and the process itself.
    pub fn bytes_per_worker(&self) -> u64 {
        // MD: the model (BENCHMARKS.md "MD against N") and the most cells a grid refitted to
        // clusters may take (4 bytes each), three times over (the model, its saved state,
        // the checkpoint's copy).
        let cells = 4 * crate::md::cells::MAX_CELLS_PER_PARTICLE as u64;
        let per_particle = match (self.model, self.dim) {
            (ModelKind::Md, Dim::Two) => 3 * (200 + cells),
            (ModelKind::Md, Dim::Three) => 3 * (250 + cells),
            (ModelKind::Dsmc | ModelKind::Enskog, d) => 3 * 8 * (d.get() as u64 + 1),
            // Positions and velocities, the speeds, the cell index and order, and at most 8
            // cells a particle (`spatial`).
            (ModelKind::Spatial, d) => 3 * (16 * d.get() as u64 + 8 + 8 + 32),
            (ModelKind::Langevin, _) => 0,
        };
        PROCESS_BYTES.saturating_add(per_particle.saturating_mul(self.particles))
    }

    /// The model of this scene from a state [`Model::save`] made: it continues as the saved
    /// one would have. A state of another model kind is refused.
    pub fn restore(&self, bytes: &[u8]) -> anyhow::Result<Box<dyn Model>> {
        let what = || format!("a saved {} state", self.label());
        Ok(match self.model {
            ModelKind::Langevin => {
                Box::new(crate::state::restore::<Langevin>(bytes).with_context(what)?)
            }
            ModelKind::Dsmc | ModelKind::Enskog => {
                Box::new(crate::state::restore::<Dsmc>(bytes).with_context(what)?)
            }
            ModelKind::Spatial => {
                Box::new(crate::state::restore::<Spatial>(bytes).with_context(what)?)
            }
            ModelKind::Md => Box::new(crate::state::restore::<Md>(bytes).with_context(what)?),
        })
    }

    /// A gas without shear (the homogeneous cooling state, or at α = 1 the elastic gas): its
    /// theory is the cooling state's, not the sheared one's. The Langevin model has no shear.
    pub fn is_unsheared_gas(&self) -> bool {
        self.shear_rate == 0.0 && self.model != ModelKind::Langevin
    }

    /// The homogeneous cooling state without shear, sampled in scaled variables: a constant
    /// anti-drag dV/dt = b V with b = ζ0(T)/2 holds the gas steady at the reference
    /// temperature T. For hard particles this is exactly the cooling gas seen in velocities
    /// scaled by Haff's thermal speed and in the matching time, so its fluctuations are the
    /// HCS's (N⟨ε²⟩ = 4 a₃₃, decay ζ̄0/2). MD collides χ times more often than the dilute
    /// gas (Enskog's contact value, as in its sheared temperature prediction), so it cools χ
    /// times faster: its b is χ times DSMC's. Zero for every other scene.
    pub fn anti_drag(&self) -> f64 {
        if self.model == ModelKind::Langevin || self.shear_rate > 0.0 || self.alpha == 1.0 {
            return 0.0;
        }
        cooling_anti_drag(
            self.model,
            self.dim,
            self.alpha,
            self.density,
            self.reference_temperature,
        )
    }

    /// Box side L = (N/n)^{1/d}.
    pub fn box_side(&self) -> f64 {
        box_side(self.dim, self.particles, self.density)
    }

    /// Whether the box is wider than the cooling state's critical side (scenes with an
    /// anti-drag only).
    pub fn past_critical_side(&self) -> bool {
        self.model == ModelKind::Md
            && self.anti_drag() > 0.0
            && crate::theory::stability::hcs_critical_side(self.alpha, self.dim, self.density)
                .is_some_and(|lc| self.box_side() > lc)
    }

    /// How a trajectory samples the slowest transverse velocity mode's time correlation:
    /// MD without shear only (the cooling state and the elastic gas), where that mode is
    /// fluctuating hydrodynamics' shear mode, decaying at νk² − ζ/2. The lags span six of
    /// the theory's correlation times (past L_c, where the mode grows, the energy's lags),
    /// at most a quarter of the measurement.
    pub fn transverse_plan(&self) -> Option<TransversePlan> {
        if self.model != ModelKind::Md || self.shear_rate != 0.0 {
            return None;
        }
        let (alpha, dim, n, side) = (self.alpha, self.dim, self.density, self.box_side());
        // The lag grid follows the dilute theory's rate; the comparison takes the scene's
        // own anti-drag (MD's carries χ), which is the mode's exact rate at k → 0.
        let rate = crate::theory::stability::hcs_transverse_rate(alpha, dim, n, side);
        let viscous = crate::theory::stability::shear_viscous_rate(alpha, dim, n, side);
        let anti_drag = self.anti_drag() * self.time_per_s();
        let window = if rate > 0.0 {
            6.0 / rate
        } else {
            self.lags as f64 * self.sample_every
        };
        let window = window.min(self.measure / collisions_per_unit_s(self.dim) / 4.0);
        let stride = (window / (TRANSVERSE_LAGS as f64 * self.sample_every)).round() as u64;
        Some(TransversePlan {
            stride: stride.max(1),
            lags: TRANSVERSE_LAGS,
            viscous_rate: viscous,
            anti_drag_rate: anti_drag,
            theory_rate: viscous - anti_drag,
        })
    }

    /// The cooling state's one line (scenes with an anti-drag): the anti-drag, and the box
    /// against the critical side of the shear mode (`theory::stability`, dilute), past
    /// which the HCS is unstable: vortices grow, then clusters, and the detectors flag it.
    pub fn cooling_note(&self) -> Option<String> {
        let b = self.anti_drag();
        if b == 0.0 {
            return None;
        }
        let drag = format!("cooling state: anti-drag b = {b:.4e} per model time holds T at T_ref");
        if self.model != ModelKind::Md {
            return Some(format!(
                "{drag} (a homogeneous model: no positions, so no box side and no instability)"
            ));
        }
        let l = self.box_side();
        let lc = crate::theory::stability::hcs_critical_side(self.alpha, self.dim, self.density)?;
        let verdict = if self.past_critical_side() {
            "past it, the homogeneous cooling state is unstable: the shear mode grows into vortices, then clusters; the run goes on and its summary flags what the Fourier modes show"
        } else {
            "below it, the cooling state stays homogeneous"
        };
        Some(format!(
            "{drag}; box side L = {l:.1}σ, the shear mode's critical side L_c = {lc:.1}σ (L/L_c = {:.2}): {verdict}",
            l / lc
        ))
    }

    /// The shear rate whose Grad steady temperature is `temperature`: a = a_s v0/λ.
    pub fn shear_for_temperature(dim: Dim, alpha: f64, density: f64, temperature: f64) -> f64 {
        let a_s = Prediction::new(alpha, dim)
            .map(|p| p.a_s_grad)
            .unwrap_or(0.0);
        a_s * (2.0 * temperature).sqrt() * density
    }
}

#[cfg(test)]
mod tests {
    use super::ModelKind;

    /// A partial stores each scene's model by its variant's position: a new model goes last,
    /// or every older partial reads back with the wrong models.
    #[test]
    fn model_kinds_keep_their_positions_in_a_partial() {
        for (kind, index) in [
            (ModelKind::Md, 0u8),
            (ModelKind::Dsmc, 1),
            (ModelKind::Langevin, 2),
            (ModelKind::Enskog, 3),
            (ModelKind::Spatial, 4),
        ] {
            assert_eq!(
                postcard::to_allocvec(&kind).unwrap(),
                vec![index],
                "{kind:?}"
            );
        }
    }
}
