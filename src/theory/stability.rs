//! Linear stability of the homogeneous states against the box's longest waves, from the
//! Navier–Stokes hydrodynamics of the dilute gas (first Sonine approximation): the box side
//! beyond which the longest wave of the box grows instead of decaying. What the detectors
//! of an inhomogeneous flow (`results`, the Fourier modes) are set beside.
//!
//! Units: σ = m = 1 at the steady (USF) or current (HCS) temperature T = 1; every length
//! here scales as 1/(n σ^{d−1}), the mean free path.

use super::{Dim, a2, cooling_rate_star, viscosity_star};
use faer::Mat;
use std::f64::consts::PI;

/// The elastic viscosity η0 = C_d √(mT)/σ^{d−1}: C_d = (d+2)Γ(d/2)/(8π^{(d−1)/2}).
fn eta0(d: Dim) -> f64 {
    (d.f() + 2.0) * d.gamma_half() / (8.0 * d.pi_power())
}

/// Reduced thermal conductivity κ* = κ/κ0 and diffusive heat conductivity μ* = nμ/(Tκ0)
/// of the dilute granular gas (Brey, Dufty, Kim & Santos 1998; Garzó & Dufty 1999), with
/// κ0 = d(d+2)/(2(d−1)) η0/m.
fn heat_conductivities(alpha: f64, d: Dim) -> (f64, f64) {
    let (df, c, zeta) = (d.f(), a2(alpha, d), cooling_rate_star(alpha, d));
    let nu_k = (1.0 + alpha) / df
        * ((df - 1.0) / 2.0
            + 3.0 * (df + 8.0) * (1.0 - alpha) / 16.0
            + (4.0 + 5.0 * df - 3.0 * (4.0 - df) * alpha) * c / 512.0);
    let kappa = (df - 1.0) / df * (1.0 + 2.0 * c) / (nu_k - 2.0 * zeta);
    let mu = if zeta > 0.0 {
        2.0 * zeta * (kappa + (df - 1.0) * c / (2.0 * df * zeta)) / (2.0 * nu_k - 3.0 * zeta)
    } else {
        0.0
    };
    (kappa, mu)
}

/// The side of a box beyond which the homogeneous cooling state's transverse (shear) mode
/// of the longest wavelength grows: in the gas' own time, its velocity decays as ηk²/ρ
/// while the thermal speed falls as ζ/2, so waves with k² < ρζ/(2η) grow relative to the
/// thermal motion: L_c = 2π C_d/(nσ^{d−1}) √(2η*/ζ*). `None` at α = 1 (no instability).
pub fn hcs_critical_side(alpha: f64, d: Dim, density: f64) -> Option<f64> {
    let zeta = cooling_rate_star(alpha, d);
    (zeta > 0.0)
        .then(|| 2.0 * PI * eta0(d) / density * (2.0 * viscosity_star(alpha, d) / zeta).sqrt())
}

/// The dense gas' (Enskog's) version of [`hcs_critical_side`], with the pair correlation
/// at contact χ of the scene's packing fraction φ: collisions are χ times as frequent, so
/// ζ* and the kinetic viscosity's collision rate are χ times the dilute ones, and the
/// collisional transfer adds to the viscosity (Garzó & Dufty, PRE 59, 5895 (1999), first
/// Sonine, in d dimensions):
/// η* = η_k* [1 + 2^{d−1}φχ(1+α)/(d+2)] + d γ*/(d+2),
/// η_k* = η*_dilute/χ · [1 − 2^{d−2}(1+α)(1−3α)φχ/(d+2)],
/// γ* = 2^{2d+1}φ²χ(1+α)(1 − a₂/32)/(π(d+2)) (the bulk viscosity).
/// At φ → 0 it is the dilute side. `None` at α = 1.
pub fn hcs_critical_side_enskog(alpha: f64, d: Dim, density: f64) -> Option<f64> {
    let zeta = cooling_rate_star(alpha, d);
    if zeta <= 0.0 {
        return None;
    }
    let (df, phi) = (d.f(), super::packing_fraction(d, density));
    let chi = super::contact_value(d, density);
    let kinetic = viscosity_star(alpha, d) / chi
        * (1.0
            - 2f64.powf(df - 2.0) / (df + 2.0) * (1.0 + alpha) * (1.0 - 3.0 * alpha) * phi * chi);
    let bulk = 2f64.powf(2.0 * df + 1.0) / (PI * (df + 2.0))
        * phi
        * phi
        * chi
        * (1.0 + alpha)
        * (1.0 - a2(alpha, d) / 32.0);
    let eta = kinetic * (1.0 + 2f64.powf(df - 1.0) / (df + 2.0) * phi * chi * (1.0 + alpha))
        + df / (df + 2.0) * bulk;
    Some(2.0 * PI * eta0(d) / density * (2.0 * eta / (chi * zeta)).sqrt())
}

