//! DSMC of the Enskog equation with positions, in the Lees–Edwards box: the rung between the
//! homogeneous Enskog DSMC ([`crate::dsmc`]) and MD.
//!
//! Why positions: a homogeneous model's collision rate is a function of the energy alone, so
//! the energy balance's noise is only Poisson's and the velocities'. MD's rate also follows
//! the configuration, and its box carries long waves (shear, sound and heat modes) whose
//! energy correlations no homogeneous model can have (docs/study.md, "The mechanism"). This
//! gas has them at the Enskog level: its particles stream through the box and collide with
//! their neighbours, so its hydrodynamics is fluctuating Enskog hydrodynamics above the cell
//! size, with the dense gas' collision rate, collisional transfer and viscous heating.
//!
//! - Streaming, exact over a step Δt, in the Lagrangian frame: x += (V_x + a y) Δt,
//!   y += V_y Δt, V_x −= a V_y Δt (the lab velocity V + a y x̂ is constant in flight).
//!   Leaving through y = L a particle re-enters at y − L and x − Δ(t), Δ = aLt mod L, its
//!   peculiar velocity unchanged (the image above the box is shifted by Δ). Without shear
//!   an optional anti-drag dV/dt = b V holds the cooling state steady, as in DSMC.
//! - Collisions in the middle of each step (Strang's splitting: half the streaming, the
//!   collisions, the other half), so that what is sampled at the end of a step carries no
//!   first-order splitting error (with the collisions at the end of each step instead, the
//!   sheared gas' stress came out 6% low at 0.2 mean free times a step: the unit test
//!   `one_cell_is_the_homogeneous_enskog_gas`). They happen
//!   within Bird's cells (side h): every pair of a cell collides
//!   as in the homogeneous Enskog DSMC with the cell as its volume, χσ^{d−1}/V_cell times
//!   (g·σ̂ − aσ σ̂_x σ̂_y)⁺, by the same exact majorant process run over the step (no time
//!   counter, no bias in the rate): the contact σ̂, the partner's flow aσ σ̂_y x̂ ahead, the
//!   momentum moved across σσ̂ (the collisional transfer). The pair counts of a cell average
//!   to the homogeneous ones exactly (E[N_c(N_c − 1)] over the cells is N(N − 1)/V), so one
//!   cell is the homogeneous Enskog DSMC.
//! - What it leaves out, on purpose: the partner is any particle of the cell, not one at
//!   r + σσ̂ (Montanero & Santos' ESMC), and χ is the mean density's, not the local one: the
//!   positions carry the gas' hydrodynamics at scales above h, not its structure at σ (the
//!   static structure is the ideal gas', S(k) = 1) nor the correlations of pairs before
//!   contact.
//! - Discretization: Δt and h are set by the scene ([`crate::scene`]) from the Enskog mean
//!   free path and time at the reference temperature; their errors are O(Δt²) and O(h²) in
//!   the transport coefficients, as in any DSMC.

use crate::dsmc::{normal_impulse, shear_direction};
use crate::model::{
    Configuration, Diagnostics, Model, ModelError, Modes, check_energy, check_forward, check_scene,
};
use crate::rng::TrajectoryRng;
use crate::theory::Dim;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1};
use std::f64::consts::PI;

/// How finely a scene is cut in time and space: the step in mean free times and the
/// cells' mean occupancy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discretization {
    /// The streaming step in mean free times of the Enskog gas at the reference temperature.
    pub step_free_times: f64,
    /// Particles a cell holds on average (the cells are never smaller than half a mean free
    /// path). Fewer make the few pairs of a cell meet again and again (a pair's collision
    /// rate χσ^{d−1}⟨w⁺⟩/V_cell grows as the cell shrinks), which wears out their relative
    /// velocity and heats the gas, a correlation no gas has; more make the cells so wide that
    /// the box's long waves fade into the homogeneous gas. results/spatial/occupancy-10.tsv
    /// and occupancy-40.tsv measure both sides beside the default's parts.tsv: ten sheared
    /// gases at φ = 0.1 and 0.2 (results/spatial/README.md).
    pub cell_occupancy: f64,
}

