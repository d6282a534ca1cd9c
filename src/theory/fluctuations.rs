//! Fluctuating moment equations: N⟨ε²⟩ and the whole C*(s) of the sheared gas from the
//! second velocity moments S_ij = Σ_k V_i V_j of the N particles, driven by the noise of
//! the individual collisions.
//!
//! Eq. (4.6) treats the stress only at Navier–Stokes order, and the measured N⟨ε²⟩ lies
//! 20–30% above it at α ≤ 0.9. Here the stress fluctuates with the energy: S obeys
//!
//!   dS/dt = L_a S + F(S) + ξ,   ⟨ξ(t) ξ(t')ᵀ⟩ = Q δ(t − t'),
//!
//! with L_a the exact streaming of the shear (dS_xx/dt = −2a S_xy, dS_xy/dt = −a S_yy),
//! F the collisional production and Q the second moment of the jump ΔS of one collision
//! times the collision rate (the diffusion limit of the jump process). F and Q are both
//! evaluated with the anisotropic Gaussian whose covariance is S/N, and from the same
//! collision integrals: that is what makes the elastic limit obey fluctuation–dissipation
//! (the traceless covariance is the Maxwellian N T²), which a Grad drift with a separately
//! computed noise would not. The linearized drift M about the steady state and Q give the
//! stationary covariance Σ from M Σ + Σ Mᵀ + Q = 0, and C*(s) = wᵀ e^{Ms} Σ w / wᵀ Σ w with
//! E = wᵀ S.
//!
//! The closure is the only approximation beyond the diffusion limit: the non-Gaussian part
//! of the velocity distribution (a₂, the fourth moments) neither moves the steady state
//! nor fluctuates. The odd components S_xz, S_yz (d = 3) decouple by the z → −z symmetry of
//! the flow and are left out.
//!
//! Units: λ = 1/(n σ^{d−1}) = 1 and v0 = (2T)^{1/2} = 1 at the steady state, so rates come
//! out in units of v0/λ (the paper's s) and S/N in units of m v0².
//!
//! Collision integrals. With g = v1 − v2 ~ N(0, 2C), g = r u, b = g·σ̂ = r c and
//! ΔS = r² D(u, σ̂) (D depends on the angles only), every expectation over colliding pairs
//! factors into a radial Gaussian moment, exact, and an angular integral. The σ̂ integral
//! over the hemisphere u·σ̂ > 0 does not depend on C and is done once per α; only the
//! integral over u (smooth and periodic: trapezoidal in azimuth, Gauss–Legendre in cos of
//! the polar angle) is repeated for each C.

use super::{Dim, TheoryError, check_restitution};
use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use std::f64::consts::PI;

/// Steady temperature of the scaled units: v0 = (2T)^{1/2} = 1.
const T_STEADY: f64 = 0.5;

/// The moment components kept: the diagonal ones, then xy.
fn components(d: usize) -> Vec<(usize, usize)> {
    let mut c: Vec<(usize, usize)> = (0..d).map(|i| (i, i)).collect();
    c.push((0, 1));
    c
}

/// Gauss–Legendre nodes and weights on [−1, 1] (Newton on P_n from the Chebyshev guess).
pub(super) fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            let mut x = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let kf = k as f64;
                    let p2 = ((2.0 * kf - 1.0) * x * p1 - (kf - 1.0) * p0) / kf;
                    p0 = p1;
                    p1 = p2;
                }
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let step = p1 / dp;
                x -= step;
                if step.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// Γ(k/2) for a positive integer k.
fn gamma_half(k: u32) -> f64 {
    match k {
        1 => PI.sqrt(),
        2 => 1.0,
        _ => (k as f64 / 2.0 - 1.0) * gamma_half(k - 2),
    }
}

/// One direction u of the relative velocity with its quadrature weight and the hemisphere
/// integrals ∫dσ̂ c D (drift) and ∫dσ̂ c D⊗D (noise), c = u·σ̂ > 0.
struct Direction {
    u: [f64; 3],
    weight: f64,
    drift: Vec<f64>,
    noise: Vec<f64>,
}

/// A direction u with an orthonormal pair ⊥ u and its quadrature weight.
type Frame = ([f64; 3], [f64; 3], [f64; 3], f64);

/// The collision integrals of one (α, d), ready to be evaluated at any second moment C.
struct CollisionIntegrals {
    d: usize,
    directions: Vec<Direction>,
}