/// Collisions per particle (each collision counting for both) per unit time σ√(m/T) of the
/// dilute gas: 2π^{(d−1)/2}/Γ(d/2) · nσ^{d−1}; what turns the rates below into collision
/// counts, the unit the runs keep their time in.
pub fn collision_frequency(d: Dim, density: f64) -> f64 {
    2.0 * d.pi_power() / d.gamma_half() * density
}

/// The decay time, in collisions per particle, of the uniform shear flow's slowest layer
/// of a box of side `side` (k = 2π/L along the gradient): 1/|λ| of [`usf_growth_rate`]
/// times [`collision_frequency`]. How long the linear theory says the band's amplitude
/// remembers itself.
pub fn usf_slowest_decay_collisions(alpha: f64, d: Dim, density: f64, side: f64) -> f64 {
    let rate = usf_growth_rate(alpha, d, density, 2.0 * PI / side);
    collision_frequency(d, density) / rate.abs()
}

/// Enhancement of the cooling state's shear-mode fluctuations, 1/(1 − (L/L_c)²), beyond
/// which a box counts as near the critical side (L > 0.58 L_c): results/hcs-md measured MD's
/// N⟨ε²⟩ +3.7% above DSMC at 0.61 L_c (α = 0.7) and +6.5% at 0.77 (α = 0.9).
pub const NEAR_CRITICAL_ENHANCEMENT: f64 = 1.5;

/// The linear theory's enhancement 1/(1 − x²) of the shear mode's fluctuations in a cooling
/// box of side x L_c (x < 1).
pub fn shear_mode_enhancement(x: f64) -> f64 {
    1.0 / (1.0 - x * x)
}

/// Decay rate, per unit of the paper's s = v0 t/λ, of the homogeneous cooling state's
/// slowest transverse velocity mode (k = 2π/L) as the anti-drag scenes see it, in the
/// scaled time where the thermal speed is steady: νk² − ζ/2 with ν = η/ρ (fluctuating
/// hydrodynamics, Navier–Stokes order, dilute), which is (ζ/2)((L_c/L)² − 1). Negative
/// past L_c: the mode grows. At α = 1 it is νk², the elastic gas' shear mode.
pub fn hcs_transverse_rate(alpha: f64, d: Dim, density: f64, side: f64) -> f64 {
    // At T = 1, σ = m = 1: ζ = ζ* n/η0 (units √T/σ), and s = t n √2.
    let zeta = cooling_rate_star(alpha, d) * density / eta0(d);
    shear_viscous_rate(alpha, d, density, side) - zeta / 2.0 / (density * 2f64.sqrt())
}

/// νk² per unit s, k = 2π/L: the viscous part of the transverse mode's rate (dilute,
/// first Sonine), the whole of it in the elastic gas. With the anti-drag b the mode decays
/// at νk² − b exactly as k → 0 (collisions conserve momentum; the anti-drag amplifies it).
pub fn shear_viscous_rate(alpha: f64, d: Dim, density: f64, side: f64) -> f64 {
    let k = 2.0 * PI / side;
    let nu = viscosity_star(alpha, d) * eta0(d) / density;
    nu * k * k / (density * 2f64.sqrt())
}

