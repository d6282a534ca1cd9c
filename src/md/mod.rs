//! Event-driven molecular dynamics of inelastic hard disks (d = 2) and spheres (d = 3) in a
//! periodic box with Lees–Edwards sliding images (shear along x, gradient along y).
//!
//! - [`reference::ReferenceMd`]: the exact, slow engine. Every pair and every nearby image is
//!   tested at each re-prediction (O(N) per event); particles keep local clocks ("delayed
//!   states"), so an event touches only its two particles. It is the oracle a fast cell-list
//!   engine is checked against, and it already serves small scenes.
//!
//! Conventions (design.md): σ = m = 1; image offset Δ(t) = aLt mod L; crossing y = L gives
//! y −= L, x −= Δ, v_x −= aL. Velocities are stored in the lab frame; the peculiar velocity
//! V = v − a y x̂ is continuous across the boundary. The internal energy
//! E(t) = Σ ½|V|² is an exact quadratic in t between collisions: with C_i = V_x(t_i) + a v_y t_i
//! (constant in free flight), Σ V_x² = Σ C² − 2at Σ C v_y + a²t² Σ v_y².

pub mod reference;

use crate::model::{Diagnostics, Model, ModelError};
use crate::rng::TrajectoryRng;
use crate::theory::Dim;
pub use reference::{MdParams, ReferenceMd};

/// An MD trajectory of either dimension.
#[derive(Clone, Debug)]
pub enum Md {
    Two(ReferenceMd<2>),
    Three(ReferenceMd<3>),
}

impl Md {
    pub fn new(dim: Dim, p: MdParams, rng: TrajectoryRng) -> Result<Md, ModelError> {
        Ok(match dim {
            Dim::Two => Md::Two(ReferenceMd::new(p, rng)?),
            Dim::Three => Md::Three(ReferenceMd::new(p, rng)?),
        })
    }
}

macro_rules! dispatch {
    ($self:ident, $s:ident => $e:expr) => {
        match $self {
            Md::Two($s) => $e,
            Md::Three($s) => $e,
        }
    };
}

impl Model for Md {
    fn time(&self) -> f64 {
        dispatch!(self, s => s.time())
    }
    fn advance_to(&mut self, t: f64) -> Result<(), ModelError> {
        dispatch!(self, s => s.advance_to(t))
    }
    fn energy_per_particle(&self) -> f64 {
        dispatch!(self, s => s.energy_per_particle())
    }
    fn diagnostics(&self) -> Diagnostics {
        dispatch!(self, s => s.diagnostics())
    }
}
