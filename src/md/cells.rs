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
//! Energy: as in the reference engine, but with the time origin t0 of C_i = V_x + a v_y (t_i − t0)
//! moved to each re-binning, so that a(t − t0) ≤ 1 and nothing cancels in 10⁹-collision runs.

use super::calendar::Calendar;
use super::contact::{TcModel, contact_time, impact, norm2};
use super::energy::{EnergySums, energy_of, flight_constant, remove_drift_and_scale};
use super::params::MdParams;
use super::setup::initial_state;
use crate::model::{Diagnostics, Model, ModelError, check_energy, check_forward};
use crate::rng::TrajectoryRng;
use std::mem::MaybeUninit;

/// Mean occupancy the cell size aims at, for d = 2 and 3. Small cells mean cheap
/// neighbourhood scans but many crossings; measured on the `usf bench md` scenes (BENCHMARKS.md):
/// in d = 2 0.8 (cells of 6.3σ in the paper's gas, 8.1 events per collision; 0.6 and 1.0 are
/// 2–4% slower), 0.2–0.3 in d = 3 (cells of ≈ 2σ in the dilute gas, 17 events per collision),
/// and the dense gas is held at cells of σ anyway.
pub const CELL_OCCUPANCY: [f64; 2] = [0.8, 0.2];

/// The grid is refitted (at a re-binning) when the rule's cells per side differ from the
/// present ones by more than this factor: a homogeneous gas, whose measured occupancy only
/// scatters about its target, keeps its grid (and its trajectory) as it always had.
const REFIT_FACTOR: f64 = 1.25;
/// At most this many cells a particle (4 bytes each in `head`), however tight the clusters.
pub const MAX_CELLS_PER_PARTICLE: usize = 16;
const NONE: u32 = u32::MAX;

/// `Plan::next` of a particle whose next event is its candidate collision; otherwise the
/// crossing along axis k, upwards or not: 2k + up.
const PAIR: u8 = u8::MAX;

/// The earliest collision a particle found among its neighbours.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    time: f64,
    j: u32,
    sj: u32,
}

const NO_CANDIDATE: Candidate = Candidate {
    time: f64::INFINITY,
    j: NONE,
    sj: 0,
};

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
    /// The scheduled event: `PAIR` (the candidate) or a crossing, 2 axis + up.
    next: u8,
}

/// One MD trajectory with cell lists, in dimension `D`.
#[derive(Clone, Debug)]
pub struct CellMd<const D: usize> {
    p: MdParams,
    l: f64,
    /// Time since `base`: every stored time (clocks, events, origins) counts from `base`,
    /// which moves forward every few collisions per particle (see `rebase_time`), so that
    /// time differences keep full precision in runs of 10⁹ collisions and more.
    t: f64,
    base: f64,
    /// Integer part of the strain: s(t) = a t − m ∈ [−½, ½).
    m: f64,
    /// Time origin of the energy sums.
    t0: f64,
    body: Vec<Body<D>>,
    plan: Vec<Plan<D>>,
    head: Vec<u32>,
    nc: [usize; D],
    width: [f64; D],
    /// Per axis, for a neighbour coordinate c + o (stored at c + o + 1, o ∈ {−1, 0, 1}):
    /// its wrapped value times the axis' stride in the cell index, and the image it lies in
    /// along that axis (k + 1 for k ∈ {−1, 0, 1}, in bits 2·axis of an image code).
    /// Lookups instead of wrap arithmetic.
    axis_cells: [Vec<(u32, u8)>; D],
    /// For a cell away from every boundary: its neighbours' index offsets, all in the home
    /// image; the whole neighbourhood, and per axis the layers at offset −1 and +1.
    near_offsets: Vec<i32>,
    layer_offsets: [[Vec<i32>; 2]; D],
    /// For two particles in interior cells at neighbour offset number q (in `near_offsets`
    /// order) from each other: which of the first one's neighbour cells the second shares,
    /// and the offsets (from the first one's cell) of the second one's other neighbours
    /// (used in d = 2, see `predict_both`).
    joint: Vec<Joint>,
    /// Items 0..N are the particles, item N the re-binning.
    queue: Calendar,
    sums: EnergySums,
    collisions: u64,
    events: u64,
    crossings: u64,
    rebins: u64,
    /// Whether re-binnings refit the grid to the clusters (see `refit_grid`); off only to
    /// measure what the refit saves.
    refit: bool,
    refits: u64,
    overlaps: u64,
    dissipated: f64,
    /// The TC model's clocks and count.
    tc: TcModel,
    /// Σ −k n⊗n over collisions (xx, yy, zz, xy, xz, yz): the collisional transfer.
    transfer: [f64; 6],
    /// (b, u_r): each kick enters the transfer times 1 + b (u − u_r), u the engine's time:
    /// the real kick of the scaled-time cooling state (`md::scaled`); (0, 0) otherwise.
    kick_frame: (f64, f64),
    /// −a ∫ Σ V_x v_y dt up to `work_time`: the streaming part of the shear work.
    streaming_work: f64,
    work_time: f64,
    /// Start (time, collisions) of the current collapse-watch window.
    watch: (f64, u64),
    failure: Option<ModelError>,
}

