//! The fast engine: cell lists that work with the sliding Lees–Edwards boundary.
//!
//! Cells live in the sheared coordinates (ξ, y[, z]) with ξ = x − s(t) y and the strain
//! s(t) = a t − m reduced to [−½, ½) by an integer m. In those coordinates the Lees–Edwards
//! images are plain periodic ones (the image of (x, y) at (x − Δ, y − L) with
//! Δ = aLt mod L has the same ξ mod L), so the neighbour cells of a cell never change with
//! the offset: no sliding boundary rows, no offset events. The price: ξ moves along a
//! parabola (dξ/dt = V_x − s v_y, the peculiar velocity), so an ξ crossing solves a
//! quadratic; and when the strain reaches ½ it is reset to −½ (m → m + 1), which changes
//! every ξ at once: a global re-binning every 1/a time units, a few thousand collisions
//! apart in the paper's scene. Contact needs |Δx|, |Δy| ≤ 1, hence |Δξ| ≤ (1 + s²)^{1/2} ≤ 1.12:
//! cells at least that wide in ξ (1 in y and z) make the 3^d neighbourhood complete.
//!
//! Every particle has one scheduled event, the earliest of its next cell crossing and its
//! predicted collisions with the particles of its neighbourhood. A collision bumps the
//! stamps of both particles (invalidating every event that involves them); a crossing
//! changes no trajectory, so it bumps nothing and only re-predicts the crossing particle,
//! which is how pairs that become neighbours find each other. Positions are stored at
//! particle-local clocks (delayed states), so an event costs O(1) work on the rest.
//!
//! Positions are stored in the image their cell sees: x such that ξ = x − s y lies in the
//! particle's ξ cell (not reduced mod L), z in its z cell. x and z change by ±L only when the
//! cell index wraps, so a scan knows each neighbour cell's image shift once per cell and
//! never reduces a pair's separation mod L.
//!
//! Clusters: the grid is sized for the mean density, and a cooling state past its critical
//! side gathers most particles into clusters several times denser, where a cell then holds
//! tens of them and every scan reads them all (5 × 10⁴ disks at α = 0.9 clustered: 42 in
//! a neighbourhood against 8 in the homogeneous gas). So each re-binning (every ln 2/b in
//! the scaled cooling state, every 1/a under shear) measures the occupancy a particle sees,
//! Σ n_c² / N − 1, and refits the grid when it strays from the design's by more than
//! REFIT_FACTOR (`refit_grid`). The rule reads the state only, so a trajectory is the same
//! whoever runs it; a homogeneous gas never meets the threshold and keeps its grid.
//!
//! The parts, each in its own module: the boundary (`md::lees_edwards`, which owns the
//! strain's integer part), the grid (`md::grid`), the schedule (`md::schedule`: each
//! particle's one event, the events as the loop executes them), the collision rule
//! (`md::contact`), the observers (`md::observe`: energy sums, dissipation, transfer,
//! shear work, collapse watch) and the time origin they all count from (`md::epoch`). This
//! file holds the particles' records and the loop: pop, validate, execute, re-predict.

pub use super::grid::{CELL_OCCUPANCY, MAX_CELLS_PER_PARTICLE, cells_per_side, refit_grid};

use super::calendar::Calendar;
use super::contact::{CollisionRule, contact_time, norm2};
use super::energy::{energy_of, remove_drift_and_scale};
use super::epoch::Shift;
use super::grid::{Grid, NONE, home_code};
use super::lees_edwards::LeesEdwards;
use super::observe::Observers;
use super::params::MdParams;
use super::schedule::{Candidate, Event, NO_CANDIDATE, Next};
use super::setup::initial_state;
use crate::model::{Diagnostics, Model, ModelError, check_energy, check_forward};
use crate::rng::TrajectoryRng;
use std::mem::MaybeUninit;

/// What a neighbourhood scan reads of each neighbour: position and velocity (lab frame) at
/// the local clock, the cell-list link, and the stamp that dates a prediction. One cache
/// line, aligned: in a big box every neighbour read is a cache miss, and a record across two
/// lines would be two.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Body<const D: usize> {
    r: [f64; D],
    v: [f64; D],
    clock: f64,
    next: u32,
    /// Bumped by each collision (and re-binning): an event predicted with an older stamp
    /// of its partner is void.
    stamp: u32,
}

/// What only a particle's own events read of it: its scheduled event, its exits from its
/// cell, its cell and its backward list link. One cache line too, apart from the `Body`
/// the neighbours' scans read.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Plan<const D: usize> {
    /// The earliest collision found among the neighbours, kept so that a crossing only has
    /// to look at the cells it brings into the neighbourhood.
    candidate: Candidate,
    /// When it leaves its cell along each axis; bit k of `up`: upwards along k.
    exit: [f64; D],
    cell: [u32; D],
    prev: u32,
    up: u8,
    /// The scheduled event: the candidate or a crossing.
    next: Next,
}

/// One MD trajectory with cell lists, in dimension `D`: the dynamics (the particles'
/// records and the collision rule), the Lees–Edwards boundary, the grid, the schedule
/// (the plans and the calendar) and the observers, each a part of its own.
#[derive(Clone, Debug)]
pub struct CellMd<const D: usize> {
    p: MdParams,
    /// Time since `base`: every stored time (clocks, events, origins) counts from `base`,
    /// which moves forward every few collisions per particle (`rebase_time`, `md::epoch`).
    t: f64,
    base: f64,
    boundary: LeesEdwards,
    body: Vec<Body<D>>,
    plan: Vec<Plan<D>>,
    grid: Grid<D>,
    /// Items 0..N are the particles, item N the re-binning.
    queue: Calendar,
    events: u64,
    crossings: u64,
    rebins: u64,
    /// Whether re-binnings refit the grid to the clusters (see `refit_grid`); off only to
    /// measure what the refit saves.
    refit: bool,
    refits: u64,
    rule: CollisionRule,
    observers: Observers,
    failure: Option<ModelError>,
}

