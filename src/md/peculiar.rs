//! Peculiar quantities for both MD engines recomputed from every particle (O(N)): the
//! oracles of the running sums (`md::energy`), the configuration and the Fourier modes. Particles come as (position,
//! velocity, local clock) in the lab frame.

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

/// Positions in the box [0, L)^d and peculiar velocities at time t: the configuration a
/// snapshot writes. `offset` is the Lees–Edwards image offset Δ(t) = aLt mod L; a particle
/// stored beyond y ∈ [0, L) is moved to its image inside (x − Δ per box up), which leaves
/// its peculiar velocity as it is.
pub fn configuration<'a, const D: usize>(
    particles: impl Iterator<Item = (&'a [f64; D], &'a [f64; D], f64)>,
    t: f64,
    a: f64,
    l: f64,
    offset: f64,
) -> Vec<([f64; D], [f64; D])> {
    particles
        .map(|(r, v, c)| {
            let u = peculiar(r, v, c, t, a);
            let mut x: [f64; D] = std::array::from_fn(|k| r[k] + v[k] * (t - c));
            let boxes = (x[1] / l).floor();
            x[1] -= boxes * l;
            x[0] -= boxes * offset;
            for xk in x.iter_mut() {
                *xk = xk.rem_euclid(l);
                // rem_euclid of a tiny negative number rounds to l itself.
                if *xk >= l {
                    *xk = 0.0;
                }
            }
            (x, u)
        })
        .collect()
}

/// Per axis: Σ e^{iθ} and Σ V⊥ e^{iθ} (as re, im), Σ V⊥², and the particles counted.
struct FourierSums {
    rho: [[f64; 2]; 3],
    flow: [[f64; 2]; 3],
    norm: [f64; 3],
    n: usize,
}

/// The sums over the particles of a box of side `l` at time t, with `strain` the
/// Lees–Edwards strain a t reduced to [−½, ½): the sheared wave vector along x is the one
/// every image of a particle agrees on.
fn fourier_sums<'a, const D: usize>(
    particles: impl Iterator<Item = (&'a [f64; D], &'a [f64; D], f64)>,
    t: f64,
    a: f64,
    l: f64,
    strain: f64,
) -> FourierSums {
    let k = std::f64::consts::TAU / l;
    let mut sums = FourierSums {
        rho: [[0.0; 2]; 3],
        flow: [[0.0; 2]; 3],
        norm: [0.0; 3],
        n: 0,
    };
    for (r, v, c) in particles {
        let dt = t - c;
        let x = r[0] + v[0] * dt;
        let y = r[1] + v[1] * dt;
        let u = peculiar(r, v, c, t, a);
        let mut phase = [k * (x - strain * y), k * y, 0.0];
        let mut across = [u[1], u[0], 0.0];
        if D == 3 {
            phase[2] = k * (r[2] + v[2] * dt);
            across[2] = u[0];
        }
        for ax in 0..D {
            let (s, co) = phase[ax].sin_cos();
            sums.rho[ax][0] += co;
            sums.rho[ax][1] += s;
            sums.flow[ax][0] += across[ax] * co;
            sums.flow[ax][1] += across[ax] * s;
            sums.norm[ax] += across[ax] * across[ax];
        }
        sums.n += 1;
    }
    sums
}

/// The lowest Fourier modes ([`crate::model::Modes`]) of particles in a box of side `l` at
/// time t (see [`fourier_sums`]).
pub fn modes<'a, const D: usize>(
    particles: impl Iterator<Item = (&'a [f64; D], &'a [f64; D], f64)>,
    t: f64,
    a: f64,
    l: f64,
    strain: f64,
) -> crate::model::Modes {
    let FourierSums { rho, flow, norm, n } = fourier_sums(particles, t, a, l, strain);
    let mut m = crate::model::Modes::default();
    for ax in 0..D {
        m.density[ax] = (rho[ax][0].powi(2) + rho[ax][1].powi(2)) / n as f64;
        m.velocity[ax] = if norm[ax] > 0.0 {
            (flow[ax][0].powi(2) + flow[ax][1].powi(2)) / norm[ax]
        } else {
            0.0
        };
    }
    m
}

