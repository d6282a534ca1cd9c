//! Grad's moment equations for the pressure tensor of the dilute sheared gas, and their
//! relaxation about the steady shear state.
//!
//! dP_ij/dt + a_ik P_kj + a_jk P_ik = −ν(p) [ζ* p δ_ij + ν₁* (P_ij − p δ_ij)],  ν ∝ p^{1/2}
//! (a_ij = a δ_ix δ_jy, density fixed). Its steady state gives Grad's normal stresses and
//! generalized viscosity; the slowest eigenvalue of its Jacobian there is the rate at which
//! an energy fluctuation relaxes, a better prediction than ζ̄0 once α is not close to 1.
//!
//! Time is in units of 1/ν_ss and pressure in units of p_ss, so ν(p) = p^{1/2}; the
//! reduced shear rate is a* = a/ν_ss with a*² = d ζ*/(2 η*_G).

use super::{Dim, TheoryError, cooling_rate_star, nu1_star, rate_factor, viscosity_grad_star};
use faer::Mat;

/// Steady pressure tensor over p in Grad's closure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradStresses {
    /// a* = a η0/p.
    pub shear_rate: f64,
    /// P_xx/p = 1 + (d−1) ζ*/ν₁*.
    pub p_xx: f64,
    /// P_yy/p = P_zz/p = 1 − ζ*/ν₁*.
    pub p_yy: f64,
    /// P_xy/p = −η*_G a*.
    pub p_xy: f64,
}

impl GradStresses {
    pub fn new(alpha: f64, d: Dim) -> GradStresses {
        let zeta = cooling_rate_star(alpha, d);
        let nu = nu1_star(alpha, d);
        let eta_g = viscosity_grad_star(alpha, d);
        let shear_rate = (d.f() * zeta / (2.0 * eta_g)).sqrt();
        GradStresses {
            shear_rate,
            p_xx: 1.0 + (d.f() - 1.0) * zeta / nu,
            p_yy: 1.0 - zeta / nu,
            p_xy: -eta_g * shear_rate,
        }
    }
}

/// The moment system for one (α, d). State: (P_xx, P_yy, [P_zz], P_xy).
#[derive(Clone, Copy, Debug)]
pub struct MomentEquations {
    d: Dim,
    zeta: f64,
    nu1: f64,
    shear_rate: f64,
}

impl MomentEquations {
    pub fn new(alpha: f64, d: Dim) -> MomentEquations {
        MomentEquations {
            d,
            zeta: cooling_rate_star(alpha, d),
            nu1: nu1_star(alpha, d),
            shear_rate: GradStresses::new(alpha, d).shear_rate,
        }
    }

    /// Number of independent components: d diagonal ones and P_xy.
    pub fn size(&self) -> usize {
        self.d.get() + 1
    }

    /// The steady state in these units (p = 1).
    pub fn steady_state(&self, alpha: f64) -> Vec<f64> {
        let s = GradStresses::new(alpha, self.d);
        let mut x = vec![s.p_yy; self.size()];
        x[0] = s.p_xx;
        x[self.d.get()] = s.p_xy;
        x
    }

    /// dP/dt for the state `x`.
    pub fn rhs(&self, x: &[f64]) -> Vec<f64> {
        let d = self.d.get();
        let p = x[..d].iter().sum::<f64>() / d as f64;
        let nu = p.sqrt();
        let pxy = x[d];
        let mut f: Vec<f64> = (0..d)
            .map(|i| -nu * (self.zeta * p + self.nu1 * (x[i] - p)))
            .collect();
        f[0] -= 2.0 * self.shear_rate * pxy;
        f.push(-self.shear_rate * x[1] - nu * self.nu1 * pxy);
        f
    }

