//! The paper's Langevin equation for the total internal energy, Eq. (3.2), integrated exactly.
//!
//! dε/ds = −ζ̄0 ε + R̄(s) + S̄(s), with
//! - R̄ the pressure-tensor noise: Gaussian, coloured, ⟨R̄(s)R̄(s')⟩ = A e^{−κ|s−s'|},
//!   A = ζ̄0 (1+a₂)/(N d η̄), κ = |λ̄₄| (Eqs. 3.9, 3.11): an Ornstein–Uhlenbeck process;
//! - S̄ the intrinsic noise: white, ⟨S̄(s)S̄(s')⟩ = D δ(s−s'), D = 4 ζ̄0 a₃₃/N (Eq. 3.14).
//!
//! The pair (ε, R̄) is a linear Gaussian process, so its transition over any step h is known
//! in closed form: the step size adds no bias. Its stationary N⟨ε²⟩ is the untruncated
//! Eq. (4.5), and its correlation decays at ζ̄0 at long times (with a faster e^{−κs} part
//! that rounds the top of C*(s)).

use crate::model::{Diagnostics, Model, ModelError, TimeUnit, check_forward};
use crate::rng::TrajectoryRng;
use crate::theory::{Dim, Prediction};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Coefficients of the Langevin equation for one (α, d, N).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LangevinParams {
    pub dim: Dim,
    /// ζ̄0: relaxation rate of ε.
    pub gamma: f64,
    /// |λ̄₄|: relaxation rate of the coloured noise.
    pub kappa: f64,
    /// Variance of the coloured noise.
    pub colour_variance: f64,
    /// Intensity of the white noise.
    pub white_intensity: f64,
}

impl LangevinParams {
    pub fn new(alpha: f64, dim: Dim, particles: u64) -> Result<LangevinParams, ModelError> {
        let p = Prediction::new(alpha, dim).map_err(|e| ModelError::InvalidScene(e.to_string()))?;
        if alpha >= 1.0 {
            return Err(ModelError::InvalidScene(
                "the Langevin model needs α < 1: at α = 1 the energy does not relax (ζ̄0 = 0)"
                    .into(),
            ));
        }
        if particles == 0 {
            return Err(ModelError::InvalidScene(
                "the number of particles must be positive".into(),
            ));
        }
        let n = particles as f64;
        Ok(LangevinParams {
            dim,
            gamma: p.zeta0_bar,
            kappa: -p.lambda4_bar,
            colour_variance: p.zeta0_bar * (1.0 + p.a2) / (n * dim.f() * p.eta_bar),
            white_intensity: 4.0 * p.zeta0_bar * p.a33 / n,
        })
    }

    /// Exact stationary ⟨ε²⟩: A/(γ(γ+κ)) + D/(2γ).
    pub fn variance(&self) -> f64 {
        let (g, k) = (self.gamma, self.kappa);
        self.colour_variance / (g * (g + k)) + self.white_intensity / (2.0 * g)
    }

    /// Exact stationary ⟨ε(s)ε(0)⟩/⟨ε²⟩.
    pub fn correlation(&self, s: f64) -> f64 {
        let (g, k) = (self.gamma, self.kappa);
        let cross = self.colour_variance / (g + k);
        let v = self.variance();
        ((-g * s).exp() * v + cross * ((-g * s).exp() - (-k * s).exp()) / (k - g)) / v
    }

    /// Stationary covariance of (ε, R̄).
    fn stationary(&self) -> [f64; 3] {
        let a = self.colour_variance;
        [self.variance(), a / (self.gamma + self.kappa), a]
    }

    /// Transition over a step h: the propagator and the Cholesky factor of the noise covariance.
    fn transition(&self, h: f64) -> Transition {
        let (g, k) = (self.gamma, self.kappa);
        // ∫₀^h e^{−cu} du, accurate for small c h.
        let e = |c: f64| if c == 0.0 { h } else { -(-c * h).exp_m1() / c };
        let q = 2.0 * k * self.colour_variance;
        let d = self.white_intensity;
        let s11 =
            d * e(2.0 * g) + q / ((k - g) * (k - g)) * (e(2.0 * g) - 2.0 * e(g + k) + e(2.0 * k));
        let s12 = q / (k - g) * (e(g + k) - e(2.0 * k));
        let s22 = q * e(2.0 * k);
        let chol = cholesky([s11, s12, s22]);
        Transition {
            h,
            decay_eps: (-g * h).exp(),
            coupling: ((-g * h).exp() - (-k * h).exp()) / (k - g),
            decay_r: (-k * h).exp(),
            chol,
        }
    }
}

/// Lower Cholesky factor (l11, l21, l22) of a 2×2 covariance (s11, s12, s22).
fn cholesky([s11, s12, s22]: [f64; 3]) -> [f64; 3] {
    let l11 = s11.max(0.0).sqrt();
    let l21 = if l11 > 0.0 { s12 / l11 } else { 0.0 };
    let l22 = (s22 - l21 * l21).max(0.0).sqrt();
    [l11, l21, l22]
}

#[derive(Clone, Copy, Debug)]
struct Transition {
    h: f64,
    decay_eps: f64,
    coupling: f64,
    decay_r: f64,
    chol: [f64; 3],
}