impl CollisionIntegrals {
    fn new(alpha: f64, d: Dim) -> CollisionIntegrals {
        CollisionIntegrals::with_resolution(alpha, d, 1)
    }

    /// `refine` multiplies every non-exact quadrature's point count (the convergence test
    /// compares 1 with 2).
    fn with_resolution(alpha: f64, d: Dim, refine: usize) -> CollisionIntegrals {
        let d = d.get();
        let comps = components(d);
        let m = comps.len();
        // σ̂ relative to u: (c, a unit vector e ⊥ u) with weight dσ̂.
        let mut hemisphere: Vec<(f64, [f64; 2], f64)> = Vec::new();
        if d == 2 {
            for (x, w) in gauss_legendre(32 * refine) {
                let theta = x * PI / 2.0;
                hemisphere.push((theta.cos(), [theta.sin(), 0.0], w * PI / 2.0));
            }
        } else {
            // The integrand is a polynomial of degree ≤ 9 in c and of order ≤ 4 in the
            // azimuth φ: 8 Gauss points and 12 azimuths integrate it exactly.
            let n_phi = 12;
            for (x, w) in gauss_legendre(8) {
                let c = 0.5 * (x + 1.0);
                let s = (1.0 - c * c).sqrt();
                for k in 0..n_phi {
                    let phi = 2.0 * PI * k as f64 / n_phi as f64;
                    hemisphere.push((
                        c,
                        [s * phi.cos(), s * phi.sin()],
                        0.5 * w * 2.0 * PI / n_phi as f64,
                    ));
                }
            }
        }
        // (u, two unit vectors ⊥ u, quadrature weight).
        let mut dirs: Vec<Frame> = Vec::new();
        if d == 2 {
            let n = 96 * refine;
            for k in 0..n {
                let psi = 2.0 * PI * k as f64 / n as f64;
                let (s, c) = psi.sin_cos();
                dirs.push(([c, s, 0.0], [-s, c, 0.0], [0.0; 3], 2.0 * PI / n as f64));
            }
        } else {
            let n_psi = 64 * refine;
            for (x, w) in gauss_legendre(32 * refine) {
                let sb = (1.0 - x * x).sqrt();
                for k in 0..n_psi {
                    let psi = 2.0 * PI * k as f64 / n_psi as f64;
                    let (s, c) = psi.sin_cos();
                    let u = [sb * c, sb * s, x];
                    let e1 = [x * c, x * s, -sb];
                    let e2 = [-s, c, 0.0];
                    dirs.push((u, e1, e2, w * 2.0 * PI / n_psi as f64));
                }
            }
        }
        let k = 1.0 + alpha;
        let directions = dirs
            .into_iter()
            .map(|(u, e1, e2, weight)| {
                let mut drift = vec![0.0; m];
                let mut noise = vec![0.0; m * m];
                let mut delta = vec![0.0; m];
                for &(c, [s1, s2], w) in &hemisphere {
                    let sig: [f64; 3] = std::array::from_fn(|i| c * u[i] + s1 * e1[i] + s2 * e2[i]);
                    for (a, &(i, j)) in comps.iter().enumerate() {
                        delta[a] = 0.5
                            * (-k * c * (u[i] * sig[j] + sig[i] * u[j])
                                + k * k * c * c * sig[i] * sig[j]);
                    }
                    for a in 0..m {
                        drift[a] += w * c * delta[a];
                        for b in 0..m {
                            noise[a * m + b] += w * c * delta[a] * delta[b];
                        }
                    }
                }
                Direction {
                    u,
                    weight,
                    drift,
                    noise,
                }
            })
            .collect();
        CollisionIntegrals { d, directions }
    }