/// The transverse velocity modes' amplitudes (`Model::transverse_mode`): Σ V⊥ e^{iθ}/√N.
pub fn transverse_mode<'a, const D: usize>(
    particles: impl Iterator<Item = (&'a [f64; D], &'a [f64; D], f64)>,
    t: f64,
    a: f64,
    l: f64,
    strain: f64,
) -> [[f64; 2]; 3] {
    let sums = fourier_sums(particles, t, a, l, strain);
    let scale = 1.0 / (sums.n.max(1) as f64).sqrt();
    sums.flow.map(|z| z.map(|x| x * scale))
}

#[cfg(test)]
mod tests {
    use super::modes;
    use rand::RngExt;

    type Particle = ([f64; 2], [f64; 2], f64);

    /// Uniform positions; lab velocities the shear profile a y x̂ plus uniform noise.
    fn gas(n: usize, l: f64, a: f64, seed: u64) -> Vec<Particle> {
        let mut rng = crate::rng::seeded(seed);
        (0..n)
            .map(|_| {
                let r = [rng.random::<f64>() * l, rng.random::<f64>() * l];
                let v = [
                    a * r[1] + rng.random::<f64>() - 0.5,
                    rng.random::<f64>() - 0.5,
                ];
                (r, v, 0.0)
            })
            .collect()
    }

    fn of(p: &[Particle], a: f64, l: f64, strain: f64) -> crate::model::Modes {
        modes(p.iter().map(|(r, v, c)| (r, v, *c)), 0.0, a, l, strain)
    }

    /// Uncorrelated positions and velocities: every mode is an exponential variable of mean
    /// 1, so the mean of 400 configurations is 1 within 4 × 1/√400.
    #[test]
    fn an_ideal_gas_has_every_ratio_one() {
        let (n, l, a) = (1000, 100.0, 0.01);
        let mut sum = crate::model::Modes::default();
        let m = 400;
        for seed in 0..m {
            let x = of(&gas(n, l, a, seed), a, l, 0.3);
            for ax in 0..2 {
                sum.density[ax] += x.density[ax] / m as f64;
                sum.velocity[ax] += x.velocity[ax] / m as f64;
            }
        }
        println!("ideal gas, mean of {m}: {sum:?}");
        for ax in 0..2 {
            assert!((sum.density[ax] - 1.0).abs() < 0.2, "{sum:?}");
            assert!((sum.velocity[ax] - 1.0).abs() < 0.2, "{sum:?}");
        }
        assert_eq!(sum.density[2], 0.0);
    }

    /// A particle moved to a Lees–Edwards image (y + L, x + Δ, v_x + aL) is the same
    /// particle: no mode may change.
    #[test]
    fn lees_edwards_images_give_the_same_modes() {
        let (n, l, a, strain) = (500, 50.0, 0.02, -0.37);
        let mut p = gas(n, l, a, 9);
        let before = of(&p, a, l, strain);
        for (k, (r, v, _)) in p.iter_mut().enumerate() {
            let ky = [1.0, -1.0, 0.0][k % 3];
            r[1] += ky * l;
            r[0] += ky * strain * l + [0.0, l, -2.0 * l][k % 3];
            v[0] += ky * a * l;
        }
        let after = of(&p, a, l, strain);
        for ax in 0..2 {
            assert!((before.density[ax] - after.density[ax]).abs() < 1e-9 * n as f64);
            assert!((before.velocity[ax] - after.velocity[ax]).abs() < 1e-9 * n as f64);
        }
    }

    /// Layers along y (density ∝ 1 + cos ky) and a sinusoidal band u_x ∝ sin ky: the y
    /// modes grow with N (|ρ_k|²/N = N/4 for the layers), the others stay near 1.
    #[test]
    fn layers_and_bands_show_in_the_y_modes() {
        let (n, l) = (4000, 200.0);
        let k = std::f64::consts::TAU / l;
        let mut rng = crate::rng::seeded(4);
        let mut p = Vec::new();
        while p.len() < n {
            let y = rng.random::<f64>() * l;
            if rng.random::<f64>() < 0.5 * (1.0 + (k * y).cos()) {
                let x = rng.random::<f64>() * l;
                let vx = (rng.random::<f64>() - 0.5) + 0.5 * (k * y).sin();
                p.push(([x, y], [vx, rng.random::<f64>() - 0.5], 0.0));
            }
        }
        let m = of(&p, 0.0, l, 0.0);
        println!("layers and a band: {m:?}");
        assert!((m.density[1] / (n as f64 / 4.0) - 1.0).abs() < 0.1, "{m:?}");
        assert!(m.velocity[1] > 100.0 && m.density[0] < 10.0, "{m:?}");
    }
}
