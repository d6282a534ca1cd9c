//! The collision rate and the collisions' normal relative velocity, against molecular chaos.
//!
//! A collision of particles i and j meets at a contact direction σ̂ (from i to j, σ = 1)
//! with the normal approach speed w = g·σ̂, where g is their relative velocity at contact.
//! In the sheared gas the partner sits at r + σ̂ and so moves with the mean flow faster by
//! a σ̂_y x̂: with G the peculiar relative velocity, w = G·σ̂ − a σ̂_x σ̂_y (MD's contacts and
//! the Enskog DSMC's alike; the Boltzmann DSMC, a point gas, has no offset). A collision
//! loses (1 − α²) w²/4 of kinetic energy, so the models' dissipation
//! (`Diagnostics::dissipated`) gives Σ w² over the collisions of an interval.
//!
//! *Molecular chaos* with a Gaussian velocity distribution of kinetic pressure tensor P
//! (m = 1): the two velocities at contact independent, the contact direction uniform
//! (the pair correlation at contact the same χ in every direction), so that G is Gaussian
//! of covariance 2P and, per direction, w is Gaussian of mean μ = −a σ̂_x σ̂_y and variance
//! s² = 2 σ̂·P·σ̂. Collisions at σ̂ come at the rate χ n E[w⁺], so
//!
//!   ν = χ n ∮ dσ̂ E[w⁺],   ⟨w²⟩_coll = ∮ dσ̂ E[w⁺³] / ∮ dσ̂ E[w⁺],
//!
//! ν per particle (each collision counted for both). Isotropic, P = T·1, without offset:
//! ν = χ Ω n (πT)^{1/2} (Ω = 2 disks, 4 spheres) and ⟨w²⟩_coll = 4T exactly. The offset
//! and the anisotropy of the sheared gas move both, by amounts [`chaos`] integrates; what
//! a model shows beyond them is non-Gaussian velocities (its fourth cumulants) or
//! correlations before collision (velocities correlated with each other or with the
//! contact direction, a pair correlation at contact other than χ or not isotropic).
//!
//! Samples come at the scene's sample times; each interval's collisions are weighted by
//! its own temperature (the mean of its ends), so the ratio to 4T is the collision-weighted
//! one and not biased by the energy's fluctuations (which change the rate). Errors are
//! jackknives over units (trajectories or blocks of one), as [`crate::parts`]'.

use crate::model::Sym3;
use crate::stats::{Estimate, jackknife_of};
use crate::theory::Dim;
use std::f64::consts::PI;

/// Directions of the quadrature: d = 2, angles; d = 3, cos θ × azimuths (midpoint rules,
/// the isotropic case exact, the sheared gas' to better than 10⁻⁶ against a finer grid).
const ANGLES_2D: usize = 720;
const POLAR_3D: usize = 256;
const AZIMUTH_3D: usize = 256;

/// What a scene's gas is, for its molecular-chaos reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gas {
    pub dim: Dim,
    pub particles: usize,
    /// Number density n (σ^{-d}).
    pub density: f64,
    /// The contact value χ the model collides with (1 for the Boltzmann gas).
    pub contact: f64,
    /// The mean-flow difference across a contact per σ̂_x σ̂_y: aσ for MD and the Enskog DSMC
    /// under shear, 0 for the Boltzmann DSMC.
    pub offset: f64,
    /// α; `None` where w² cannot be had from the dissipation (α = 1, or the TC model, which
    /// makes some collisions elastic).
    pub restitution: Option<f64>,
}

/// Why a sample or an estimate is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImpactsError {
    #[error("a sample holds a non-finite time, dissipation or pressure")]
    NonFinite,
    #[error("the collisions or the time went backwards between two samples")]
    Backwards,
    #[error("need at least 2 units (trajectories or blocks) for error bars, got {0}")]
    TooFewUnits(usize),
    #[error("no collisions in some units: nothing to average over")]
    NoCollisions,
}

/// The previous sample of the trajectory in progress.
#[derive(Clone, Copy, Debug)]
struct Last {
    time: f64,
    collisions: u64,
    dissipated: Option<f64>,
    temperature: f64,
}

/// One unit's sums over its intervals.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Sums {
    /// Σ Δt.
    span: f64,
    /// Σ ΔC (collisions, each of two particles).
    collisions: f64,
    /// Σ Δt T̄^{1/2}, T̄ the interval's mean temperature.
    root_time: f64,
    /// Σ ΔW, W = Σ_collisions w², over the intervals that have it.
    impacts: f64,
    /// Σ ΔC T̄ over the same intervals.
    weighted: f64,
    /// Intervals without the dissipation.
    missing: f64,
    samples: f64,
    /// Σ P over samples.
    pressure: Sym3,
}

