//! The exact reference engine: every pair, every nearby Lees–Edwards image, O(N) per event.
//!
//! Predictions are exact within a horizon τ_h in which no pair can move by more than L/2
//! relative to each other (τ_h (2 v_max + aL) = L/2); the nearest image ±1 in every
//! direction then contains every possible collision partner. A global rescan re-predicts
//! everything at the horizon, or at once when a collision produces a speed above v_max.

use super::contact::{CollisionRule, contact_time, norm2};
use super::energy::{EnergySums, energy_of, flight_constant, remove_drift_and_scale};
use super::params::MdParams;
use crate::model::{Diagnostics, Model, ModelError, check_energy, check_forward};
use crate::rng::TrajectoryRng;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

#[derive(Clone, Copy, Debug)]
enum Kind {
    /// Collision of i with the image (ky, mx, mz) of j.
    Pair { j: u32, sj: u64, image: [i8; 3] },
    /// Re-predict everything (horizon reached).
    Rescan,
}

#[derive(Clone, Copy, Debug)]
struct Event {
    time: f64,
    id: u64,
    i: u32,
    si: u64,
    kind: Kind,
}

impl PartialEq for Event {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Event {}
impl PartialOrd for Event {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Event {
    /// Reversed, so that the max-heap pops the earliest event; ties by id keep it deterministic.
    fn cmp(&self, o: &Self) -> Ordering {
        o.time.total_cmp(&self.time).then(o.id.cmp(&self.id))
    }
}

/// One MD trajectory in dimension `D`.
#[derive(Clone, Debug)]
pub struct ReferenceMd<const D: usize> {
    p: MdParams,
    l: f64,
    t: f64,
    pos: Vec<[f64; D]>,
    vel: Vec<[f64; D]>,
    clock: Vec<f64>,
    stamp: Vec<u64>,
    scheduled: Vec<u64>,
    heap: BinaryHeap<Event>,
    next_id: u64,
    /// Σ C², Σ C v_y, Σ v_y², Σ v_z² (see the module doc of `md`).
    sums: EnergySums,
    vmax_bound: f64,
    horizon_end: f64,
    collisions: u64,
    events: u64,
    /// Energy dissipated in collisions, (1−α²)/4 (g·σ̂)² each.
    dissipated: f64,
    /// The collision rule, with the TC model's clocks and count.
    rule: CollisionRule,
}

impl<const D: usize> ReferenceMd<D> {
    pub fn particle_count(&self) -> usize {
        self.pos.len()
    }

    pub fn new(p: MdParams, mut rng: TrajectoryRng) -> Result<Self, ModelError> {
        assert!(D == 2 || D == 3, "MD is defined for d = 2 and 3");
        let (l, pos, vel) = super::setup::initial_state::<D>(&p, &mut rng)?;
        let n = p.particles;
        let mut md = ReferenceMd {
            p,
            l,
            t: 0.0,
            pos,
            vel,
            clock: vec![0.0; n],
            stamp: vec![0; n],
            scheduled: vec![u64::MAX; n],
            heap: BinaryHeap::new(),
            next_id: 0,
            sums: EnergySums::ZERO,
            vmax_bound: 0.0,
            horizon_end: 0.0,
            collisions: 0,
            events: 0,
            dissipated: 0.0,
            rule: CollisionRule::new(p.restitution, p.tc, n),
        };
        md.recompute_sums();
        md.rescan();
        Ok(md)
    }

    /// Image offset Δ(t) = aLt mod L.
    fn offset(&self, t: f64) -> f64 {
        (self.p.shear_rate * self.l * t).rem_euclid(self.l)
    }

    fn add_sums(&mut self, i: usize, sign: f64) {
        let (r, v) = (&self.pos[i], &self.vel[i]);
        let c = flight_constant(r, v, self.p.shear_rate, self.clock[i]);
        self.sums.add(c, v, sign);
    }

    fn recompute_sums(&mut self) {
        self.sums = EnergySums::ZERO;
        for i in 0..self.pos.len() {
            self.add_sums(i, 1.0);
        }
    }

