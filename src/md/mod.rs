//! Event-driven molecular dynamics of inelastic hard disks (d = 2) and spheres (d = 3) in a
//! periodic box with Lees–Edwards sliding images (shear along x, gradient along y).
//!
//! - [`reference::ReferenceMd`]: the exact, slow engine. Every pair and every nearby image is
//!   tested at each re-prediction (O(N) per event); particles keep local clocks ("delayed
//!   states"), so an event touches only its two particles. It is the oracle a fast cell-list
//!   engine is checked against, and it already serves small scenes.
//! - [`cells::CellMd`]: the fast engine, cell lists in sheared coordinates with one event per
//!   particle in a calendar queue (`calendar`); `usf bench md` measures it (BENCHMARKS.md).
//!   Its parts: the Lees–Edwards boundary (`lees_edwards`, owning its offset), the cell grid
//!   (`grid`), the schedule and its events (`schedule`), the observers of collisions and
//!   re-binnings (`observe`), the one time rebase (`epoch`).
//! - `contact`: the contact time and the collision rule (restitution, TC model), both engines'.
//! - `energy`: the running energy sums and the stress read from them, both engines' and DSMC's.
//! - [`scaled`]: the unsheared inelastic gas held steady by an anti-drag (the homogeneous
//!   cooling state in scaled variables), run exactly by either engine in a transformed time.
//!
//! Conventions (design.md): σ = m = 1; image offset Δ(t) = aLt mod L; crossing y = L gives
//! y −= L, x −= Δ, v_x −= aL. Velocities are stored in the lab frame; the peculiar velocity
//! V = v − a y x̂ is continuous across the boundary. The internal energy
//! E(t) = Σ ½|V|² is an exact quadratic in t between collisions: with C_i = V_x(t_i) + a v_y t_i
//! (constant in free flight), Σ V_x² = Σ C² − 2at Σ C v_y + a²t² Σ v_y².

mod calendar;
pub mod cells;
mod contact;
pub(crate) mod energy;
mod epoch;
mod grid;
mod lees_edwards;
mod observe;
mod params;
pub(crate) mod peculiar;
pub mod reference;
pub mod scaled;
mod schedule;
pub mod setup;

use crate::model::{Configuration, Diagnostics, Model, ModelError, check_forward};
use crate::rng::TrajectoryRng;
use crate::theory::Dim;
pub use cells::CellMd;
pub use params::MdParams;
pub use reference::ReferenceMd;
use scaled::{Leg, ScaledClock};

/// An MD trajectory of either dimension: the cell-list engine where the box holds at
/// least 4 cells per side, the reference engine in smaller boxes; with an anti-drag, the
/// engine runs in the scaled time of [`scaled`].
#[derive(Clone, Debug)]
pub struct Md {
    engine: Engine,
    clock: Option<ScaledClock>,
}

#[derive(Clone, Debug)]
enum Engine {
    Cells2(CellMd<2>),
    Cells3(CellMd<3>),
    Reference2(ReferenceMd<2>),
    Reference3(ReferenceMd<3>),
}

macro_rules! dispatch {
    ($engine:expr, $s:ident => $e:expr) => {
        match $engine {
            Engine::Cells2($s) => $e,
            Engine::Cells3($s) => $e,
            Engine::Reference2($s) => $e,
            Engine::Reference3($s) => $e,
        }
    };
}

fn widen<const D: usize>(c: Vec<([f64; D], [f64; D])>) -> Vec<([f64; 3], [f64; 3])> {
    let pad = |x: [f64; D]| std::array::from_fn(|k| if k < D { x[k] } else { 0.0 });
    c.into_iter().map(|(r, v)| (pad(r), pad(v))).collect()
}

/// Which engine runs a trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EngineKind {
    Cells,
    Reference,
}

