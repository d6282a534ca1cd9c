//! Direct simulation Monte Carlo of the homogeneous Boltzmann equation of inelastic hard
//! disks or spheres, in the Lagrangian frame of the uniform shear flow.
//!
//! - Streaming: dV/dt = −a V_y x̂ + b V, exact between collisions: all particles follow the
//!   same linear map, so velocities are stored at a common reference time and mapped lazily
//!   (O(1) per collision). a is the shear rate; b ≥ 0 an optional anti-drag that keeps the
//!   homogeneous cooling state steady in scaled variables (b = ζ/2).
//! - Collisions: each pair collides at rate β_d σ^{d−1} |g| / V (β₂ = 2, β₃ = π), V = N/n, as
//!   in a real gas of N particles: one simulated particle per real one, so the 1/N energy
//!   fluctuations are those of the gas. Candidates arrive as a Poisson process with a majorant
//!   rate, bounded over a short window; accepted with probability |g|/G: no time-step error.
//! - The scattering direction σ̂ has density ∝ (ĝ·σ̂) on the forward hemisphere.
//! - Initial state: Maxwellian, zero total momentum, scaled to the exact temperature.
//!
//! With `enskog`, the same gas obeys the homogeneous Enskog equation (Montanero & Santos,
//! Phys. Fluids 9, 2057 (1997)): a pair collides χ times as often (χ the contact value
//! `theory::contact_value`, Henderson's for disks, Carnahan–Starling's for spheres), at a
//! contact σ̂ uniform in direction, the partner sitting at r + σσ̂, so that under shear its
//! flow velocity differs by a σ σ̂_y x̂: the pair meets with g·σ̂ − aσ σ̂_x σ̂_y > 0 and that
//! is what it exchanges. Both partners are updated (the total energy's noise needs the pair),
//! and each collision moves momentum across σσ̂: the collisional transfer of the stress, and
//! the collisional share of the viscous heating. Without shear it is the Boltzmann gas with
//! every rate times χ.

use crate::md::energy::{EnergySums, energy_of};
use crate::model::{Diagnostics, Model, ModelError, check_energy, check_forward, check_scene};
use crate::rng::TrajectoryRng;
use crate::theory::Dim;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1, StandardNormal};
use std::f64::consts::PI;

/// A homogeneous scene for DSMC.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DsmcParams {
    pub particles: usize,
    /// Number density n (σ^{-d}).
    pub density: f64,
    pub restitution: f64,
    /// Shear rate a ((T(0)/m)^{1/2}/σ).
    pub shear_rate: f64,
    /// Anti-drag rate b of dV/dt = b V (0 for the physical gas).
    pub anti_drag: f64,
    /// Initial temperature (Maxwellian, zero total momentum).
    pub temperature: f64,
    /// The Enskog equation instead of Boltzmann's (see the module documentation).
    pub enskog: bool,
}

impl DsmcParams {
    pub fn validate(&self) -> Result<(), ModelError> {
        check_scene(
            "DSMC",
            self.particles,
            self.restitution,
            &[
                ("density", self.density, true),
                ("temperature", self.temperature, true),
                ("shear rate", self.shear_rate, false),
                ("anti-drag", self.anti_drag, false),
            ],
        )
    }
}

/// One DSMC trajectory in dimension `D`.
#[derive(Clone, Debug)]
pub struct DsmcState<const D: usize> {
    p: DsmcParams,
    rng: TrajectoryRng,
    /// Velocities at the reference time `t_ref`.
    v: Vec<[f64; D]>,
    t: f64,
    t_ref: f64,
    window_end: f64,
    /// The strain a (window_end − t_ref) of the window.
    window_shear: f64,
    /// Σ V_x², Σ V_x V_y, Σ V_y², Σ V_z² at the reference time.
    sums: EnergySums,
    /// Bound on |V_i(t)| over the window without the anti-drag factor: the weights of the
    /// pair selection. |V(t)|² = (V_x − a(t − t_ref)V_y)² + V_y² (+ V_z²) is convex in t, so
    /// its largest value is at one end of the window.
    w: Vec<f64>,
    /// Σ w_i.
    wsum: f64,
    /// Largest w_i, including weights replaced since (a bound on every w_i, for the
    /// rejection sampling of the weighted particle).
    vmax: f64,
    /// e^{b (window length)}: the anti-drag's growth of every speed over the window.
    growth: f64,
    /// β_d σ^{d−1}/V: pair collision rate per unit relative speed.
    pair_rate: f64,
    /// pair_rate (N − 1) e^{b (window length)}: the candidate rate per unit of Σ w_i.
    rate_per_weight: f64,
    next_candidate: f64,
    collisions: u64,
    candidates: u64,
    violations: u64,
    /// Enskog: the shear offset aσ across a contact (0 for Boltzmann or without shear).
    offset: f64,
    /// Enskog: the candidate rate of the offset's share of the majorant,
    /// (χ/V) aσ M_d N(N − 1)/2 with M_d = ∫|σ̂_x σ̂_y| dσ̂.
    offset_rate: f64,
    /// Enskog: Σ_collisions Δp_i ⊗ r_ij (xx, yy, zz, xy, xz, yz), σ = 1.
    transfer: [f64; 6],
    /// Energy lost in collisions so far, (1 − α²)/4 (g·σ̂ − aσ σ̂_x σ̂_y)² each (the offset
    /// is 0 in the Boltzmann gas).
    dissipated: f64,
}