    /// Moves particle i along its free flight to time t and wraps it into the box.
    fn bring(&mut self, i: usize, t: f64) {
        let dt = t - self.clock[i];
        let (l, a) = (self.l, self.p.shear_rate);
        let off = self.offset(t);
        let (r, v) = (&mut self.pos[i], &mut self.vel[i]);
        for k in 0..D {
            r[k] += v[k] * dt;
        }
        if r[1] >= l {
            r[1] -= l;
            r[0] -= off;
            v[0] -= a * l;
        } else if r[1] < 0.0 {
            r[1] += l;
            r[0] += off;
            v[0] += a * l;
        }
        r.iter_mut().for_each(|c| *c = c.rem_euclid(l));
        self.clock[i] = t;
    }

    /// Relative position and velocity of i and the image `image` of j, both at time t.
    fn relative(&self, i: usize, j: usize, t: f64, image: [i8; 3]) -> ([f64; D], [f64; D]) {
        let (l, a) = (self.l, self.p.shear_rate);
        let ky = image[0] as f64;
        let off = self.offset(t);
        let (ri, rj) = (&self.pos[i], &self.pos[j]);
        let (vi, vj) = (&self.vel[i], &self.vel[j]);
        let (di, dj) = (t - self.clock[i], t - self.clock[j]);
        let mut r = [0.0; D];
        let mut g = [0.0; D];
        for k in 0..D {
            r[k] = (ri[k] + vi[k] * di) - (rj[k] + vj[k] * dj);
            g[k] = vi[k] - vj[k];
        }
        r[1] -= ky * l;
        r[0] -= ky * off;
        g[0] -= ky * a * l;
        r[0] -= l * (r[0] / l).round() + image[1] as f64 * l;
        if D == 3 {
            r[2] -= l * (r[2] / l).round() + image[2] as f64 * l;
        }
        (r, g)
    }

    /// Earliest collision of i with any image of j after time t, as (time, image).
    fn predict_pair(&self, i: usize, j: usize, t: f64) -> Option<(f64, [i8; 3])> {
        let mut best: Option<(f64, [i8; 3])> = None;
        for image in images::<D>() {
            let (r, g) = self.relative(i, j, t, image);
            if let Some(tau) = contact_time(&r, &g) {
                let when = t + tau;
                if best.is_none_or(|(b, _)| when < b) {
                    best = Some((when, image));
                }
            }
        }
        best
    }

    fn push(&mut self, time: f64, i: usize, kind: Kind) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        self.heap.push(Event {
            time,
            id,
            i: i as u32,
            si: self.stamp[i],
            kind,
        });
        id
    }

    /// Schedules the earliest collision of i within the horizon.
    fn predict(&mut self, i: usize) {
        let t = self.t;
        let mut best: Option<(f64, usize, [i8; 3])> = None;
        for j in 0..self.pos.len() {
            if j == i {
                continue;
            }
            if let Some((when, image)) = self.predict_pair(i, j, t)
                && when < self.horizon_end
                && best.is_none_or(|(b, _, _)| when < b)
            {
                best = Some((when, j, image));
            }
        }
        self.scheduled[i] = match best {
            Some((when, j, image)) => {
                let sj = self.stamp[j];
                self.push(
                    when,
                    i,
                    Kind::Pair {
                        j: j as u32,
                        sj,
                        image,
                    },
                )
            }
            None => u64::MAX,
        };
    }

    /// Invalidates every event and re-predicts all particles with a fresh horizon.
    fn rescan(&mut self) {
        self.heap.clear();
        for i in 0..self.pos.len() {
            let t = self.t;
            self.bring(i, t);
            self.stamp[i] += 1;
        }
        let vmax = self
            .vel
            .iter()
            .zip(&self.pos)
            .map(|(v, r)| peculiar_speed(v, r, self.p.shear_rate))
            .fold(0.0, f64::max);
        self.vmax_bound = 1.5 * vmax;
        let horizon = 0.5 * self.l / (2.0 * self.vmax_bound + self.p.shear_rate * self.l);
        self.horizon_end = self.t + horizon;
        self.push(self.horizon_end, 0, Kind::Rescan);
        for i in 0..self.pos.len() {
            self.predict(i);
        }
    }

