//! N⟨ε²⟩ split exactly into one particle's part and the particles' correlations.
//!
//! With e_i = ½|V_i|² the peculiar energy of particle i, Ē = Σ e_i/N and ē = ⟨Ē⟩,
//!
//!   N⟨ε²⟩ = N(⟨Ē²⟩ − ē²)/ē² = [⟨e_i²⟩ − ē²]/ē² + (1/(N ē²)) Σ_{i≠j} (⟨e_i e_j⟩ − ē²),
//!
//! the *self* part (a one-particle moment, ⟨·⟩ over particles and samples) and the *distinct*
//! part (energy correlations between particles), the difference of the two others. The self
//! part is itself the Gaussian part of the mean kinetic pressure tensor P (per particle,
//! m = 1), 2 tr(P²)/(tr P)² — what a Gaussian velocity distribution of covariance P would
//! give, 2/d if isotropic — plus what the fourth cumulants add, the *cumulant* part
//! ((d + 2)a₂/d in an isotropic gas). A one-particle kinetic theory can get the self part
//! right; the distinct part is what collisions correlate.
//!
//! Samples are gathered in units (trajectories, or blocks of one); every part is a smooth
//! function of the units' pooled means, so its error is the jackknife over units, as the
//! summary's N⟨ε²⟩ (`stats::Ensemble`).

use crate::model::Sym3;
use crate::stats::{Estimate, jackknife_of};

/// Why a sample or an estimate is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PartsError {
    #[error("a sample holds {got} particle energies where the gas has {want}")]
    WrongCount { want: usize, got: usize },
    #[error("a sample holds a non-finite energy or pressure")]
    NonFinite,
    #[error("need at least 2 units (trajectories or blocks) for error bars, got {0}")]
    TooFewUnits(usize),
    #[error("the mean energy is not positive: nothing to normalise by")]
    NoEnergy,
}

/// Pooled sums of one unit's samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Sums {
    samples: f64,
    /// Σ Ē.
    mean: f64,
    /// Σ Ē².
    mean2: f64,
    /// Σ (Σ_i e_i²/N).
    one2: f64,
    /// Σ P (xx, yy, zz, xy, xz, yz).
    pressure: Sym3,
}

impl Sums {
    fn add(&mut self, o: &Sums, sign: f64) {
        self.samples += sign * o.samples;
        self.mean += sign * o.mean;
        self.mean2 += sign * o.mean2;
        self.one2 += sign * o.one2;
        for (sum, p) in self.pressure.iter_mut().zip(o.pressure) {
            *sum += sign * p;
        }
    }

    fn point(&self, particles: f64) -> Option<[f64; 5]> {
        let n = self.samples;
        let e = self.mean / n;
        if e.is_nan() || e <= 0.0 {
            return None;
        }
        let total = particles * (self.mean2 / n - e * e) / (e * e);
        let one = (self.one2 / n - e * e) / (e * e);
        let p = self.pressure.map(|x| x / n);
        let trace = p[0] + p[1] + p[2];
        let square = p[0] * p[0]
            + p[1] * p[1]
            + p[2] * p[2]
            + 2.0 * (p[3] * p[3] + p[4] * p[4] + p[5] * p[5]);
        let gaussian = 2.0 * square / (trace * trace);
        Some([e, total, one, total - one, gaussian])
    }
}

/// The samples of a trajectory's (or an ensemble's) particle energies, unit by unit.
#[derive(Clone, Debug)]
pub struct Parts {
    particles: usize,
    units: Vec<Sums>,
    current: Sums,
}

/// The split of N⟨ε²⟩, each part with its jackknife error over `units`.
#[derive(Clone, Debug)]
pub struct Split {
    pub units: usize,
    pub samples: u64,
    /// ē = ⟨E⟩/N.
    pub mean_energy: Estimate,
    /// N⟨ε²⟩ = N(⟨Ē²⟩ − ē²)/ē².
    pub n_eps2: Estimate,
    /// [⟨e_i²⟩ − ē²]/ē².
    pub self_part: Estimate,
    /// N⟨ε²⟩ − self.
    pub distinct: Estimate,
    /// 2 tr(P²)/(tr P)² of the mean kinetic pressure tensor.
    pub gaussian: Estimate,
    /// self − Gaussian: the fourth cumulants' share.
    pub cumulant: Estimate,
}