// The particle records are one cache line each (a neighbour read is one miss in a big
// box), and the calendar's entries did not grow with the events' enum.
const _: () = assert!(std::mem::size_of::<Body<2>>() == 64 && std::mem::size_of::<Body<3>>() == 64);
const _: () = assert!(std::mem::size_of::<Plan<2>>() == 64 && std::mem::size_of::<Plan<3>>() == 64);

impl<const D: usize> CellMd<D> {
    pub fn new(p: MdParams, mut rng: TrajectoryRng) -> Result<Self, ModelError> {
        assert!(D == 2 || D == 3, "MD is defined for d = 2 and 3");
        let (l, pos, vel) = initial_state::<D>(&p, &mut rng)?;
        let nc3 = cells_per_side(D, l, p.density, p.shear_rate > 0.0).ok_or_else(|| {
            ModelError::InvalidScene(format!(
                "box side {l:.2}σ holds fewer than 4 cells per side: too small for cell lists"
            ))
        })?;
        let nc: [usize; D] = std::array::from_fn(|k| nc3[k]);
        let n = pos.len();
        let mut md = CellMd {
            p,
            t: 0.0,
            base: 0.0,
            boundary: LeesEdwards::new(p.shear_rate, l),
            body: pos
                .into_iter()
                .zip(vel)
                .map(|(r, v)| Body {
                    r,
                    v,
                    clock: 0.0,
                    next: NONE,
                    stamp: 0,
                })
                .collect(),
            plan: vec![
                Plan {
                    candidate: NO_CANDIDATE,
                    exit: [f64::INFINITY; D],
                    cell: [0; D],
                    prev: NONE,
                    up: 0,
                    next: Next::Cross { axis: 0, up: false },
                };
                n
            ],
            grid: Grid::new(nc, l),
            queue: Calendar::new(n + 1),
            events: 0,
            crossings: 0,
            rebins: 0,
            refit: true,
            refits: 0,
            rule: CollisionRule::new(p.restitution, p.tc, n),
            observers: Observers::new(),
            failure: None,
        };
        md.set_grid(nc);
        md.rebin();
        md.queue.rebuild(md.t);
        Ok(md)
    }

    /// Lays out a grid of `nc` cells per side (the cells' lists are left empty: `rebin`
    /// fills them).
    fn set_grid(&mut self, nc: [usize; D]) {
        self.grid = Grid::new(nc, self.boundary.side());
    }

    /// Cells per side now.
    pub fn grid(&self) -> [usize; D] {
        self.grid.nc
    }

    /// Times the grid was refitted to the clusters.
    pub fn refits(&self) -> u64 {
        self.refits
    }

    /// Back to the homogeneous design grid, kept from now on (re-binnings refit it by
    /// default): the engine as it was before the refit, to measure what the refit saves.
    pub fn fix_grid(&mut self) {
        self.refit = false;
        let design = self.design_grid();
        if design != self.grid.nc {
            self.regrid(design);
        }
    }

    /// The homogeneous gas' grid (`cells_per_side`), which `new` checked the box holds.
    fn design_grid(&self) -> [usize; D] {
        let nc = cells_per_side(
            D,
            self.boundary.side(),
            self.p.density,
            self.p.shear_rate > 0.0,
        )
        .expect("a cell engine's box holds its design grid");
        std::array::from_fn(|k| nc[k])
    }

    /// The grid `refit_grid` asks for, from the cell lists as they stand (before a
    /// re-binning clears them); `None` to keep the present one.
    fn grid_for_clusters(&self) -> Option<[usize; D]> {
        let n = self.body.len();
        if n == 0 || self.grid.head.is_empty() {
            return None;
        }
        let mut squares = 0u64;
        for &first in &self.grid.head {
            let mut count = 0u64;
            let mut j = first;
            while j != NONE {
                count += 1;
                j = self.body[j as usize].next;
            }
            squares += count * count;
        }
        if squares == 0 {
            // Not yet binned (the first re-binning of `new`).
            return None;
        }
        let seen = squares as f64 / n as f64 - 1.0;
        let sheared = self.p.shear_rate > 0.0;
        let min_width = std::array::from_fn(|k| if k == 0 && sheared { 1.125 } else { 1.0 });
        refit_grid(
            seen,
            self.grid.nc,
            self.design_grid(),
            self.boundary.side(),
            min_width,
            n,
        )
    }

    /// Re-bins every particle into a grid of `nc` cells per side and re-predicts every
    /// event (O(N)); `nc` must hold at least 4 cells of at least the contact reach per side.
    fn regrid(&mut self, nc: [usize; D]) {
        self.set_grid(nc);
        self.rebin();
        self.queue.rebuild(self.t);
    }

    fn strain(&self, t: f64) -> f64 {
        self.boundary.strain(t)
    }

    fn offset(&self, t: f64) -> f64 {
        self.boundary.offset(t)
    }

    fn link(&mut self, i: usize) {
        let c = self.grid.index(&self.plan[i].cell);
        let h = self.grid.head[c];
        self.body[i].next = h;
        self.plan[i].prev = NONE;
        if h != NONE {
            self.plan[h as usize].prev = i as u32;
        }
        self.grid.head[c] = i as u32;
    }

    fn unlink(&mut self, i: usize) {
        let (p, n) = (self.plan[i].prev, self.body[i].next);
        if p != NONE {
            self.body[p as usize].next = n;
        } else {
            let c = self.grid.index(&self.plan[i].cell);
            self.grid.head[c] = n;
        }
        if n != NONE {
            self.plan[n as usize].prev = p;
        }
    }