    fn collide(&mut self, i: usize, j: usize, image: [i8; 3]) {
        let t = self.t;
        self.add_sums(i, -1.0);
        self.add_sums(j, -1.0);
        let (r, g) = self.relative(i, j, t, image);
        let hit = self.rule.impact(i, j, t, &r, &g);
        self.bring(i, t);
        self.bring(j, t);
        let (mut vi, mut vj) = (self.vel[i], self.vel[j]);
        hit.apply(&mut vi, &mut vj);
        (self.vel[i], self.vel[j]) = (vi, vj);
        self.dissipated += hit.dissipated;
        self.add_sums(i, 1.0);
        self.add_sums(j, 1.0);
        self.stamp[i] += 1;
        self.stamp[j] += 1;
        self.collisions += 1;
        let a = self.p.shear_rate;
        let fast = [i, j]
            .iter()
            .any(|&k| peculiar_speed(&self.vel[k], &self.pos[k], a) > self.vmax_bound);
        if fast {
            self.rescan();
        } else {
            self.predict(i);
            self.predict(j);
        }
    }

    /// Processes the next event if it happens no later than `target`.
    fn step(&mut self, target: f64) -> bool {
        let Some(&ev) = self.heap.peek() else {
            return false;
        };
        if ev.time > target {
            return false;
        }
        self.heap.pop();
        self.events += 1;
        let i = ev.i as usize;
        match ev.kind {
            Kind::Rescan => {
                self.t = ev.time;
                self.rescan();
            }
            Kind::Pair { j, sj, image } => {
                let j = j as usize;
                let (valid_i, valid_j) = (self.stamp[i] == ev.si, self.stamp[j] == sj);
                if valid_i && valid_j {
                    self.t = ev.time;
                    self.collide(i, j, image);
                } else if valid_i && self.scheduled[i] == ev.id {
                    // i's partner changed course: i needs a new prediction.
                    self.predict(i);
                }
            }
        }
        true
    }

    /// Smallest pair distance over σ at the current time (1 or more: no overlaps).
    pub fn min_distance(&self) -> f64 {
        let mut best = f64::INFINITY;
        let n = self.pos.len();
        for i in 0..n {
            for j in i + 1..n {
                for image in images::<D>() {
                    let (r, _) = self.relative(i, j, self.t, image);
                    best = best.min(norm2(&r));
                }
            }
        }
        best.sqrt()
    }

    /// Kinetic stress over density from the running sums (their origin is t = 0 here).
    fn kinetic_stress(&self) -> [f64; 6] {
        self.sums
            .stress(self.p.shear_rate, self.t, self.pos.len() as f64, 1.0)
    }

    /// (position, velocity, clock) of every particle, as `md::peculiar` takes them.
    fn particles(&self) -> impl Iterator<Item = (&[f64; D], &[f64; D], f64)> {
        self.pos
            .iter()
            .zip(&self.vel)
            .zip(&self.clock)
            .map(|((r, v), &c)| (r, v, c))
    }

    /// E/N recomputed from every particle (O(N)): the oracle of the O(1) sums.
    pub fn energy_direct(&self) -> f64 {
        super::peculiar::energy_per_particle(self.particles(), self.t, self.p.shear_rate)
    }

    /// Total peculiar momentum per particle (zero but for round-off).
    pub fn peculiar_momentum(&self) -> [f64; D] {
        super::peculiar::momentum_per_particle(self.particles(), self.t, self.p.shear_rate)
    }

    pub fn dissipated(&self) -> f64 {
        self.dissipated
    }

    /// Box side and Lees–Edwards image offset now.
    pub fn box_now(&self) -> (f64, f64) {
        (self.l, self.offset(self.t))
    }

    /// Positions in [0, L)^d and peculiar velocities now (O(N)): what a snapshot writes.
    pub fn configuration(&self) -> Vec<([f64; D], [f64; D])> {
        super::peculiar::configuration(
            self.particles(),
            self.t,
            self.p.shear_rate,
            self.l,
            self.offset(self.t),
        )
    }