impl<const D: usize> DsmcState<D> {
    pub fn new(p: DsmcParams, mut rng: TrajectoryRng) -> Result<Self, ModelError> {
        assert!(D == 2 || D == 3, "DSMC is defined for d = 2 and 3");
        p.validate()?;
        let n = p.particles;
        let v: Vec<[f64; D]> = maxwellian(n, p.temperature, &mut rng);
        let beta = if D == 2 { 2.0 } else { PI };
        let volume = n as f64 / p.density;
        let dim = if D == 2 { Dim::Two } else { Dim::Three };
        let chi = if p.enskog {
            crate::theory::contact_value(dim, p.density)
        } else {
            1.0
        };
        let offset = if p.enskog { p.shear_rate } else { 0.0 };
        let m_d = if D == 2 { 2.0 } else { 8.0 / 3.0 };
        let pairs = 0.5 * n as f64 * (n as f64 - 1.0);
        let mut s = DsmcState {
            p,
            rng,
            v,
            t: 0.0,
            t_ref: 0.0,
            window_end: 0.0,
            window_shear: 0.0,
            sums: EnergySums::ZERO,
            w: vec![0.0; n],
            wsum: 0.0,
            vmax: 0.0,
            growth: 1.0,
            pair_rate: chi * beta / volume,
            rate_per_weight: 0.0,
            next_candidate: 0.0,
            collisions: 0,
            candidates: 0,
            violations: 0,
            offset,
            offset_rate: chi / volume * offset * m_d * pairs,
            transfer: [0.0; 6],
            dissipated: 0.0,
        };
        s.rebase();
        Ok(s)
    }

    /// Maps all velocities to the current time, recomputes sums and the majorant, and opens
    /// a new window; drift of the running sums is reset here.
    fn rebase(&mut self) {
        let tau = self.t - self.t_ref;
        let (a, g) = (self.p.shear_rate, (self.p.anti_drag * tau).exp());
        let mut mean = [0.0; D];
        for vi in &mut self.v {
            vi[0] = g * (vi[0] - a * tau * vi[1]);
            for c in vi.iter_mut().skip(1) {
                *c *= g;
            }
            (0..D).for_each(|k| mean[k] += vi[k]);
        }
        // Collisions conserve momentum, so the total is zero but for round-off; the anti-drag
        // would amplify that round-off as e^{bt} until the gas moves as a block. Project it out.
        let n = self.v.len() as f64;
        mean.iter_mut().for_each(|m| *m /= n);
        let mut sums = EnergySums::ZERO;
        for vi in self.v.iter_mut() {
            (0..D).for_each(|k| vi[k] -= mean[k]);
            sums.add(vi[0], vi, 1.0);
        }
        self.sums = sums;
        self.t_ref = self.t;
        let sums = sums.0;
        // Window: short enough that streaming grows speeds by at most 10%, and about one
        // mean free time long so that a rebase (O(N)) costs about as much as N/2 collisions.
        let temperature = (sums[0] + sums[2] + sums[3]) / (D as f64 * self.v.len() as f64);
        let free_time =
            1.0 / (self.pair_rate * self.v.len() as f64 * 1.77 * temperature.sqrt()).max(1e-300);
        // The anti-drag grows every speed by e^{bτ}: keep that under 10% per window. The
        // shear needs no limit (the weights bound each speed exactly), but a(t − t_ref)
        // stays below one mean free time's worth so the stored velocities stay well scaled.
        let length = if self.p.anti_drag > 0.0 {
            free_time.min(0.095 / self.p.anti_drag)
        } else if self.p.shear_rate > 0.0 {
            free_time
        } else {
            // Nothing streams: the window only bounds the drift of the running sums, and a
            // longer one makes the O(N) rebase rarer.
            8.0 * free_time
        };
        self.window_end = self.t + length;
        self.window_shear = self.p.shear_rate * length;
        self.growth = (self.p.anti_drag * length).exp();
        self.rate_per_weight = self.pair_rate * (self.v.len() as f64 - 1.0) * self.growth;
        let (mut wsum, mut vmax) = (0.0f64, 0.0f64);
        for i in 0..self.v.len() {
            let w = self.weight(&self.v[i]);
            self.w[i] = w;
            wsum += w;
            vmax = vmax.max(w);
        }
        self.wsum = wsum;
        self.vmax = vmax;
        self.draw_candidate();
    }

