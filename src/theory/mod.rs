//! The paper's theory as pure functions of the restitution coefficient α and dimension d.
//!
//! Everything here is dilute-gas kinetic theory in the first Sonine approximation
//! (Brey, García de Soria, Maynar; equation numbers are the paper's):
//!
//! - [`a2`], [`cooling_rate_star`], [`nu1_star`], [`viscosity_star`]: Eqs. (2.17)–(2.19);
//! - [`cooling_rate_bar`], [`viscosity_bar`]: the same in the time unit s = v0 t/λ, Eqs. (3.6), (3.10);
//! - [`integral_i`], [`lambda4_bar`]: the colour of the pressure-tensor noise, Eqs. (3.11), (3.12);
//! - [`b`], [`a33`]: the intrinsic (dissipative) noise, Eqs. (3.15), (3.16) with the α³ correction;
//! - [`Prediction`]: every figure of the paper and of Grad's 13-moment rheology for one (α, d),
//!   including the relaxation rate of the linearized moment equations ([`relaxation`]) and
//!   N⟨ε²⟩ and C*(s) of the fluctuating moment equations ([`fluctuations`]).
//!
//! Units: σ = m = k_B = 1, λ = 1/(n σ^{d−1}), v0 = (2T/m)^{1/2} with T the steady temperature.

pub mod enskog;
pub mod fluctuations;
pub mod relaxation;
pub mod stability;

use serde::Serialize;
use std::f64::consts::PI;
use std::fmt;

/// Spatial dimension: disks (2) or spheres (3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(try_from = "u32", into = "u32")]
pub enum Dim {
    Two,
    Three,
}

impl Dim {
    pub fn new(d: u32) -> Result<Dim, TheoryError> {
        match d {
            2 => Ok(Dim::Two),
            3 => Ok(Dim::Three),
            other => Err(TheoryError::Dimension(other)),
        }
    }

    pub fn get(self) -> usize {
        match self {
            Dim::Two => 2,
            Dim::Three => 3,
        }
    }

    pub fn f(self) -> f64 {
        self.get() as f64
    }

    /// Γ(d/2).
    pub(crate) fn gamma_half(self) -> f64 {
        match self {
            Dim::Two => 1.0,
            Dim::Three => PI.sqrt() / 2.0,
        }
    }

    /// π^{(d−1)/2}, the solid-angle factor of the collision integrals.
    pub(crate) fn pi_power(self) -> f64 {
        PI.powf((self.f() - 1.0) / 2.0)
    }
}

impl TryFrom<u32> for Dim {
    type Error = TheoryError;
    fn try_from(d: u32) -> Result<Self, Self::Error> {
        Dim::new(d)
    }
}

impl From<Dim> for u32 {
    fn from(d: Dim) -> u32 {
        d.get() as u32
    }
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.get())
    }
}

/// Why a theoretical prediction cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TheoryError {
    #[error("dimension must be 2 (disks) or 3 (spheres), got {0}")]
    Dimension(u32),
    #[error(
        "coefficient of restitution must be a number in (0, 1], got {0} (1 is elastic; 0 and below are unphysical)"
    )]
    Restitution(f64),
    #[error("{what} must be a positive finite number, got {value}")]
    NotPositive { what: &'static str, value: f64 },
    #[error("the elastic gas (α = 1) has no steady shear state: the shear heats it without bound")]
    NoSteadyState,
    #[error("the eigen-decomposition of the moment equations failed: {0}")]
    Eigen(String),
}

/// Checks that α is a coefficient of normal restitution, α ∈ (0, 1].
pub fn check_restitution(alpha: f64) -> Result<f64, TheoryError> {
    if alpha.is_finite() && alpha > 0.0 && alpha <= 1.0 {
        Ok(alpha)
    } else {
        Err(TheoryError::Restitution(alpha))
    }
}