/// Collisions per particle per watch window, and how many times the Boltzmann collision
/// rate at the current temperature the rate in a window may reach before the trajectory
/// is declared collapsed (clusters raise it by the contact value, a few at most; inelastic
/// collapse makes it diverge).
const WATCH_COLLISIONS_PER_PARTICLE: u64 = 10;
const COLLAPSE_RATE_FACTOR: f64 = 1000.0;

/// Cells per side for box side `l` and density `n`; `None` if fewer than 4 fit (the
/// neighbourhood would then wrap onto itself: use the reference engine).
pub fn cells_per_side(d: usize, l: f64, density: f64, sheared: bool) -> Option<[usize; 3]> {
    let occupancy = CELL_OCCUPANCY[if d == 2 { 0 } else { 1 }];
    let target = (occupancy / density).powf(1.0 / d as f64);
    let mut nc = [1usize; 3];
    for (k, slot) in nc.iter_mut().enumerate().take(d) {
        let min = if k == 0 && sheared { 1.125 } else { 1.0 };
        let w = target.max(min);
        // At most 2^10 per side in d = 3 (2^15 in d = 2): indices fit in a u32 with room.
        let n = ((l / w).floor() as usize).min(1 << (30 / d));
        if n < 4 {
            return None;
        }
        *slot = n;
    }
    Some(nc)
}