/// One trajectory of the Langevin model. Time is the paper's s.
#[derive(Clone, Debug)]
pub struct Langevin {
    params: LangevinParams,
    rng: TrajectoryRng,
    s: f64,
    eps: f64,
    noise: f64,
    steps: u64,
    last: Option<Transition>,
}

impl Langevin {
    /// Starts from a draw of the stationary distribution, so no warm-up is needed.
    pub fn new(params: LangevinParams, mut rng: TrajectoryRng) -> Langevin {
        let [l11, l21, l22] = cholesky(params.stationary());
        let (z1, z2) = (normal(&mut rng), normal(&mut rng));
        Langevin {
            params,
            rng,
            s: 0.0,
            eps: l11 * z1,
            noise: l21 * z1 + l22 * z2,
            steps: 0,
            last: None,
        }
    }

    pub fn params(&self) -> &LangevinParams {
        &self.params
    }

    /// ε(s), the relative deviation of the total energy.
    pub fn epsilon(&self) -> f64 {
        self.eps
    }

    /// Advances by h with the exact transition (cached for repeated step sizes).
    pub fn step(&mut self, h: f64) {
        let t = match self.last {
            Some(t) if t.h == h => t,
            _ => {
                let t = self.params.transition(h);
                self.last = Some(t);
                t
            }
        };
        let (z1, z2) = (normal(&mut self.rng), normal(&mut self.rng));
        let [l11, l21, l22] = t.chol;
        let eps = t.decay_eps * self.eps + t.coupling * self.noise + l11 * z1;
        self.noise = t.decay_r * self.noise + l21 * z1 + l22 * z2;
        self.eps = eps;
        self.s += h;
        self.steps += 1;
    }
}

fn normal(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

impl Model for Langevin {
    fn save(&self) -> Vec<u8> {
        crate::state::save(self)
    }

    fn time(&self) -> f64 {
        self.s
    }

    fn advance_to(&mut self, t: f64) -> Result<(), ModelError> {
        check_forward(self.s, t)?;
        if t > self.s {
            self.step(t - self.s);
        }
        if !self.eps.is_finite() {
            return Err(ModelError::NonFinite {
                time: self.s,
                what: "ε".into(),
            });
        }
        Ok(())
    }

    /// (d/2)(1 + ε): the energy per particle at unit steady temperature.
    fn energy_per_particle(&self) -> f64 {
        self.params.dim.f() / 2.0 * (1.0 + self.eps)
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics {
            collisions: self.steps,
            events: self.steps,
            ..Diagnostics::default()
        }
    }

    fn time_unit(&self) -> TimeUnit {
        TimeUnit::Reduced
    }
}

crate::state_struct!(LangevinParams {
    dim,
    gamma,
    kappa,
    colour_variance,
    white_intensity
});
crate::state_struct!(Transition {
    h,
    decay_eps,
    coupling,
    decay_r,
    chol
});
crate::state_struct!(Langevin {
    params,
    rng,
    s,
    eps,
    noise,
    steps,
    last
});
#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    #[test]
    fn variance_is_untruncated_eq_4_5() {
        for alpha in [0.7, 0.9, 0.99] {
            let p = LangevinParams::new(alpha, Dim::Two, 1).unwrap();
            let theory = Prediction::new(alpha, Dim::Two).unwrap().n_eps2_untruncated;
            assert!(
                (p.variance() - theory).abs() < 1e-13 * theory,
                "{} vs {theory}",
                p.variance()
            );
        }
    }

    #[test]
    fn transition_preserves_stationary_covariance() {
        // Σ_stat = Φ Σ_stat Φᵀ + Σ(h) for any h: the update is exact, not an approximation.
        let p = LangevinParams::new(0.8, Dim::Three, 10).unwrap();
        let [v, c, a] = p.stationary();
        for h in [1e-3, 0.1, 1.0, 10.0] {
            let t = p.transition(h);
            let [l11, l21, l22] = t.chol;
            let (s11, s12, s22) = (l11 * l11, l11 * l21, l21 * l21 + l22 * l22);
            let (f11, f12, f22) = (t.decay_eps, t.coupling, t.decay_r);
            let v2 = f11 * f11 * v + 2.0 * f11 * f12 * c + f12 * f12 * a + s11;
            let c2 = f11 * f22 * c + f12 * f22 * a + s12;
            let a2 = f22 * f22 * a + s22;
            for (x, y) in [(v, v2), (c, c2), (a, a2)] {
                assert!((x - y).abs() < 1e-12 * v, "h={h}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn rejects_elastic_and_empty() {
        assert!(LangevinParams::new(1.0, Dim::Two, 100).is_err());
        assert!(LangevinParams::new(0.9, Dim::Two, 0).is_err());
        assert!(LangevinParams::new(1.2, Dim::Two, 100).is_err());
    }

    #[test]
    fn deterministic_for_a_seed() {
        let p = LangevinParams::new(0.9, Dim::Two, 2000).unwrap();
        let run = || {
            let mut m = Langevin::new(p, seeded(7));
            for _ in 0..100 {
                m.step(0.05);
            }
            m.epsilon()
        };
        assert_eq!(run().to_bits(), run().to_bits());
    }
}