/// Sonine coefficient of the homogeneous cooling state, Eq. (2.18):
/// a₂ = 16(1−α)(1−2α²) / [9 + 24d + (8d−41)α + 30α² − 30α³].
///
/// ```
/// use usf::theory::{a2, Dim};
/// assert_eq!(a2(1.0, Dim::Two), 0.0);
/// assert!((a2(0.9, Dim::Two) + 0.026861630111).abs() < 1e-11);
/// ```
pub fn a2(alpha: f64, d: Dim) -> f64 {
    let d = d.f();
    16.0 * (1.0 - alpha) * (1.0 - 2.0 * alpha * alpha)
        / (9.0 + 24.0 * d + (8.0 * d - 41.0) * alpha + 30.0 * alpha * alpha - 30.0 * alpha.powi(3))
}

/// Reduced cooling rate ζ* = ζ0 η0/p, Eq. (2.17): ζ* = (2+d)/(4d) (1−α²)(1 + 3a₂/16).
pub fn cooling_rate_star(alpha: f64, d: Dim) -> f64 {
    let df = d.f();
    (2.0 + df) / (4.0 * df) * (1.0 - alpha * alpha) * (1.0 + 3.0 * a2(alpha, d) / 16.0)
}

/// Reduced collision frequency of the pressure tensor, Eq. (2.19):
/// ν₁* = (3 − 3α + 2d)(1+α)/(4d) (1 − a₂/32).
pub fn nu1_star(alpha: f64, d: Dim) -> f64 {
    let df = d.f();
    (3.0 - 3.0 * alpha + 2.0 * df) * (1.0 + alpha) / (4.0 * df) * (1.0 - a2(alpha, d) / 32.0)
}

/// Reduced Navier–Stokes shear viscosity η* = η/η0 = [ν₁* − ζ*/2]⁻¹.
pub fn viscosity_star(alpha: f64, d: Dim) -> f64 {
    1.0 / (nu1_star(alpha, d) - cooling_rate_star(alpha, d) / 2.0)
}

/// Grad's generalized (rheological) viscosity of the steady shear flow,
/// η*_G = −P_xy/(a η0) = (ν₁* − ζ*)/ν₁*² (13-moment closure, dilute limit).
pub fn viscosity_grad_star(alpha: f64, d: Dim) -> f64 {
    let nu = nu1_star(alpha, d);
    (nu - cooling_rate_star(alpha, d)) / (nu * nu)
}

/// Converts a rate in units of ν0 = p/η0 into units of v0/λ (the paper's s):
/// K_d = ν0 λ/v0 = 1/(2 η̄0) = 4√2 π^{(d−1)/2} / [(d+2) Γ(d/2)].
pub fn rate_factor(d: Dim) -> f64 {
    1.0 / (2.0 * elastic_viscosity_bar(d))
}

/// The elastic viscosity in units of n m λ v0, Eqs. (2.16), (3.10) at α = 1:
/// η̄0 = (2+d) Γ(d/2) / (8 √2 π^{(d−1)/2}).
pub fn elastic_viscosity_bar(d: Dim) -> f64 {
    (2.0 + d.f()) * d.gamma_half() / (8.0 * 2f64.sqrt() * d.pi_power())
}

/// Dimensionless cooling rate ζ̄0 = λ ζ0/v0, Eq. (3.6).
///
/// ```
/// use usf::theory::{cooling_rate_bar, Dim};
/// assert!((cooling_rate_bar(0.9, Dim::Two) - 0.236930332675).abs() < 1e-11);
/// ```
pub fn cooling_rate_bar(alpha: f64, d: Dim) -> f64 {
    rate_factor(d) * cooling_rate_star(alpha, d)
}

/// Dimensionless shear viscosity η̄ = η/(n m λ v0), Eq. (3.10).
pub fn viscosity_bar(alpha: f64, d: Dim) -> f64 {
    elastic_viscosity_bar(d) * viscosity_star(alpha, d)
}