impl Sums {
    fn add(&mut self, o: &Sums, sign: f64) {
        self.span += sign * o.span;
        self.collisions += sign * o.collisions;
        self.root_time += sign * o.root_time;
        self.impacts += sign * o.impacts;
        self.weighted += sign * o.weighted;
        self.missing += sign * o.missing;
        self.samples += sign * o.samples;
        for (s, p) in self.pressure.iter_mut().zip(o.pressure) {
            *s += sign * p;
        }
    }
}

/// The interval-by-interval record of a scene's collisions, unit by unit.
#[derive(Clone, Debug)]
pub struct Impacts {
    gas: Gas,
    units: Vec<Sums>,
    current: Sums,
    last: Option<Last>,
}

/// The estimates, each with its jackknife error over `units`.
#[derive(Clone, Debug)]
pub struct ImpactSplit {
    pub units: usize,
    /// Collisions per particle per unit time, 2 ΔC/(N Δt).
    pub rate: Estimate,
    /// The rate over molecular chaos' at the same temperature (χ n ∮ E[w⁺] with the mean
    /// P's shape, scaled by each interval's T^{1/2}).
    pub rate_over_chaos: Estimate,
    /// ⟨w²⟩ per collision over 4T (collision-weighted T); `None` without the dissipation.
    pub impact_over_4t: Option<Estimate>,
    /// Molecular chaos' ⟨w²⟩_coll/(4T) for a Gaussian of the mean kinetic P, with the
    /// offset.
    pub chaos_impact_over_4t: Estimate,
}

impl Impacts {
    pub fn new(gas: Gas) -> Impacts {
        Impacts {
            gas,
            units: Vec::new(),
            current: Sums::default(),
            last: None,
        }
    }

    /// One sample: the model's time, collisions, dissipation (`Diagnostics`) and kinetic
    /// pressure tensor over the density now.
    pub fn push(
        &mut self,
        time: f64,
        collisions: u64,
        dissipated: Option<f64>,
        pressure: &Sym3,
    ) -> Result<(), ImpactsError> {
        if !time.is_finite()
            || dissipated.is_some_and(|q| !q.is_finite())
            || pressure.iter().any(|p| !p.is_finite())
        {
            return Err(ImpactsError::NonFinite);
        }
        let d = self.gas.dim.f();
        let temperature = (pressure[0] + pressure[1] + pressure[2]) / d;
        if let Some(last) = self.last
            && (time < last.time || collisions < last.collisions)
        {
            return Err(ImpactsError::Backwards);
        }
        let now = Last {
            time,
            collisions,
            dissipated,
            temperature,
        };
        let c = &mut self.current;
        c.samples += 1.0;
        for (s, p) in c.pressure.iter_mut().zip(pressure) {
            *s += p;
        }
        if let Some(last) = self.last.replace(now) {
            let dt = time - last.time;
            let dc = (collisions - last.collisions) as f64;
            let mean_t = 0.5 * (temperature + last.temperature);
            c.span += dt;
            c.collisions += dc;
            c.root_time += dt * mean_t.max(0.0).sqrt();
            match (self.gas.restitution, dissipated, last.dissipated) {
                (Some(alpha), Some(q), Some(q0)) => {
                    c.impacts += 4.0 * (q - q0) / (1.0 - alpha * alpha);
                    c.weighted += dc * mean_t;
                }
                _ => c.missing += 1.0,
            }
        }
        Ok(())
    }

    /// Closes the current unit (a block or a trajectory); an empty one is dropped. The
    /// interval into a unit's first sample belongs to it.
    pub fn end_unit(&mut self) {
        if self.current.samples > 0.0 {
            self.units.push(self.current);
        }
        self.current = Sums::default();
    }

    /// The trajectory ended: the next sample starts no interval with this one's last.
    pub fn end_trajectory(&mut self) {
        self.end_unit();
        self.last = None;
    }