    /// The reference engine keeps no collisional transfer: nothing to weigh.
    pub fn set_kick_frame(&mut self, _b: f64, _u_r: f64) {}

    /// As [`super::CellMd::rescale_velocities`]: every particle brought to now, the total
    /// momentum taken out, every velocity times `factor`, every event re-predicted.
    pub fn rescale_velocities(&mut self, factor: f64) {
        assert_eq!(
            self.p.shear_rate, 0.0,
            "velocities are rescaled without shear only"
        );
        let t = self.t;
        for i in 0..self.pos.len() {
            self.bring(i, t);
        }
        remove_drift_and_scale(&mut self.vel, |v: &mut [f64; D]| v, factor);
        self.recompute_sums();
        self.rescan();
    }
}

/// The images (ky, mx, mz) of a partner that can hold its nearest copy: ±1 box in y (with the
/// Lees–Edwards offset), ±1 around the minimum image in x and, in d = 3, in z.
fn images<const D: usize>() -> impl Iterator<Item = [i8; 3]> {
    let zs: &'static [i8] = if D == 3 { &[-1, 0, 1] } else { &[0] };
    (-1..=1i8)
        .flat_map(move |ky| (-1..=1i8).flat_map(move |mx| zs.iter().map(move |&mz| [ky, mx, mz])))
}

fn peculiar_speed<const D: usize>(v: &[f64; D], r: &[f64; D], a: f64) -> f64 {
    let mut u = *v;
    u[0] -= a * r[1];
    norm2(&u).sqrt()
}

impl<const D: usize> Model for ReferenceMd<D> {
    fn save(&self) -> Vec<u8> {
        crate::state::save(self)
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn advance_to(&mut self, target: f64) -> Result<(), ModelError> {
        check_forward(self.t, target)?;
        while self.step(target) {}
        self.t = target;
        check_energy(self.t, self.energy_per_particle())?;
        Ok(())
    }

    fn energy_per_particle(&self) -> f64 {
        energy_of(&self.kinetic_stress())
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            collisions: self.collisions,
            events: self.events,
            pressure_over_density: self.kinetic_stress(),
            collisional_transfer: [0.0; 6],
            guards: vec![("tc_elastic".into(), self.rule.elastic())],
            dissipated: Some(self.dissipated),
        }
    }

    fn modes(&self) -> Option<crate::model::Modes> {
        // The strain a t mod 1 in [−½, ½), as the image offset `offset` places it.
        let at = self.p.shear_rate * self.t;
        Some(super::peculiar::modes(
            self.particles(),
            self.t,
            self.p.shear_rate,
            self.l,
            at - at.round(),
        ))
    }

    fn transverse_mode(&self) -> Option<[[f64; 2]; 3]> {
        let at = self.p.shear_rate * self.t;
        Some(super::peculiar::transverse_mode(
            self.particles(),
            self.t,
            self.p.shear_rate,
            self.l,
            at - at.round(),
        ))
    }
}

crate::state_struct!(Event {
    time,
    id,
    i,
    si,
    kind
});
crate::state_struct!(ReferenceMd<D> {
    p, l, t, pos, vel, clock, stamp, scheduled, heap, next_id, sums, vmax_bound, horizon_end,
    collisions, events, dissipated, rule,
});

impl crate::state::State for Kind {
    fn put(&self, out: &mut Vec<u8>) {
        match *self {
            Kind::Pair { j, sj, image } => {
                0u8.put(out);
                j.put(out);
                sj.put(out);
                image.put(out);
            }
            Kind::Rescan => 1u8.put(out),
        }
    }
    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        use crate::state::State;
        Ok(match u8::take(input)? {
            0 => Kind::Pair {
                j: State::take(input)?,
                sj: State::take(input)?,
                image: State::take(input)?,
            },
            1 => Kind::Rescan,
            k => anyhow::bail!("a saved MD state holds event kind {k}"),
        })
    }
}