/// I(α) of Eq. (3.12):
/// I = −(2d+3−3α)(1+α) π^{(d−1)/2} / [2√2 d(d+2) Γ(d/2)] · (1 + 23a₂/16).
pub fn integral_i(alpha: f64, d: Dim) -> f64 {
    let df = d.f();
    -(2.0 * df + 3.0 - 3.0 * alpha) * (1.0 + alpha) * d.pi_power()
        / (2.0 * 2f64.sqrt() * df * (df + 2.0) * d.gamma_half())
        * (1.0 + 23.0 * a2(alpha, d) / 16.0)
}

/// Exponent of the pressure-noise correlation, Eq. (3.11): λ̄₄ = ζ̄0 + 4I/(1+a₂) (negative).
pub fn lambda4_bar(alpha: f64, d: Dim) -> f64 {
    cooling_rate_bar(alpha, d) + 4.0 * integral_i(alpha, d) / (1.0 + a2(alpha, d))
}

/// b(α) of Eq. (3.16), with the misprint corrected: the last numerator term is 2(10−d)α³.
///
/// Only the α³ form agrees with direct simulations of the energy fluctuations of the
/// homogeneous cooling state; b(1) = −(d+1)/(2d) so that a₃₃(1) = 0.
pub fn b(alpha: f64, d: Dim) -> f64 {
    let d = d.f();
    let (a, a2, a3) = (alpha, alpha * alpha, alpha.powi(3));
    let num =
        2.0 + d - 6.0 * d * d - (10.0 - 15.0 * d + 2.0 * d * d) * a - 2.0 * (2.0 + 7.0 * d) * a2
            + 2.0 * (10.0 - d) * a3;
    let den =
        6.0 * d * (2.0 * d + 1.0) - 2.0 * d * (11.0 - 2.0 * d) * a + 12.0 * d * a2 - 12.0 * d * a3;
    num / den
}

/// Strength of the intrinsic noise, Eq. (3.15): a₃₃ = (d+1)/(2d) + (d+2)/(4d) a₂ + b.
pub fn a33(alpha: f64, d: Dim) -> f64 {
    let df = d.f();
    (df + 1.0) / (2.0 * df) + (df + 2.0) / (4.0 * df) * a2(alpha, d) + b(alpha, d)
}

/// N⟨ε²⟩ of the Langevin equation (3.2) for a given reduced viscosity η̄, Eq. (4.5) and (4.6).
///
/// The integral of Eq. (4.5) is exact: ∫₀^∞ G(τ) e^{−ζ̄0 τ} dτ = (1+a₂)²/(16|I|), so
/// N⟨ε²⟩ = 2a₃₃ + (1+a₂)²/(4 η̄ |I| d). With `truncated`, (1+a₂)² → 1 + 2a₂ as the paper's
/// Eq. (4.6) does, for consistency with the first Sonine approximation.
pub fn energy_variance(alpha: f64, d: Dim, eta_bar: f64, truncated: bool) -> f64 {
    let a2 = a2(alpha, d);
    let colour = if truncated {
        1.0 + 2.0 * a2
    } else {
        (1.0 + a2) * (1.0 + a2)
    };
    2.0 * a33(alpha, d) + colour / (4.0 * eta_bar * integral_i(alpha, d).abs() * d.f())
}

/// Steady reduced shear rate a_s = aλ/v0 from the energy balance a P_xy + ζ e = 0 (Eq. 2.5):
/// a_s² = d ζ̄0/(4 η̄) for a viscosity η̄ in units of n m λ v0.
pub fn reduced_shear_rate(alpha: f64, d: Dim, eta_bar: f64) -> f64 {
    (d.f() * cooling_rate_bar(alpha, d) / (4.0 * eta_bar)).sqrt()
}

/// The contact value χ of the pair correlation of hard disks (Henderson,
/// (1 − 7φ/16)/(1 − φ)²) or spheres (Carnahan–Starling, (1 − φ/2)/(1 − φ)³) at number
/// density `density` (σ = 1): the Enskog factor by which a dense gas collides more often
/// than a Boltzmann one. At the paper's n = 0.02 in d = 2, χ = 1.025.
pub fn contact_value(d: Dim, density: f64) -> f64 {
    let phi = packing_fraction(d, density);
    match d {
        Dim::Two => (1.0 - 7.0 * phi / 16.0) / (1.0 - phi).powi(2),
        Dim::Three => (1.0 - phi / 2.0) / (1.0 - phi).powi(3),
    }
}