    /// max(|V(t_ref)|, |V(window_end)|) of a velocity stored at t_ref (without anti-drag).
    #[inline]
    fn weight(&self, r: &[f64; D]) -> f64 {
        if self.window_shear == 0.0 {
            return norm2(r).sqrt();
        }
        let mut end = *r;
        end[0] -= self.window_shear * r[1];
        norm2(r).max(norm2(&end)).sqrt()
    }

    /// Candidates come at the rate Σ_{i<j} pair_rate (w_i + w_j) G = pair_rate (N − 1) W G,
    /// the majorant of the true rate Σ_{i<j} pair_rate |g_ij|, since |g_ij| ≤ |V_i| + |V_j|.
    fn draw_candidate(&mut self) {
        let rate = self.rate_per_weight * self.wsum + self.offset_rate;
        let wait: f64 = Exp1.sample(&mut self.rng);
        self.next_candidate = self.t + wait / rate;
    }

    /// Velocity of particle i at the current time.
    #[inline]
    fn velocity(&self, i: usize) -> [f64; D] {
        let tau = self.t - self.t_ref;
        let mut v = self.v[i];
        v[0] -= self.p.shear_rate * tau * v[1];
        if self.p.anti_drag != 0.0 {
            let g = (self.p.anti_drag * tau).exp();
            v.iter_mut().for_each(|c| *c *= g);
        }
        v
    }

    /// Stores a current-time velocity back at the reference time.
    #[inline]
    fn store(&mut self, i: usize, v: [f64; D]) {
        let tau = self.t - self.t_ref;
        let mut r = v;
        if self.p.anti_drag != 0.0 {
            let ginv = (-self.p.anti_drag * tau).exp();
            r.iter_mut().for_each(|c| *c *= ginv);
        }
        r[0] += self.p.shear_rate * tau * r[1];
        self.sums.replace(&self.v[i], &r);
        self.v[i] = r;
        let w = self.weight(&r);
        self.wsum += w - self.w[i];
        self.w[i] = w;
        self.vmax = self.vmax.max(w);
    }

    fn candidate(&mut self) {
        if self.p.enskog {
            return self.candidate_enskog();
        }
        self.candidates += 1;
        let n = self.v.len();
        // A pair with probability ∝ w_i + w_j: i ∝ w_i, j uniform among the others.
        let i = self.weighted_particle();
        // j and the acceptance uniform from one draw, as for i.
        let x = self.rng.next_u64();
        let mut j = (((x >> 32) * (n as u64 - 1)) >> 32) as usize;
        if j >= i {
            j += 1;
        }
        let u = (x & 0xFFFF_FFFF) as f64 * (1.0 / 4_294_967_296.0);
        let (v1, v2) = (self.velocity(i), self.velocity(j));
        let g: [f64; D] = std::array::from_fn(|k| v1[k] - v2[k]);
        // Compared squared: the square root is needed only for an accepted pair in d = 3.
        let speed2 = norm2(&g);
        let bound = (self.w[i] + self.w[j]) * self.growth;
        if speed2 > bound * bound {
            self.violations += 1;
        }
        let threshold = u * bound;
        if threshold * threshold >= speed2 {
            return;
        }
        let impulse = normal_impulse(&g, speed2, &mut self.rng);
        let f = 0.5 * (1.0 + self.p.restitution);
        let v1n: [f64; D] = std::array::from_fn(|k| v1[k] - f * impulse[k]);
        let v2n: [f64; D] = std::array::from_fn(|k| v2[k] + f * impulse[k]);
        self.store(i, v1n);
        self.store(j, v2n);
        // |(g·σ̂) σ̂|² = (g·σ̂)².
        self.dissipated += 0.25 * (1.0 - self.p.restitution.powi(2)) * norm2(&impulse);
        self.collisions += 1;
    }