    /// Per particle and unit time (n σ^{d−1} = 1): the collisional production of S/N and the
    /// noise covariance of S/N times N, for the Gaussian of second moment C (components as
    /// [`components`]).
    fn evaluate(&self, c: &[f64], with_noise: bool) -> Result<(Vec<f64>, Vec<f64>), TheoryError> {
        let d = self.d;
        let m = d + 1;
        // G = 2C, full symmetric d × d.
        let mut g = [[0.0; 3]; 3];
        for i in 0..d {
            g[i][i] = 2.0 * c[i];
        }
        g[0][1] = 2.0 * c[d];
        g[1][0] = 2.0 * c[d];
        let (inv, det) = invert(&g, d).ok_or(TheoryError::NotPositive {
            what: "second-moment tensor (a steady state of the moment equations)",
            value: f64::NAN,
        })?;
        // ½ (pairs counted once) × the normalisation of N(0, G).
        let norm = 0.5 / ((2.0 * PI).powf(d as f64 / 2.0) * det.sqrt());
        let radial =
            |k: u32, q: f64| 0.5 * (2.0 / q).powf((k as f64 + 1.0) / 2.0) * gamma_half(k + 1);
        let (kd, kn) = (d as u32 + 2, d as u32 + 4);
        let mut drift = vec![0.0; m];
        let mut noise = vec![0.0; if with_noise { m * m } else { 0 }];
        for dir in &self.directions {
            let u = dir.u;
            let mut q = 0.0;
            for i in 0..d {
                for j in 0..d {
                    q += u[i] * inv[i][j] * u[j];
                }
            }
            let wd = norm * dir.weight * radial(kd, q);
            for (f, x) in drift.iter_mut().zip(&dir.drift) {
                *f += wd * x;
            }
            if with_noise {
                let wn = norm * dir.weight * radial(kn, q);
                for (f, x) in noise.iter_mut().zip(&dir.noise) {
                    *f += wn * x;
                }
            }
        }
        Ok((drift, noise))
    }
}

/// Inverse and determinant of the leading d × d block, if it is positive definite.
fn invert(g: &[[f64; 3]; 3], d: usize) -> Option<([[f64; 3]; 3], f64)> {
    let mut inv = [[0.0; 3]; 3];
    let det = if d == 2 {
        let det = g[0][0] * g[1][1] - g[0][1] * g[1][0];
        inv[0][0] = g[1][1] / det;
        inv[1][1] = g[0][0] / det;
        inv[0][1] = -g[0][1] / det;
        inv[1][0] = -g[1][0] / det;
        det
    } else {
        let cof = |i: usize, j: usize| {
            let (r0, r1) = ((i + 1) % 3, (i + 2) % 3);
            let (c0, c1) = ((j + 1) % 3, (j + 2) % 3);
            g[r0][c0] * g[r1][c1] - g[r0][c1] * g[r1][c0]
        };
        let det = (0..3).map(|j| g[0][j] * cof(0, j)).sum::<f64>();
        for (j, row) in inv.iter_mut().enumerate() {
            for (i, x) in row.iter_mut().enumerate() {
                *x = cof(i, j) / det;
            }
        }
        det
    };
    (det.is_finite() && det > 0.0 && g[0][0] > 0.0).then_some((inv, det))
}

/// The fluctuating moment theory at one (α, d): steady state, linear drift, noise and
/// stationary covariance, in the units of the module documentation.
#[derive(Clone, Debug)]
pub struct FluctuatingMoments {
    d: usize,
    /// Reduced shear rate a λ/v0 of the steady state.
    pub shear_rate: f64,
    /// Steady S/N per component (xx, yy, [zz], xy), in units of m v0².
    pub steady: Vec<f64>,
    /// Linearized drift M = ∂(dS/dt)/∂S at the steady state (rates in units of v0/λ).
    pub drift: Mat<f64>,
    /// Noise covariance per particle, Q/N.
    pub noise: Mat<f64>,
    /// Stationary covariance per particle, Σ/N.
    pub covariance: Mat<f64>,
}

/// What the theory predicts for the energy: the two columns of `usf theory` and the modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnergyFluctuations {
    /// N⟨ε²⟩ = N Var(E)/⟨E⟩².
    pub n_eps2: f64,
    /// Slowest rate of the linearized drift (units of s).
    pub slow_rate: f64,
    /// Weight of the slowest mode in C*(s): C*(s) → A e^{−γ s} at long times.
    pub slow_amplitude: f64,
    /// Real part of the next-slowest rate.
    pub fast_rate: f64,
}

impl FluctuatingMoments {
    /// The theory for inelastic gases, α ∈ (0, 1): at α = 1 there is no steady shear state.
    pub fn new(alpha: f64, d: Dim) -> Result<FluctuatingMoments, TheoryError> {
        let alpha = check_restitution(alpha)?;
        if alpha == 1.0 {
            return Err(TheoryError::NoSteadyState);
        }
        FluctuatingMoments::from_integrals(&CollisionIntegrals::new(alpha, d), alpha, d)
    }