/// The packing fraction φ of hard disks (π n/4) or spheres (π n/6) at number density n
/// (σ = 1).
pub fn packing_fraction(d: Dim, density: f64) -> f64 {
    match d {
        Dim::Two => PI / 4.0 * density,
        Dim::Three => PI / 6.0 * density,
    }
}

/// Steady granular temperature of a scene given in the paper's units (T(0) = 1, σ = m = 1):
/// a_s = aλ/v0 with v0 = (2T)^{1/2}, so T = (aλ/a_s)²/2, λ = 1/(n σ^{d−1}).
pub fn steady_temperature(
    shear_rate: f64,
    density: f64,
    reduced_shear_rate: f64,
) -> Result<f64, TheoryError> {
    for (what, value) in [("shear rate", shear_rate), ("density", density)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(TheoryError::NotPositive { what, value });
        }
    }
    if reduced_shear_rate <= 0.0 {
        return Err(TheoryError::NoSteadyState);
    }
    let lambda = 1.0 / density;
    let v0 = shear_rate * lambda / reduced_shear_rate;
    Ok(v0 * v0 / 2.0)
}

/// Every prediction for one (α, d). Field names are the column names of `usf theory`.
#[derive(Clone, Debug, Serialize)]
pub struct Prediction {
    pub d: u32,
    pub alpha: f64,
    pub a2: f64,
    pub zeta_star: f64,
    pub nu1_star: f64,
    pub eta_star: f64,
    pub zeta0_bar: f64,
    pub eta_bar: f64,
    #[serde(rename = "I")]
    pub i: f64,
    pub lambda4_bar: f64,
    pub b: f64,
    pub a33: f64,
    /// Eq. (4.6): Navier–Stokes viscosity, O(a₂²) dropped.
    #[serde(rename = "N_eps2_NS")]
    pub n_eps2_ns: f64,
    /// Eq. (4.6) with Grad's rheological viscosity (dashed line of Fig. 1).
    #[serde(rename = "N_eps2_etaG")]
    pub n_eps2_eta_g: f64,
    #[serde(rename = "a_s_NS")]
    pub a_s_ns: f64,
    #[serde(rename = "a_s_Grad")]
    pub a_s_grad: f64,
    /// Eq. (4.5) integrated exactly: what the Langevin model converges to.
    #[serde(rename = "N_eps2_untruncated")]
    pub n_eps2_untruncated: f64,
    /// Eq. (4.5) exact with Grad's viscosity.
    #[serde(rename = "N_eps2_etaG_untruncated")]
    pub n_eps2_eta_g_untruncated: f64,
    #[serde(rename = "eta_G_star")]
    pub eta_g_star: f64,
    #[serde(rename = "P_xx")]
    pub p_xx: f64,
    #[serde(rename = "P_yy")]
    pub p_yy: f64,
    /// P_zz/p (= P_yy/p in Grad's closure); only in d = 3.
    #[serde(rename = "P_zz", skip_serializing_if = "Option::is_none")]
    pub p_zz: Option<f64>,
    #[serde(rename = "P_xy")]
    pub p_xy: f64,
    /// Homogeneous cooling state: N⟨ε²⟩ = 4 a₃₃.
    #[serde(rename = "hcs_N_eps2")]
    pub hcs_n_eps2: f64,
    /// Homogeneous cooling state: the energy fluctuations decay at ζ̄0/2.
    pub hcs_decay_rate: f64,
    /// Homogeneous cooling state by the fluctuating moment equations at a = 0 with the
    /// anti-drag ([`fluctuations::FluctuatingMoments::cooling`]): the Gaussian closure's
    /// 4(1 − α²)/d.
    #[serde(rename = "hcs_N_eps2_moments")]
    pub hcs_n_eps2_moments: f64,
    /// Their energy mode's rate, ζ/2 without a₂ (units of s).
    pub hcs_moments_rate: f64,
    /// Slowest relaxation rate of the linearized moment equations (units of s).
    pub moment_rate: f64,
    /// N⟨ε²⟩ of the fluctuating moment equations ([`fluctuations`]).
    #[serde(rename = "N_eps2_moments")]
    pub n_eps2_moments: f64,
    /// Their slowest rate (units of s): C*(s) → A e^{−γ s}.
    pub moments_slow_rate: f64,
    /// A, the weight of the slowest mode in C*(s).
    pub moments_slow_amplitude: f64,
    /// The next rate, of the stress modes that round the top of C*(s).
    pub moments_fast_rate: f64,
}