    fn settle_work(&mut self, t: f64) {
        self.observers.settle_work(t, self.p.shear_rate);
    }

    fn add_sums(&mut self, i: usize, sign: f64) {
        let b = &self.body[i];
        self.observers
            .count(&b.r, &b.v, b.clock, self.p.shear_rate, sign);
    }

    /// Free flight of i to time t; the crossings keep the coordinates in their cells' images.
    #[inline(always)]
    fn bring(&mut self, i: usize, t: f64) {
        let b = &mut self.body[i];
        let dt = t - b.clock;
        for k in 0..D {
            b.r[k] += b.v[k] * dt;
        }
        b.clock = t;
    }

    /// The Lees–Edwards wrap of i across y = L (up) or y = 0 (down), at time t.
    fn wrap_y(&mut self, i: usize, up: bool, t: f64) {
        let b = &mut self.body[i];
        self.boundary.wrap_y(&mut b.r, &mut b.v, up, t);
    }

    /// Position and velocity of j's image ky (in y) relative to i, at time t.
    #[inline]
    fn relative(&self, i: usize, j: usize, t: f64, ky: f64) -> ([f64; D], [f64; D]) {
        let l = self.boundary.side();
        let (ri, rj) = (&self.body[i].r, &self.body[j].r);
        let (vi, vj) = (&self.body[i].v, &self.body[j].v);
        let (di, dj) = (t - self.body[i].clock, t - self.body[j].clock);
        let mut r = [0.0; D];
        let mut g = [0.0; D];
        for k in 0..D {
            r[k] = (ri[k] + vi[k] * di) - (rj[k] + vj[k] * dj);
            g[k] = vi[k] - vj[k];
        }
        self.boundary.to_image(&mut r, &mut g, ky, t);
        r[0] = nearest(r[0], l, 0.5 * l);
        if D == 3 {
            r[2] = nearest(r[2], l, 0.5 * l);
        }
        (r, g)
    }

    /// When i (brought to the current time) leaves its cell along `k`, and whether upwards.
    #[inline]
    fn axis_exit(&self, i: usize, k: usize) -> (f64, bool) {
        let (r, v) = (&self.body[i].r, &self.body[i].v);
        let c = self.plan[i].cell[k];
        let w = self.grid.width[k];
        let (tau, up) = if k == 0 {
            // ξ(τ) = ξ0 + B τ + A τ², the sheared coordinate under free flight.
            let a = self.p.shear_rate;
            let s = self.strain(self.t);
            let xi = r[0] - s * r[1];
            let u = (xi - c as f64 * w).clamp(0.0, w);
            parabola_exit(-a * v[1], v[0] - s * v[1] - a * r[1], u, w)
        } else {
            let u = r[k] - c as f64 * w;
            if v[k] > 0.0 {
                (((w - u) / v[k]).max(0.0), true)
            } else if v[k] < 0.0 {
                ((u / -v[k]).max(0.0), false)
            } else {
                (f64::INFINITY, true)
            }
        };
        (self.t + tau, up)
    }

    /// Recomputes i's exit times along every axis (`None`) or along one: after a crossing
    /// the flight is the same, so only the crossed axis has a new exit (a Lees–Edwards wrap
    /// in y leaves ξ's motion unchanged too). Returns the earliest exit.
    #[inline]
    fn update_exits(&mut self, i: usize, axes: Option<usize>) -> (f64, u8, bool) {
        let mut set = |k: usize| {
            let (time, up) = self.axis_exit(i, k);
            let plan = &mut self.plan[i];
            plan.exit[k] = time;
            plan.up = plan.up & !(1 << k) | (up as u8) << k;
        };
        match axes {
            None => (0..D).for_each(&mut set),
            Some(k) => set(k),
        }
        let plan = &self.plan[i];
        let mut best = (plan.exit[0], 0u8);
        for (k, &time) in plan.exit.iter().enumerate().skip(1) {
            if time < best.0 {
                best = (time, k as u8);
            }
        }
        (best.0, best.1, plan.up >> best.1 & 1 != 0)
    }

    /// Earliest collision of i (brought to the current time) with the particles of its
    /// neighbourhood (its own cell and the 3^d − 1 around it), or with `layer =
    /// Some((axis, side))` only of the cells at offset `side` (±1) along `axis`.
    #[inline(always)]
    fn scan(&self, i: usize, layer: Option<(usize, i8)>) -> Candidate {
        let c = self.plan[i].cell;
        let range = |d: usize| -> &[(u32, u8)] {
            let at = c[d] as usize;
            match layer {
                Some((axis, side)) if axis == d => {
                    let k = (at as isize + 1 + side as isize) as usize;
                    &self.grid.axis_cells[d][k..k + 1]
                }
                _ => &self.grid.axis_cells[d][at..at + 3],
            }
        };
        // The occupied cells first (no floating point; most cells of a dilute gas are empty,
        // and the branch-free append keeps their cost to a load and an add), then one flat
        // loop over them: first particle and image code.
        // Packed as first << 8 | code, and left uninitialized beyond what is written: the
        // scan reads only the `len` entries it noted.
        let mut found = [const { MaybeUninit::<u64>::uninit() }; 27];
        let mut len = 0;
        let home = home_code::<D>();
        // In d = 2 the lookups are as cheap as the test (three cells a layer).
        let interior = D == 3 && self.grid.interior(&c);
        let head = &self.grid.head[..];
        let mut note = |cell: u32, code: u8| {
            debug_assert!((cell as usize) < head.len() && len < 27);
            // SAFETY: the lookups hold wrapped coordinates times strides, so every cell
            // index is below the cell count; at most 3^d ≤ 27 cells are noted.
            unsafe {
                let first = *head.get_unchecked(cell as usize);
                found
                    .get_unchecked_mut(len)
                    .write((first as u64) << 8 | code as u64);
                len += (first != NONE) as usize;
            }
        };
        if interior {
            // No wraps anywhere in the neighbourhood: fixed offsets, the home image.
            let base = self.grid.index(&c) as i32;
            let offsets = match layer {
                None => &self.grid.near_offsets,
                Some((axis, side)) => &self.grid.layer_offsets[axis][(side > 0) as usize],
            };
            for &o in offsets {
                note((base + o) as u32, home);
            }
        } else {
            for &(c0, k0) in range(0) {
                for &(c1, k1) in range(1) {
                    if D == 2 {
                        note(c0 + c1, k0 | k1);
                    } else {
                        for &(c2, k2) in range(2) {
                            note(c0 + c1 + c2, k0 | k1 | k2);
                        }
                    }
                }
            }
        }
        let near = Near::new(self, i);
        let mut best = NO_CANDIDATE;
        for entry in &found[..len] {
            // SAFETY: entries 0..len were written by `note` (each write precedes the
            // increment that takes it in).
            let packed = unsafe { entry.assume_init() };
            let first = (packed >> 8) as u32;
            if interior {
                // Every cell in the home image: no shift to look at.
                self.walk(near.i, &near.r, &near.v, first, &mut best);
            } else {
                self.scan_cell(&near, first, packed as u8, &mut best);
            }
        }
        best
    }