    /// Particle i ∝ w_i, by rejection against vmax (one 64-bit draw per try: the index from
    /// the high half, the uniform from the low half).
    fn weighted_particle(&mut self) -> usize {
        let n = self.v.len();
        loop {
            let x = self.rng.next_u64();
            let k = (((x >> 32) * n as u64) >> 32) as usize;
            let u = (x & 0xFFFF_FFFF) as f64 * (1.0 / 4_294_967_296.0);
            if u * self.vmax < self.w[k] {
                break k;
            }
        }
    }

    /// A particle other than i, uniformly.
    fn other_particle(&mut self, i: usize) -> usize {
        let n = self.v.len() as u64;
        let mut j = (((self.rng.next_u64() >> 32) * (n - 1)) >> 32) as usize;
        if j >= i {
            j += 1;
        }
        j
    }

    /// An Enskog candidate: a pair and a contact direction from the majorant
    /// κ[(w_i + w_j) e^{bτ} (ĝ·σ̂)⁺ + aσ |σ̂_x σ̂_y|], κ = χσ^{d−1}/V, sampled as its two parts
    /// (pairs ∝ w_i + w_j with σ̂ ∝ (ĝ·σ̂)⁺, as the Boltzmann candidates; uniform pairs with
    /// σ̂ ∝ |σ̂_x σ̂_y|), accepted with the true rate κ (g·σ̂ − aσ σ̂_x σ̂_y)⁺ over it. Without
    /// shear this is the Boltzmann candidate, χ times as often.
    fn candidate_enskog(&mut self) {
        self.candidates += 1;
        let a1 = self.rate_per_weight * self.wsum;
        let shear_part = self.rng.random::<f64>() * (a1 + self.offset_rate) < self.offset_rate;
        let (i, j, sigma) = if shear_part {
            let i = (((self.rng.next_u64() >> 32) * self.v.len() as u64) >> 32) as usize;
            let j = self.other_particle(i);
            (i, j, shear_direction::<D>(&mut self.rng))
        } else {
            let i = self.weighted_particle();
            let j = self.other_particle(i);
            let (v1, v2) = (self.velocity(i), self.velocity(j));
            let g: [f64; D] = std::array::from_fn(|k| v1[k] - v2[k]);
            let p = normal_impulse(&g, norm2(&g), &mut self.rng);
            let size = norm2(&p).sqrt();
            if size == 0.0 {
                return;
            }
            (i, j, p.map(|c| c / size))
        };
        let (v1, v2) = (self.velocity(i), self.velocity(j));
        let g: [f64; D] = std::array::from_fn(|k| v1[k] - v2[k]);
        let speed = norm2(&g).sqrt();
        let gs: f64 = (0..D).map(|k| g[k] * sigma[k]).sum();
        let xy = sigma[0] * sigma[1];
        let approach = gs - self.offset * xy;
        let forward = if speed > 0.0 {
            (gs / speed).max(0.0)
        } else {
            0.0
        };
        let bound = (self.w[i] + self.w[j]) * self.growth * forward + self.offset * xy.abs();
        if approach > bound * (1.0 + 1e-12) {
            self.violations += 1;
        }
        if approach <= 0.0 || self.rng.random::<f64>() * bound >= approach {
            return;
        }
        let f = 0.5 * (1.0 + self.p.restitution);
        let kick: [f64; D] = sigma.map(|c| f * approach * c);
        let v1n: [f64; D] = std::array::from_fn(|k| v1[k] - kick[k]);
        let v2n: [f64; D] = std::array::from_fn(|k| v2[k] + kick[k]);
        self.store(i, v1n);
        self.store(j, v2n);
        // Δp_i ⊗ r_ij with Δp_i = −kick and r_ij = −σ̂ (σ = 1).
        let z = if D == 3 { sigma[2] } else { 0.0 };
        let k = f * approach;
        let (x, y) = (sigma[0], sigma[1]);
        for (t, v) in self
            .transfer
            .iter_mut()
            .zip([x * x, y * y, z * z, x * y, x * z, y * z])
        {
            *t += k * v;
        }
        self.dissipated += 0.25 * (1.0 - self.p.restitution.powi(2)) * approach * approach;
        self.collisions += 1;
    }

    /// Kinetic pressure tensor over density at the current time.
    fn pressure(&self) -> [f64; 6] {
        let tau = self.t - self.t_ref;
        let a = self.p.shear_rate;
        let g2 = (2.0 * self.p.anti_drag * tau).exp();
        self.sums.stress(a, tau, self.v.len() as f64, g2)
    }

    pub fn candidates(&self) -> u64 {
        self.candidates
    }
}

