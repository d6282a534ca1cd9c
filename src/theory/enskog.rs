//! Grad's method for the Enskog equation of the uniform shear flow: the steady rheology of a
//! gas at finite packing fraction φ, beside the dilute one of [`super::relaxation`].
//!
//! The velocity distribution of the homogeneous shear flow is closed by Grad's form,
//! f(V) = f_M(V) [1 + Π:VV/(2nT²)] with Π = P^k − p^k I the kinetic pressure tensor's
//! traceless part, and the steady balance of P^k,
//!
//!   a (δ_ix P^k_yj + δ_jx P^k_yi) = Λ_ij,
//!
//! is solved for the shear rate a and Π at T = 1/2 (v0 = 1). Λ is the Enskog collisional
//! production of Σ V_iV_j per unit volume: pairs at contact σ σ̂ apart collide at χ times
//! Boltzmann's rate and their relative velocity carries the shear across the contact,
//! g + a σ σ̂_y x̂, so that the collision both dissipates and does the collisional part of
//! the viscous work. Beside it the collisional transfer P^c_ij = ½ n² χ σ^d ⟨Θ (1+α)/2 w² σ̂_iσ̂_j⟩
//! (w the approach speed) adds to the pressure, as MD and `model = "enskog"` measure it.
//!
//! The moments are computed, not expanded: Λ and P^c are linear in Π (the Π² term of the
//! pair distribution is dropped, as in the dilute Grad closure) but exact in the shear, by
//! quadrature — the approach speed along σ̂ is a shifted Gaussian on a half line
//! (Gauss–Legendre), the directions σ̂ a smooth periodic integral (trapezoidal in azimuth,
//! Gauss–Legendre in cos θ). Two limits hold it: without the shift across the contact it is
//! the dilute Grad closure with every rate times χ (the pure Gaussian's, a₂ = 0), and in
//! the elastic gas the transfer is the hard-disk/sphere virial 2^{d−1}φχ nT.
//!
//! The published solutions of the Enskog equation for the USF by moments (Lutsko, Phys. Rev.
//! Lett. 78, 243 (1997); Montanero, Garzó, Santos & Brey, J. Fluid Mech. 389, 391 (1999),
//! beside their DSMC) are of the same kind; their closed forms were not available here, so
//! this is computed from the operator itself and held to the two limits above and to the
//! simulations (results/density, density-3d), not to those formulas. The shear enters the
//! moments exactly here; a closure that expands them in aσ/v0 = a_s σ/λ (0.22 at φ = 0.2,
//! α = 0.9, d = 2) differs from it at second order in that number.

use super::fluctuations::gauss_legendre;
use super::{Dim, TheoryError, check_restitution, contact_value, packing_fraction};
use faer::Mat;
use faer::linalg::solvers::Solve;
use std::f64::consts::PI;

/// The steady shear state of the Enskog gas in Grad's closure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnskogRheology {
    pub phi: f64,
    pub chi: f64,
    /// a_s = aλ/v0, λ = 1/(nσ^{d−1}).
    pub a_s: f64,
    /// The total pressure tensor (kinetic + collisional) over p = tr P/d.
    pub p_xx: f64,
    pub p_yy: f64,
    pub p_zz: f64,
    pub p_xy: f64,
    /// p/(nT): 1 in the dilute gas, 1 + 2^{d−1}φχ(1+α)/2 near equilibrium.
    pub compressibility: f64,
    /// The collisional share of −P_xy.
    pub collisional_shear_share: f64,
    /// The kinetic pressure tensor over nT: P^k_yy/(nT) and P^k_xy/(nT).
    pub kinetic_p_yy: f64,
    pub kinetic_p_xy: f64,
}

/// Which parts of the Enskog operator are kept: `shift = false` drops the shear across the
/// contact and leaves the Boltzmann operator times χ (a limit and a reference).
#[derive(Clone, Copy)]
struct Operator {
    d: usize,
    density: f64,
    chi: f64,
    c: f64,
    shift: bool,
    /// Multiplies every quadrature's point count (the convergence test compares 1 with 2).
    refine: usize,
}