    /// Lowers `best` to the earliest contact of a particle at (ri, vi) now (particle `skip`
    /// itself, if it is in the list) with the particles of a cell list from `first` on.
    #[inline(always)]
    fn walk(&self, skip: usize, ri: &[f64; D], vi: &[f64; D], first: u32, best: &mut Candidate) {
        let mut j = first;
        while j != NONE {
            let ju = j as usize;
            let bj = self.body_at(ju);
            j = bj.next;
            if ju != skip {
                self.consider(ri, vi, bj, ju, best);
            }
        }
    }

    /// Lowers `best` to i's earliest collision with the particles of one cell (from
    /// `first` on), seen in the image `code` (bits 2k: the image along axis k, plus 1).
    #[inline(always)]
    fn scan_cell(&self, near: &Near<D>, first: u32, code: u8, best: &mut Candidate) {
        const UNIT: [f64; 4] = [-1.0, 0.0, 1.0, 0.0];
        let l = self.boundary.side();
        // i seen from the image: shifted by minus the image's shift, once per cell.
        let mut ri = near.r;
        let mut vi = near.v;
        if code != home_code::<D>() {
            let (kx, ky) = (UNIT[(code & 3) as usize], UNIT[((code >> 2) & 3) as usize]);
            ri[0] -= kx * l + ky * near.sl;
            ri[1] -= ky * l;
            vi[0] -= ky * near.al;
            if D == 3 {
                ri[2] -= UNIT[((code >> 4) & 3) as usize] * l;
            }
        }
        self.walk(near.i, &ri, &vi, first, best);
    }

    /// A particle from a cell list.
    #[inline(always)]
    fn body_at(&self, j: usize) -> &Body<D> {
        debug_assert!(j < self.body.len());
        // SAFETY: the cell lists link particle indices only (`link`), all below N.
        unsafe { self.body.get_unchecked(j) }
    }

    /// Lowers `best` to the contact of a particle at (ri, vi) now with particle j.
    #[inline(always)]
    fn consider(&self, ri: &[f64; D], vi: &[f64; D], bj: &Body<D>, j: usize, best: &mut Candidate) {
        let t = self.t;
        let dj = t - bj.clock;
        let mut r = [0.0; D];
        let mut g = [0.0; D];
        for k in 0..D {
            r[k] = ri[k] - (bj.r[k] + bj.v[k] * dj);
            g[k] = vi[k] - bj.v[k];
        }
        if let Some(tau) = contact_time(&r, &g)
            && t + tau < best.time
        {
            *best = Candidate {
                time: t + tau,
                j: j as u32,
                sj: bj.stamp,
            };
        }
    }

    /// The full predictions of i and j, which just collided: in d = 2, one pass over the
    /// union of their neighbourhoods when both cells are interior (they are neighbours: in
    /// contact), so the cells they share are visited and their particles read once for both.
    /// (In d = 3 the two passes of `predict` are faster: dense-3d lost 10–14% of its rate
    /// with one pass, though it ran 2–5% fewer instructions.)
    fn predict_both(&mut self, i: usize, j: usize) {
        let (ci, cj) = (self.plan[i].cell, self.plan[j].cell);
        let step = |d: usize| cj[d] as i64 - ci[d] as i64;
        if D == 3
            || !(self.grid.interior(&ci) && self.grid.interior(&cj))
            || (0..D).any(|d| step(d).abs() > 1)
        {
            self.predict(i);
            self.predict(j);
            return;
        }
        let t = self.t;
        self.bring(i, t);
        self.bring(j, t);
        let q = (0..D).fold(0, |q, d| 3 * q + (step(d) + 1) as usize);
        let joint = &self.grid.joint[q];
        let base = self.grid.index(&ci) as i32;
        let (ni, nj) = (Near::new(self, i), Near::new(self, j));
        let (mut best_i, mut best_j) = (NO_CANDIDATE, NO_CANDIDATE);
        for (p, &o) in self.grid.near_offsets.iter().enumerate() {
            let mut k = self.grid.head[(base + o) as usize];
            let both = joint.shared >> p & 1 != 0;
            while k != NONE {
                let ku = k as usize;
                let bk = self.body_at(ku);
                k = bk.next;
                if ku != i {
                    self.consider(&ni.r, &ni.v, bk, ku, &mut best_i);
                }
                if both && ku != j {
                    self.consider(&nj.r, &nj.v, bk, ku, &mut best_j);
                }
            }
        }
        for &o in &joint.extra {
            let mut k = self.grid.head[(base + o) as usize];
            while k != NONE {
                let ku = k as usize;
                let bk = self.body_at(ku);
                k = bk.next;
                self.consider(&nj.r, &nj.v, bk, ku, &mut best_j);
            }
        }
        self.schedule(i, best_i, None);
        self.schedule(j, best_j, None);
    }