/// `n` velocities drawn from the Maxwellian at `temperature`, the mean removed (zero total
/// momentum) and scaled to the exact temperature: a finite sample's own temperature
/// scatters by (2/(dN))^{1/2}, which would bias every comparison with the theory at t = 0.
pub(crate) fn maxwellian<const D: usize>(
    n: usize,
    temperature: f64,
    rng: &mut impl Rng,
) -> Vec<[f64; D]> {
    let sd = temperature.sqrt();
    let mut v: Vec<[f64; D]> = (0..n)
        .map(|_| std::array::from_fn(|_| sd * Distribution::<f64>::sample(&StandardNormal, rng)))
        .collect();
    let mut mean = [0.0; D];
    for vi in &v {
        for k in 0..D {
            mean[k] += vi[k] / n as f64;
        }
    }
    for vi in &mut v {
        for k in 0..D {
            vi[k] -= mean[k];
        }
    }
    let kinetic: f64 = v.iter().map(norm2).sum::<f64>() / (D * n) as f64;
    let scale = (temperature / kinetic).sqrt();
    v.iter_mut()
        .for_each(|vi| vi.iter_mut().for_each(|c| *c *= scale));
    v
}

#[inline]
fn norm2<const D: usize>(v: &[f64; D]) -> f64 {
    v.iter().map(|c| c * c).sum()
}

/// The normal impulse (g·σ̂) σ̂ of a collision (`speed2` = |g|²), with σ̂ on the hemisphere
/// around ĝ drawn with density ∝ ĝ·σ̂. Built without normalizing σ̂ (one division and one
/// square root in d = 3, neither in d = 2).
pub(crate) fn normal_impulse<const D: usize>(
    g: &[f64; D],
    speed2: f64,
    rng: &mut impl Rng,
) -> [f64; D] {
    if D == 2 {
        // sin θ uniform on (−1, 1); with σ̂ = ĝ rotated by θ, (g·σ̂) σ̂ = cos θ · R_θ g.
        let s: f64 = 2.0 * rng.random::<f64>() - 1.0;
        let c = (1.0 - s * s).sqrt();
        std::array::from_fn(|k| {
            if k == 0 {
                c * (c * g[0] - s * g[1])
            } else {
                c * (s * g[0] + c * g[1])
            }
        })
    } else {
        // σ̂ ∥ h = g + |g| û with û uniform on the sphere: the half angle θ of the rhombus
        // has density sin 2θ on (0, π/2), which is the ∝ ĝ·σ̂ law; then (g·σ̂) σ̂ = (g·h) h/|h|².
        // û by Marsaglia's method (no trigonometry).
        let u = loop {
            // Two 32-bit uniforms from one draw: ample resolution for a direction.
            let x = rng.next_u64();
            let half = |b: u64| (b & 0xFFFF_FFFF) as f64 * (2.0 / 4_294_967_296.0) - 1.0;
            let (x1, x2) = (half(x >> 32), half(x));
            let q = x1 * x1 + x2 * x2;
            if q < 1.0 {
                let f = 2.0 * (1.0 - q).sqrt();
                break [x1 * f, x2 * f, 1.0 - 2.0 * q];
            }
        };
        let speed = speed2.sqrt();
        let h: [f64; D] = std::array::from_fn(|k| g[k] + speed * u[k]);
        let h2 = norm2(&h);
        if h2 < 1e-24 * speed2 {
            // û = −ĝ (probability zero): a grazing contact, σ̂ ⊥ g, no impulse.
            return [0.0; D];
        }
        let gh: f64 = (0..D).map(|k| g[k] * h[k]).sum();
        let f = gh / h2;
        h.map(|c| c * f)
    }
}

/// A contact direction with density ∝ |σ̂_x σ̂_y| (the shear offset's share of the Enskog
/// majorant): in d = 2, θ in a random quadrant with density ∝ sin 2θ within it; in d = 3
/// the same for the azimuth, and cos θ with density ∝ 1 − cos²θ (by rejection).
pub(crate) fn shear_direction<const D: usize>(rng: &mut impl Rng) -> [f64; D] {
    let quadrant = (rng.next_u64() >> 62) as f64;
    let u: f64 = rng.random();
    let phi = 0.5 * (1.0 - 2.0 * u).acos() + quadrant * PI / 2.0;
    let (s, c) = phi.sin_cos();
    if D == 2 {
        return std::array::from_fn(|k| if k == 0 { c } else { s });
    }
    let z = loop {
        let z: f64 = 2.0 * rng.random::<f64>() - 1.0;
        if rng.random::<f64>() < 1.0 - z * z {
            break z;
        }
    };
    let r = (1.0 - z * z).sqrt();
    std::array::from_fn(|k| [r * c, r * s, z][k])
}