    fn point(&self, s: &Sums) -> Option<[f64; 4]> {
        if s.collisions <= 0.0 || s.span <= 0.0 || s.samples <= 0.0 {
            return None;
        }
        let g = &self.gas;
        let n = g.particles as f64;
        let rate = 2.0 * s.collisions / (n * s.span);
        let p = s.pressure.map(|x| x / s.samples);
        let t = (p[0] + p[1] + p[2]) / g.dim.f();
        let reference = chaos(g.dim, &p, g.offset);
        // The chaos rate scales as T^{1/2} at a fixed shape of P (the offset's share, small,
        // taken at the mean T): its time average is that of T^{1/2}.
        let chaos_rate = g.contact * g.density * reference.rate / t.sqrt() * s.root_time / s.span;
        let impact = if s.missing == 0.0 && s.weighted > 0.0 {
            s.impacts / (4.0 * s.weighted)
        } else {
            f64::NAN
        };
        Some([
            rate,
            rate / chaos_rate,
            impact,
            reference.impact / (4.0 * t),
        ])
    }

    /// The estimates over the closed units.
    pub fn split(&self) -> Result<ImpactSplit, ImpactsError> {
        if self.units.len() < 2 {
            return Err(ImpactsError::TooFewUnits(self.units.len()));
        }
        let mut all = Sums::default();
        self.units.iter().for_each(|u| all.add(u, 1.0));
        let full = self.point(&all).ok_or(ImpactsError::NoCollisions)?;
        let loo = self
            .units
            .iter()
            .map(|u| {
                let mut rest = all;
                rest.add(u, -1.0);
                self.point(&rest).ok_or(ImpactsError::NoCollisions)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let jack = |k: usize| {
            let vals: Vec<f64> = loo.iter().map(|p| p[k]).collect();
            jackknife_of(full[k], &vals)
        };
        Ok(ImpactSplit {
            units: self.units.len(),
            rate: jack(0),
            rate_over_chaos: jack(1),
            impact_over_4t: (all.missing == 0.0 && full[2].is_finite()).then(|| jack(2)),
            chaos_impact_over_4t: jack(3),
        })
    }
}

/// Molecular chaos' collisions in a Gaussian gas (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chaos {
    /// ∮ dσ̂ E[w⁺]: the rate per particle over χ n.
    pub rate: f64,
    /// ⟨w²⟩ per collision.
    pub impact: f64,
}

/// ∮ dσ̂ E[w⁺] and ∮ dσ̂ E[w⁺³]/∮ dσ̂ E[w⁺] for w Gaussian of mean −offset σ̂_x σ̂_y and
/// variance 2 σ̂·P·σ̂, P the kinetic pressure tensor over the density (xx, yy, zz, xy, xz,
/// yz).
pub fn chaos(dim: Dim, p: &Sym3, offset: f64) -> Chaos {
    let (mut one, mut three) = (0.0, 0.0);
    let mut add = |n: [f64; 3], weight: f64| {
        let q = p[0] * n[0] * n[0]
            + p[1] * n[1] * n[1]
            + p[2] * n[2] * n[2]
            + 2.0 * (p[3] * n[0] * n[1] + p[4] * n[0] * n[2] + p[5] * n[1] * n[2]);
        let s = (2.0 * q).max(0.0).sqrt();
        let mu = -offset * n[0] * n[1];
        let (m1, m3) = positive_moments(mu, s);
        one += weight * m1;
        three += weight * m3;
    };
    match dim {
        Dim::Two => {
            let h = 2.0 * PI / ANGLES_2D as f64;
            for k in 0..ANGLES_2D {
                let (s, c) = ((k as f64 + 0.5) * h).sin_cos();
                add([c, s, 0.0], h);
            }
        }
        Dim::Three => {
            let (hu, hp) = (2.0 / POLAR_3D as f64, 2.0 * PI / AZIMUTH_3D as f64);
            for i in 0..POLAR_3D {
                let u = -1.0 + (i as f64 + 0.5) * hu;
                let r = (1.0 - u * u).sqrt();
                for k in 0..AZIMUTH_3D {
                    let (s, c) = ((k as f64 + 0.5) * hp).sin_cos();
                    add([r * c, r * s, u], hu * hp);
                }
            }
        }
    }
    Chaos {
        rate: one,
        impact: three / one,
    }
}

/// E[x⁺] and E[x⁺³] for x Gaussian of mean μ and standard deviation s ≥ 0.
fn positive_moments(mu: f64, s: f64) -> (f64, f64) {
    if s == 0.0 {
        let x = mu.max(0.0);
        return (x, x * x * x);
    }
    let z = mu / s;
    let density = (-0.5 * z * z).exp() / (2.0 * PI).sqrt();
    let cumulative = 0.5 * erfc(-z / std::f64::consts::SQRT_2);
    let m1 = mu * cumulative + s * density;
    let m3 = (mu * mu * mu + 3.0 * mu * s * s) * cumulative + (mu * mu + 2.0 * s * s) * s * density;
    (m1, m3)
}

/// The complementary error function, to a relative error below 1.2 × 10⁻⁷ (Numerical
/// Recipes' Chebyshev fit): ample beside the statistical errors it is compared with.
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dsmc::{Dsmc, DsmcParams};
    use crate::md::{Md, MdParams};
    use crate::model::Model;
    use crate::rng::seeded;
    use rand::RngExt;
    use rand_distr::{Distribution, StandardNormal};