impl Prediction {
    pub fn new(alpha: f64, d: Dim) -> Result<Prediction, TheoryError> {
        let alpha = check_restitution(alpha)?;
        let eta_bar = viscosity_bar(alpha, d);
        let eta_g_star = viscosity_grad_star(alpha, d);
        let eta_g_bar = elastic_viscosity_bar(d) * eta_g_star;
        let zeta = cooling_rate_star(alpha, d);
        let nu1 = nu1_star(alpha, d);
        let stresses = relaxation::GradStresses::new(alpha, d);
        let moment_rate = relaxation::moment_rate(alpha, d)?;
        let moments = fluctuations::FluctuatingMoments::energy_at(alpha, d)?;
        let cooling = fluctuations::FluctuatingMoments::cooling_energy_at(alpha, d)?;
        let p = Prediction {
            d: d.get() as u32,
            alpha,
            a2: a2(alpha, d),
            zeta_star: zeta,
            nu1_star: nu1,
            eta_star: viscosity_star(alpha, d),
            zeta0_bar: cooling_rate_bar(alpha, d),
            eta_bar,
            i: integral_i(alpha, d),
            lambda4_bar: lambda4_bar(alpha, d),
            b: b(alpha, d),
            a33: a33(alpha, d),
            n_eps2_ns: energy_variance(alpha, d, eta_bar, true),
            n_eps2_eta_g: energy_variance(alpha, d, eta_g_bar, true),
            a_s_ns: reduced_shear_rate(alpha, d, eta_bar),
            a_s_grad: reduced_shear_rate(alpha, d, eta_g_bar),
            n_eps2_untruncated: energy_variance(alpha, d, eta_bar, false),
            n_eps2_eta_g_untruncated: energy_variance(alpha, d, eta_g_bar, false),
            eta_g_star,
            p_xx: stresses.p_xx,
            p_yy: stresses.p_yy,
            p_zz: (d == Dim::Three).then_some(stresses.p_yy),
            p_xy: stresses.p_xy,
            hcs_n_eps2: 4.0 * a33(alpha, d),
            hcs_decay_rate: cooling_rate_bar(alpha, d) / 2.0,
            hcs_n_eps2_moments: cooling.n_eps2,
            hcs_moments_rate: cooling.slow_rate,
            moment_rate,
            n_eps2_moments: moments.n_eps2,
            moments_slow_rate: moments.slow_rate,
            moments_slow_amplitude: moments.slow_amplitude,
            moments_fast_rate: moments.fast_rate,
        };
        Ok(p)
    }