    /// Analytic Jacobian ∂(dP/dt)/∂P at `x`.
    pub fn jacobian(&self, x: &[f64]) -> Mat<f64> {
        let d = self.d.get();
        let df = d as f64;
        let p = x[..d].iter().sum::<f64>() / df;
        let nu = p.sqrt();
        let dnu = 0.5 / (nu * df); // ∂ν/∂P_kk
        let pxy = x[d];
        Mat::from_fn(d + 1, d + 1, |i, k| match (i < d, k < d) {
            (true, true) => {
                let g = self.zeta * p + self.nu1 * (x[i] - p);
                let delta = if i == k { 1.0 } else { 0.0 };
                -dnu * g - nu * (self.zeta / df + self.nu1 * (delta - 1.0 / df))
            }
            (true, false) => {
                if i == 0 {
                    -2.0 * self.shear_rate
                } else {
                    0.0
                }
            }
            (false, true) => {
                let ay = if k == 1 { self.shear_rate } else { 0.0 };
                -ay - dnu * self.nu1 * pxy
            }
            (false, false) => -nu * self.nu1,
        })
    }
}

/// Slowest relaxation rate of the linearized moment equations about the steady shear
/// state, in units of s (v0/λ): −max Re λ(J) × K_d. Tends to ζ̄0 as α → 1.
pub fn moment_rate(alpha: f64, d: Dim) -> Result<f64, TheoryError> {
    if alpha == 1.0 {
        // a = 0 and ζ* = 0: the energy is conserved and its relaxation rate is zero.
        return Ok(0.0);
    }
    let eq = MomentEquations::new(alpha, d);
    let j = eq.jacobian(&eq.steady_state(alpha));
    let eigenvalues = j
        .eigenvalues()
        .map_err(|e| TheoryError::Eigen(format!("{e:?}")))?;
    let slowest = eigenvalues
        .iter()
        .map(|z| -z.re)
        .fold(f64::INFINITY, f64::min);
    Ok(slowest * rate_factor(d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::cooling_rate_bar;

    #[test]
    fn steady_state_is_stationary() {
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.5, 0.7, 0.9, 0.99] {
                let eq = MomentEquations::new(alpha, d);
                let f = eq.rhs(&eq.steady_state(alpha));
                let worst = f.iter().map(|v| v.abs()).fold(0.0, f64::max);
                assert!(worst < 1e-14, "d={d} α={alpha}: residual {worst}");
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        for d in [Dim::Two, Dim::Three] {
            let eq = MomentEquations::new(0.8, d);
            let x0 = eq.steady_state(0.8);
            let j = eq.jacobian(&x0);
            let h = 1e-6;
            for k in 0..eq.size() {
                let (mut xp, mut xm) = (x0.clone(), x0.clone());
                xp[k] += h;
                xm[k] -= h;
                let (fp, fm) = (eq.rhs(&xp), eq.rhs(&xm));
                for i in 0..eq.size() {
                    let fd = (fp[i] - fm[i]) / (2.0 * h);
                    assert!(
                        (fd - j[(i, k)]).abs() < 1e-8,
                        "J[{i},{k}] = {} vs {fd}",
                        j[(i, k)]
                    );
                }
            }
        }
    }

    #[test]
    fn trace_identity_of_grad_stresses() {
        for d in [Dim::Two, Dim::Three] {
            let s = GradStresses::new(0.7, d);
            let trace = s.p_xx + (d.f() - 1.0) * s.p_yy;
            assert!((trace - d.f()).abs() < 1e-14);
        }
    }

    #[test]
    fn moment_rate_tends_to_cooling_rate() {
        for d in [Dim::Two, Dim::Three] {
            let mut last = f64::INFINITY;
            for alpha in [0.99, 0.999, 0.9999] {
                let ratio = moment_rate(alpha, d).unwrap() / cooling_rate_bar(alpha, d);
                println!("d={d} α={alpha}: moment rate / ζ̄0 = {ratio}");
                assert!((ratio - 1.0).abs() < last, "the ratio does not approach 1");
                last = (ratio - 1.0).abs();
            }
            assert!(
                last < 1e-3,
                "at α = 0.9999 the ratio is still {last} away from 1"
            );
        }
    }
}