/// Quadrature points: directions (d = 2: half the azimuth; d = 3: cos θ ∈ [0, 1] × half the
/// azimuth) and, per panel of
/// the half-line integral, Gauss–Legendre points.
const AZIMUTH: usize = 48;
const POLAR: usize = 12;
const LINE_PANELS: usize = 4;
const LINE_POINTS: usize = 12;
/// The approach speed's Gaussian (unit variance at T = 1/2) is cut at ±10.
const CUT: f64 = 10.0;

/// Symmetric tensors as 3 × 3 arrays; components past d stay zero.
type Tensor = [[f64; 3]; 3];

/// The traceless tensors Π is expanded in: d = 2 diag(1, −1) and xy; d = 3 diag(1, 0, −1),
/// diag(0, 1, −1) and xy. The shear flow has no xz, yz.
fn basis(d: usize) -> Vec<Tensor> {
    let mut xy = [[0.0; 3]; 3];
    xy[0][1] = 1.0;
    xy[1][0] = 1.0;
    if d == 2 {
        let mut e = [[0.0; 3]; 3];
        e[0][0] = 1.0;
        e[1][1] = -1.0;
        vec![e, xy]
    } else {
        let (mut e1, mut e2) = ([[0.0; 3]; 3], [[0.0; 3]; 3]);
        e1[0][0] = 1.0;
        e1[2][2] = -1.0;
        e2[1][1] = 1.0;
        e2[2][2] = -1.0;
        vec![e1, e2, xy]
    }
}

/// Directions σ̂ with their solid-angle weights. Every integrand is even under σ̂ → −σ̂ and
/// (d = 3) under σ̂_z → −σ̂_z (the flow has no xz, yz), so half the azimuth (and the upper
/// hemisphere) carries the whole integral.
fn directions(d: usize, refine: usize) -> Vec<([f64; 3], f64)> {
    let azimuth = AZIMUTH * refine;
    let step = PI / azimuth as f64;
    let azimuths = (0..azimuth).map(|k| (k as f64 + 0.5) * step);
    if d == 2 {
        azimuths
            .map(|t| ([t.cos(), t.sin(), 0.0], 2.0 * step))
            .collect()
    } else {
        let mut out = Vec::with_capacity(azimuth * POLAR * refine);
        for (x, wx) in gauss_legendre(POLAR * refine) {
            let u = 0.5 * (1.0 + x);
            let r = (1.0 - u * u).sqrt();
            for t in azimuths.clone() {
                out.push(([r * t.cos(), r * t.sin(), u], 2.0 * wx * step));
            }
        }
        out
    }
}

/// The half-line moments J(p, k) = E[Θ(−w) w^p x^k], w = x + s, x ~ N(0, 1), for the
/// (p, k) the production needs: (2,0) (2,1) (2,2) (2,3) (3,0) (3,2).
fn line_moments(s: f64, nodes: &[(f64, f64)]) -> [f64; 6] {
    let upper = (-s).min(CUT);
    let mut j = [0.0; 6];
    if upper <= -CUT {
        return j;
    }
    let width = (upper + CUT) / LINE_PANELS as f64;
    for panel in 0..LINE_PANELS {
        let mid = -CUT + (panel as f64 + 0.5) * width;
        for &(t, wt) in nodes {
            let x = mid + 0.5 * width * t;
            let weight = 0.5 * width * wt * (-0.5 * x * x).exp() / (2.0 * PI).sqrt();
            let w = x + s;
            let (w2, x2) = (w * w, x * x);
            j[0] += weight * w2;
            j[1] += weight * w2 * x;
            j[2] += weight * w2 * x2;
            j[3] += weight * w2 * x2 * x;
            j[4] += weight * w2 * w;
            j[5] += weight * w2 * w * x2;
        }
    }
    j
}

/// Λ and P^c at T = 1/2 for shear rate `a`, as the part without Π and the parts per unit
/// coefficient of each basis tensor (both are linear in Π).
struct Production {
    lambda: Vec<Tensor>,
    transfer: Vec<Tensor>,
}

