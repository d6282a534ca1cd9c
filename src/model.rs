//! The one interface every model of a scene implements: advance a trajectory in time and
//! hand out its internal energy and diagnostics. Models know nothing of processes or IPC.

use serde::{Deserialize, Serialize};

/// Symmetric tensor components (xx, yy, zz, xy, xz, yz); z components are 0 in d = 2.
pub type Sym3 = [f64; 6];

/// What a model reports besides the energy.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Binary collisions executed (or Langevin steps taken).
    pub collisions: u64,
    /// Events processed (collisions, cell crossings, rejected candidates, ...).
    pub events: u64,
    /// Kinetic part of the pressure tensor over the number density, P_ij/n, now.
    pub pressure_over_density: Sym3,
    /// Collisional transfer so far, Σ_collisions Δp_i ⊗ r_ij per particle (MD only): its
    /// increase over a time Δt, divided by Δt, is the collisional part of P_ij/n.
    pub collisional_transfer: Sym3,
    /// Guards that fired (TC-model elastic collisions, majorant violations, overlaps, ...).
    pub guards: Vec<(String, u64)>,
    /// Kinetic energy lost in collisions so far, Σ (1 − α²)/4 (g·σ̂)² with g·σ̂ the normal
    /// relative velocity at contact (mean flow included), in the model's physical
    /// velocities: what [`crate::impacts`] turns into the collisions' ⟨(g·σ̂)²⟩. `None`
    /// where it is not kept (Langevin; MD of the cooling state, whose engine runs in
    /// scaled velocities). Absent from a serialized value written before it: `None`.
    #[serde(default)]
    pub dissipated: Option<f64>,
}

/// Why a trajectory had to stop. Such a trajectory is reported, never averaged in.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
pub enum ModelError {
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    #[error("non-finite state at t = {time}: {what}")]
    NonFinite { time: f64, what: String },
    #[error(
        "inelastic collapse at t = {time}: {collisions} collisions in the last {span:.3e} time units, where even 1000 times the Boltzmann rate allows {limit}; raise α, lower the density, or set tc_guard (the TC model)"
    )]
    Collapse {
        time: f64,
        span: f64,
        collisions: u64,
        limit: u64,
    },
    #[error("cannot go back in time from t = {now} to t = {target}")]
    Backwards { now: f64, target: f64 },
    #[error("{0}")]
    Failed(String),
}

/// One trajectory of a model. Time is in the model's own unit ([`TimeUnit`]).
pub trait Model {
    /// Current time.
    fn time(&self) -> f64;
    /// Advances the trajectory to time `t` ≥ [`Model::time`].
    fn advance_to(&mut self, t: f64) -> Result<(), ModelError>;
    /// Internal (peculiar) kinetic energy per particle, E/N, at the current time.
    fn energy_per_particle(&self) -> f64;
    /// Collision counts, pressure tensor, guards.
    fn diagnostics(&self) -> Diagnostics;
    /// The unit of [`Model::time`].
    fn time_unit(&self) -> TimeUnit {
        TimeUnit::Physical
    }
    /// The lowest Fourier modes of the density and the flow now, if the model has
    /// positions (MD): what shows layering, clusters and shear bands.
    fn modes(&self) -> Option<Modes> {
        None
    }
    /// The complex amplitude of the slowest transverse velocity mode along each axis a,
    /// Σ_j V⊥_j e^{ik·r_j}/√N as (re, im), with k and V⊥ as in [`Modes::velocity`] (z is 0
    /// in d = 2), if the model has positions: its time correlation is the shear mode's
    /// decay that fluctuating hydrodynamics predicts.
    fn transverse_mode(&self) -> Option<[[f64; 2]; 3]> {
        None
    }
    /// Positions and peculiar velocities now, if the model has positions (MD): what a
    /// snapshot of the flow writes.
    fn configuration(&self) -> Option<Configuration> {
        None
    }
    /// The peculiar kinetic energy ½|V_i|² of every particle now (V = v − a y x̂, the
    /// Lagrangian frame), if the model has particles (MD, DSMC): what splits N⟨ε²⟩ into one
    /// particle's energy variance and the correlations between particles ([`crate::parts`]).
    fn peculiar_energies(&self) -> Option<Vec<f64>> {
        None
    }
    /// The model's whole state now, as bytes ([`crate::state`]): restored by
    /// [`crate::scene::Scene::restore`], it continues bit for bit as this one does.
    fn save(&self) -> Vec<u8>;
}

/// The particles of a model with positions, at one time: positions in the box [0, L)^d and
/// peculiar velocities, with z = 0 in d = 2.
#[derive(Clone, Debug, PartialEq)]
pub struct Configuration {
    pub dim: usize,
    /// Box side L (σ).
    pub side: f64,
    /// Lees–Edwards image offset Δ = aLt mod L: the image above the box is shifted by Δ
    /// along x (0 without shear).
    pub offset: f64,
    pub particles: Vec<([f64; 3], [f64; 3])>,
}

/// The lowest Fourier modes of a particle configuration, one per axis a (x, y, z; z is 0
/// in d = 2), each over its value in an ideal homogeneous gas, so that 1 means no
/// structure at the scale of the box:
/// - `density[a]` = |Σ_j e^{ik·r_j}|²/N with k the box's lowest wave vector along a (the
///   structure factor S(k); along x, the sheared wave vector k(x̂ − s ŷ) that Lees–Edwards
///   images share, s the strain mod 1 in [−½, ½));
/// - `velocity[a]` = |Σ_j V⊥_j e^{ik·r_j}|²/Σ_j V⊥_j², with V⊥ the peculiar velocity
///   across k (V_x for k along y or z, V_y for k along x): shear bands and vortices.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Modes {
    pub density: [f64; 3],
    pub velocity: [f64; 3],
}