impl<const D: usize> Model for DsmcState<D> {
    fn save(&self) -> Vec<u8> {
        crate::state::save(self)
    }

    fn time(&self) -> f64 {
        self.t
    }

    fn advance_to(&mut self, target: f64) -> Result<(), ModelError> {
        check_forward(self.t, target)?;
        loop {
            let next = self.next_candidate.min(self.window_end);
            if next > target {
                self.t = target;
                break;
            }
            self.t = next;
            if next == self.window_end {
                self.rebase();
            } else {
                self.candidate();
                self.draw_candidate();
            }
        }
        check_energy(self.t, self.energy_per_particle())?;
        if self.violations > 0 {
            return Err(ModelError::Failed(format!(
                "{} candidate pairs exceeded the majorant: the collision rate was biased",
                self.violations
            )));
        }
        Ok(())
    }

    fn energy_per_particle(&self) -> f64 {
        energy_of(&self.pressure())
    }

    fn peculiar_energies(&self) -> Option<Vec<f64>> {
        // The stored velocities are those of t_ref; `velocity` streams each to now (the
        // shear's −a τ V_y along x and the anti-drag's growth), exactly as the sums are.
        Some(
            (0..self.v.len())
                .map(|i| 0.5 * norm2(&self.velocity(i)))
                .collect(),
        )
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            collisions: self.collisions,
            events: self.candidates,
            pressure_over_density: self.pressure(),
            collisional_transfer: self.transfer.map(|t| t / self.v.len() as f64),
            guards: vec![("majorant_violations".into(), self.violations)],
            dissipated: Some(self.dissipated),
        }
    }
}

crate::model_of_either_dimension!(
    /// A DSMC trajectory of either dimension.
    Dsmc,
    DsmcState,
    DsmcParams,
    "DSMC"
);

impl Dsmc {
    pub fn candidates(&self) -> u64 {
        match self {
            Dsmc::Two(s) => s.candidates(),
            Dsmc::Three(s) => s.candidates(),
        }
    }
}

crate::state_struct!(DsmcParams {
    particles,
    density,
    restitution,
    shear_rate,
    anti_drag,
    temperature,
    enskog
});
crate::state_struct!(DsmcState<D> {
    p, rng, v, t, t_ref, window_end, window_shear, sums, w, wsum, vmax, growth, pair_rate,
    rate_per_weight, next_candidate, collisions, candidates, violations, offset, offset_rate,
    transfer, dissipated,
});