    /// Schedules the earlier of `candidate` and i's next crossing.
    #[inline(always)]
    fn schedule(&mut self, i: usize, candidate: Candidate, axes: Option<usize>) {
        let (cross, axis, up) = self.update_exits(i, axes);
        let plan = &mut self.plan[i];
        plan.candidate = candidate;
        let (next, time) = Next::earlier(candidate.time, cross, axis, up);
        debug_assert!(!time.is_nan(), "particle {i} scheduled at NaN");
        plan.next = next;
        self.queue.set(i, time);
    }

    /// Schedules i's earliest event after scanning its whole neighbourhood.
    fn predict(&mut self, i: usize) {
        let t = self.t;
        self.bring(i, t);
        let best = self.scan(i, None);
        self.schedule(i, best, None);
    }

    /// After i crossed along `axis`: only the layer of cells it brought into its
    /// neighbourhood is new; the rest is covered by its kept candidate, if still valid.
    fn predict_after_crossing(&mut self, i: usize, axis: usize, up: bool) {
        let kept = self.plan[i].candidate;
        if kept.j != NONE && self.body[kept.j as usize].stamp != kept.sj {
            self.predict(i);
            return;
        }
        let side = if up { 1 } else { -1 };
        let fresh = self.scan(i, Some((axis, side)));
        let best = if fresh.time < kept.time { fresh } else { kept };
        self.schedule(i, best, Some(axis));
    }

    /// Bins every particle afresh (ξ changes with m), rebases the energy sums and
    /// re-predicts everything; schedules the next re-binning at strain ½.
    fn rebin(&mut self) {
        let t = self.t;
        if self.refit
            && let Some(nc) = self.grid_for_clusters()
        {
            self.set_grid(nc);
            self.refits += 1;
        }
        self.grid.head.iter_mut().for_each(|h| *h = NONE);
        let s = self.strain(t);
        for i in 0..self.body.len() {
            self.bring(i, t);
            while self.body[i].r[1] >= self.boundary.side() {
                self.wrap_y(i, true, t);
            }
            while self.body[i].r[1] < 0.0 {
                self.wrap_y(i, false, t);
            }
            let r = self.body[i].r;
            let xi = (r[0] - s * r[1]).rem_euclid(self.boundary.side());
            self.body[i].r[0] = xi + s * r[1];
            if D == 3 {
                self.body[i].r[2] = r[2].rem_euclid(self.boundary.side());
            }
            let r = self.body[i].r;
            let coord = |k: usize, x: f64| -> u32 {
                ((x / self.grid.width[k]).floor().max(0.0) as usize).min(self.grid.nc[k] - 1) as u32
            };
            let mut c = [0u32; D];
            c[0] = coord(0, xi);
            c[1] = coord(1, r[1]);
            if D == 3 {
                c[2] = coord(2, r[2]);
            }
            self.plan[i].cell = c;
            self.link(i);
            self.body[i].stamp = self.body[i].stamp.wrapping_add(1);
        }
        self.settle_work(t);
        self.observers.t0 = t;
        self.observers.sums = Default::default();
        for i in 0..self.body.len() {
            self.add_sums(i, 1.0);
        }
        self.rebins += 1;
        let n = self.body.len();
        self.queue.set(n, self.boundary.next_reset(t));
        for i in 0..self.body.len() {
            self.predict(i);
        }
    }

    fn cross(&mut self, i: usize, axis: usize, up: bool) {
        let t = self.t;
        self.bring(i, t);
        self.unlink(i);
        let n = self.grid.nc[axis] as u32;
        let c = &mut self.plan[i].cell[axis];
        let wrapped = if up {
            *c += 1;
            let w = *c == n;
            if w {
                *c = 0;
            }
            w
        } else if *c == 0 {
            *c = n - 1;
            true
        } else {
            *c -= 1;
            false
        };
        if wrapped {
            // Into the image the new cell sees.
            if axis == 1 {
                self.wrap_y(i, up, t);
            } else {
                self.body[i].r[axis] -= if up {
                    self.boundary.side()
                } else {
                    -self.boundary.side()
                };
            }
        }
        self.link(i);
        self.crossings += 1;
        self.predict_after_crossing(i, axis, up);
    }

    fn collide(&mut self, i: usize, j: usize) {
        let t = self.t;
        // The partner's image in y: the one within L/2 (at contact |Δy| ≤ σ ≪ L/2); x and z
        // are then reduced to the nearest image by `relative`.
        let y = |k: usize| self.body[k].r[1] + self.body[k].v[1] * (t - self.body[k].clock);
        let dy = y(i) - y(j);
        let ky = if dy > 0.5 * self.boundary.side() {
            1.0
        } else if dy < -0.5 * self.boundary.side() {
            -1.0
        } else {
            0.0
        };
        let (r, g) = self.relative(i, j, t, ky);
        // The observers see the pair leave the sums, the impact, and the pair come back.
        self.settle_work(t);
        self.add_sums(i, -1.0);
        self.add_sums(j, -1.0);
        let hit = self.rule.impact(i, j, t, &r, &g);
        self.bring(i, t);
        self.bring(j, t);
        let (mut vi, mut vj) = (self.body[i].v, self.body[j].v);
        hit.apply(&mut vi, &mut vj);
        (self.body[i].v, self.body[j].v) = (vi, vj);
        self.observers.collided(&hit, self.base + t);
        self.add_sums(i, 1.0);
        self.add_sums(j, 1.0);
        self.body[i].stamp = self.body[i].stamp.wrapping_add(1);
        self.body[j].stamp = self.body[j].stamp.wrapping_add(1);
        if self.observers.watch_due(self.body.len()) {
            let (a, n) = (self.p.shear_rate, self.body.len());
            let collapse =
                self.observers
                    .watch_collapse::<D>(self.t, self.base, a, n, self.p.density);
            if collapse.is_some() {
                self.failure = collapse;
            }
            self.rebase_time();
        }
        self.predict_both(i, j);
    }