/// How a model counts time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TimeUnit {
    /// σ (m/T(0))^{1/2}: MD and DSMC.
    Physical,
    /// The paper's s = v0 t/λ at the steady temperature: the Langevin model.
    Reduced,
}

/// Checks that a target time is reachable from `now`.
pub fn check_forward(now: f64, target: f64) -> Result<(), ModelError> {
    if target.is_finite() && target >= now {
        Ok(())
    } else {
        Err(ModelError::Backwards { now, target })
    }
}

/// Checks that the energy a model reached at `time` is a number: a NaN or infinity is an
/// error, never a sample.
pub fn check_energy(time: f64, energy: f64) -> Result<(), ModelError> {
    if energy.is_finite() {
        Ok(())
    } else {
        Err(ModelError::NonFinite {
            time,
            what: "energy".into(),
        })
    }
}

/// Checks the parameters every particle model shares: at least two particles, α ∈ (0, 1],
/// and each named number finite and > 0 (`positive`) or ≥ 0.
pub fn check_scene(
    model: &str,
    particles: usize,
    restitution: f64,
    numbers: &[(&str, f64, bool)],
) -> Result<(), ModelError> {
    if particles < 2 {
        return Err(ModelError::InvalidScene(format!(
            "{model} needs at least 2 particles, got {particles}"
        )));
    }
    crate::theory::check_restitution(restitution)
        .map_err(|e| ModelError::InvalidScene(e.to_string()))?;
    for &(what, v, positive) in numbers {
        if !v.is_finite() || v < 0.0 || (positive && v == 0.0) {
            let bound = if positive { ">" } else { "≥" };
            return Err(ModelError::InvalidScene(format!(
                "{what} must be a finite number {bound} 0, got {v}"
            )));
        }
    }
    Ok(())
}

/// The model of either dimension around a particle model written once for both as
/// `$state<D>` (`$state::new($params, rng)`): an enum of its d = 2 and d = 3 trajectories
/// that forwards every [`Model`] method and saves its dimension ahead of its state
/// ([`crate::state`]); `$what` names the model where a saved state holds another dimension.
#[macro_export]
macro_rules! model_of_either_dimension {
    ($(#[$doc:meta])* $name:ident, $state:ident, $params:ty, $what:literal) => {
        $(#[$doc])*
        #[derive(Clone, Debug)]
        pub enum $name {
            Two($state<2>),
            Three($state<3>),
        }

        impl $name {
            pub fn new(
                dim: $crate::theory::Dim,
                p: $params,
                rng: $crate::rng::TrajectoryRng,
            ) -> Result<$name, $crate::model::ModelError> {
                Ok(match dim {
                    $crate::theory::Dim::Two => $name::Two($state::new(p, rng)?),
                    $crate::theory::Dim::Three => $name::Three($state::new(p, rng)?),
                })
            }
        }

        impl $crate::model::Model for $name {
            fn save(&self) -> Vec<u8> {
                $crate::state::save(self)
            }
            fn time(&self) -> f64 {
                match self {
                    $name::Two(s) => s.time(),
                    $name::Three(s) => s.time(),
                }
            }
            fn advance_to(&mut self, t: f64) -> Result<(), $crate::model::ModelError> {
                match self {
                    $name::Two(s) => s.advance_to(t),
                    $name::Three(s) => s.advance_to(t),
                }
            }
            fn energy_per_particle(&self) -> f64 {
                match self {
                    $name::Two(s) => s.energy_per_particle(),
                    $name::Three(s) => s.energy_per_particle(),
                }
            }
            fn diagnostics(&self) -> $crate::model::Diagnostics {
                match self {
                    $name::Two(s) => s.diagnostics(),
                    $name::Three(s) => s.diagnostics(),
                }
            }
            fn time_unit(&self) -> $crate::model::TimeUnit {
                match self {
                    $name::Two(s) => s.time_unit(),
                    $name::Three(s) => s.time_unit(),
                }
            }
            fn modes(&self) -> Option<$crate::model::Modes> {
                match self {
                    $name::Two(s) => s.modes(),
                    $name::Three(s) => s.modes(),
                }
            }
            fn transverse_mode(&self) -> Option<[[f64; 2]; 3]> {
                match self {
                    $name::Two(s) => s.transverse_mode(),
                    $name::Three(s) => s.transverse_mode(),
                }
            }
            fn configuration(&self) -> Option<$crate::model::Configuration> {
                match self {
                    $name::Two(s) => s.configuration(),
                    $name::Three(s) => s.configuration(),
                }
            }
            fn peculiar_energies(&self) -> Option<Vec<f64>> {
                match self {
                    $name::Two(s) => s.peculiar_energies(),
                    $name::Three(s) => s.peculiar_energies(),
                }
            }
        }

        impl $crate::state::State for $name {
            fn put(&self, out: &mut Vec<u8>) {
                match self {
                    $name::Two(s) => (2u8, s).put(out),
                    $name::Three(s) => (3u8, s).put(out),
                }
            }
            fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
                Ok(match u8::take(input)? {
                    2 => $name::Two($crate::state::State::take(input)?),
                    3 => $name::Three($crate::state::State::take(input)?),
                    k => anyhow::bail!("a saved {} state holds dimension {k}", $what),
                })
            }
        }
    };
}