impl Md {
    /// The cell engine where the box holds at least 4 cells per side, the reference engine
    /// otherwise.
    pub fn new(dim: Dim, p: MdParams, rng: TrajectoryRng) -> Result<Md, ModelError> {
        let d = dim.get();
        let l = (p.particles as f64 / p.density).powf(1.0 / d as f64);
        let cells =
            p.density > 0.0 && cells::cells_per_side(d, l, p.density, p.shear_rate > 0.0).is_some();
        let kind = if cells {
            EngineKind::Cells
        } else {
            EngineKind::Reference
        };
        Md::with_engine(dim, p, rng, kind)
    }

    /// A trajectory on the engine named (the cell engine refuses boxes of fewer than 4
    /// cells per side): how the two are compared trajectory by trajectory.
    pub fn with_engine(
        dim: Dim,
        p: MdParams,
        rng: TrajectoryRng,
        kind: EngineKind,
    ) -> Result<Md, ModelError> {
        let engine = match (dim, kind) {
            (Dim::Two, EngineKind::Cells) => Engine::Cells2(CellMd::new(p, rng)?),
            (Dim::Three, EngineKind::Cells) => Engine::Cells3(CellMd::new(p, rng)?),
            (Dim::Two, EngineKind::Reference) => Engine::Reference2(ReferenceMd::new(p, rng)?),
            (Dim::Three, EngineKind::Reference) => Engine::Reference3(ReferenceMd::new(p, rng)?),
        };
        let mut md = Md {
            engine,
            clock: (p.anti_drag > 0.0).then(|| ScaledClock::new(p.anti_drag, 0.0)),
        };
        md.set_kick_frame();
        Ok(md)
    }

    /// Which engine runs: "cells" or "reference".
    pub fn engine(&self) -> &'static str {
        match self.engine {
            Engine::Cells2(_) | Engine::Cells3(_) => "cells",
            Engine::Reference2(_) | Engine::Reference3(_) => "reference",
        }
    }

    /// The engine weighs each kick of its collisional transfer by V/w, so that the transfer
    /// is the real one, exactly.
    fn set_kick_frame(&mut self) {
        if let Some((b, u_r)) = self.clock.as_ref().map(ScaledClock::kick_frame) {
            dispatch!(&mut self.engine, s => s.set_kick_frame(b, u_r));
        }
    }

    /// Real velocity over engine velocity: 1 without an anti-drag.
    fn factor(&self) -> f64 {
        self.clock
            .as_ref()
            .map_or(1.0, |c| c.factor(dispatch!(&self.engine, s => s.time())))
    }

    /// Number of particles.
    pub fn particles(&self) -> usize {
        dispatch!(&self.engine, s => s.particle_count())
    }

    /// The cell engine's grid from now on the homogeneous one, never refitted to clusters
    /// (`CellMd::fix_grid`): what the refit saves is measured against it.
    pub fn fix_grid(&mut self) {
        match &mut self.engine {
            Engine::Cells2(s) => s.fix_grid(),
            Engine::Cells3(s) => s.fix_grid(),
            Engine::Reference2(_) | Engine::Reference3(_) => {}
        }
    }

    /// Cells per side (the first d entries; zeros for the reference engine) and refits of
    /// the grid so far.
    pub fn grid(&self) -> ([usize; 3], u64) {
        let pad = |g: &[usize]| std::array::from_fn(|k| g.get(k).copied().unwrap_or(1));
        match &self.engine {
            Engine::Cells2(s) => (pad(&s.grid()), s.refits()),
            Engine::Cells3(s) => (pad(&s.grid()), s.refits()),
            Engine::Reference2(_) | Engine::Reference3(_) => ([0; 3], 0),
        }
    }

    /// Rebases of the scaled time so far (0 without an anti-drag).
    pub fn rebases(&self) -> u64 {
        self.clock.as_ref().map_or(0, ScaledClock::rebases)
    }

    /// Positions in [0, L)^d and peculiar velocities now.
    pub fn configuration(&self) -> Configuration {
        let f = self.factor();
        let (side, offset) = dispatch!(&self.engine, s => s.box_now());
        let mut particles = match &self.engine {
            Engine::Cells2(s) => widen(s.configuration()),
            Engine::Cells3(s) => widen(s.configuration()),
            Engine::Reference2(s) => widen(s.configuration()),
            Engine::Reference3(s) => widen(s.configuration()),
        };
        if f != 1.0 {
            particles
                .iter_mut()
                .for_each(|(_, v)| v.iter_mut().for_each(|x| *x *= f));
        }
        let dim = match &self.engine {
            Engine::Cells2(_) | Engine::Reference2(_) => 2,
            Engine::Cells3(_) | Engine::Reference3(_) => 3,
        };
        Configuration {
            dim,
            side,
            offset,
            particles,
        }
    }
}

