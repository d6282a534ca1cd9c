//! Peculiar quantities recomputed from every particle (O(N)), for both MD engines: the
//! oracles of their O(1) running sums. Particles are stored at local clocks in the lab frame.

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
pub fn energy_per_particle<const D: usize>(
    pos: &[[f64; D]],
    vel: &[[f64; D]],
    clock: &[f64],
    t: f64,
    a: f64,
) -> f64 {
    let e: f64 = (0..pos.len())
        .map(|i| {
            let u = peculiar(&pos[i], &vel[i], clock[i], t, a);
            0.5 * u.iter().map(|c| c * c).sum::<f64>()
        })
        .sum();
    e / pos.len() as f64
}

/// Σ V / N at time t (zero but for round-off).
pub fn momentum_per_particle<const D: usize>(
    pos: &[[f64; D]],
    vel: &[[f64; D]],
    clock: &[f64],
    t: f64,
    a: f64,
) -> [f64; D] {
    let mut m = [0.0; D];
    for i in 0..pos.len() {
        let u = peculiar(&pos[i], &vel[i], clock[i], t, a);
        (0..D).for_each(|k| m[k] += u[k]);
    }
    m.map(|c| c / pos.len() as f64)
}