/// The grid a clustered gas needs: cells shrunk until a particle shares its cell with as
/// many others on average as the design grid offers a homogeneous gas (its occupancy), so
/// that a scan reads about as many particles as there. `seen` is that mean number of others
/// now (Σ n_c² / N − 1, which a homogeneous gas holds at the mean occupancy), `nc` the
/// present cells per side, `design` the homogeneous grid's (`cells_per_side`), `min_width`
/// per axis the contact reach. Cells never grow past the design's; the seen occupancy is
/// taken to scale as the cell volume (clusters larger than cells). `None`: keep `nc`.
pub fn refit_grid<const D: usize>(
    seen: f64,
    nc: [usize; D],
    design: [usize; D],
    l: f64,
    min_width: [f64; D],
    particles: usize,
) -> Option<[usize; D]> {
    let occupancy = CELL_OCCUPANCY[if D == 2 { 0 } else { 1 }];
    if !seen.is_finite() {
        return None;
    }
    // Nobody shares a cell (seen = 0): the design grid, the widest allowed.
    let scale = (seen.max(0.0) / occupancy).powf(1.0 / D as f64);
    let mut want: [usize; D] = std::array::from_fn(|k| {
        let most = ((l / min_width[k]).floor() as usize).min(1 << (30 / D));
        ((nc[k] as f64 * scale).round() as usize).clamp(design[k], most.max(design[k]))
    });
    // The memory bound, applied evenly to every axis.
    let cap = MAX_CELLS_PER_PARTICLE * particles;
    while want.iter().product::<usize>() > cap && want.iter().zip(&design).any(|(w, d)| w > d) {
        for (w, d) in want.iter_mut().zip(&design) {
            *w = ((*w as f64 / 1.05) as usize).max(*d);
        }
    }
    let ratio = want[0] as f64 / nc[0] as f64;
    (!(1.0 / REFIT_FACTOR..=REFIT_FACTOR).contains(&ratio) && want != nc).then_some(want)
}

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
            l,
            t: 0.0,
            base: 0.0,
            m: 0.0,
            t0: 0.0,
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
                    next: 0,
                };
                n
            ],
            head: Vec::new(),
            nc,
            width: [0.0; D],
            axis_cells: std::array::from_fn(|_| Vec::new()),
            near_offsets: Vec::new(),
            joint: Vec::new(),
            layer_offsets: std::array::from_fn(|_| [Vec::new(), Vec::new()]),
            queue: Calendar::new(n + 1),
            sums: EnergySums::ZERO,
            collisions: 0,
            events: 0,
            crossings: 0,
            rebins: 0,
            refit: true,
            refits: 0,
            overlaps: 0,
            dissipated: 0.0,
            tc: TcModel::new(p.restitution, p.tc, n),
            transfer: [0.0; 6],
            kick_frame: (0.0, 0.0),
            streaming_work: 0.0,
            work_time: 0.0,
            watch: (0.0, 0),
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
        self.nc = nc;
        self.width = std::array::from_fn(|k| self.l / nc[k] as f64);
        self.head = vec![NONE; nc.iter().product()];
        self.axis_cells = axis_cells(nc);
        self.near_offsets = neighbour_offsets(nc, None);
        self.joint = joint_neighbourhoods(nc);
        self.layer_offsets = std::array::from_fn(|k| {
            [
                neighbour_offsets(nc, Some((k, -1))),
                neighbour_offsets(nc, Some((k, 1))),
            ]
        });
    }

    /// Cells per side now.
    pub fn grid(&self) -> [usize; D] {
        self.nc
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
        if design != self.nc {
            self.regrid(design);
        }
    }

    /// The homogeneous gas' grid (`cells_per_side`), which `new` checked the box holds.
    fn design_grid(&self) -> [usize; D] {
        let nc = cells_per_side(D, self.l, self.p.density, self.p.shear_rate > 0.0)
            .expect("a cell engine's box holds its design grid");
        std::array::from_fn(|k| nc[k])
    }

    /// The grid `refit_grid` asks for, from the cell lists as they stand (before a
    /// re-binning clears them); `None` to keep the present one.
    fn grid_for_clusters(&self) -> Option<[usize; D]> {
        let n = self.body.len();
        if n == 0 || self.head.is_empty() {
            return None;
        }
        let mut squares = 0u64;
        for &first in &self.head {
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
        refit_grid(seen, self.nc, self.design_grid(), self.l, min_width, n)
    }

    /// Re-bins every particle into a grid of `nc` cells per side and re-predicts every
    /// event (O(N)); `nc` must hold at least 4 cells of at least the contact reach per side.
    fn regrid(&mut self, nc: [usize; D]) {
        self.set_grid(nc);
        self.rebin();
        self.queue.rebuild(self.t);
    }

    fn strain(&self, t: f64) -> f64 {
        self.p.shear_rate * t - self.m
    }

    /// Image offset Δ(t) = aLt mod L, from the reduced strain (no large products).
    fn offset(&self, t: f64) -> f64 {
        let s = self.strain(t);
        // s ∈ [−½, ½] but for round-off: comparisons, not f64::floor (a libm call).
        let frac = if (0.0..1.0).contains(&s) {
            s
        } else if (-1.0..0.0).contains(&s) {
            s + 1.0
        } else {
            s - s.floor()
        };
        self.l * frac
    }

    fn index(&self, c: &[u32; D]) -> usize {
        c.iter()
            .zip(&self.nc)
            .fold(0usize, |acc, (&ck, &n)| acc * n + ck as usize)
    }

    fn link(&mut self, i: usize) {
        let c = self.index(&self.plan[i].cell);
        let h = self.head[c];
        self.body[i].next = h;
        self.plan[i].prev = NONE;
        if h != NONE {
            self.plan[h as usize].prev = i as u32;
        }
        self.head[c] = i as u32;
    }

    fn unlink(&mut self, i: usize) {
        let (p, n) = (self.plan[i].prev, self.body[i].next);
        if p != NONE {
            self.body[p as usize].next = n;
        } else {
            let c = self.index(&self.plan[i].cell);
            self.head[c] = n;
        }
        if n != NONE {
            self.plan[n as usize].prev = p;
        }
    }

    /// −a ∫ Σ V_x v_y dt from `work_time` to t, with the sums as they stand: between
    /// collisions Σ V_x v_y = Σ C v_y − a (t − t0) Σ v_y² is linear in t.
    fn pending_work(&self, t: f64) -> f64 {
        let a = self.p.shear_rate;
        let (t1, t2) = (self.work_time - self.t0, t - self.t0);
        -a * (self.sums.0[1] * (t2 - t1) - 0.5 * a * self.sums.0[2] * (t2 * t2 - t1 * t1))
    }

    fn settle_work(&mut self, t: f64) {
        self.streaming_work += self.pending_work(t);
        self.work_time = t;
    }

    fn add_sums(&mut self, i: usize, sign: f64) {
        let b = &self.body[i];
        let c = flight_constant(&b.r, &b.v, self.p.shear_rate, b.clock - self.t0);
        self.sums.add(c, &b.v, sign);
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

    /// The Lees–Edwards wrap of i across y = L (up) or y = 0 (down), at time t: x moves by
    /// s L, which is the offset Δ = aLt mod L up to a multiple of L and keeps ξ as it was.
    fn wrap_y(&mut self, i: usize, up: bool, t: f64) {
        let (l, a, s) = (self.l, self.p.shear_rate, self.strain(t));
        let b = &mut self.body[i];
        let (r, v) = (&mut b.r, &mut b.v);
        let sign = if up { 1.0 } else { -1.0 };
        r[1] -= sign * l;
        r[0] -= sign * s * l;
        v[0] -= sign * a * l;
    }

    /// Position and velocity of j's image ky (in y) relative to i, at time t.
    #[inline]
    fn relative(&self, i: usize, j: usize, t: f64, ky: f64) -> ([f64; D], [f64; D]) {
        let l = self.l;
        let (ri, rj) = (&self.body[i].r, &self.body[j].r);
        let (vi, vj) = (&self.body[i].v, &self.body[j].v);
        let (di, dj) = (t - self.body[i].clock, t - self.body[j].clock);
        let mut r = [0.0; D];
        let mut g = [0.0; D];
        for k in 0..D {
            r[k] = (ri[k] + vi[k] * di) - (rj[k] + vj[k] * dj);
            g[k] = vi[k] - vj[k];
        }
        if ky != 0.0 {
            r[1] -= ky * l;
            r[0] -= ky * self.offset(t);
            g[0] -= ky * self.p.shear_rate * l;
        }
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
        let w = self.width[k];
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
                    &self.axis_cells[d][k..k + 1]
                }
                _ => &self.axis_cells[d][at..at + 3],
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
        let interior = D == 3 && self.interior(&c);
        let head = &self.head[..];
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
            let base = self.index(&c) as i32;
            let offsets = match layer {
                None => &self.near_offsets,
                Some((axis, side)) => &self.layer_offsets[axis][(side > 0) as usize],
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
        let l = self.l;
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

    /// Whether a cell is away from every boundary (its whole neighbourhood in the home image).
    #[inline(always)]
    fn interior(&self, c: &[u32; D]) -> bool {
        (0..D).all(|d| c[d].wrapping_sub(1) < self.nc[d] as u32 - 2)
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
            || !(self.interior(&ci) && self.interior(&cj))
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
        let joint = &self.joint[q];
        let base = self.index(&ci) as i32;
        let (ni, nj) = (Near::new(self, i), Near::new(self, j));
        let (mut best_i, mut best_j) = (NO_CANDIDATE, NO_CANDIDATE);
        for (p, &o) in self.near_offsets.iter().enumerate() {
            let mut k = self.head[(base + o) as usize];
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
            let mut k = self.head[(base + o) as usize];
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
        if candidate.time < cross {
            plan.next = PAIR;
            self.queue.set(i, candidate.time);
        } else {
            plan.next = 2 * axis + up as u8;
            self.queue.set(i, cross);
        }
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
        let a = self.p.shear_rate;
        if self.refit
            && let Some(nc) = self.grid_for_clusters()
        {
            self.set_grid(nc);
            self.refits += 1;
        }
        self.head.iter_mut().for_each(|h| *h = NONE);
        let s = self.strain(t);
        for i in 0..self.body.len() {
            self.bring(i, t);
            while self.body[i].r[1] >= self.l {
                self.wrap_y(i, true, t);
            }
            while self.body[i].r[1] < 0.0 {
                self.wrap_y(i, false, t);
            }
            let r = self.body[i].r;
            let xi = (r[0] - s * r[1]).rem_euclid(self.l);
            self.body[i].r[0] = xi + s * r[1];
            if D == 3 {
                self.body[i].r[2] = r[2].rem_euclid(self.l);
            }
            let r = self.body[i].r;
            let coord = |k: usize, x: f64| -> u32 {
                ((x / self.width[k]).floor().max(0.0) as usize).min(self.nc[k] - 1) as u32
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
        self.t0 = t;
        self.sums = EnergySums::ZERO;
        for i in 0..self.body.len() {
            self.add_sums(i, 1.0);
        }
        self.rebins += 1;
        let n = self.body.len();
        let when = if a > 0.0 {
            ((self.m + 0.5) / a).max(t)
        } else {
            f64::INFINITY
        };
        self.queue.set(n, when);
        for i in 0..self.body.len() {
            self.predict(i);
        }
    }

    fn cross(&mut self, i: usize, axis: usize, up: bool) {
        let t = self.t;
        self.bring(i, t);
        self.unlink(i);
        let n = self.nc[axis] as u32;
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
                self.body[i].r[axis] -= if up { self.l } else { -self.l };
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
        let ky = if dy > 0.5 * self.l {
            1.0
        } else if dy < -0.5 * self.l {
            -1.0
        } else {
            0.0
        };
        let (r, g) = self.relative(i, j, t, ky);
        self.settle_work(t);
        self.add_sums(i, -1.0);
        self.add_sums(j, -1.0);
        let alpha = self.tc.collide(i, j, t);
        let hit = impact(&r, &g, alpha);
        self.bring(i, t);
        self.bring(j, t);
        for (k, nk) in hit.normal.iter().enumerate() {
            self.body[i].v[k] -= hit.kick * nk;
            self.body[j].v[k] += hit.kick * nk;
        }
        self.dissipated += hit.dissipated;
        let nrm = hit.normal;
        let nz = if D == 3 { nrm[2] } else { 0.0 };
        let kick = hit.kick * (1.0 + self.kick_frame.0 * (self.base + t - self.kick_frame.1));
        let (nx, ny) = (nrm[0], nrm[1]);
        for (slot, v) in
            self.transfer
                .iter_mut()
                .zip([nx * nx, ny * ny, nz * nz, nx * ny, nx * nz, ny * nz])
        {
            *slot -= kick * v;
        }
        self.add_sums(i, 1.0);
        self.add_sums(j, 1.0);
        self.body[i].stamp = self.body[i].stamp.wrapping_add(1);
        self.body[j].stamp = self.body[j].stamp.wrapping_add(1);
        self.collisions += 1;
        if hit.distance < 1.0 - 1e-9 {
            self.overlaps += 1;
        }
        let n = self.body.len() as u64;
        if self.collisions - self.watch.1 >= WATCH_COLLISIONS_PER_PARTICLE * n {
            self.watch_collapse();
        }
        self.predict_both(i, j);
    }

    /// Compares the collision rate of the window that just ended with the Boltzmann rate
    /// ν = Ω_d n (πT)^{1/2} (Ω = 2 disks, 4 spheres) at the current temperature.
    fn watch_collapse(&mut self) {
        let (t0, c0) = self.watch;
        let n = self.body.len() as f64;
        let span = self.t - t0;
        let per_particle = 2.0 * (self.collisions - c0) as f64 / n;
        let temperature = 2.0 * self.energy_per_particle() / D as f64;
        let omega = if D == 2 { 2.0 } else { 4.0 };
        let expected = omega * self.p.density * (std::f64::consts::PI * temperature).sqrt();
        let limit = COLLAPSE_RATE_FACTOR * expected * span;
        if per_particle > limit {
            self.failure = Some(ModelError::Collapse {
                time: self.base + self.t,
                span,
                collisions: self.collisions - c0,
                limit: (limit * n / 2.0).floor() as u64,
            });
        }
        self.watch = (self.t, self.collisions);
        self.rebase_time();
    }

    /// Moves the time origin to the present (to the last re-binning under shear, so that the
    /// strain's integer part m becomes 0 and the Lees–Edwards offset stays aLt mod L exactly).
    /// Every stored time shifts by the same amount; event order is unchanged.
    fn rebase_time(&mut self) {
        let a = self.p.shear_rate;
        let shift = if a > 0.0 { self.m / a } else { self.t };
        if shift == 0.0 {
            return;
        }
        self.base += shift;
        self.t -= shift;
        self.t0 -= shift;
        self.work_time -= shift;
        self.watch.0 -= shift;
        if a > 0.0 {
            self.m = 0.0;
        }
        self.body.iter_mut().for_each(|b| b.clock -= shift);
        self.tc.shift(shift);
        for plan in &mut self.plan {
            plan.candidate.time -= shift;
            plan.exit.iter_mut().for_each(|x| *x -= shift);
        }
        self.queue.shift(shift, self.t);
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
        if i == self.body.len() {
            // Counted, not recomputed from a t: at a t = m + ½ rounding could go either way.
            self.m += 1.0;
            self.rebin();
            return true;
        }
        match self.plan[i].next {
            PAIR => {
                let Candidate { j, sj, .. } = self.plan[i].candidate;
                if self.body[j as usize].stamp == sj {
                    self.collide(i, j as usize);
                } else {
                    // The partner changed course: i needs a new prediction.
                    self.predict(i);
                }
            }
            code => self.cross(i, (code >> 1) as usize, code & 1 != 0),
        }
        true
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
        let (a, tau, n) = (self.p.shear_rate, self.t - self.t0, self.body.len() as f64);
        self.sums.stress(a, tau, n, 1.0)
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
        self.dissipated
    }

    /// Work done on the peculiar motion by the shear so far (total): the streaming part
    /// −a ∫ Σ V_x v_y dt plus the collisional part −a Σ (−k n_x n_y). In the lab frame this
    /// is the work of the sliding Lees–Edwards boundary: the x-momentum particles carry and
    /// collisions transfer across y = L, times its speed aL. With the dissipation it closes
    /// the energy balance E(t) − E(0) = W − Q.
    pub fn shear_work(&self) -> f64 {
        self.streaming_work + self.pending_work(self.t) - self.p.shear_rate * self.transfer[3]
    }

    /// Slabs of equal width across y at the current time: (particles, Σ peculiar V_x) per
    /// slab. A linear profile v_x = a y means Σ V_x ≈ 0 in every slab; a uniform density,
    /// equal counts.
    pub fn profile(&self, slabs: usize) -> Vec<(u64, f64)> {
        let a = self.p.shear_rate;
        let mut out = vec![(0u64, 0.0); slabs];
        for i in 0..self.body.len() {
            let y = self.body[i].r[1] + self.body[i].v[1] * (self.t - self.body[i].clock);
            let y = y.rem_euclid(self.l);
            let k = ((y / self.l * slabs as f64) as usize).min(slabs - 1);
            let vx = self.body[i].v[0]
                - a * (self.body[i].r[1] + self.body[i].v[1] * (self.t - self.body[i].clock));
            out[k].0 += 1;
            out[k].1 += vx;
        }
        out
    }

    /// Box side and Lees–Edwards image offset now.
    pub fn box_now(&self) -> (f64, f64) {
        (self.l, self.offset(self.t))
    }

    /// Positions in [0, L)^d and peculiar velocities now (O(N)): what a snapshot writes.
    pub fn configuration(&self) -> Vec<([f64; D], [f64; D])> {
        super::peculiar::configuration(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
            self.l,
            self.offset(self.t),
        )
    }

    /// Kicks enter the collisional transfer times 1 + b (u − u_r) from now on (see
    /// `kick_frame`).
    pub fn set_kick_frame(&mut self, b: f64, u_r: f64) {
        self.kick_frame = (b, u_r);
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

/// The image code of a cell in the home image along every axis (k + 1 = 1 in each pair of
/// bits): no shift.
const fn home_code<const D: usize>() -> u8 {
    if D == 2 { 0b0101 } else { 0b01_0101 }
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
        Near {
            i,
            r: md.body[i].r,
            v: md.body[i].v,
            sl: md.strain(md.t) * md.l,
            al: md.p.shear_rate * md.l,
        }
    }
}

/// The 3^d neighbour steps as vectors, the first axis slowest: the order of every table
/// indexed by neighbour number (`near_offsets`, `Joint::shared`).
fn neighbour_steps<const D: usize>() -> Vec<[i32; D]> {
    (0..3usize.pow(D as u32))
        .map(|k| std::array::from_fn(|d| (k / 3usize.pow((D - 1 - d) as u32) % 3) as i32 - 1))
        .collect()
}

/// A step as a difference of cell indices (valid between cells away from the boundaries).
fn linear_offset<const D: usize>(nc: [usize; D], step: &[i32; D]) -> i32 {
    (0..D)
        .map(|d| step[d] * nc[d + 1..].iter().product::<usize>() as i32)
        .sum()
}

/// Index offsets of the neighbour cells of a cell away from the boundaries: the whole
/// 3^d neighbourhood (`None`) or its layer at offset `side` along `axis`.
fn neighbour_offsets<const D: usize>(nc: [usize; D], layer: Option<(usize, i8)>) -> Vec<i32> {
    neighbour_steps::<D>()
        .iter()
        .filter(|o| layer.is_none_or(|(axis, side)| o[axis] == side as i32))
        .map(|o| linear_offset(nc, o))
        .collect()
}

/// See `CellMd::joint`.
#[derive(Clone, Debug)]
struct Joint {
    /// Bit p: the p-th neighbour cell of the first particle neighbours the second one too.
    shared: u32,
    extra: Vec<i32>,
}

/// The `Joint` tables for the 3^d neighbour steps, worked out on the steps as vectors (as
/// index differences, two steps along an axis of 4 cells could alias a step along another).
fn joint_neighbourhoods<const D: usize>(nc: [usize; D]) -> Vec<Joint> {
    let steps = neighbour_steps::<D>();
    let near = |a: &[i32; D], b: &[i32; D]| (0..D).all(|d| (a[d] - b[d]).abs() <= 1);
    steps
        .iter()
        .map(|step| Joint {
            shared: steps
                .iter()
                .enumerate()
                .filter(|(_, o)| near(o, step))
                .fold(0, |m, (p, _)| m | 1 << p),
            extra: steps
                .iter()
                .map(|o| std::array::from_fn(|d| step[d] + o[d]))
                .filter(|o: &[i32; D]| !near(o, &[0; D]))
                .map(|o| linear_offset(nc, &o))
                .collect(),
        })
        .collect()
}

/// The per-axis neighbour lookups of `CellMd::axis_cells`.
fn axis_cells<const D: usize>(nc: [usize; D]) -> [Vec<(u32, u8)>; D] {
    let stride = |d: usize| nc[d + 1..].iter().product::<usize>() as u32;
    std::array::from_fn(|d| {
        let n = nc[d] as i64;
        (-1..=n)
            .map(|raw| {
                let (w, k) = if raw >= n {
                    (raw - n, 2u8)
                } else if raw < 0 {
                    (raw + n, 0)
                } else {
                    (raw, 1)
                };
                (w as u32 * stride(d), k << (2 * d))
            })
            .collect()
    })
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
            collisions: self.collisions,
            events: self.events,
            pressure_over_density: self.kinetic_stress(),
            collisional_transfer: self.transfer.map(|x| x / n),
            guards: vec![
                ("overlaps".into(), self.overlaps),
                ("tc_elastic".into(), self.tc.elastic()),
            ],
        }
    }

    fn modes(&self) -> Option<crate::model::Modes> {
        Some(super::peculiar::modes(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
            self.l,
            self.strain(self.t),
        ))
    }

    fn transverse_mode(&self) -> Option<[[f64; 2]; 3]> {
        Some(super::peculiar::transverse_mode(
            self.body.iter().map(|b| (&b.r, &b.v, b.clock)),
            self.t,
            self.p.shear_rate,
            self.l,
            self.strain(self.t),
        ))
    }
}

// The exact state of a trajectory (`crate::state`): every field, the calendar and the
// cached predictions included.
crate::state_struct!(Candidate { time, j, sj });
crate::state_struct!(Body<D> { r, v, clock, next, stamp });
crate::state_struct!(Plan<D> { candidate, exit, cell, prev, up, next });
crate::state_struct!(Joint { shared, extra });
crate::state_struct!(CellMd<D> {
    p, l, t, base, m, t0, body, plan, head, nc, width, axis_cells, near_offsets,
    layer_offsets, joint, queue, sums, collisions, events, crossings,
    rebins, refit, refits, overlaps, dissipated, tc, transfer, kick_frame, streaming_work, work_time, watch,
    failure,
});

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
