//! Event-driven molecular dynamics of inelastic hard disks (d = 2) and spheres (d = 3) in a
//! periodic box with Lees–Edwards sliding images (shear along x, gradient along y).
//!
//! - [`reference::ReferenceMd`]: the exact, slow engine. Every pair and every nearby image is
//!   tested at each re-prediction (O(N) per event); particles keep local clocks ("delayed
//!   states"), so an event touches only its two particles. It is the oracle a fast cell-list
//!   engine is checked against, and it already serves small scenes.
//! - [`cells::CellMd`]: the fast engine, cell lists in sheared coordinates with one event per
//!   particle in a calendar queue (`calendar`); `usf bench md` measures it (BENCHMARKS.md).
//!
//! Conventions (design.md): σ = m = 1; image offset Δ(t) = aLt mod L; crossing y = L gives
//! y −= L, x −= Δ, v_x −= aL. Velocities are stored in the lab frame; the peculiar velocity
//! V = v − a y x̂ is continuous across the boundary. The internal energy
//! E(t) = Σ ½|V|² is an exact quadratic in t between collisions: with C_i = V_x(t_i) + a v_y t_i
//! (constant in free flight), Σ V_x² = Σ C² − 2at Σ C v_y + a²t² Σ v_y².

mod calendar;
pub mod cells;
mod contact;
mod params;
mod peculiar;
pub mod reference;
pub mod setup;

use crate::model::{Diagnostics, Model, ModelError};
use crate::rng::TrajectoryRng;
use crate::theory::Dim;
pub use cells::CellMd;
pub use params::MdParams;
pub use reference::ReferenceMd;

/// An MD trajectory of either dimension: the cell-list engine where the box holds at
/// least 4 cells per side, the reference engine in smaller boxes.
#[derive(Clone, Debug)]
pub enum Md {
    Cells2(CellMd<2>),
    Cells3(CellMd<3>),
    Reference2(ReferenceMd<2>),
    Reference3(ReferenceMd<3>),
}

impl Md {
    pub fn new(dim: Dim, p: MdParams, rng: TrajectoryRng) -> Result<Md, ModelError> {
        let d = dim.get();
        let l = (p.particles as f64 / p.density).powf(1.0 / d as f64);
        let cells =
            p.density > 0.0 && cells::cells_per_side(d, l, p.density, p.shear_rate > 0.0).is_some();
        Ok(match (dim, cells) {
            (Dim::Two, true) => Md::Cells2(CellMd::new(p, rng)?),
            (Dim::Three, true) => Md::Cells3(CellMd::new(p, rng)?),
            (Dim::Two, false) => Md::Reference2(ReferenceMd::new(p, rng)?),
            (Dim::Three, false) => Md::Reference3(ReferenceMd::new(p, rng)?),
        })
    }
}

impl Md {
    /// Which engine runs: "cells" or "reference".
    pub fn engine(&self) -> &'static str {
        match self {
            Md::Cells2(_) | Md::Cells3(_) => "cells",
            Md::Reference2(_) | Md::Reference3(_) => "reference",
        }
    }
}

macro_rules! dispatch {
    ($self:ident, $s:ident => $e:expr) => {
        match $self {
            Md::Cells2($s) => $e,
            Md::Cells3($s) => $e,
            Md::Reference2($s) => $e,
            Md::Reference3($s) => $e,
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
    fn modes(&self) -> Option<crate::model::Modes> {
        dispatch!(self, s => s.modes())
    }
}