impl Parts {
    pub fn new(particles: usize) -> Parts {
        Parts {
            particles,
            units: Vec::new(),
            current: Sums::default(),
        }
    }

    /// One sample: every particle's peculiar energy and the kinetic pressure tensor over the
    /// density (`Diagnostics::pressure_over_density`) at the same time.
    pub fn push(&mut self, energies: &[f64], pressure: &Sym3) -> Result<(), PartsError> {
        if energies.len() != self.particles {
            return Err(PartsError::WrongCount {
                want: self.particles,
                got: energies.len(),
            });
        }
        let n = self.particles as f64;
        let (mut s1, mut s2) = (0.0, 0.0);
        for &e in energies {
            s1 += e;
            s2 += e * e;
        }
        let (mean, one2) = (s1 / n, s2 / n);
        if !mean.is_finite() || !one2.is_finite() || pressure.iter().any(|p| !p.is_finite()) {
            return Err(PartsError::NonFinite);
        }
        let c = &mut self.current;
        c.samples += 1.0;
        c.mean += mean;
        c.mean2 += mean * mean;
        c.one2 += one2;
        for (sum, p) in c.pressure.iter_mut().zip(pressure) {
            *sum += p;
        }
        Ok(())
    }

    /// Closes the current unit (a trajectory or a block); an empty one is dropped.
    pub fn end_unit(&mut self) {
        if self.current.samples > 0.0 {
            self.units.push(self.current);
        }
        self.current = Sums::default();
    }