    use crate::stats::assert_within as within;

    #[test]
    fn the_isotropic_gaussian_gas_collides_at_boltzmann_s_rate_with_4t() {
        for (dim, omega) in [(Dim::Two, 2.0), (Dim::Three, 4.0)] {
            let t = 1.7;
            let d = dim.get();
            let p = [t, t, if d == 3 { t } else { 0.0 }, 0.0, 0.0, 0.0];
            let c = chaos(dim, &p, 0.0);
            let rate = omega * (PI * t).sqrt();
            println!(
                "d = {d}: rate {} (want {rate}), ⟨w²⟩/4T {}",
                c.rate,
                c.impact / (4.0 * t)
            );
            assert!((c.rate / rate - 1.0).abs() < 1e-6);
            assert!((c.impact / (4.0 * t) - 1.0).abs() < 1e-6);
        }
    }

    /// The quadrature against a Monte Carlo of its definition: Gaussian relative velocities
    /// of covariance 2P (a sheared gas' anisotropic P), uniform directions, the offset,
    /// each approaching pair weighted by w. 4 × 10⁵ draws: ⟨w²⟩ known to about 0.3%.
    #[test]
    fn the_chaos_reference_is_its_own_monte_carlo() {
        let p = [1.25, 0.8, 0.95, -0.3, 0.0, 0.0];
        let offset = 0.6;
        for dim in [Dim::Two, Dim::Three] {
            let d = dim.get();
            let mut p = p;
            if d == 2 {
                p[2] = 0.0;
            }
            let c = chaos(dim, &p, offset);
            // G = L ξ with L L^T = 2P (Cholesky of the xy block; z independent).
            let (a, b, e) = (2.0 * p[0], 2.0 * p[3], 2.0 * p[1]);
            let l11 = a.sqrt();
            let l21 = b / l11;
            let l22 = (e - l21 * l21).sqrt();
            let l33 = (2.0 * p[2]).sqrt();
            let mut rng = seeded(11);
            let draws = 400_000;
            // Sums of w⁺^k, k = 1..6 (index k − 1).
            let mut m = [0.0f64; 6];
            for _ in 0..draws {
                let x: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
                let g = [l11 * x[0], l21 * x[0] + l22 * x[1], l33 * x[2]];
                let n = if d == 2 {
                    let (s, c) = (2.0 * PI * rng.random::<f64>()).sin_cos();
                    [c, s, 0.0]
                } else {
                    let u = 2.0 * rng.random::<f64>() - 1.0;
                    let r = (1.0 - u * u).sqrt();
                    let (s, c) = (2.0 * PI * rng.random::<f64>()).sin_cos();
                    [r * c, r * s, u]
                };
                let w = g[0] * n[0] + g[1] * n[1] + g[2] * n[2] - offset * n[0] * n[1];
                if w > 0.0 {
                    (0..6).for_each(|k| m[k] += w.powi(k as i32 + 1));
                }
            }
            let m = m.map(|x| x / draws as f64);
            let area = if d == 2 { 2.0 * PI } else { 4.0 * PI };
            let rate = area * m[0];
            let rate_err = area * ((m[1] - m[0] * m[0]) / draws as f64).sqrt();
            // The ratio A/B of means of w⁺³ and w⁺: the variance of w⁺³ − R w⁺ over B².
            let impact = m[2] / m[0];
            let resid = m[5] - 2.0 * impact * m[3] + impact * impact * m[1];
            let err = (resid / draws as f64).sqrt() / m[0];
            println!(
                "d = {d}: rate {:.5} (Monte Carlo {rate:.5} ± {rate_err:.5}), ⟨w²⟩ {:.5} ({impact:.5} ± {err:.5})",
                c.rate, c.impact
            );
            assert!((c.rate - rate).abs() < 4.0 * rate_err);
            assert!((c.impact - impact).abs() < 4.0 * err);
        }
    }