    /// Moves the time origin to the present (to the last reset of the strain under shear,
    /// so that its integer part becomes 0 and the Lees–Edwards offset stays aLt mod L
    /// exactly). Every stored time shifts by the same amount; event order is unchanged.
    fn rebase_time(&mut self) {
        // Every field named (`md::epoch`): a new one does not compile until its shift is
        // decided here.
        let CellMd {
            p: _,
            t,
            base,
            boundary,
            body,
            plan,
            grid: _,
            queue,
            events: _,
            crossings: _,
            rebins: _,
            refit: _,
            refits: _,
            rule,
            observers,
            failure: _,
        } = self;
        let shift = boundary.take_epoch(*t);
        if shift == 0.0 {
            return;
        }
        *base += shift;
        *t -= shift;
        observers.shift(shift);
        body.shift(shift);
        rule.shift(shift);
        plan.shift(shift);
        queue.shift(shift, *t);
    }

    /// Time since the start of the trajectory, as the stored times see it (for tests).
    pub fn internal_time(&self) -> f64 {
        self.t
    }

    /// Asks the memory for what an event of particle j reads of it, so that the loads
    /// overlap the event being processed (in a big box each is a cache miss otherwise).
    #[inline(always)]
    fn prefetch(&self, j: usize) {
        #[cfg(not(target_arch = "x86_64"))]
        let _ = j;
        #[cfg(target_arch = "x86_64")]
        if j < self.body.len() {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            fn at<T>(v: &[T], j: usize) -> *const i8 {
                v.as_ptr().wrapping_add(j) as *const i8
            }
            // SAFETY: prefetching is a hint; it never faults, whatever the address.
            unsafe {
                _mm_prefetch(at(&self.body, j), _MM_HINT_T0);
                _mm_prefetch(at(&self.plan, j), _MM_HINT_T0);
            }
        }
    }

    /// Processes the next event if it happens no later than `target`.
    fn step(&mut self, target: f64) -> bool {
        let (i, time) = self.queue.top();
        if time > target {
            return false;
        }
        for j in self.queue.upcoming() {
            self.prefetch(j);
        }
        self.events += 1;
        self.t = time;
        match self.event(i) {
            Event::Rebin => {
                self.boundary.reset();
                self.rebin();
            }
            Event::Pair { i, j, sj } => {
                if self.body[j].stamp == sj {
                    self.collide(i, j);
                } else {
                    // The partner changed course: i needs a new prediction.
                    self.predict(i);
                }
            }
            Event::Cross { i, axis, up } => self.cross(i, axis, up),
        }
        true
    }

    /// What item i of the calendar stands for now.
    #[inline(always)]
    fn event(&self, i: usize) -> Event {
        if i == self.body.len() {
            return Event::Rebin;
        }
        match self.plan[i].next {
            Next::Pair => {
                let Candidate { j, sj, .. } = self.plan[i].candidate;
                Event::Pair {
                    i,
                    j: j as usize,
                    sj,
                }
            }
            Next::Cross { axis, up } => Event::Cross {
                i,
                axis: axis as usize,
                up,
            },
        }
    }

    /// Smallest pair distance over σ at the current time, over the neighbourhoods (O(N)).
    pub fn min_distance(&self) -> f64 {
        let mut best = f64::INFINITY;
        for i in 0..self.body.len() {
            for j in 0..self.body.len() {
                if i == j {
                    continue;
                }
                for ky in [0.0, 1.0, -1.0] {
                    let (r, _) = self.relative(i, j, self.t, ky);
                    best = best.min(norm2(&r));
                }
            }
        }
        best.sqrt()
    }

    /// Kinetic stress over density from the running sums (their origin is t0).
    fn kinetic_stress(&self) -> [f64; 6] {
        self.observers
            .stress(self.t, self.p.shear_rate, self.body.len())
    }

    /// E/N recomputed from every particle (O(N)): the oracle of the O(1) sums.
    pub fn energy_direct(&self) -> f64 {
        super::peculiar::energy_per_particle(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
        )
    }

    /// Total peculiar momentum per particle (zero but for round-off).
    pub fn peculiar_momentum(&self) -> [f64; D] {
        super::peculiar::momentum_per_particle(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
        )
    }

    /// Energy lost in collisions so far, (1 − α²)/4 (g·σ̂)² each (total, not per particle).
    pub fn dissipated(&self) -> f64 {
        self.observers.dissipated
    }

    /// Work done on the peculiar motion by the shear so far (total): the streaming part
    /// −a ∫ Σ V_x v_y dt plus the collisional part −a Σ (−k n_x n_y). In the lab frame this
    /// is the work of the sliding Lees–Edwards boundary: the x-momentum particles carry and
    /// collisions transfer across y = L, times its speed aL. With the dissipation it closes
    /// the energy balance E(t) − E(0) = W − Q.
    pub fn shear_work(&self) -> f64 {
        self.observers.streaming_work + self.observers.pending_work(self.t, self.p.shear_rate)
            - self.p.shear_rate * self.observers.transfer[3]
    }

