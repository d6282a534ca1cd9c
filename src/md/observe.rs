//! What the cell engine measures as it runs, fed by its collisions and re-binnings: the
//! energy sums, the dissipation, the collisional transfer, the streaming part of the shear
//! work, and the watch for inelastic collapse.
//!
//! Energy: as in the reference engine, but with the time origin t0 of
//! C_i = V_x + a v_y (t_i − t0) moved to each re-binning, so that a(t − t0) ≤ 1 and nothing
//! cancels in 10⁹-collision runs.

use super::contact::Impact;
use super::energy::{EnergySums, energy_of, flight_constant};
use crate::model::ModelError;

/// Collisions per particle per watch window, and how many times the Boltzmann collision
/// rate at the current temperature the rate in a window may reach before the trajectory
/// is declared collapsed (clusters raise it by the contact value, a few at most; inelastic
/// collapse makes it diverge).
const WATCH_COLLISIONS_PER_PARTICLE: u64 = 10;
const COLLAPSE_RATE_FACTOR: f64 = 1000.0;

/// The observers of one trajectory, in the engine's stored time.
#[derive(Clone, Debug)]
pub struct Observers {
    /// Time origin of the energy sums.
    pub t0: f64,
    pub sums: EnergySums,
    pub collisions: u64,
    /// Collisions found closer than contact (round-off).
    pub overlaps: u64,
    /// Energy lost in collisions, (1 − α²)/4 (g·σ̂)² each (total).
    pub dissipated: f64,
    /// Σ −k n⊗n over collisions (xx, yy, zz, xy, xz, yz): the collisional transfer.
    pub transfer: [f64; 6],
    /// (b, u_r): each kick enters the transfer times 1 + b (u − u_r), u the engine's time:
    /// the real kick of the scaled-time cooling state (`md::scaled`); (0, 0) otherwise.
    pub kick_frame: (f64, f64),
    /// −a ∫ Σ V_x v_y dt up to `work_time`: the streaming part of the shear work.
    pub streaming_work: f64,
    pub work_time: f64,
    /// Start (time, collisions) of the current collapse-watch window.
    pub watch: (f64, u64),
}

impl Observers {
    pub fn new() -> Observers {
        Observers {
            t0: 0.0,
            sums: EnergySums::ZERO,
            collisions: 0,
            overlaps: 0,
            dissipated: 0.0,
            transfer: [0.0; 6],
            kick_frame: (0.0, 0.0),
            streaming_work: 0.0,
            work_time: 0.0,
            watch: (0.0, 0),
        }
    }

    /// Adds (sign 1) or removes (−1) a particle at (r, v) on its clock to the energy sums.
    #[inline(always)]
    pub fn count<const D: usize>(
        &mut self,
        r: &[f64; D],
        v: &[f64; D],
        clock: f64,
        a: f64,
        sign: f64,
    ) {
        let c = flight_constant(r, v, a, clock - self.t0);
        self.sums.add(c, v, sign);
    }

    /// −a ∫ Σ V_x v_y dt from `work_time` to t, with the sums as they stand: between
    /// collisions Σ V_x v_y = Σ C v_y − a (t − t0) Σ v_y² is linear in t.
    pub fn pending_work(&self, t: f64, a: f64) -> f64 {
        let (t1, t2) = (self.work_time - self.t0, t - self.t0);
        let s = &self.sums.0;
        -a * (s[1] * (t2 - t1) - 0.5 * a * s[2] * (t2 * t2 - t1 * t1))
    }

    /// Books the streaming work up to t (before the sums change).
    #[inline]
    pub fn settle_work(&mut self, t: f64, a: f64) {
        self.streaming_work += self.pending_work(t, a);
        self.work_time = t;
    }

    /// A collision's impact at engine time `u` (base + stored time): its dissipation, its
    /// kick in the transfer, and whether it was found in overlap.
    #[inline]
    pub fn collided<const D: usize>(&mut self, hit: &Impact<D>, u: f64) {
        self.dissipated += hit.dissipated;
        let nrm = hit.normal;
        let nz = if D == 3 { nrm[2] } else { 0.0 };
        let kick = hit.kick * (1.0 + self.kick_frame.0 * (u - self.kick_frame.1));
        let (nx, ny) = (nrm[0], nrm[1]);
        for (slot, v) in
            self.transfer
                .iter_mut()
                .zip([nx * nx, ny * ny, nz * nz, nx * ny, nx * nz, ny * nz])
        {
            *slot -= kick * v;
        }
        self.collisions += 1;
        if hit.distance < 1.0 - 1e-9 {
            self.overlaps += 1;
        }
    }

    /// Kinetic stress over density of n particles at stored time t.
    #[inline]
    pub fn stress(&self, t: f64, a: f64, n: usize) -> [f64; 6] {
        self.sums.stress(a, t - self.t0, n as f64, 1.0)
    }

    /// Whether the collapse-watch window of n particles is over.
    #[inline(always)]
    pub fn watch_due(&self, n: usize) -> bool {
        self.collisions - self.watch.1 >= WATCH_COLLISIONS_PER_PARTICLE * n as u64
    }

    /// Compares the collision rate of the window that just ended at stored time t (engine
    /// time `base + t`) with the Boltzmann rate ν = Ω_d n (πT)^{1/2} (Ω = 2 disks, 4
    /// spheres) at the current temperature, and opens the next window.
    pub fn watch_collapse<const D: usize>(
        &mut self,
        t: f64,
        base: f64,
        a: f64,
        n: usize,
        density: f64,
    ) -> Option<ModelError> {
        let (t0, c0) = self.watch;
        let nf = n as f64;
        let span = t - t0;
        let per_particle = 2.0 * (self.collisions - c0) as f64 / nf;
        let temperature = 2.0 * energy_of(&self.stress(t, a, n)) / D as f64;
        let omega = if D == 2 { 2.0 } else { 4.0 };
        let expected = omega * density * (std::f64::consts::PI * temperature).sqrt();
        let limit = COLLAPSE_RATE_FACTOR * expected * span;
        let failure = (per_particle > limit).then(|| ModelError::Collapse {
            time: base + t,
            span,
            collisions: self.collisions - c0,
            limit: (limit * nf / 2.0).floor() as u64,
        });
        self.watch = (t, self.collisions);
        failure
    }
}

impl super::epoch::Shift for Observers {
    fn shift(&mut self, dt: f64) {
        // Every field named: a new one does not compile until its shift is decided.
        let Observers {
            t0,
            sums: _,
            collisions: _,
            overlaps: _,
            dissipated: _,
            transfer: _,
            kick_frame: _,
            streaming_work: _,
            work_time,
            watch,
        } = self;
        *t0 -= dt;
        *work_time -= dt;
        watch.0 -= dt;
    }
}