    /// Samples every `every` time units of a cooling trajectory into `units` units.
    fn sample(
        m: &mut dyn Model,
        gas: Gas,
        start: f64,
        every: f64,
        units: usize,
        per: usize,
    ) -> ImpactSplit {
        let mut imp = Impacts::new(gas);
        m.advance_to(start).unwrap();
        let mut t = start;
        for _ in 0..units {
            for _ in 0..per {
                let d = m.diagnostics();
                imp.push(t, d.collisions, d.dissipated, &d.pressure_over_density)
                    .unwrap();
                t += every;
                m.advance_to(t).unwrap();
            }
            imp.end_unit();
        }
        imp.split().unwrap()
    }

    /// Nearly elastic gases without shear (α = 0.999, cooling by 0.1% a collision per
    /// particle): the velocities stay Maxwellian and, as in elastic equilibrium, those of a
    /// pair about to collide are independent, so ⟨w²⟩ = 4T and the rate is χ's. The dilute
    /// Boltzmann DSMC, the Enskog DSMC at φ = 0.1 and MD at φ = 0.01 (Henderson's χ = 1.015).
    #[test]
    fn nearly_elastic_gases_collide_by_molecular_chaos() {
        let alpha = 0.999;
        for (enskog, density) in [(false, 0.02), (true, 0.127)] {
            let p = DsmcParams {
                particles: 400,
                density,
                restitution: alpha,
                shear_rate: 0.0,
                anti_drag: 0.0,
                temperature: 1.0,
                enskog,
            };
            let mut m = Dsmc::new(Dim::Two, p, seeded(21)).unwrap();
            let contact = if enskog {
                crate::theory::contact_value(Dim::Two, density)
            } else {
                1.0
            };
            let gas = Gas {
                dim: Dim::Two,
                particles: 400,
                density,
                contact,
                offset: 0.0,
                restitution: Some(alpha),
            };
            // About half a collision per particle a sample, 250 a trajectory.
            let every = 0.5 / (2.0 * contact * density * PI.sqrt());
            let s = sample(&mut m, gas, 10.0 * every, every, 25, 20);
            let what = if enskog { "Enskog" } else { "Boltzmann" };
            within(
                s.impact_over_4t.as_ref().unwrap(),
                1.0,
                &format!("{what} ⟨w²⟩/4T"),
            );
            within(&s.rate_over_chaos, 1.0, &format!("{what} rate over chaos"));
            within(
                &s.chaos_impact_over_4t,
                1.0,
                &format!("{what} chaos ⟨w²⟩/4T"),
            );
        }
        let density = 0.0127;
        let mut md = Md::new(
            Dim::Two,
            MdParams {
                particles: 400,
                density,
                restitution: alpha,
                shear_rate: 0.0,
                temperature: 1.0,
                tc: 0.0,
                anti_drag: 0.0,
            },
            seeded(22),
        )
        .unwrap();
        let contact = crate::theory::contact_value(Dim::Two, density);
        let gas = Gas {
            dim: Dim::Two,
            particles: 400,
            density,
            contact,
            offset: 0.0,
            restitution: Some(alpha),
        };
        let every = 0.5 / (2.0 * contact * density * PI.sqrt());
        // 20 collisions per particle for the positions to forget their lattice.
        let s = sample(&mut md, gas, 40.0 * every, every, 25, 20);
        within(s.impact_over_4t.as_ref().unwrap(), 1.0, "MD ⟨w²⟩/4T");
        within(&s.rate_over_chaos, 1.0, "MD rate over chaos");
    }

    #[test]
    fn bad_samples_are_refused_and_missing_dissipation_leaves_no_impact() {
        let gas = Gas {
            dim: Dim::Two,
            particles: 10,
            density: 0.1,
            contact: 1.0,
            offset: 0.0,
            restitution: Some(0.9),
        };
        let p = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let mut imp = Impacts::new(gas);
        assert_eq!(
            imp.push(f64::NAN, 0, Some(0.0), &p),
            Err(ImpactsError::NonFinite)
        );
        imp.push(1.0, 5, Some(0.0), &p).unwrap();
        assert_eq!(
            imp.push(0.5, 6, Some(0.1), &p),
            Err(ImpactsError::Backwards)
        );
        let mut imp = Impacts::new(gas);
        for k in 0..4 {
            imp.push(k as f64, 10 * k, None, &p).unwrap();
            imp.end_unit();
        }
        let s = imp.split().unwrap();
        assert!(s.impact_over_4t.is_none());
        assert!(s.rate.value > 0.0);
        let mut one = Impacts::new(gas);
        one.push(0.0, 0, Some(0.0), &p).unwrap();
        one.end_trajectory();
        assert_eq!(one.split().unwrap_err(), ImpactsError::TooFewUnits(1));
    }
}