    fn from_integrals(
        integrals: &CollisionIntegrals,
        alpha: f64,
        d: Dim,
    ) -> Result<FluctuatingMoments, TheoryError> {
        let (steady, shear_rate) = steady_state(integrals, alpha, d)?;
        let drift = linear_drift(integrals, &steady, shear_rate)?;
        let m = d.get() + 1;
        let (_, q) = integrals.evaluate(&steady, true)?;
        let noise = Mat::from_fn(m, m, |a, b| q[a * m + b]);
        let covariance = lyapunov(&drift, &noise);
        Ok(FluctuatingMoments {
            d: d.get(),
            shear_rate,
            steady,
            drift,
            noise,
            covariance,
        })
    }
    /// The homogeneous cooling state held steady by the anti-drag dV/dt = bV (a = 0), as the
    /// cooling-state scenes run it: the drift gains 2b S, with b = ζ/2 of this closure's own
    /// cooling rate at T = 1/2. N⟨ε²⟩ and the rates are scale-free (ζ ∝ T^{1/2}), so the
    /// scene's b, set from ζ̄0 with a₂, leaves them unchanged. The energy mode decays at ζ/2
    /// and decouples from the traceless stress by isotropy. α ∈ (0, 1): at α = 1 nothing
    /// cools and E is a constant of motion.
    pub fn cooling(alpha: f64, d: Dim) -> Result<FluctuatingMoments, TheoryError> {
        let alpha = check_restitution(alpha)?;
        if alpha == 1.0 {
            return Err(TheoryError::NoSteadyState);
        }
        FluctuatingMoments::cooling_from(&CollisionIntegrals::new(alpha, d), d)
    }

    fn cooling_from(
        integrals: &CollisionIntegrals,
        d: Dim,
    ) -> Result<FluctuatingMoments, TheoryError> {
        let dn = d.get();
        let m = dn + 1;
        let mut steady = vec![T_STEADY; m];
        steady[dn] = 0.0;
        let (production, q) = integrals.evaluate(&steady, true)?;
        let anti_drag = -production[0] / (2.0 * steady[0]);
        let mut drift = linear_drift(integrals, &steady, 0.0)?;
        for k in 0..m {
            drift[(k, k)] += 2.0 * anti_drag;
        }
        let noise = Mat::from_fn(m, m, |a, b| q[a * m + b]);
        let covariance = lyapunov(&drift, &noise);
        Ok(FluctuatingMoments {
            d: dn,
            shear_rate: 0.0,
            steady,
            drift,
            noise,
            covariance,
        })
    }

    /// The cooling state's energy for any α ∈ (0, 1]: at α = 1 the limit α → 1, where the
    /// energy noise (∝ (1 − α²)²) vanishes faster than its decay rate (∝ 1 − α²).
    pub fn cooling_energy_at(alpha: f64, d: Dim) -> Result<EnergyFluctuations, TheoryError> {
        if check_restitution(alpha)? < 1.0 {
            return FluctuatingMoments::cooling(alpha, d)?.energy();
        }
        Ok(EnergyFluctuations {
            n_eps2: 0.0,
            slow_rate: 0.0,
            slow_amplitude: 1.0,
            fast_rate: FluctuatingMoments::energy_at(1.0, d)?.fast_rate,
        })
    }

    /// E/N = wᵀ S/N.
    fn energy_weights(&self) -> Vec<f64> {
        let mut w = vec![0.5; self.d + 1];
        w[self.d] = 0.0;
        w
    }

    /// N⟨ε²⟩ = N Var(E)/⟨E⟩².
    pub fn n_eps2(&self) -> f64 {
        let w = self.energy_weights();
        let mean: f64 = w.iter().zip(&self.steady).map(|(a, b)| a * b).sum();
        quadratic(&self.covariance, &w, &w) / (mean * mean)
    }

    /// The predicted C*(s) = ⟨δE(s) δE(0)⟩/⟨δE²⟩, s in units of λ/v0.
    pub fn correlation(&self, s: f64) -> f64 {
        let w = self.energy_weights();
        let prop = expm(&self.drift, s);
        let evolved = &prop * &self.covariance;
        quadratic(&evolved, &w, &w) / quadratic(&self.covariance, &w, &w)
    }

    /// The decay rates −Re λ of the drift, slowest first.
    pub fn rates(&self) -> Result<Vec<f64>, TheoryError> {
        let ev = self
            .drift
            .eigenvalues()
            .map_err(|e| TheoryError::Eigen(format!("{e:?}")))?;
        let mut r: Vec<f64> = ev.iter().map(|z| -z.re).collect();
        r.sort_by(f64::total_cmp);
        Ok(r)
    }