impl Operator {
    fn production(&self, a: f64) -> Production {
        let d = self.d;
        let basis = basis(d);
        let parts = basis.len() + 1;
        let mut lambda = vec![[[0.0; 3]; 3]; parts];
        let mut transfer = vec![[[0.0; 3]; 3]; parts];
        let nodes = gauss_legendre(LINE_POINTS * self.refine);
        // ½ n² χ σ^{d−1}, σ = 1.
        let k = 0.5 * self.density * self.density * self.chi;
        let (n, c) = (self.density, self.c);
        for (e, weight) in directions(d, self.refine) {
            let s = if self.shift { a * e[0] * e[1] } else { 0.0 };
            let [j20, j21, j22, j23, j30, j32] = line_moments(s, &nodes);
            for part in 0..parts {
                // Π·σ̂, Π_σσ and (P⊥Π σ̂) of this part (zero for the part without Π).
                let (pi_e, pi_ee) = if part == 0 {
                    ([0.0; 3], 0.0)
                } else {
                    let p = &basis[part - 1];
                    let pe: [f64; 3] =
                        std::array::from_fn(|i| (0..3).map(|m| p[i][m] * e[m]).sum());
                    let pee = (0..3).map(|i| pe[i] * e[i]).sum::<f64>();
                    (pe, pee)
                };
                let (has, r) = if part == 0 {
                    (1.0, 0.0)
                } else {
                    (0.0, 1.0 / n)
                };
                let a1 = has * j21 + r * (j23 - j21) * pi_ee;
                let a3 = has * j30 + r * (j32 - j30) * pi_ee;
                let a0 = has * j20 + r * (j22 - j20) * pi_ee;
                let v: [f64; 3] = std::array::from_fn(|i| pi_e[i] - pi_ee * e[i]);
                for i in 0..d {
                    for jj in 0..d {
                        let ee = e[i] * e[jj];
                        lambda[part][i][jj] += weight
                            * k
                            * (c * (2.0 * ee * a1 + 2.0 * r * j21 * (v[i] * e[jj] + e[i] * v[jj]))
                                - 2.0 * c * c * ee * a3);
                        transfer[part][i][jj] += weight * k * c * ee * a0;
                    }
                }
            }
        }
        Production { lambda, transfer }
    }

    /// Π (basis coefficients) solving the traceless balance at shear rate `a`, and the
    /// residual of the trace balance (negative: the gas cools; positive: it heats).
    fn balance(&self, a: f64) -> (Vec<f64>, f64, Production) {
        let d = self.d;
        let prod = self.production(a);
        let basis = basis(d);
        let m = basis.len();
        let p0 = 0.5 * self.density;
        // Residual R_ij = Λ_ij − a(δ_ix P_yj + δ_jx P_yi), P = p0 I + Σ c_k E_k; equations:
        // R_ii − R_dd (i < d−1... the diagonal differences) and R_xy.
        let shear = |p: &Tensor| -> Tensor {
            let mut s = [[0.0; 3]; 3];
            for j in 0..d {
                s[0][j] += a * p[1][j];
                s[j][0] += a * p[1][j];
            }
            s
        };
        let eqs = |t: &Tensor| -> Vec<f64> {
            let mut v: Vec<f64> = (0..d - 1).map(|i| t[i][i] - t[d - 1][d - 1]).collect();
            v.push(t[0][1]);
            v
        };
        let mut iso = [[0.0; 3]; 3];
        for (i, row) in iso.iter_mut().enumerate().take(d) {
            row[i] = p0;
        }
        let sub = |x: &Tensor, y: &Tensor| -> Tensor {
            std::array::from_fn(|i| std::array::from_fn(|j| x[i][j] - y[i][j]))
        };
        let r0 = eqs(&sub(&prod.lambda[0], &shear(&iso)));
        let columns: Vec<Vec<f64>> = (0..m)
            .map(|k| eqs(&sub(&prod.lambda[k + 1], &shear(&basis[k]))))
            .collect();
        // Solve Σ_k columns[k] c_k = −r0 (m ≤ 3).
        let lhs = Mat::from_fn(m, m, |row, k| columns[k][row]);
        let rhs = Mat::from_fn(m, 1, |row, _| -r0[row]);
        let solved = lhs.partial_piv_lu().solve(&rhs);
        let coef: Vec<f64> = (0..m).map(|k| solved[(k, 0)]).collect();
        let total = |parts: &[Tensor]| -> Tensor {
            std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    parts[0][i][j] + (0..m).map(|k| coef[k] * parts[k + 1][i][j]).sum::<f64>()
                })
            })
        };
        let lam = total(&prod.lambda);
        let mut pk = iso;
        for (k, e) in basis.iter().enumerate() {
            for i in 0..3 {
                for j in 0..3 {
                    pk[i][j] += coef[k] * e[i][j];
                }
            }
        }
        let trace = (0..d).map(|i| lam[i][i]).sum::<f64>() - 2.0 * a * pk[0][1];
        (coef, trace, prod)
    }
}