/// The elastic Enskog gas at rest after a time t of a model of `particles` at T = 1: its
/// collision count is the Enskog rate's, χ times Boltzmann's (within 4σ of Poisson's), and
/// its collisional transfer is the hard-particle virial 2φχ (disks) or 4φχ (spheres), with
/// no shear part: what every Enskog model must show (the homogeneous and the spatial one).
#[cfg(test)]
pub(crate) fn check_elastic_enskog_gas(
    m: &dyn Model,
    d: Dim,
    density: f64,
    particles: usize,
    t: f64,
) {
    let diag = m.diagnostics();
    let n = particles as f64;
    let chi = crate::theory::contact_value(d, density);
    let mean_g = match d {
        Dim::Two => 2f64.sqrt() * (PI / 2.0).sqrt(),
        Dim::Three => 2f64.sqrt() * (8.0 / PI).sqrt(),
    };
    let beta = if d == Dim::Two { 2.0 } else { PI };
    let expected = chi * 0.5 * n * ((n - 1.0) * density / n) * beta * mean_g * t;
    let collisions = diag.collisions as f64;
    let phi = crate::theory::packing_fraction(d, density);
    let virial = if d == Dim::Two { 2.0 } else { 4.0 } * phi * chi;
    // T = 1 exactly (elastic); the transfer per particle over the time.
    let pc: Vec<f64> = (0..d.get())
        .map(|k| diag.collisional_transfer[k] / t)
        .collect();
    let mean = pc.iter().sum::<f64>() / pc.len() as f64;
    // Each collision adds (g·σ̂)² ~ 2T with relative spread ~1: the mean over C of them is
    // known to about (2/C)^{1/2} of its value.
    let tol = 4.0 * (2.0 / collisions).sqrt() * virial;
    println!(
        "d={d} n={density}: {collisions} collisions (Enskog χ = {chi:.4}: {expected:.0} ± {:.0}); P^c/(nT) {pc:.5?} (2φχ or 4φχ = {virial:.5}, ± {tol:.5}), xy {:.2e}",
        expected.sqrt(),
        diag.collisional_transfer[3] / t
    );
    assert!((collisions - expected).abs() < 4.0 * expected.sqrt());
    assert!((mean - virial).abs() < tol, "{mean} vs {virial}");
    assert!((diag.collisional_transfer[3] / t).abs() < tol);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    fn params(alpha: f64, a: f64) -> DsmcParams {
        DsmcParams {
            particles: 500,
            density: 0.02,
            restitution: alpha,
            shear_rate: a,
            anti_drag: 0.0,
            temperature: 1.0,
            enskog: false,
        }
    }

    #[test]
    fn elastic_conserves_energy_and_momentum_at_the_boltzmann_collision_rate() {
        for d in [Dim::Two, Dim::Three] {
            let mut m = Dsmc::new(d, params(1.0, 0.0), seeded(1)).unwrap();
            let e0 = m.energy_per_particle();
            let t = 2000.0;
            m.advance_to(t).unwrap();
            let (collisions, drift) = (
                m.diagnostics().collisions as f64,
                (m.energy_per_particle() - e0).abs() / e0,
            );
            // ⟨|g|⟩ = √2 ⟨|v|⟩ for a Maxwellian; each of N particles meets N−1 others in V.
            let mean_g = match d {
                Dim::Two => 2f64.sqrt() * (PI / 2.0).sqrt(),
                Dim::Three => 2f64.sqrt() * (8.0 / PI).sqrt(),
            };
            let beta = if d == Dim::Two { 2.0 } else { PI };
            let expected = 0.5 * 500.0 * (499.0 * 0.02 / 500.0) * beta * mean_g * t;
            let sigma = expected.sqrt();
            println!(
                "d={d}: {collisions} collisions (Boltzmann {expected:.0} ± {sigma:.0}), energy drift {drift:.1e}"
            );
            assert!((collisions - expected).abs() < 3.0 * sigma);
            assert!(drift < 1e-12);
            if let Dsmc::Three(s) = &m {
                let mom: Vec<f64> = (0..3)
                    .map(|k| (0..500).map(|i| s.velocity(i)[k]).sum::<f64>())
                    .collect();
                assert!(mom.iter().all(|p| p.abs() < 1e-10), "{mom:?}");
            }
        }
    }

    /// The elastic Enskog gas at rest: the Enskog collision rate, χ times Boltzmann's, and the
    /// collisional pressure of the hard-particle equation of state, p/(nT) − 1 = 2φχ (disks)
    /// or 4φχ (spheres), that the transfer across σσ̂ must add to the kinetic nT.
    #[test]
    fn the_elastic_enskog_gas_has_the_enskog_rate_and_pressure() {
        for (d, density) in [(Dim::Two, 0.3), (Dim::Three, 0.2)] {
            let p = DsmcParams {
                density,
                enskog: true,
                ..params(1.0, 0.0)
            };
            let mut m = Dsmc::new(d, p, seeded(7)).unwrap();
            let t = 200.0;
            m.advance_to(t).unwrap();
            check_elastic_enskog_gas(&m, d, density, 500, t);
        }
    }

    /// Under shear the partner above moves faster: the pairs meet preferentially with
    /// σ̂_x σ̂_y < 0, so the collisional shear stress has the kinetic one's sign (both make
    /// the viscosity positive); and in the elastic gas every collision's energy change is
    /// the offset's work, so the gas heats as −a (P^k_xy + P^c_xy) per unit volume, which
    /// the energy's growth must match.
    #[test]
    fn the_collisional_shear_stress_has_the_kinetic_sign_and_does_the_work() {
        for d in [Dim::Two, Dim::Three] {
            let a = 0.05;
            let p = DsmcParams {
                density: 0.3,
                enskog: true,
                ..params(1.0, a)
            };
            let mut m = Dsmc::new(d, p, seeded(8)).unwrap();
            let (n, dt, steps) = (500.0, 0.002, 20000);
            let e0 = m.energy_per_particle();
            let mut kinetic_work = 0.0;
            let mut last = m.diagnostics().pressure_over_density[3];
            for k in 1..=steps {
                m.advance_to(k as f64 * dt).unwrap();
                let now = m.diagnostics().pressure_over_density[3];
                kinetic_work -= a * 0.5 * (last + now) * dt;
                last = now;
            }
            let diag = m.diagnostics();
            let (pk, pc) = (
                -kinetic_work / (a * steps as f64 * dt),
                diag.collisional_transfer[3] / (steps as f64 * dt),
            );
            let gain = m.energy_per_particle() - e0;
            let work = kinetic_work - a * diag.collisional_transfer[3];
            println!(
                "d={d}: P^k_xy/n = {pk:.5}, P^c_xy/n = {pc:.5}; energy gained {gain:.6} per particle, shear work {work:.6} (of it collisional {:.6}), N = {n}",
                -a * diag.collisional_transfer[3]
            );
            assert!(pk < 0.0 && pc < 0.0, "P^c_xy {pc} against P^k_xy {pk}");
            // The trapezoid over steps of ~1/60 of a collision time misses a little of the
            // kinetic stress' jumps: 1% is a hundred times the collisional part's own error.
            assert!((gain / work - 1.0).abs() < 0.01, "{gain} vs {work}");
        }
    }

    /// The shear offset's contact directions: unit vectors with density ∝ |σ̂_x σ̂_y|, whose
    /// ⟨|σ̂_x σ̂_y|⟩ is ⟨(xy)²⟩/⟨|xy|⟩ of the uniform law: π/8 (d = 2), π/10 (d = 3).
    #[test]
    fn shear_directions_follow_their_law() {
        fn check<const D: usize>(want: f64) {
            let mut rng = seeded(9);
            let n = 40000;
            let mut mean = 0.0;
            let mut quadrants = [0usize; 4];
            for _ in 0..n {
                let s: [f64; D] = shear_direction(&mut rng);
                assert!((norm2(&s) - 1.0).abs() < 1e-12);
                mean += (s[0] * s[1]).abs() / n as f64;
                quadrants[(s[0] > 0.0) as usize * 2 + (s[1] > 0.0) as usize] += 1;
            }
            println!("d = {D}: ⟨|xy|⟩ = {mean:.4} (want {want:.4}); quadrants {quadrants:?}");
            assert!((mean - want).abs() < 0.006);
            assert!(
                quadrants
                    .iter()
                    .all(|&q| (q as f64 - n as f64 / 4.0).abs() < 500.0)
            );
        }
        check::<2>(PI / 8.0);
        check::<3>(PI / 10.0);
    }

    #[test]
    fn running_sums_match_recomputation() {
        let mut m = DsmcState::<2>::new(params(0.8, 0.01), seeded(2)).unwrap();
        m.advance_to(37.3).unwrap();
        let direct: f64 = (0..500).map(|i| norm2(&m.velocity(i))).sum::<f64>() / 1000.0;
        assert!((direct - m.energy_per_particle()).abs() < 1e-12 * direct);
    }

    /// The impulse is (g·σ̂) σ̂ with σ̂ a unit vector on g's hemisphere, and cos θ = ĝ·σ̂ has
    /// the ∝ cos θ law: mean 2/3 in d = 3, π/4 in d = 2 (standard errors ≈ 0.0017 here).
    #[test]
    fn impulse_is_forward_with_the_cosine_law() {
        fn check<const D: usize>(g: [f64; D], want: f64) {
            let mut rng = seeded(5);
            let speed2 = norm2(&g);
            let speed = speed2.sqrt();
            let samples = 20000;
            let mut mean_cos = 0.0;
            for _ in 0..samples {
                let p = normal_impulse(&g, speed2, &mut rng);
                let size = norm2(&p).sqrt();
                let sigma = p.map(|c| c / size);
                let c = (0..D).map(|k| sigma[k] * g[k]).sum::<f64>() / speed;
                assert!(c >= 0.0);
                // (g·σ̂) σ̂ has length g·σ̂ = |g| cos θ.
                assert!(
                    (size - speed * c).abs() < 1e-12 * speed,
                    "{size} vs {}",
                    speed * c
                );
                mean_cos += c / samples as f64;
            }
            println!("d = {D}: ⟨cos θ⟩ = {mean_cos:.4} (want {want:.4})");
            assert!((mean_cos - want).abs() < 0.01, "{mean_cos}");
        }
        check([0.3, -1.2, 0.5], 2.0 / 3.0);
        check([0.3, -1.2], PI / 4.0);
    }

    #[test]
    fn rejects_bad_scenes() {
        let mut p = params(0.9, 0.0);
        p.particles = 1;
        assert!(DsmcState::<2>::new(p, seeded(0)).is_err());
        let mut p = params(0.9, 0.0);
        p.density = f64::NAN;
        assert!(DsmcState::<2>::new(p, seeded(0)).is_err());
        assert!(DsmcState::<2>::new(params(1.5, 0.0), seeded(0)).is_err());
    }
}