/// Growth rate (largest real part of the eigenvalues, in units of √T/σ) of the linear
/// Navier–Stokes waves of the uniform shear flow with wave vector k ŷ along the gradient
/// (layers), around the Navier–Stokes steady state (viscous heating η a² = cooling
/// (d/2) n T ζ). The fields δn, δu_x, δu_y, δT ∝ e^{iky + λt}; the velocities are written
/// as i·(real) so that the matrix is real.
///
/// What it shows (tests below): no layer grows, but the slowest one decays only as k⁴. A
/// denser layer cools more (ζ ∝ n) under a viscous heating that does not depend on n, which
/// alone would make it draw in more gas (λ ≈ k√T, the clustering of the cooling state);
/// but as it is compressed, the momentum it carries across the gradient (−a δu_y) shears
/// it faster by exactly a δn/n, and the extra viscous heating 2a²η δn/n cancels the extra
/// cooling. Left marginal at order k², such a wave is only weakly damped, and its
/// fluctuations grow with the box: at fixed noise per mode ∝ k², the intensity of the
/// longest one goes as 1/k², as L² (∝ N in d = 2).
///
/// Below α ≈ 0.35 in d = 2 the heat flux driven by density gradients (μ*, as large as κ*
/// there) makes these equations unstable at every wavelength, down to a fraction of a mean
/// free path where Navier–Stokes does not apply: an artifact of the hydrodynamics at that
/// inelasticity, not a prediction (without μ they stay marginal).
pub fn usf_growth_rate(alpha: f64, d: Dim, density: f64, k: f64) -> f64 {
    let (df, n, t) = (d.f(), density, 1.0f64);
    let eta = viscosity_star(alpha, d) * eta0(d) * t.sqrt();
    let kappa0 = df * (df + 2.0) / (2.0 * (df - 1.0)) * eta0(d) * t.sqrt();
    let (ks, ms) = heat_conductivities(alpha, d);
    let (kappa, mu) = (ks * kappa0, ms * t * kappa0 / n);
    let zeta = cooling_rate_star(alpha, d) * n * t / (eta0(d) * t.sqrt());
    let a = (df / 2.0 * n * t * zeta / eta).sqrt();
    let heat = eta * a * a;
    let e = 2.0 / (df * n);
    // Rows: λ δn, λ X, λ Y, λ δT with δu_x = iX, δu_y = iY.
    let m = [
        [0.0, 0.0, k * n, 0.0],
        [0.0, -eta * k * k / n, -a, k * a * eta / (2.0 * n * t)],
        [
            -k * t / n,
            0.0,
            -2.0 * eta * (1.0 - 1.0 / df) * k * k / n,
            -k,
        ],
        [
            e * (-2.0 * heat / n - mu * k * k),
            e * (-2.0 * eta * a * k),
            e * (k * n * t),
            e * (-heat / t - kappa * k * k),
        ],
    ];
    let mat = Mat::from_fn(4, 4, |i, j| m[i][j]);
    match mat.eigenvalues() {
        Ok(ev) => ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max),
        Err(_) => f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transverse mode's rate vanishes at L_c, is (ζ̄0/2)((L_c/L)² − 1) in between (the
    /// paper's ζ̄0, from another module's units), and at α = 1 is the elastic η̄ k² in s.
    #[test]
    fn the_transverse_rate_crosses_zero_at_the_critical_side() {
        for d in [Dim::Two, Dim::Three] {
            for (alpha, n) in [(0.9, 0.02), (0.7, 0.1)] {
                let lc = hcs_critical_side(alpha, d, n).unwrap();
                let zeta = crate::theory::cooling_rate_bar(alpha, d);
                for x in [0.3, 0.7, 1.0, 1.5] {
                    let got = hcs_transverse_rate(alpha, d, n, x * lc);
                    let want = zeta / 2.0 * (1.0 / (x * x) - 1.0);
                    println!(
                        "d={d} α={alpha} L/L_c={x}: {got:.6} (ζ̄0/2 ((L_c/L)² − 1) = {want:.6})"
                    );
                    assert!((got - want).abs() < 1e-12 * zeta);
                }
            }
            let (n, l) = (0.02, 150.0);
            let k = 2.0 * PI / (n * l);
            let elastic = crate::theory::elastic_viscosity_bar(d) * k * k;
            let got = hcs_transverse_rate(1.0, d, n, l);
            println!("d={d} α=1: {got:.6} (η̄ k² = {elastic:.6})");
            assert!((got / elastic - 1.0).abs() < 1e-12);
        }
    }

    /// The HCS critical sides at the paper's n = 0.02 in d = 2 (the values the stability
    /// issue quotes: about 410σ at α = 0.9, 260σ at α = 0.7), growing as α → 1.
    #[test]
    fn hcs_critical_sides_of_the_paper_density() {
        let l9 = hcs_critical_side(0.9, Dim::Two, 0.02).unwrap();
        let l7 = hcs_critical_side(0.7, Dim::Two, 0.02).unwrap();
        println!("HCS, d = 2, n = 0.02: L_c = {l9:.1}σ (α = 0.9), {l7:.1}σ (α = 0.7)");
        assert!((l9 - 410.0).abs() < 10.0 && (l7 - 260.0).abs() < 5.0);
        assert!(hcs_critical_side(0.99, Dim::Two, 0.02).unwrap() > 3.0 * l9);
        assert!(hcs_critical_side(1.0, Dim::Two, 0.02).is_none());
        // Lengths scale with the mean free path, 1/n.
        let half = hcs_critical_side(0.9, Dim::Two, 0.01).unwrap();
        assert!((half / l9 - 2.0).abs() < 1e-12);
    }

    /// Enskog's side is the dilute one as φ → 0 (to first order in φ), and shorter at the
    /// big boxes' spheres (φ = 0.052, χ = 1.14), where collisions are χ times as frequent.
    #[test]
    fn the_enskog_critical_side_has_the_dilute_limit() {
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.5, 0.7, 0.9] {
                let dilute = hcs_critical_side(alpha, d, 1e-6).unwrap();
                let dense = hcs_critical_side_enskog(alpha, d, 1e-6).unwrap();
                assert!((dense / dilute - 1.0).abs() < 1e-5, "d = {d} α = {alpha}");
            }
        }
        let n = 0.052 * 6.0 / PI;
        let (dilute, dense) = (
            hcs_critical_side(0.7, Dim::Three, n).unwrap(),
            hcs_critical_side_enskog(0.7, Dim::Three, n).unwrap(),
        );
        let chi = crate::theory::contact_value(Dim::Three, n);
        println!(
            "spheres φ = 0.052, α = 0.7: χ = {chi:.3}, L_c = {dilute:.2}σ dilute, {dense:.2}σ Enskog ({:.3})",
            dense / dilute
        );
        // Shorter than the dilute side, but not by the 1/χ of a viscosity χ times smaller:
        // the collisional transfer gives back what the more frequent collisions take.
        assert!(dense / dilute < 0.97 && dense / dilute > 1.0 / chi);
        assert!(hcs_critical_side_enskog(1.0, Dim::Two, 0.02).is_none());
        let (d9, e9) = (
            hcs_critical_side(0.9, Dim::Two, 0.02).unwrap(),
            hcs_critical_side_enskog(0.9, Dim::Two, 0.02).unwrap(),
        );
        println!("disks n = 0.02, α = 0.9: L_c = {d9:.1}σ dilute, {e9:.1}σ Enskog");
        assert!(e9 < d9 && e9 > 0.97 * d9);
    }

    /// The collision frequency is the dilute gas' nσ^{d−1}√(πT/m)·(2 in d = 2, 4 in d = 3),
    /// and the sheared box of results/shear-band has its slowest layer's decay time.
    #[test]
    fn the_slowest_layers_decay_time_in_collisions() {
        assert!((collision_frequency(Dim::Two, 0.02) - 2.0 * 0.02 * PI.sqrt()).abs() < 1e-15);
        assert!((collision_frequency(Dim::Three, 0.1) - 4.0 * 0.1 * PI.sqrt()).abs() < 1e-15);
        let side = (32000.0f64 / 0.02).sqrt();
        for alpha in [0.7, 0.9] {
            let t = usf_slowest_decay_collisions(alpha, Dim::Two, 0.02, side);
            let half = usf_slowest_decay_collisions(alpha, Dim::Two, 0.02, side / 2.0);
            println!(
                "USF α = {alpha}, L = {side:.0}σ: slowest layer decays in {t:.0} collisions per particle ({half:.0} at L/2)"
            );
            // Towards k⁴ (16 times as fast in a box half as wide) and past the k² of a
            // diffusive mode (4 times), at 12–25 mean free paths.
            assert!(t / half > 8.0 && t / half < 16.5, "{t} / {half}");
            assert!(t > 1000.0, "{t}");
        }
    }

    /// The sheared gas's layers at the Navier–Stokes level: short waves decay at the rate
    /// of viscosity and conduction, none grows at any α from 0.4 to 0.99, and the slowest
    /// decays as k⁴ at long wavelengths (halving k divides its rate by 16).
    #[test]
    fn the_uniform_shear_flows_layers_are_marginal_not_unstable() {
        for d in [Dim::Two, Dim::Three] {
            for alpha in [0.4, 0.5, 0.7, 0.9, 0.99] {
                let mfp = 1.0 / 0.02;
                let worst = (0..200)
                    .map(|j| 2.0 * PI / (mfp * 10f64.powf(-1.0 + 4.0 * j as f64 / 200.0)))
                    .map(|k| usf_growth_rate(alpha, d, 0.02, k))
                    .fold(f64::NEG_INFINITY, f64::max);
                assert!(
                    worst < 1e-11,
                    "d = {} α = {alpha}: a layer grows at {worst:e}",
                    d.get()
                );
            }
            let k = 2.0 * PI / 1e4;
            let (r1, r2) = (
                usf_growth_rate(0.9, d, 0.02, k),
                usf_growth_rate(0.9, d, 0.02, k / 2.0),
            );
            let short = usf_growth_rate(0.9, d, 0.02, 2.0 * PI / 5.0);
            println!(
                "USF, d = {}, α = 0.9, n = 0.02: slowest layer rate {r1:.3e} at L = 10⁴σ, {r2:.3e} at 2·10⁴σ (ratio {:.2}); {short:.3e} at L = 5σ",
                d.get(),
                r1 / r2
            );
            assert!(r1 < 0.0 && (r1 / r2 / 16.0 - 1.0).abs() < 0.05);
            assert!(short < 100.0 * r1);
        }
    }
}