impl EnskogRheology {
    /// The steady state at packing fraction φ(`density`), with χ from
    /// [`super::contact_value`].
    pub fn new(alpha: f64, d: Dim, density: f64) -> Result<EnskogRheology, TheoryError> {
        EnskogRheology::solve(alpha, d, density, true, 1)
    }

    /// The same without the shear across the contact: the Boltzmann–Grad gas colliding χ
    /// times as often (its a_s is χ times the dilute one, its p/(nT) still has the virial).
    pub fn without_shift(alpha: f64, d: Dim, density: f64) -> Result<EnskogRheology, TheoryError> {
        EnskogRheology::solve(alpha, d, density, false, 1)
    }

    fn solve(
        alpha: f64,
        d: Dim,
        density: f64,
        shift: bool,
        refine: usize,
    ) -> Result<EnskogRheology, TheoryError> {
        let alpha = check_restitution(alpha)?;
        if alpha == 1.0 {
            return Err(TheoryError::NoSteadyState);
        }
        if !(density.is_finite() && density > 0.0) {
            return Err(TheoryError::NotPositive {
                what: "density",
                value: density,
            });
        }
        let chi = contact_value(d, density);
        let op = Operator {
            d: d.get(),
            density,
            chi,
            c: 0.5 * (1.0 + alpha),
            shift,
            refine,
        };
        // Bracket the shear rate that makes the trace balance vanish: the dilute Grad a
        // times χ is close; widen until the sign changes, then bisect with secant steps.
        let guess = density
            * chi
            * super::relaxation::GradStresses::new(alpha, d).shear_rate
            * super::rate_factor(d);
        let residual = |a: f64| op.balance(a).1;
        // The transfer raises the shear a given T needs (by up to 1.4 at φ = 0.2): bracket
        // from the shift-free value up, then the Illinois variant of regula falsi.
        let (mut lo, mut hi) = (0.9 * guess, 1.6 * guess);
        let (mut flo, mut fhi) = (residual(lo), residual(hi));
        let mut widen = 0;
        while flo > 0.0 || fhi < 0.0 {
            if flo > 0.0 {
                lo *= 0.5;
                flo = residual(lo);
            }
            if fhi < 0.0 {
                hi *= 2.0;
                fhi = residual(hi);
            }
            widen += 1;
            if widen > 40 {
                return Err(TheoryError::NoSteadyState);
            }
        }
        let mut a = 0.5 * (lo + hi);
        let mut kept = 0i8;
        for _ in 0..100 {
            a = (lo * fhi - hi * flo) / (fhi - flo);
            let f = residual(a);
            if f < 0.0 {
                (lo, flo) = (a, f);
                if kept == 1 {
                    fhi *= 0.5;
                }
                kept = 1;
            } else {
                (hi, fhi) = (a, f);
                if kept == -1 {
                    flo *= 0.5;
                }
                kept = -1;
            }
            if hi - lo < 1e-12 * a || f == 0.0 {
                break;
            }
        }
        let (coef, _, prod) = op.balance(a);
        let dd = d.get();
        let basis = basis(dd);
        let mut total = [[0.0; 3]; 3];
        let mut collisional = [[0.0; 3]; 3];
        let mut kinetic = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let pc = prod.transfer[0][i][j]
                    + (0..basis.len())
                        .map(|k| coef[k] * prod.transfer[k + 1][i][j])
                        .sum::<f64>();
                let pk = if i == j && i < dd { 0.5 * density } else { 0.0 }
                    + (0..basis.len())
                        .map(|k| coef[k] * basis[k][i][j])
                        .sum::<f64>();
                collisional[i][j] = pc;
                kinetic[i][j] = pk;
                total[i][j] = pk + pc;
            }
        }
        let p = (0..dd).map(|i| total[i][i]).sum::<f64>() / dd as f64;
        Ok(EnskogRheology {
            phi: packing_fraction(d, density),
            chi,
            a_s: a / density,
            p_xx: total[0][0] / p,
            p_yy: total[1][1] / p,
            p_zz: if dd == 3 { total[2][2] / p } else { 0.0 },
            p_xy: total[0][1] / p,
            compressibility: p / (0.5 * density),
            collisional_shear_share: collisional[0][1] / total[0][1],
            kinetic_p_yy: kinetic[1][1] / (0.5 * density),
            kinetic_p_xy: kinetic[0][1] / (0.5 * density),
        })
    }
}