    /// The energy's N⟨ε²⟩ and modes for any α ∈ (0, 1]. At α = 1 these are the limits
    /// α → 1 (the test `elastic_limit_of_the_sheared_gas` checks N⟨ε²⟩ → 2/d): the energy
    /// mode has stopped (rate 0, the whole weight) and the stress relaxes as in the
    /// elastic gas.
    pub fn energy_at(alpha: f64, d: Dim) -> Result<EnergyFluctuations, TheoryError> {
        if check_restitution(alpha)? < 1.0 {
            return FluctuatingMoments::new(alpha, d)?.energy();
        }
        let integrals = CollisionIntegrals::new(1.0, d);
        let mut maxwell = vec![T_STEADY; d.get() + 1];
        maxwell[d.get()] = 0.0;
        let ev = linear_drift(&integrals, &maxwell, 0.0)?
            .eigenvalues()
            .map_err(|e| TheoryError::Eigen(format!("{e:?}")))?;
        let fast = ev.iter().map(|z| -z.re).fold(0.0, f64::max);
        Ok(EnergyFluctuations {
            n_eps2: 2.0 / d.f(),
            slow_rate: 0.0,
            slow_amplitude: 1.0,
            fast_rate: fast,
        })
    }

    pub fn energy(&self) -> Result<EnergyFluctuations, TheoryError> {
        let rates = self.rates()?;
        let (slow, fast) = (rates[0], rates[1]);
        // Long enough for the faster modes to have died away to e^{−40} of the slow one.
        let s = 40.0 / (fast - slow);
        Ok(EnergyFluctuations {
            n_eps2: self.n_eps2(),
            slow_rate: slow,
            slow_amplitude: self.correlation(s) * (slow * s).exp(),
            fast_rate: fast,
        })
    }
}