impl Model for Md {
    fn save(&self) -> Vec<u8> {
        crate::state::save(self)
    }

    fn time(&self) -> f64 {
        match &self.clock {
            Some(c) => c.time(),
            None => dispatch!(&self.engine, s => s.time()),
        }
    }

    fn advance_to(&mut self, t: f64) -> Result<(), ModelError> {
        let Some(clock) = &mut self.clock else {
            return dispatch!(&mut self.engine, s => s.advance_to(t));
        };
        check_forward(clock.time(), t)?;
        loop {
            let leg = clock.leg(t);
            let (Leg::Reach(u) | Leg::Rebase(u)) = leg;
            let u = dispatch!(&mut self.engine, s => {
                // Round-off may put the target a hair behind the engine after a rebase.
                s.advance_to(u.max(s.time()))?;
                s.time()
            });
            if let Leg::Reach(_) = leg {
                break;
            }
            let f = clock.factor(u);
            dispatch!(&mut self.engine, s => s.rescale_velocities(f));
            clock.rebased(u);
            let (b, u_r) = clock.kick_frame();
            dispatch!(&mut self.engine, s => s.set_kick_frame(b, u_r));
        }
        clock.reached(t);
        crate::model::check_energy(t, self.energy_per_particle())
    }

    fn energy_per_particle(&self) -> f64 {
        let f = self.factor();
        f * f * dispatch!(&self.engine, s => s.energy_per_particle())
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = dispatch!(&self.engine, s => s.diagnostics());
        if self.clock.is_some() {
            let f2 = self.factor().powi(2);
            d.pressure_over_density.iter_mut().for_each(|p| *p *= f2);
            // The engine's sum is of its scaled velocities, rescaled at every rebase.
            d.dissipated = None;
        }
        d
    }

    fn modes(&self) -> Option<crate::model::Modes> {
        // Ratios of velocity sums: the same in w as in V.
        dispatch!(&self.engine, s => s.modes())
    }

    fn transverse_mode(&self) -> Option<[[f64; 2]; 3]> {
        let f = self.factor();
        dispatch!(&self.engine, s => s.transverse_mode()).map(|m| m.map(|z| z.map(|x| x * f)))
    }

    fn configuration(&self) -> Option<Configuration> {
        Some(Md::configuration(self))
    }

    fn peculiar_energies(&self) -> Option<Vec<f64>> {
        let c = Md::configuration(self);
        Some(
            c.particles
                .iter()
                .map(|(_, v)| 0.5 * v.iter().map(|x| x * x).sum::<f64>())
                .collect(),
        )
    }
}

crate::state_struct!(Md { engine, clock });

impl crate::state::State for Engine {
    fn put(&self, out: &mut Vec<u8>) {
        match self {
            Engine::Cells2(e) => (0u8, e).put(out),
            Engine::Cells3(e) => (1u8, e).put(out),
            Engine::Reference2(e) => (2u8, e).put(out),
            Engine::Reference3(e) => (3u8, e).put(out),
        }
    }
    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        use crate::state::State;
        Ok(match u8::take(input)? {
            0 => Engine::Cells2(State::take(input)?),
            1 => Engine::Cells3(State::take(input)?),
            2 => Engine::Reference2(State::take(input)?),
            3 => Engine::Reference3(State::take(input)?),
            k => anyhow::bail!("a saved MD state holds engine {k}"),
        })
    }
}