/// a_s of the dilute gas in Grad's closure with the Gaussian's collision moments (a₂ = 0):
/// what the operator gives without the shift across the contact, divided by χ.
fn dilute_reduced_shear_rate(alpha: f64, d: Dim) -> f64 {
    let df = d.f();
    let zeta = (2.0 + df) / (4.0 * df) * (1.0 - alpha * alpha);
    let nu = (3.0 - 3.0 * alpha + 2.0 * df) * (1.0 + alpha) / (4.0 * df);
    let eta_g = (nu - zeta) / (nu * nu);
    (df * zeta / (2.0 * eta_g)).sqrt() * super::rate_factor(d)
}

/// The steady temperature of the Enskog gas over that of the Boltzmann gas colliding χ
/// times as often, at one shear rate: what the collisional transfer alone does to T.
/// (a_s at a fixed T scales as the shear rate, and T ∝ (aλ/a_s)², so the ratio is
/// (a_s without the shift / a_s with it)²; without the shift a_s is χ times the dilute
/// closure's, which `without_the_shift_it_is_grads_dilute_closure_times_chi` holds.)
pub fn transfer_temperature_factor(alpha: f64, d: Dim, density: f64) -> Result<f64, TheoryError> {
    let with = EnskogRheology::new(alpha, d, density)?;
    Ok((with.chi * dilute_reduced_shear_rate(alpha, d) / with.a_s).powi(2))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::theory::{Dim, rate_factor};

    /// The pure-Gaussian Grad closure of the dilute gas (a₂ = 0): the reference the shift-free
    /// operator must reproduce, with every rate times χ.
    fn grad_without_a2(alpha: f64, d: Dim) -> (f64, f64, f64) {
        let df = d.f();
        let zeta = (2.0 + df) / (4.0 * df) * (1.0 - alpha * alpha);
        let nu = (3.0 - 3.0 * alpha + 2.0 * df) * (1.0 + alpha) / (4.0 * df);
        let eta_g = (nu - zeta) / (nu * nu);
        let a_star = (df * zeta / (2.0 * eta_g)).sqrt();
        // a* is in units of ν0 = p/η0; a_s = a λ/v0 = a* K_d.
        (a_star * rate_factor(d), 1.0 - zeta / nu, -eta_g * a_star)
    }

    #[test]
    fn without_the_shift_it_is_grads_dilute_closure_times_chi() {
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.5, 0.7, 0.9, 0.99] {
                for density in [1e-4, 0.1] {
                    let e = EnskogRheology::without_shift(alpha, d, density).unwrap();
                    let (a_s, p_yy_kin, p_xy_kin) = grad_without_a2(alpha, d);
                    println!(
                        "d = {d} α = {alpha} n = {density}: a_s/χ = {:.10} (Grad {a_s:.10})",
                        e.a_s / e.chi
                    );
                    assert!((e.a_s / e.chi / a_s - 1.0).abs() < 1e-9);
                    assert!((dilute_reduced_shear_rate(alpha, d) / a_s - 1.0).abs() < 1e-12);
                    println!(
                        "  P^k_xy/nT {:.10} (Grad {p_xy_kin:.10}), P^k_yy/nT {:.10} (Grad {p_yy_kin:.10})",
                        e.kinetic_p_xy, e.kinetic_p_yy
                    );
                    assert!((e.kinetic_p_xy - p_xy_kin).abs() < 1e-9);
                    assert!((e.kinetic_p_yy - p_yy_kin).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn near_elastic_transfer_is_the_virial() {
        // α → 1 at small shear: p/(nT) → 1 + 2^{d−1} φ χ (the hard-disk/sphere equation of
        // state), with a correction O(1 − α) from the (1+α)/2 of the transfer and O(a²).
        for d in [Dim::Two, Dim::Three] {
            let density = if d == Dim::Two { 0.25 } else { 0.2 };
            let e = EnskogRheology::without_shift(0.9999, d, density).unwrap();
            let virial = 1.0 + 2f64.powi(d.get() as i32 - 1) * e.phi * e.chi;
            println!(
                "d = {d}: p/(nT) = {:.8}, virial {virial:.8}",
                e.compressibility
            );
            assert!((e.compressibility / virial - 1.0).abs() < 1e-4);
        }
    }

    #[test]
    fn the_dilute_limit_has_no_transfer() {
        for d in [Dim::Two, Dim::Three] {
            let with = EnskogRheology::new(0.8, d, 1e-5).unwrap();
            let without = EnskogRheology::without_shift(0.8, d, 1e-5).unwrap();
            assert!((with.a_s / without.a_s - 1.0).abs() < 1e-5);
            assert!((with.p_xy / without.p_xy - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn the_elastic_heating_is_the_collisional_work() {
        // In an elastic collision Δ(V1² + V2²) = 2 a σ σ̂_xσ̂_y q exactly, so tr Λ = −2a P^c_xy:
        // an identity between two differently assembled sums of the quadrature.
        for d in [2usize, 3] {
            let op = Operator {
                d,
                density: 0.3,
                chi: 1.7,
                c: 1.0,
                shift: true,
                refine: 1,
            };
            for a in [0.05, 0.4] {
                let prod = op.production(a);
                for part in 0..prod.lambda.len() {
                    let tr: f64 = (0..d).map(|i| prod.lambda[part][i][i]).sum();
                    let work = -2.0 * a * prod.transfer[part][0][1];
                    println!(
                        "d = {d} a = {a} part {part}: tr Λ = {tr:.3e}, −2aP^c_xy = {work:.3e}"
                    );
                    assert!((tr - work).abs() < 1e-10 * (1.0 + work.abs()));
                }
            }
        }
    }

    #[test]
    fn quadrature_is_converged() {
        for d in [Dim::Two, Dim::Three] {
            let density = if d == Dim::Two { 0.255 } else { 0.38 };
            let coarse = EnskogRheology::solve(0.7, d, density, true, 1).unwrap();
            let fine = EnskogRheology::solve(0.7, d, density, true, 2).unwrap();
            println!(
                "d = {d} φ = {:.2}: a_s {:.12} / {:.12}, P_xy/p {:.12} / {:.12}",
                coarse.phi, coarse.a_s, fine.a_s, coarse.p_xy, fine.p_xy
            );
            assert!((coarse.a_s / fine.a_s - 1.0).abs() < 1e-10);
            assert!((coarse.p_xy / fine.p_xy - 1.0).abs() < 1e-10);
        }
    }
}
