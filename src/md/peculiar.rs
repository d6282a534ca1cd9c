//! Peculiar quantities for both MD engines: the kinetic stress from their O(1) running sums,
//! and its oracles recomputed from every particle (O(N)). Particles come as (position,
//! velocity, local clock) in the lab frame.

/// Kinetic stress over density (xx, yy, zz, xy, xz, yz) of n particles from the running sums
/// [Σ C², Σ C v_y, Σ v_y², Σ v_z²] with C = V_x + a v_y τ_i, τ counted from the sums' origin:
/// Σ V_x² = Σ C² − 2aτ Σ C v_y + a²τ² Σ v_y² and Σ V_x v_y = Σ C v_y − aτ Σ v_y².
#[inline]
pub fn kinetic_stress(sums: [f64; 4], a: f64, tau: f64, n: f64) -> [f64; 6] {
    let [cc, cv, vv, zz] = sums;
    [
        (cc - 2.0 * a * tau * cv + a * a * tau * tau * vv) / n,
        vv / n,
        zz / n,
        (cv - a * tau * vv) / n,
        0.0,
        0.0,
    ]
}

/// Peculiar velocity V = v − a y x̂ of a particle at time t (y may have left [0, L): V is
/// the same for every Lees–Edwards image).
#[inline]
fn peculiar<const D: usize>(r: &[f64; D], v: &[f64; D], clock: f64, t: f64, a: f64) -> [f64; D] {
    let y = r[1] + v[1] * (t - clock);
    let mut u = *v;
    u[0] -= a * y;
    u
}

/// E/N = Σ ½|V|² / N at time t.
pub fn energy_per_particle<'a, const D: usize>(
    particles: impl Iterator<Item = (&'a [f64; D], &'a [f64; D], f64)>,
    t: f64,
    a: f64,
) -> f64 {
    let (mut e, mut n) = (0.0, 0usize);
    for (r, v, c) in particles {
        let u = peculiar(r, v, c, t, a);
        e += 0.5 * u.iter().map(|x| x * x).sum::<f64>();
        n += 1;
    }
    e / n as f64
}

/// Σ V / N at time t (zero but for round-off).
pub fn momentum_per_particle<'a, const D: usize>(
    particles: impl Iterator<Item = (&'a [f64; D], &'a [f64; D], f64)>,
    t: f64,
    a: f64,
) -> [f64; D] {
    let (mut m, mut n) = ([0.0; D], 0usize);
    for (r, v, c) in particles {
        let u = peculiar(r, v, c, t, a);
        (0..D).for_each(|k| m[k] += u[k]);
        n += 1;
    }
    m.map(|x| x / n as f64)
}