impl Default for Discretization {
    fn default() -> Discretization {
        Discretization {
            step_free_times: 0.2,
            cell_occupancy: 20.0,
        }
    }
}

/// The cells are never narrower than this many mean free paths.
const CELL_FREE_PATHS: f64 = 0.5;

impl Discretization {
    /// The step Δt and the cells' side h of a scene at number density n and temperature T:
    /// `step_free_times` mean free times 1/ν, and the side that holds `cell_occupancy`
    /// particles but at least half a mean free path v̄/ν; ν = χ n σ^{d−1} 2^{d−1}
    /// (π/2)^{1/2} (2T)^{1/2} is the Enskog collision frequency and v̄ the mean speed.
    pub fn of(&self, dim: Dim, density: f64, temperature: f64) -> (f64, f64) {
        let chi = crate::theory::contact_value(dim, density);
        let nu =
            chi * density * crate::scene::collisions_per_unit_s(dim) * (2.0 * temperature).sqrt();
        let mean_speed = match dim {
            Dim::Two => (PI * temperature / 2.0).sqrt(),
            Dim::Three => (8.0 * temperature / PI).sqrt(),
        };
        let occupied = (self.cell_occupancy / density).powf(1.0 / dim.f());
        (
            self.step_free_times / nu,
            (CELL_FREE_PATHS * mean_speed / nu).max(occupied),
        )
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        for (what, v) in [
            ("the step in mean free times", self.step_free_times),
            ("the cells' occupancy", self.cell_occupancy),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(ModelError::InvalidScene(format!(
                    "{what} must be a finite number > 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// A scene for the Enskog DSMC with positions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialParams {
    pub particles: usize,
    /// Number density n (σ^{-d}).
    pub density: f64,
    pub restitution: f64,
    /// Shear rate a ((T(0)/m)^{1/2}/σ).
    pub shear_rate: f64,
    /// Anti-drag rate b of dV/dt = b V (0 for the physical gas; only without shear).
    pub anti_drag: f64,
    /// Initial temperature (Maxwellian, zero total momentum, uniform positions).
    pub temperature: f64,
    /// The streaming step Δt (model time).
    pub time_step: f64,
    /// The cells' side aimed at (σ): the box holds ⌊L/h⌋ of them per side, at least one.
    pub cell_side: f64,
}

impl SpatialParams {
    pub fn validate(&self) -> Result<(), ModelError> {
        check_scene(
            "the spatial Enskog DSMC",
            self.particles,
            self.restitution,
            &[
                ("density", self.density, true),
                ("temperature", self.temperature, true),
                ("shear rate", self.shear_rate, false),
                ("anti-drag", self.anti_drag, false),
                ("time step", self.time_step, true),
                ("cell side", self.cell_side, true),
            ],
        )?;
        if self.shear_rate > 0.0 && self.anti_drag > 0.0 {
            return Err(ModelError::InvalidScene(
                "the spatial Enskog DSMC takes an anti-drag only without shear (the cooling state)"
                    .into(),
            ));
        }
        Ok(())
    }
}

/// One trajectory in dimension `D`.
#[derive(Clone, Debug)]
pub struct SpatialState<const D: usize> {
    p: SpatialParams,
    rng: TrajectoryRng,
    /// Positions in [0, L)^d.
    r: Vec<[f64; D]>,
    /// Peculiar velocities V = v − a y x̂.
    v: Vec<[f64; D]>,
    t: f64,
    side: f64,
    /// Cells per side m; the cells' side is L/m.
    cells: usize,
    /// χσ^{d−1}/V_cell: a pair's collision rate per unit approach speed.
    pair_factor: f64,
    /// β_d = ∮(ĝ·σ̂)⁺ dσ̂ and M_d = ∮|σ̂_x σ̂_y| dσ̂: the majorant's two parts.
    beta: f64,
    m_d: f64,
    /// Scratch of the collision phase, rebuilt from the positions at every step (kept so
    /// that a step allocates nothing): |V_i|, each particle's cell, the cells' first index
    /// into `order`, and the particles ordered by cell.
    speed: Vec<f64>,
    cell_of: Vec<u32>,
    start: Vec<u32>,
    order: Vec<u32>,
    collisions: u64,
    candidates: u64,
    steps: u64,
    /// Σ_collisions Δp_i ⊗ r_ij (xx, yy, zz, xy, xz, yz), σ = 1.
    transfer: [f64; 6],
    /// Energy lost in collisions so far, (1 − α²)/4 (g·σ̂ − aσ σ̂_x σ̂_y)² each.
    dissipated: f64,
}

impl<const D: usize> SpatialState<D> {
    pub fn new(p: SpatialParams, mut rng: TrajectoryRng) -> Result<Self, ModelError> {
        assert!(
            D == 2 || D == 3,
            "the spatial Enskog DSMC is defined for d = 2 and 3"
        );
        p.validate()?;
        let n = p.particles;
        let dim = if D == 2 { Dim::Two } else { Dim::Three };
        let side = crate::scene::box_side(dim, n as u64, p.density);
        let cells = ((side / p.cell_side).floor() as usize).max(1);
        let total_cells = cells.checked_pow(D as u32).filter(|&c| c <= 8 * n + 8);
        let Some(total_cells) = total_cells else {
            return Err(ModelError::InvalidScene(format!(
                "cells of side {:.3}σ in a box of {side:.1}σ would be {cells}^{D}, more than 8 per particle: raise the cell side",
                p.cell_side
            )));
        };
        let r: Vec<[f64; D]> = (0..n)
            .map(|_| std::array::from_fn(|_| side * rng.random::<f64>()))
            .collect();
        let v: Vec<[f64; D]> = crate::dsmc::maxwellian(n, p.temperature, &mut rng);
        let chi = crate::theory::contact_value(dim, p.density);
        let cell_volume = (side / cells as f64).powi(D as i32);
        Ok(SpatialState {
            p,
            rng,
            r,
            v,
            t: 0.0,
            side,
            cells,
            pair_factor: chi / cell_volume,
            beta: if D == 2 { 2.0 } else { PI },
            m_d: if D == 2 { 2.0 } else { 8.0 / 3.0 },
            speed: vec![0.0; n],
            cell_of: vec![0; n],
            start: vec![0; total_cells + 1],
            order: vec![0; n],
            collisions: 0,
            candidates: 0,
            steps: 0,
            transfer: [0.0; 6],
            dissipated: 0.0,
        })
    }

    /// The Lees–Edwards image offset Δ(t) = aLt mod L.
    fn offset(&self, t: f64) -> f64 {
        let s = (self.p.shear_rate * t).rem_euclid(1.0);
        self.side * s
    }

    /// Streams every particle over `h`, to time `t_end` = t + h.
    fn stream(&mut self, h: f64, t_end: f64) {
        let (a, b, l) = (self.p.shear_rate, self.p.anti_drag, self.side);
        let (grow, travel) = if b > 0.0 {
            ((b * h).exp(), (b * h).exp_m1() / b)
        } else {
            (1.0, h)
        };
        let offset = self.offset(t_end);
        for (r, v) in self.r.iter_mut().zip(self.v.iter_mut()) {
            r[0] += v[0] * travel + a * r[1] * h;
            (1..D).for_each(|k| r[k] += v[k] * travel);
            v[0] -= a * v[1] * h;
            if grow != 1.0 {
                v.iter_mut().for_each(|c| *c *= grow);
            }
            while r[1] >= l {
                r[1] -= l;
                r[0] -= offset;
            }
            while r[1] < 0.0 {
                r[1] += l;
                r[0] += offset;
            }
            // A step moves a particle far less than L, but the image shift can take x a box
            // over: comparisons, as rem_euclid (a libm call) costs more than the step itself.
            for c in r.iter_mut() {
                if *c >= l || *c < 0.0 {
                    *c -= l * (*c / l).floor();
                    // A tiny negative number rounds to l itself.
                    if *c >= l {
                        *c = 0.0;
                    }
                }
            }
        }
        if grow != 1.0 {
            // Collisions conserve momentum, so the total is zero but for round-off, which the
            // anti-drag would amplify until the gas moved as a block: project it out.
            let n = self.v.len() as f64;
            let mut mean = [0.0; D];
            self.v
                .iter()
                .for_each(|vi| (0..D).for_each(|k| mean[k] += vi[k] / n));
            self.v
                .iter_mut()
                .for_each(|vi| (0..D).for_each(|k| vi[k] -= mean[k]));
        }
    }

    /// Sorts the particles into cells (a counting sort) and takes their speeds.
    fn sort(&mut self) {
        let m = self.cells;
        let per_side = m as f64 / self.side;
        self.start.iter_mut().for_each(|s| *s = 0);
        for (i, r) in self.r.iter().enumerate() {
            let mut c = 0usize;
            for k in (0..D).rev() {
                let q = ((r[k] * per_side) as usize).min(m - 1);
                c = c * m + q;
            }
            self.cell_of[i] = c as u32;
            self.start[c + 1] += 1;
            self.speed[i] = norm2(&self.v[i]).sqrt();
        }
        let cells = self.start.len() - 1;
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        // Filled from each cell's end down, start[c + 1] as the cursor: it ends at the cell's
        // first index, one place to the right of where it belongs.
        for i in (0..self.r.len()).rev() {
            let c = self.cell_of[i] as usize;
            self.start[c + 1] -= 1;
            self.order[self.start[c + 1] as usize] = i as u32;
        }
        self.start.copy_within(1.., 0);
        self.start[cells] = self.r.len() as u32;
    }

    /// The collisions of every cell over a step of length `h`.
    fn collide(&mut self, h: f64) {
        self.sort();
        for c in 0..self.start.len() - 1 {
            let (lo, hi) = (self.start[c] as usize, self.start[c + 1] as usize);
            if hi - lo >= 2 {
                self.collide_cell(lo, hi, h);
            }
        }
    }

    /// The cell holding `order[lo..hi]`: candidates as a Poisson process of the majorant
    /// κ[(n_c − 1) β Σ|V_i| + aσ M_d n_c(n_c − 1)/2], κ = χσ^{d−1}/V_cell, redrawn after each
    /// collision (the speeds change), over the step.
    fn collide_cell(&mut self, lo: usize, hi: usize, h: f64) {
        let nc = (hi - lo) as f64;
        let mut wsum: f64 = (lo..hi).map(|k| self.speed[self.order[k] as usize]).sum();
        let mut vmax = (lo..hi).fold(0.0f64, |m, k| m.max(self.speed[self.order[k] as usize]));
        let offset_rate = self.pair_factor * self.p.shear_rate * self.m_d * 0.5 * nc * (nc - 1.0);
        let mut clock = 0.0;
        loop {
            let speed_rate = self.pair_factor * self.beta * (nc - 1.0) * wsum;
            let wait: f64 = Exp1.sample(&mut self.rng);
            clock += wait / (speed_rate + offset_rate);
            if clock > h || !clock.is_finite() {
                return;
            }
            self.candidates += 1;
            let shear_part = self.rng.random::<f64>() * (speed_rate + offset_rate) < offset_rate;
            let (i, j, sigma) = if shear_part {
                let (i, j) = self.two_members(lo, hi);
                (i, j, shear_direction::<D>(&mut self.rng))
            } else {
                let i = self.weighted_member(lo, hi, vmax);
                let j = self.other_member(lo, hi, i);
                let g: [f64; D] = std::array::from_fn(|k| self.v[i][k] - self.v[j][k]);
                let p = normal_impulse(&g, norm2(&g), &mut self.rng);
                let size = norm2(&p).sqrt();
                if size == 0.0 {
                    continue;
                }
                (i, j, p.map(|c| c / size))
            };
            let g: [f64; D] = std::array::from_fn(|k| self.v[i][k] - self.v[j][k]);
            let speed = norm2(&g).sqrt();
            let gs: f64 = (0..D).map(|k| g[k] * sigma[k]).sum();
            let xy = sigma[0] * sigma[1];
            let approach = gs - self.p.shear_rate * xy;
            let forward = if speed > 0.0 {
                (gs / speed).max(0.0)
            } else {
                0.0
            };
            // |g| ≤ |V_i| + |V_j| with the speeds as they are now: the bound is exact.
            let bound = (self.speed[i] + self.speed[j]) * forward + self.p.shear_rate * xy.abs();
            if approach <= 0.0 || self.rng.random::<f64>() * bound >= approach {
                continue;
            }
            let f = 0.5 * (1.0 + self.p.restitution);
            let k = f * approach;
            for (d, s) in sigma.iter().enumerate() {
                self.v[i][d] -= k * s;
                self.v[j][d] += k * s;
            }
            for q in [i, j] {
                let s = norm2(&self.v[q]).sqrt();
                wsum += s - self.speed[q];
                self.speed[q] = s;
                vmax = vmax.max(s);
            }
            // Δp_i ⊗ r_ij with Δp_i = −k σ̂ and r_ij = −σ̂ (σ = 1).
            let z = if D == 3 { sigma[2] } else { 0.0 };
            let (x, y) = (sigma[0], sigma[1]);
            for (t, s) in self
                .transfer
                .iter_mut()
                .zip([x * x, y * y, z * z, x * y, x * z, y * z])
            {
                *t += k * s;
            }
            self.dissipated += 0.25 * (1.0 - self.p.restitution.powi(2)) * approach * approach;
            self.collisions += 1;
        }
    }

    /// A member of the cell `order[lo..hi]` with probability ∝ |V|, by rejection against
    /// `vmax` (a bound on every member's speed).
    fn weighted_member(&mut self, lo: usize, hi: usize, vmax: f64) -> usize {
        loop {
            let x = self.rng.next_u64();
            let k = lo + (((x >> 32) * (hi - lo) as u64) >> 32) as usize;
            let u = (x & 0xFFFF_FFFF) as f64 * (1.0 / 4_294_967_296.0);
            let i = self.order[k] as usize;
            if u * vmax < self.speed[i] {
                break i;
            }
        }
    }

    /// A member of the cell other than i, uniformly.
    fn other_member(&mut self, lo: usize, hi: usize, i: usize) -> usize {
        loop {
            let k = lo + (((self.rng.next_u64() >> 32) * (hi - lo) as u64) >> 32) as usize;
            let j = self.order[k] as usize;
            if j != i {
                break j;
            }
        }
    }

    /// Two distinct members of the cell, uniformly.
    fn two_members(&mut self, lo: usize, hi: usize) -> (usize, usize) {
        let k = lo + (((self.rng.next_u64() >> 32) * (hi - lo) as u64) >> 32) as usize;
        let i = self.order[k] as usize;
        (i, self.other_member(lo, hi, i))
    }

    /// Kinetic pressure tensor over density, (xx, yy, zz, xy, xz, yz).
    fn pressure(&self) -> [f64; 6] {
        let mut p = [0.0; 6];
        for v in &self.v {
            let z = if D == 3 { v[2] } else { 0.0 };
            let (x, y) = (v[0], v[1]);
            for (s, t) in p.iter_mut().zip([x * x, y * y, z * z, x * y, x * z, y * z]) {
                *s += t;
            }
        }
        p.map(|s| s / self.v.len() as f64)
    }

    /// Particles as (position, lab velocity, clock) at the current time: what the MD
    /// engines hand to the Fourier modes and the configuration.
    fn lab(&self) -> Vec<([f64; D], [f64; D], f64)> {
        self.r
            .iter()
            .zip(&self.v)
            .map(|(r, v)| {
                let mut u = *v;
                u[0] += self.p.shear_rate * r[1];
                (*r, u, self.t)
            })
            .collect()
    }

    /// The strain a t reduced to [−½, ½): the sheared wave vector the images share.
    fn strain(&self) -> f64 {
        let s = (self.p.shear_rate * self.t).rem_euclid(1.0);
        if s >= 0.5 { s - 1.0 } else { s }
    }

    /// Cells per side.
    pub fn cells_per_side(&self) -> usize {
        self.cells
    }
}

#[inline]
fn norm2<const D: usize>(v: &[f64; D]) -> f64 {
    v.iter().map(|c| c * c).sum()
}

impl<const D: usize> Model for SpatialState<D> {
    fn save(&self) -> Vec<u8> {
        crate::state::save(self)
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn advance_to(&mut self, target: f64) -> Result<(), ModelError> {
        check_forward(self.t, target)?;
        while self.t < target {
            let left = target - self.t;
            // A remainder of a step below 10⁻⁹ of it is round-off of the sample grid, not a step.
            let h = if left <= self.p.time_step * (1.0 + 1e-9) {
                left
            } else {
                self.p.time_step
            };
            let end = if h == left { target } else { self.t + h };
            // Strang's splitting: half the streaming, the step's collisions, the other half.
            let middle = self.t + 0.5 * h;
            self.stream(0.5 * h, middle);
            self.collide(h);
            self.stream(end - middle, end);
            self.t = end;
            self.steps += 1;
        }
        check_energy(self.t, self.energy_per_particle())
    }

    fn energy_per_particle(&self) -> f64 {
        0.5 * self.v.iter().map(norm2).sum::<f64>() / self.v.len() as f64
    }

    fn peculiar_energies(&self) -> Option<Vec<f64>> {
        Some(self.v.iter().map(|v| 0.5 * norm2(v)).collect())
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            collisions: self.collisions,
            events: self.candidates,
            pressure_over_density: self.pressure(),
            collisional_transfer: self.transfer.map(|t| t / self.v.len() as f64),
            guards: vec![],
            dissipated: Some(self.dissipated),
        }
    }

    fn modes(&self) -> Option<Modes> {
        let lab = self.lab();
        Some(crate::md::peculiar::modes(
            lab.iter().map(|(r, v, c)| (r, v, *c)),
            self.t,
            self.p.shear_rate,
            self.side,
            self.strain(),
        ))
    }

    fn transverse_mode(&self) -> Option<[[f64; 2]; 3]> {
        let lab = self.lab();
        Some(crate::md::peculiar::transverse_mode(
            lab.iter().map(|(r, v, c)| (r, v, *c)),
            self.t,
            self.p.shear_rate,
            self.side,
            self.strain(),
        ))
    }

    fn configuration(&self) -> Option<Configuration> {
        Some(Configuration {
            dim: D,
            side: self.side,
            offset: self.offset(self.t),
            particles: self
                .r
                .iter()
                .zip(&self.v)
                .map(|(r, v)| (widen(r), widen(v)))
                .collect(),
        })
    }
}

fn widen<const D: usize>(x: &[f64; D]) -> [f64; 3] {
    std::array::from_fn(|k| if k < D { x[k] } else { 0.0 })
}

crate::model_of_either_dimension!(
    /// A trajectory of either dimension.
    Spatial,
    SpatialState,
    SpatialParams,
    "spatial Enskog DSMC"
);

crate::state_struct!(SpatialParams {
    particles,
    density,
    restitution,
    shear_rate,
    anti_drag,
    temperature,
    time_step,
    cell_side
});
crate::state_struct!(SpatialState<D> {
    p, rng, r, v, t, side, cells, pair_factor, beta, m_d, speed, cell_of, start, order,
    collisions, candidates, steps, transfer, dissipated,
});

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    fn params(alpha: f64, a: f64, density: f64) -> SpatialParams {
        SpatialParams {
            particles: 500,
            density,
            restitution: alpha,
            shear_rate: a,
            anti_drag: 0.0,
            temperature: 1.0,
            time_step: 0.05,
            cell_side: 2.0,
        }
    }

    /// The elastic gas at rest: energy and momentum conserved to round-off, the Enskog
    /// collision rate (χ times Boltzmann's: the cells' pair counts average to the whole
    /// box's), and the hard-particle equation of state's collisional pressure 2φχ or 4φχ.
    #[test]
    fn the_elastic_gas_has_the_enskog_rate_and_pressure() {
        for (d, density) in [(Dim::Two, 0.3), (Dim::Three, 0.2)] {
            let mut m = Spatial::new(d, params(1.0, 0.0, density), seeded(7)).unwrap();
            let e0 = m.energy_per_particle();
            let t = 200.0;
            m.advance_to(t).unwrap();
            crate::dsmc::check_elastic_enskog_gas(&m, d, density, 500, t);
            let drift = (m.energy_per_particle() - e0).abs() / e0;
            let momentum: Vec<f64> = match &m {
                Spatial::Two(s) => (0..2).map(|k| s.v.iter().map(|v| v[k]).sum()).collect(),
                Spatial::Three(s) => (0..3).map(|k| s.v.iter().map(|v| v[k]).sum()).collect(),
            };
            println!("d={d} n={density}: energy drift {drift:.1e}, momentum {momentum:?}");
            assert!(drift < 1e-12);
            assert!(momentum.iter().all(|p| p.abs() < 1e-10));
        }
    }

    /// Free flight across the Lees–Edwards boundary: a lone pair in a huge box (so rare a
    /// collision that none comes) keeps its lab velocities, and the box images of its
    /// unwrapped lab positions r(0) + v t are where the steps put it: x − kΔ(t) and
    /// v_x − k aL after k boxes up, the peculiar velocity the lab one less a y.
    #[test]
    fn free_flight_crosses_the_sliding_boundary_as_its_image() {
        let a = 0.01;
        let p = SpatialParams {
            particles: 2,
            density: 1e-6,
            shear_rate: a,
            cell_side: 1e4,
            ..params(0.9, 0.0, 1e-6)
        };
        let mut m = SpatialState::<2>::new(p, seeded(3)).unwrap();
        let l = m.side;
        let start = [[10.0, 1300.0], [700.0, 100.0]];
        m.r = start.to_vec();
        m.v = vec![[0.3, 0.7], [-0.3, -0.7]];
        let lab: Vec<[f64; 2]> = (0..2)
            .map(|i| [m.v[i][0] + a * start[i][1], m.v[i][1]])
            .collect();
        let t = 400.0;
        m.advance_to(t).unwrap();
        assert_eq!(m.collisions, 0);
        for i in 0..2 {
            let (r0, v) = (start[i], lab[i]);
            let y = r0[1] + v[1] * t;
            let boxes = (y / l).floor();
            let want = [
                (r0[0] + v[0] * t - boxes * a * l * t).rem_euclid(l),
                y - boxes * l,
            ];
            let got = m.r[i];
            let dx = (got[0] - want[0]).abs();
            let dx = dx.min(l - dx);
            let peculiar = v[0] - boxes * a * l - a * got[1];
            println!(
                "particle {i}: at {got:.6?}, want {want:.6?} ({boxes} boxes); V_x {:.9} want {peculiar:.9}",
                m.v[i][0]
            );
            assert!(boxes != 0.0, "the test must cross the boundary");
            assert!((got[1] - want[1]).abs() < 1e-8 && dx < 1e-8, "{got:?}");
            // 8000 steps of V_x −= a V_y Δt: round-off of a few 10⁻¹³.
            assert!((m.v[i][0] - peculiar).abs() < 1e-10);
        }
    }

    /// With one cell the gas is the homogeneous Enskog DSMC: the sheared steady temperature
    /// and the shear stress of both agree within their error bars at a run's step of 0.2
    /// mean free times (the splitting's error is second order; with the collisions at the
    /// end of each step instead, P_xy/n came out −0.0074 ± 0.0001 against −0.0079 ± 0.0001).
    #[test]
    fn one_cell_is_the_homogeneous_enskog_gas() {
        use crate::dsmc::{Dsmc, DsmcParams};
        let (alpha, a, density) = (0.95, 0.05, 0.3);
        let measure = |model: &mut dyn Model| {
            model.advance_to(100.0).unwrap();
            let (mut t, mut pxy, k) = (Vec::new(), Vec::new(), 4000);
            for s in 1..=k {
                model.advance_to(100.0 + s as f64).unwrap();
                let d = model.diagnostics();
                t.push(model.energy_per_particle());
                pxy.push(d.pressure_over_density[3]);
            }
            let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
            // Blocks of 400 samples (~150 collision times): 10 nearly independent means.
            let err = |x: &[f64]| {
                let b: Vec<f64> = x.chunks(400).map(mean).collect();
                let m = mean(&b);
                (b.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (b.len() * (b.len() - 1)) as f64)
                    .sqrt()
            };
            (mean(&t), err(&t), mean(&pxy), err(&pxy))
        };
        let homogeneous = DsmcParams {
            particles: 500,
            density,
            restitution: alpha,
            shear_rate: a,
            anti_drag: 0.0,
            temperature: 1.0,
            enskog: true,
        };
        let mut h = Dsmc::new(Dim::Two, homogeneous, seeded(11)).unwrap();
        let reference = measure(&mut h);
        {
            let cell_side = 1e3;
            // 0.2 mean free times at this T (≈ 0.04): the step a run takes.
            let p = SpatialParams {
                time_step: 0.5,
                cell_side,
                ..params(alpha, a, density)
            };
            let mut s = Spatial::new(Dim::Two, p, seeded(12)).unwrap();
            let got = measure(&mut s);
            let cells = match &s {
                Spatial::Two(x) => x.cells_per_side(),
                Spatial::Three(x) => x.cells_per_side(),
            };
            println!(
                "{cells}² cells: E/N {:.4} ± {:.4}, P_xy/n {:.4} ± {:.4}; homogeneous {:.4} ± {:.4}, {:.4} ± {:.4}",
                got.0, got.1, got.2, got.3, reference.0, reference.1, reference.2, reference.3
            );
            let z = (got.0 - reference.0) / got.1.hypot(reference.1);
            let zs = (got.2 - reference.2) / got.3.hypot(reference.3);
            assert!(z.abs() < 4.0 && zs.abs() < 4.0, "z = {z:.2}, {zs:.2}");
        }
    }

    #[test]
    fn a_saved_state_continues_bit_for_bit() {
        let p = SpatialParams {
            particles: 200,
            ..params(0.9, 0.1, 0.2)
        };
        let mut a = Spatial::new(Dim::Three, p, seeded(5)).unwrap();
        a.advance_to(3.3).unwrap();
        let mut b: Spatial = crate::state::restore(&a.save()).unwrap();
        a.advance_to(9.1).unwrap();
        b.advance_to(9.1).unwrap();
        assert_eq!(a.save(), b.save());
    }

    #[test]
    fn rejects_bad_scenes() {
        let mut p = params(0.9, 0.0, 0.1);
        p.time_step = 0.0;
        assert!(SpatialState::<2>::new(p, seeded(0)).is_err());
        let mut p = params(0.9, 0.1, 0.1);
        p.anti_drag = 0.1;
        assert!(SpatialState::<2>::new(p, seeded(0)).is_err());
        let mut p = params(0.9, 0.0, 0.1);
        p.cell_side = 1e-3;
        let e = SpatialState::<3>::new(p, seeded(0)).unwrap_err();
        println!("{e}");
        assert!(e.to_string().contains("more than 8 per particle"));
    }
}