/// M = ∂(dS/dt)/∂S at `steady` for the shear rate `a` (held fixed, as a scene holds it).
/// The quadrature is deterministic, so central differences are clean to ~1e-10.
fn linear_drift(
    integrals: &CollisionIntegrals,
    steady: &[f64],
    a: f64,
) -> Result<Mat<f64>, TheoryError> {
    let d = integrals.d;
    let m = d + 1;
    let rhs = |c: &[f64]| -> Result<Vec<f64>, TheoryError> {
        let (mut f, _) = integrals.evaluate(c, false)?;
        f[0] -= 2.0 * a * c[d];
        f[d] -= a * c[1];
        Ok(f)
    };
    let h = 1e-5 * steady[..d].iter().sum::<f64>();
    let mut drift = Mat::zeros(m, m);
    for k in 0..m {
        let (mut xp, mut xm) = (steady.to_vec(), steady.to_vec());
        xp[k] += h;
        xm[k] -= h;
        let (fp, fm) = (rhs(&xp)?, rhs(&xm)?);
        for i in 0..m {
            drift[(i, k)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    Ok(drift)
}

/// The steady state of dS/dt = L_a S + F(S) at T = 1/2: the anisotropy and the shear rate
/// (Newton on the balance plus the trace condition, from Grad's solution).
fn steady_state(
    integrals: &CollisionIntegrals,
    alpha: f64,
    d: Dim,
) -> Result<(Vec<f64>, f64), TheoryError> {
    let dn = d.get();
    let m = dn + 1;
    let grad = super::relaxation::GradStresses::new(alpha, d);
    let eta_g_bar = super::elastic_viscosity_bar(d) * super::viscosity_grad_star(alpha, d);
    let mut x = vec![T_STEADY * grad.p_yy; m + 1];
    x[0] = T_STEADY * grad.p_xx;
    x[dn] = T_STEADY * grad.p_xy;
    x[m] = super::reduced_shear_rate(alpha, d, eta_g_bar);
    let residual = |x: &[f64]| -> Result<Vec<f64>, TheoryError> {
        let (mut f, _) = integrals.evaluate(&x[..m], false)?;
        let a = x[m];
        f[0] -= 2.0 * a * x[dn];
        f[dn] -= a * x[1];
        f.push(x[..dn].iter().sum::<f64>() - dn as f64 * T_STEADY);
        Ok(f)
    };
    for _ in 0..50 {
        let r = residual(&x)?;
        let size = r.iter().map(|v| v.abs()).fold(0.0, f64::max);
        if size < 1e-14 {
            return Ok((x[..m].to_vec(), x[m]));
        }
        let h = 1e-7;
        let mut jac = Mat::zeros(m + 1, m + 1);
        for k in 0..=m {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[k] += h;
            xm[k] -= h;
            let (rp, rm) = (residual(&xp)?, residual(&xm)?);
            for i in 0..=m {
                jac[(i, k)] = (rp[i] - rm[i]) / (2.0 * h);
            }
        }
        let rhs = Mat::from_fn(m + 1, 1, |i, _| -r[i]);
        let step = jac.qr().solve_lstsq(&rhs);
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += step[(i, 0)];
        }
    }
    Err(TheoryError::Eigen(format!(
        "the steady state of the fluctuating moment equations did not converge at α = {alpha}"
    )))
}

/// wᵀ A v.
fn quadratic(a: &Mat<f64>, w: &[f64], v: &[f64]) -> f64 {
    let mut s = 0.0;
    for (i, wi) in w.iter().enumerate() {
        for (j, vj) in v.iter().enumerate() {
            s += wi * a[(i, j)] * vj;
        }
    }
    s
}

/// Σ solving M Σ + Σ Mᵀ + Q = 0, through the Kronecker form (I⊗M + M⊗I) vec Σ = −vec Q.
fn lyapunov(m: &Mat<f64>, q: &Mat<f64>) -> Mat<f64> {
    let n = m.nrows();
    let big = Mat::from_fn(n * n, n * n, |r, c| {
        // vec index r = i + n j for Σ_ij.
        let (i, j) = (r % n, r / n);
        let (k, l) = (c % n, c / n);
        let mut v = 0.0;
        if l == j {
            v += m[(i, k)];
        }
        if k == i {
            v += m[(j, l)];
        }
        v
    });
    let rhs = Mat::from_fn(n * n, 1, |r, _| -q[(r % n, r / n)]);
    let x = big.qr().solve_lstsq(&rhs);
    let sigma = Mat::from_fn(n, n, |i, j| x[(i + n * j, 0)]);
    // Symmetrize away the round-off.
    Mat::from_fn(n, n, |i, j| 0.5 * (sigma[(i, j)] + sigma[(j, i)]))
}

/// e^{M s} by scaling and squaring a Taylor series (the matrices are 3 × 3 or 4 × 4).
fn expm(m: &Mat<f64>, s: f64) -> Mat<f64> {
    let n = m.nrows();
    let norm = (0..n)
        .map(|i| (0..n).map(|j| m[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max)
        * s.abs();
    let squarings = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let scale = s / 2f64.powi(squarings);
    let a = Mat::from_fn(n, n, |i, j| m[(i, j)] * scale);
    let mut result = Mat::<f64>::identity(n, n);
    let mut term = Mat::<f64>::identity(n, n);
    for k in 1..=20 {
        term = &term * &a * (1.0 / k as f64);
        result += &term;
    }
    for _ in 0..squarings {
        result = &result * &result;
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials() {
        let rule = gauss_legendre(8);
        for p in 0..16 {
            let got: f64 = rule.iter().map(|(x, w)| w * x.powi(p)).sum();
            let exact = if p % 2 == 0 {
                2.0 / (p as f64 + 1.0)
            } else {
                0.0
            };
            assert!((got - exact).abs() < 1e-14, "x^{p}: {got} vs {exact}");
        }
    }

    #[test]
    fn expm_and_lyapunov_on_a_known_case() {
        // M = diag(−1, −3), Q = diag(2, 6): Σ = I, and e^{Ms} = diag(e^{−s}, e^{−3s}).
        let m = Mat::from_fn(
            2,
            2,
            |i, j| if i == j { -1.0 - 2.0 * i as f64 } else { 0.0 },
        );
        let q = Mat::from_fn(2, 2, |i, j| if i == j { 2.0 + 4.0 * i as f64 } else { 0.0 });
        let sigma = lyapunov(&m, &q);
        let e = expm(&m, 2.0);
        for i in 0..2 {
            for j in 0..2 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((sigma[(i, j)] - want).abs() < 1e-13);
            }
        }
        assert!((e[(0, 0)] - (-2.0f64).exp()).abs() < 1e-14);
        assert!((e[(1, 1)] - (-6.0f64).exp()).abs() < 1e-14);
    }

    /// The drift and noise of the elastic gas (a = 0) about the Maxwellian at T = 1/2.
    fn elastic(d: Dim) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let integrals = CollisionIntegrals::new(1.0, d);
        let dn = d.get();
        let m = dn + 1;
        let mut c0 = vec![T_STEADY; m];
        c0[dn] = 0.0;
        let drift = linear_drift(&integrals, &c0, 0.0).unwrap();
        let q = integrals.evaluate(&c0, true).unwrap().1;
        let noise = Mat::from_fn(m, m, |a, b| q[a * m + b]);
        // Maxwellian: Cov(V_i V_j, V_k V_l) = T²(δ_ik δ_jl + δ_il δ_jk).
        let t2 = T_STEADY * T_STEADY;
        let maxwell = Mat::from_fn(m, m, |a, b| match (a == b, a < dn) {
            (true, true) => 2.0 * t2,
            (true, false) => t2,
            _ => 0.0,
        });
        (drift, noise, maxwell)
    }

    #[test]
    fn elastic_equilibrium_obeys_fluctuation_dissipation() {
        for d in [Dim::Two, Dim::Three] {
            let (m, q, sigma) = elastic(d);
            let n = m.nrows();
            let w: Vec<f64> = (0..n)
                .map(|i| if i < d.get() { 0.5 } else { 0.0 })
                .collect();
            let q_ee = quadratic(&q, &w, &w);
            let scale = q[(n - 1, n - 1)];
            println!("d={d}: Q_EE = {q_ee:.2e} (Q_xy,xy = {scale:.6})");
            assert!(q_ee.abs() < 1e-12 * scale, "energy noise {q_ee} at α = 1");
            // M Σ + Σ Mᵀ + Q = 0 with Σ the Maxwellian covariance.
            let res = &m * &sigma + &sigma * m.transpose() + &q;
            let worst = (0..n)
                .flat_map(|i| (0..n).map(move |j| (i, j)))
                .map(|(i, j)| res[(i, j)].abs())
                .fold(0.0, f64::max);
            let nu = -m[(n - 1, n - 1)];
            println!(
                "d={d}: |MΣ + ΣMᵀ + Q| ≤ {worst:.2e}; the xy rate {nu:.6}, Var(S_xy)/N = {:.8} (N T² = 0.25 N)",
                q[(n - 1, n - 1)] / (2.0 * nu)
            );
            assert!(
                worst < 1e-9 * scale,
                "fluctuation–dissipation broken: {worst}"
            );
        }
    }

    #[test]
    fn elastic_limit_of_the_sheared_gas() {
        for d in [Dim::Two, Dim::Three] {
            let mut last = f64::INFINITY;
            for alpha in [0.99, 0.999, 0.9999] {
                let th = FluctuatingMoments::new(alpha, d).unwrap();
                let gap = th.n_eps2() - 2.0 / d.f();
                println!(
                    "d={d} α={alpha}: N<eps^2> = {} (Eq. 4.6 at α = 1: {})",
                    th.n_eps2(),
                    2.0 / d.f()
                );
                assert!(gap.abs() < last, "N<eps^2> does not approach 2/d");
                last = gap.abs();
            }
            assert!(last < 2e-3, "at α = 0.9999 still {last} from 2/d");
        }
    }

    #[test]
    fn slowest_mode_is_the_moment_rate_and_dominates_the_tail() {
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.7, 0.9, 0.97] {
                let th = FluctuatingMoments::new(alpha, d).unwrap();
                let e = th.energy().unwrap();
                let grad = super::super::relaxation::moment_rate(alpha, d).unwrap();
                // C*(s) at long times: its log-slope is the slowest rate.
                let s = 30.0 / (e.fast_rate - e.slow_rate);
                let slope = (th.correlation(s).ln() - th.correlation(s + 1.0).ln()) / 1.0;
                println!(
                    "d={d} α={alpha}: N<eps^2> {:.5}, slow rate {:.5} (Grad moment_rate {grad:.5}), tail slope {slope:.5}, A {:.4}, fast {:.4}",
                    e.n_eps2, e.slow_rate, e.slow_amplitude, e.fast_rate
                );
                assert!((slope - e.slow_rate).abs() < 1e-6 * e.slow_rate);
                assert!(
                    (e.slow_rate / grad - 1.0).abs() < 0.03,
                    "far from moment_rate"
                );
                assert!((th.correlation(0.0) - 1.0).abs() < 1e-12);
                assert!(e.slow_amplitude > 0.9 && e.slow_amplitude < 1.2);
            }
        }
    }

    #[test]
    fn covariances_are_positive_definite() {
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.3, 0.6, 0.9] {
                let th = FluctuatingMoments::new(alpha, d).unwrap();
                let ev = th
                    .covariance
                    .self_adjoint_eigenvalues(faer::Side::Lower)
                    .unwrap();
                println!("d={d} α={alpha}: eigenvalues of Σ/N {ev:?}");
                assert!(ev.iter().all(|&v| v.is_finite() && v > 0.0));
            }
        }
    }

    #[test]
    fn quadrature_is_converged() {
        // At α = 0.3 the steady state is the most anisotropic that a config can ask for.
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.3, 0.9] {
                let coarse = FluctuatingMoments::new(alpha, d).unwrap();
                let fine = FluctuatingMoments::from_integrals(
                    &CollisionIntegrals::with_resolution(alpha, d, 2),
                    alpha,
                    d,
                )
                .unwrap();
                let rel = (coarse.n_eps2() / fine.n_eps2() - 1.0).abs();
                let rate = (coarse.rates().unwrap()[0] / fine.rates().unwrap()[0] - 1.0).abs();
                println!(
                    "d={d} α={alpha}: N<eps^2> changes by {rel:.1e}, the slow rate by {rate:.1e} on doubling every quadrature"
                );
                // A millionth: four decades below the closure's own few-percent error.
                assert!(rel < 1e-6 && rate < 1e-6);
            }
        }
    }
    #[test]
    fn cooling_state_in_closed_form() {
        // Under the Gaussian closure the cooling state's energy is analytic: one collision
        // loses (1 − α²)(g·σ̂)²/4, and the collision-weighted ⟨(g·σ̂)⁴⟩/⟨(g·σ̂)²⟩ = 8T, so
        // N⟨ε²⟩ = Q_EE/(ζ ⟨E/N⟩²) = 4(1 − α²)/d, and the energy mode decays at ζ/2 with ζ
        // the first Sonine cooling rate without a₂. The quadrature must reproduce both.
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.3, 0.5, 0.7, 0.9, 0.97, 0.999] {
                let e = FluctuatingMoments::cooling(alpha, d)
                    .unwrap()
                    .energy()
                    .unwrap();
                let closed = 4.0 * (1.0 - alpha * alpha) / d.f();
                let a2 = super::super::a2(alpha, d);
                let zeta_gauss = super::super::cooling_rate_bar(alpha, d) / (1.0 + 3.0 * a2 / 16.0);
                let four_a33 = 4.0 * super::super::a33(alpha, d);
                println!(
                    "d={d} α={alpha}: N<eps^2> {:.6} (4(1-α²)/d {closed:.6}, off by {:.1e}; 4a33 {four_a33:.5}, {:+.2}%), rate {:.6} (ζ_Gauss/2 {:.6}), A {:.9}, next rate {:.4}",
                    e.n_eps2,
                    e.n_eps2 / closed - 1.0,
                    100.0 * (e.n_eps2 / four_a33 - 1.0),
                    e.slow_rate,
                    zeta_gauss / 2.0,
                    e.slow_amplitude,
                    e.fast_rate
                );
                // Central differences of the drift (h = 1e-5) leave ~1e-10 absolute in a rate
                // that is 2e-3 at α = 0.999.
                assert!((e.n_eps2 / closed - 1.0).abs() < 1e-6);
                assert!((e.slow_rate / (zeta_gauss / 2.0) - 1.0).abs() < 1e-6);
                // The energy decouples from the traceless stress: one exponential.
                assert!((e.slow_amplitude - 1.0).abs() < 1e-9);
                assert!(e.fast_rate > 2.0 * e.slow_rate);
            }
        }
        assert_eq!(
            FluctuatingMoments::cooling_energy_at(1.0, Dim::Two)
                .unwrap()
                .n_eps2,
            0.0
        );
    }

    #[test]
    fn the_stress_noise_carries_most_of_the_energy_variance() {
        // The energy noise of the collisions alone, deposited isotropically, against the
        // whole: what Eq. (4.6)'s Navier–Stokes stress leaves out is the larger part.
        let mut last = 1.0;
        for alpha in [0.7, 0.8, 0.9, 0.97] {
            let th = FluctuatingMoments::new(alpha, Dim::Two).unwrap();
            let w = th.energy_weights();
            let q_ee = quadratic(&th.noise, &w, &w);
            let v = [1.0, 1.0, 0.0];
            let alone = lyapunov(&th.drift, &Mat::from_fn(3, 3, |i, j| v[i] * q_ee * v[j]));
            let share = quadratic(&alone, &w, &w) / quadratic(&th.covariance, &w, &w);
            println!("α={alpha}: the energy noise alone gives {share:.3} of N<eps^2>");
            assert!(share > 0.0 && share < 0.5 && share < last);
            last = share;
        }
    }
}