    /// The split over the closed units.
    pub fn split(&self) -> Result<Split, PartsError> {
        if self.units.len() < 2 {
            return Err(PartsError::TooFewUnits(self.units.len()));
        }
        let mut all = Sums::default();
        self.units.iter().for_each(|u| all.add(u, 1.0));
        let n = self.particles as f64;
        let full = all.point(n).ok_or(PartsError::NoEnergy)?;
        let loo = self
            .units
            .iter()
            .map(|u| {
                let mut rest = all;
                rest.add(u, -1.0);
                rest.point(n).ok_or(PartsError::NoEnergy)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let jack = |k: usize| {
            let vals: Vec<f64> = loo.iter().map(|p| p[k]).collect();
            jackknife_of(full[k], &vals)
        };
        let cumulant = {
            let vals: Vec<f64> = loo.iter().map(|p| p[2] - p[4]).collect();
            jackknife_of(full[2] - full[4], &vals)
        };
        Ok(Split {
            units: self.units.len(),
            samples: all.samples as u64,
            mean_energy: jack(0),
            n_eps2: jack(1),
            self_part: jack(2),
            distinct: jack(3),
            gaussian: jack(4),
            cumulant,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dsmc::{Dsmc, DsmcParams};
    use crate::md::{Md, MdParams};
    use crate::model::Model;
    use crate::rng::seeded;
    use crate::scene::{ModelKind, cooling_anti_drag};
    use crate::theory::{Dim, a2};
    use rand_distr::{Distribution, StandardNormal};

    use crate::stats::assert_within as within;

    /// Independent Maxwellian velocities: one particle's variance is 2/d, nothing is
    /// correlated, and N⟨ε²⟩ is the self part alone.
    #[test]
    fn a_maxwellian_sample_has_the_ideal_self_part_and_no_distinct_part() {
        for d in [2usize, 3] {
            let mut rng = seeded(40 + d as u64);
            let n = 200;
            let mut parts = Parts::new(n);
            for _unit in 0..20 {
                for _ in 0..100 {
                    let v: Vec<Vec<f64>> = (0..n)
                        .map(|_| (0..d).map(|_| StandardNormal.sample(&mut rng)).collect())
                        .collect();
                    let e: Vec<f64> = v
                        .iter()
                        .map(|v| 0.5 * v.iter().map(|x: &f64| x * x).sum::<f64>())
                        .collect();
                    let mut p = [0.0; 6];
                    for v in &v {
                        p[0] += v[0] * v[0] / n as f64;
                        p[1] += v[1] * v[1] / n as f64;
                        if d == 3 {
                            p[2] += v[2] * v[2] / n as f64;
                        }
                        p[3] += v[0] * v[1] / n as f64;
                    }
                    parts.push(&e, &p).unwrap();
                }
                parts.end_unit();
            }
            let s = parts.split().unwrap();
            let ideal = 2.0 / d as f64;
            within(&s.self_part, ideal, &format!("d = {d} self"));
            within(&s.n_eps2, ideal, &format!("d = {d} N⟨ε²⟩"));
            within(&s.distinct, 0.0, &format!("d = {d} distinct"));
            within(&s.gaussian, ideal, &format!("d = {d} Gaussian"));
            within(&s.cumulant, 0.0, &format!("d = {d} cumulant"));
        }
    }

    /// The homogeneous cooling state held steady by the anti-drag: its self part is
    /// 2/d + (d + 2)a₂/d, the Gaussian part 2/d, and the energies average to the model's
    /// E/N mid-window. α = 0.5, where the cumulant is 20σ from 0; a₂ there is the first
    /// Sonine approximation's, which this seed finds 9% above the gas' own (2.3σ: the
    /// tolerance holds the approximation's error, not only the noise).
    #[test]
    fn the_cooling_dsmc_gas_has_the_sonine_self_part() {
        let (alpha, d, n) = (0.5, Dim::Two, 400);
        let b = cooling_anti_drag(ModelKind::Dsmc, d, alpha, 0.02, 1.0);
        let p = DsmcParams {
            particles: n,
            density: 0.02,
            restitution: alpha,
            shear_rate: 0.0,
            anti_drag: b,
            temperature: 1.0,
            enskog: false,
        };
        let mut m = Dsmc::new(d, p, seeded(7)).unwrap();
        // One collision per particle takes about 14 time units at n = 0.02, T = 1.
        m.advance_to(300.0).unwrap();
        let mut parts = Parts::new(n);
        let mut t = 300.0;
        for _unit in 0..24 {
            for _ in 0..40 {
                t += 13.7;
                m.advance_to(t).unwrap();
                let e = m.peculiar_energies().unwrap();
                let mean = e.iter().sum::<f64>() / n as f64;
                let direct = m.energy_per_particle();
                assert!((mean - direct).abs() < 1e-9 * direct, "{mean} vs {direct}");
                parts
                    .push(&e, &m.diagnostics().pressure_over_density)
                    .unwrap();
            }
            parts.end_unit();
        }
        let s = parts.split().unwrap();
        within(&s.self_part, 1.0 + 2.0 * a2(alpha, d), "self");
        within(&s.gaussian, 1.0, "Gaussian");
        within(&s.cumulant, 2.0 * a2(alpha, d), "cumulant");
        assert!(
            s.self_part.sigmas_from(1.0) > 5.0,
            "the cumulant is not resolved: {:?}",
            s.self_part
        );
    }

    /// Between re-basings the DSMC stores velocities of an earlier time; in the sheared
    /// gas with anti-drag the energies handed out must be those of now, and MD's too.
    #[test]
    fn peculiar_energies_average_to_the_energy_now() {
        let mut dsmc = Dsmc::new(
            Dim::Three,
            DsmcParams {
                particles: 300,
                density: 0.05,
                restitution: 0.8,
                shear_rate: 0.05,
                anti_drag: 0.01,
                temperature: 1.0,
                enskog: true,
            },
            seeded(3),
        )
        .unwrap();
        let mut md = Md::new(
            Dim::Two,
            MdParams {
                particles: 200,
                density: 0.1,
                restitution: 0.9,
                shear_rate: 0.05,
                temperature: 1.0,
                tc: 0.0,
                anti_drag: 0.0,
            },
            seeded(4),
        )
        .unwrap();
        for t in [0.37, 3.1, 17.3, 40.9] {
            for m in [&mut dsmc as &mut dyn Model, &mut md] {
                m.advance_to(t).unwrap();
                let e = m.peculiar_energies().unwrap();
                let mean = e.iter().sum::<f64>() / e.len() as f64;
                let direct = m.energy_per_particle();
                assert!(
                    (mean - direct).abs() < 1e-9 * direct,
                    "t = {t}: {mean} vs {direct}"
                );
            }
        }
    }

    #[test]
    fn bad_samples_are_refused() {
        let mut parts = Parts::new(3);
        let p = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(
            parts.push(&[1.0, 2.0], &p),
            Err(PartsError::WrongCount { want: 3, got: 2 })
        );
        assert_eq!(
            parts.push(&[1.0, f64::NAN, 2.0], &p),
            Err(PartsError::NonFinite)
        );
        parts.push(&[1.0, 2.0, 3.0], &p).unwrap();
        parts.end_unit();
        assert_eq!(parts.split().unwrap_err(), PartsError::TooFewUnits(1));
    }
}