    /// (column name, value) in output order; the single source of both TSV and table output.
    pub fn columns(&self) -> Vec<(String, f64)> {
        let value = serde_json::to_value(self).expect("a Prediction always serializes");
        let serde_json::Value::Object(map) = value else {
            unreachable!("Prediction serializes as an object")
        };
        map.into_iter()
            .map(|(k, v)| (k, v.as_f64().unwrap_or(f64::NAN)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REFERENCE: &str = include_str!("../../tests/data/theory.tsv");

    #[test]
    fn reproduces_reference_table() {
        let mut lines = REFERENCE.lines();
        let header: Vec<&str> = lines.next().unwrap().split('\t').collect();
        let mut rows = 0;
        let mut worst = 0.0f64;
        for line in lines {
            let values: Vec<f64> = line.split('\t').map(|v| v.parse().unwrap()).collect();
            let d = Dim::new(values[0] as u32).unwrap();
            let p = Prediction::new(values[1], d).unwrap();
            let cols: std::collections::HashMap<String, f64> = p.columns().into_iter().collect();
            for (name, &expected) in header.iter().zip(&values) {
                let got = cols[*name];
                let err = (got - expected).abs() / expected.abs().max(1e-300);
                let ok = if expected == 0.0 {
                    got.abs() < 1e-15
                } else {
                    err < 1e-6
                };
                assert!(ok, "{name} at d={d} α={}: {got} vs {expected}", values[1]);
                if expected != 0.0 {
                    worst = worst.max(err);
                }
            }
            rows += 1;
        }
        println!(
            "{rows} rows x {} columns reproduced, worst relative error {worst:.2e}",
            header.len()
        );
        assert_eq!(rows, 12);
    }

    #[test]
    fn elastic_limits() {
        for d in [Dim::Two, Dim::Three] {
            let p = Prediction::new(1.0, d).unwrap();
            println!("d={d}: N<eps^2>={} a33={} b={}", p.n_eps2_ns, p.a33, p.b);
            assert!((p.n_eps2_ns - 2.0 / d.f()).abs() < 1e-14);
            assert!((p.n_eps2_untruncated - 2.0 / d.f()).abs() < 1e-14);
            assert!(p.a33.abs() < 1e-15);
            assert!((p.b + (d.f() + 1.0) / (2.0 * d.f())).abs() < 1e-15);
            assert_eq!(p.zeta0_bar, 0.0);
            assert_eq!(p.a_s_grad, 0.0);
        }
    }

    #[test]
    fn shear_rate_identity() {
        for d in [Dim::Two, Dim::Three] {
            for k in 1..100 {
                let alpha = k as f64 / 100.0;
                let p = Prediction::new(alpha, d).unwrap();
                let lhs = p.a_s_ns * p.a_s_ns;
                let rhs = d.f() * p.zeta0_bar / (4.0 * p.eta_bar);
                assert!(
                    (lhs - rhs).abs() <= 1e-14 * rhs,
                    "α={alpha}: {lhs} vs {rhs}"
                );
            }
        }
    }

    #[test]
    fn untruncated_differs_from_eq_4_6_by_a2_squared() {
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.7, 0.8, 0.9, 0.99] {
                let p = Prediction::new(alpha, d).unwrap();
                let expected = p.a2 * p.a2 / (4.0 * p.eta_bar * p.i.abs() * d.f());
                let diff = p.n_eps2_untruncated - p.n_eps2_ns;
                assert!((diff - expected).abs() < 1e-14, "{diff} vs {expected}");
            }
        }
    }

    #[test]
    fn rejects_bad_input() {
        for bad in [0.0, -0.5, 1.0000001, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Prediction::new(bad, Dim::Two),
                Err(TheoryError::Restitution(_))
            ));
        }
        assert_eq!(Dim::new(4), Err(TheoryError::Dimension(4)));
        assert!(steady_temperature(f64::NAN, 0.02, 0.8).is_err());
        assert_eq!(
            steady_temperature(1e-3, 0.02, 0.0),
            Err(TheoryError::NoSteadyState)
        );
    }

    #[test]
    fn steady_temperature_of_paper_scene() {
        // a = 6.32e-3, n = 0.02, α = 0.9: a_s (Grad) = 0.817852 → T = (a λ / a_s)²/2.
        let p = Prediction::new(0.9, Dim::Two).unwrap();
        assert!((contact_value(Dim::Two, 0.02) - 1.025_07).abs() < 1e-5);
        assert!((contact_value(Dim::Three, 0.0) - 1.0).abs() < 1e-15);
        let t = steady_temperature(6.32e-3, 0.02, p.a_s_grad).unwrap();
        let v0 = (2.0 * t).sqrt();
        assert!((6.32e-3 * 50.0 / v0 - p.a_s_grad).abs() < 1e-14);
        println!("paper scene at α=0.9: steady T = {t}");
    }
}