    /// Slabs of equal width across y at the current time: (particles, Σ peculiar V_x) per
    /// slab. A linear profile v_x = a y means Σ V_x ≈ 0 in every slab; a uniform density,
    /// equal counts.
    pub fn profile(&self, slabs: usize) -> Vec<(u64, f64)> {
        let a = self.p.shear_rate;
        let mut out = vec![(0u64, 0.0); slabs];
        for i in 0..self.body.len() {
            let y = self.body[i].r[1] + self.body[i].v[1] * (self.t - self.body[i].clock);
            let y = y.rem_euclid(self.boundary.side());
            let k = ((y / self.boundary.side() * slabs as f64) as usize).min(slabs - 1);
            let vx = self.body[i].v[0]
                - a * (self.body[i].r[1] + self.body[i].v[1] * (self.t - self.body[i].clock));
            out[k].0 += 1;
            out[k].1 += vx;
        }
        out
    }

    /// Box side and Lees–Edwards image offset now.
    pub fn box_now(&self) -> (f64, f64) {
        (self.boundary.side(), self.offset(self.t))
    }

    /// Positions in [0, L)^d and peculiar velocities now (O(N)): what a snapshot writes.
    pub fn configuration(&self) -> Vec<([f64; D], [f64; D])> {
        super::peculiar::configuration(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
            self.boundary.side(),
            self.offset(self.t),
        )
    }

    /// Kicks enter the collisional transfer times 1 + b (u − u_r) from now on (see
    /// `kick_frame`).
    pub fn set_kick_frame(&mut self, b: f64, u_r: f64) {
        self.observers.kick_frame = (b, u_r);
    }

    /// Brings every particle to now, takes out the total momentum, multiplies every
    /// velocity by `factor` and re-predicts every event (O(N), like a re-binning): the
    /// rebase of the scaled-time cooling state (`md::scaled`). Unsheared boxes only (a
    /// shear profile would be scaled too).
    pub fn rescale_velocities(&mut self, factor: f64) {
        assert_eq!(
            self.p.shear_rate, 0.0,
            "velocities are rescaled without shear only"
        );
        let t = self.t;
        for i in 0..self.body.len() {
            self.bring(i, t);
        }
        remove_drift_and_scale(&mut self.body, |b: &mut Body<D>| &mut b.v, factor);
        self.rebin();
        self.queue.rebuild(self.t);
    }

    pub fn particle_count(&self) -> usize {
        self.body.len()
    }

    pub fn crossings(&self) -> u64 {
        self.crossings
    }
}

/// What a scan needs of the scanning particle, read once.
struct Near<const D: usize> {
    i: usize,
    r: [f64; D],
    v: [f64; D],
    /// The x shift s L and velocity shift aL of the images across y = L.
    sl: f64,
    al: f64,
}

impl<const D: usize> Near<D> {
    #[inline(always)]
    fn new(md: &CellMd<D>, i: usize) -> Near<D> {
        let (sl, al) = md.boundary.image_shift(md.t);
        Near {
            i,
            r: md.body[i].r,
            v: md.body[i].v,
            sl,
            al,
        }
    }
}

/// x ∈ (−2L, 2L) reduced to [−L/2, L/2] by comparisons (f64::round is a libm call on
/// baseline x86-64, and this sits in the innermost loop).
#[inline(always)]
fn nearest(mut x: f64, l: f64, half: f64) -> f64 {
    if x > half {
        x -= l;
        if x > half {
            x -= l;
        }
    } else if x < -half {
        x += l;
        if x < -half {
            x += l;
        }
    }
    x
}

/// First exit of u(τ) = u + Bτ + Aτ² from [0, w], with u ∈ [0, w]: (τ, through the top).
/// In closed form, with the roots taken in their cancellation-free forms.
#[inline]
fn parabola_exit(a: f64, b: f64, u: f64, w: f64) -> (f64, bool) {
    if a < 0.0 {
        // The mirror image u → w − u turns a downward parabola into an upward one.
        let (tau, top) = parabola_exit(-a, -b, w - u, w);
        return (tau, !top);
    }
    let top = w - u;
    if a == 0.0 {
        return if b > 0.0 {
            (top / b, true)
        } else if b < 0.0 {
            (u / -b, false)
        } else {
            (f64::INFINITY, true)
        };
    }
    // Moving down, the bottom comes first if the dip reaches it: the smaller root of
    // Aτ² + Bτ + u = 0 (before the vertex, so before the top is reached).
    if b < 0.0 {
        let disc = b * b - 4.0 * a * u;
        if disc >= 0.0 {
            return (2.0 * u / (disc.sqrt() - b), false);
        }
    }
    // The top is reached for sure: the root ≥ 0 of Aτ² + Bτ − top = 0.
    let root = (b * b + 4.0 * a * top).sqrt();
    let tau = if b >= 0.0 {
        let q = b + root;
        // q = 0 only at the top already, at rest in ξ: it leaves at once.
        if q > 0.0 { 2.0 * top / q } else { 0.0 }
    } else {
        (root - b) / (2.0 * a)
    };
    (tau, true)
}

impl<const D: usize> Model for CellMd<D> {
    fn save(&self) -> Vec<u8> {
        crate::state::save(self)
    }

    fn time(&self) -> f64 {
        self.base + self.t
    }

    fn advance_to(&mut self, target: f64) -> Result<(), ModelError> {
        check_forward(self.time(), target)?;
        if let Some(e) = &self.failure {
            return Err(e.clone());
        }
        // The target in stored time, recomputed after each event: the origin may move.
        while self.step((target - self.base).max(self.t)) {
            if let Some(e) = &self.failure {
                return Err(e.clone());
            }
        }
        self.t = (target - self.base).max(self.t);
        check_energy(self.t, self.energy_per_particle())?;
        Ok(())
    }

    fn energy_per_particle(&self) -> f64 {
        energy_of(&self.kinetic_stress())
    }

    fn diagnostics(&self) -> Diagnostics {
        let n = self.body.len() as f64;
        Diagnostics {
            collisions: self.observers.collisions,
            events: self.events,
            pressure_over_density: self.kinetic_stress(),
            collisional_transfer: self.observers.transfer.map(|x| x / n),
            guards: vec![
                ("overlaps".into(), self.observers.overlaps),
                ("tc_elastic".into(), self.rule.elastic()),
            ],
            dissipated: Some(self.observers.dissipated),
        }
    }

    fn modes(&self) -> Option<crate::model::Modes> {
        Some(super::peculiar::modes(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
            self.boundary.side(),
            self.strain(self.t),
        ))
    }

    fn transverse_mode(&self) -> Option<[[f64; 2]; 3]> {
        Some(super::peculiar::transverse_mode(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
            self.boundary.side(),
            self.strain(self.t),
        ))
    }
}

// The exact state of a trajectory (`crate::state`): every field, the calendar and the
// cached predictions included.
crate::state_struct!(Body<D> { r, v, clock, next, stamp });
crate::state_struct!(Plan<D> { candidate, exit, cell, prev, up, next });

impl<const D: usize> Shift for Body<D> {
    fn shift(&mut self, dt: f64) {
        let Body {
            r: _,
            v: _,
            clock,
            next: _,
            stamp: _,
        } = self;
        *clock -= dt;
    }
}

impl<const D: usize> Shift for Plan<D> {
    fn shift(&mut self, dt: f64) {
        let Plan {
            candidate,
            exit,
            cell: _,
            prev: _,
            up: _,
            next: _,
        } = self;
        candidate.time -= dt;
        exit.iter_mut().for_each(|x| *x -= dt);
    }
}

/// The exact state of a trajectory (`crate::state`): every field, the calendar and the
/// cached predictions included, in the order the saved states have always had (the
/// boundary's side and strain, the observers' fields where they stood before the parts).
impl<const D: usize> crate::state::State for CellMd<D> {
    fn put(&self, out: &mut Vec<u8>) {
        let CellMd {
            p,
            t,
            base,
            boundary,
            body,
            plan,
            grid,
            queue,
            events,
            crossings,
            rebins,
            refit,
            refits,
            rule,
            observers,
            failure,
        } = self;
        let Observers {
            t0,
            sums,
            collisions,
            overlaps,
            dissipated,
            transfer,
            kick_frame,
            streaming_work,
            work_time,
            watch,
        } = observers;
        p.put(out);
        boundary.side().put(out);
        t.put(out);
        base.put(out);
        boundary.turns().put(out);
        t0.put(out);
        body.put(out);
        plan.put(out);
        grid.put(out);
        queue.put(out);
        sums.put(out);
        collisions.put(out);
        events.put(out);
        crossings.put(out);
        rebins.put(out);
        refit.put(out);
        refits.put(out);
        overlaps.put(out);
        dissipated.put(out);
        rule.put(out);
        transfer.put(out);
        kick_frame.put(out);
        streaming_work.put(out);
        work_time.put(out);
        watch.put(out);
        failure.put(out);
    }

    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        use crate::state::State as S;
        let p: MdParams = S::take(input)?;
        let l = S::take(input)?;
        let t = S::take(input)?;
        let base = S::take(input)?;
        let m = S::take(input)?;
        let t0 = S::take(input)?;
        let body = S::take(input)?;
        let plan = S::take(input)?;
        let grid = S::take(input)?;
        let queue = S::take(input)?;
        let sums = S::take(input)?;
        let collisions = S::take(input)?;
        let events = S::take(input)?;
        let crossings = S::take(input)?;
        let rebins = S::take(input)?;
        let refit = S::take(input)?;
        let refits = S::take(input)?;
        let overlaps = S::take(input)?;
        let dissipated = S::take(input)?;
        let rule = S::take(input)?;
        let transfer = S::take(input)?;
        let kick_frame = S::take(input)?;
        let streaming_work = S::take(input)?;
        let work_time = S::take(input)?;
        let watch = S::take(input)?;
        let failure = S::take(input)?;
        Ok(CellMd {
            p,
            t,
            base,
            boundary: LeesEdwards::restored(p.shear_rate, l, m),
            body,
            plan,
            grid,
            queue,
            events,
            crossings,
            rebins,
            refit,
            refits,
            rule,
            observers: Observers {
                t0,
                sums,
                collisions,
                overlaps,
                dissipated,
                transfer,
                kick_frame,
                streaming_work,
                work_time,
                watch,
            },
            failure,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::parabola_exit;

    /// Against a fine march along the parabola: the first τ at which u(τ) leaves [0, w].
    #[test]
    fn parabola_exit_is_the_first_exit() {
        let w = 2.0;
        for &a in &[-0.3, -0.01, 0.0, 0.01, 0.3] {
            for &b in &[-1.5, -0.2, 0.0, 0.2, 1.5] {
                for &u in &[0.0, 0.3, 1.0, 1.9, 2.0] {
                    let (tau, top) = parabola_exit(a, b, u, w);
                    let at = |t: f64| u + b * t + a * t * t;
                    let h = 1e-4;
                    let mut t = 0.0;
                    let march = loop {
                        let x = at(t + h);
                        if !(0.0..=w).contains(&x) {
                            break Some((t + h, x > w));
                        }
                        t += h;
                        if t > 100.0 {
                            break None;
                        }
                    };
                    match march {
                        None => assert!(tau > 99.0, "a {a} b {b} u {u}: {tau}"),
                        Some((tm, up)) => {
                            assert!(
                                (tau - tm).abs() <= 2.0 * h,
                                "a {a} b {b} u {u}: {tau} vs {tm}"
                            );
                            if tm > 2.0 * h {
                                assert_eq!(top, up, "a {a} b {b} u {u}");
                            }
                        }
                    }
                }
            }
        }
    }
}
