//! What a snapshot's particles say at scales between the particle and the box: the
//! density's structure factor S(k) in shells of |k| (the cooling state's clusters), and
//! the profiles along the velocity gradient y (the sheared gas' band), averaged over
//! snapshots with each one's band moved to the box's middle first.
//!
//! Both read a [`Configuration`] (positions in [0, L)^d, peculiar velocities) and know
//! nothing of where it came from; `usf plot` turns them into fig12 and fig13.

use crate::model::Configuration;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Shells of |k| a snapshot's S(k) is kept in: in d = 2 the wavelengths down to L/32 (99σ
/// in a box of 2 × 10⁵ disks at n = 0.02), in d = 3 down to L/16.
pub fn shells(dim: usize) -> usize {
    if dim == 2 { 32 } else { 16 }
}

/// Slabs along y of a snapshot's profiles: 1000 disks a slab in a box of 32 000, whose
/// temperature is then known to about 3% per snapshot.
pub const BINS: usize = 32;

/// The structure factor of one configuration in shells of |k|: shell s (1 ≤ s ≤ K) holds the
/// box's wave vectors k = (2π/L) m with s − ½ ≤ |m| < s + ½, and S(k) = |Σ_j e^{−ik·r_j}|²/N
/// averaged over them (1 in an ideal gas at every k; a cluster spacing λ raises it near
/// k = 2π/λ). Only valid without shear: a sheared box's images are not periodic in x.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shells {
    pub side: f64,
    /// |k| of shell s = 1, 2, …, K: 2π s/L.
    pub k: Vec<f64>,
    pub s: Vec<f64>,
    /// Wave vectors in each shell (one of each ±k pair).
    pub modes: Vec<u32>,
}

impl Shells {
    /// The shell where S(k) is largest: its wavelength 2π/k is the clusters' spacing, to
    /// the box's resolution L/s.
    pub fn peak(&self) -> Option<(f64, f64)> {
        let (i, s) = self
            .s
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))?;
        Some((self.k[i], *s))
    }

    /// Whether [`Shells::peak`] is a peak the data resolve: above each neighbouring shell by
    /// more than their joint error, a shell's S/√m over its m wave vectors (a Gaussian
    /// density field's |ρ_k|²/N is exponential: its spread is its mean). One snapshot's
    /// shells are all the error there is; a peak not so resolved is only the highest shell.
    pub fn peak_resolved(&self) -> bool {
        let Some((i, _)) = self.s.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else {
            return false;
        };
        let error = |j: usize| self.s[j] / (self.modes[j].max(1) as f64).sqrt();
        [i.checked_sub(1), Some(i + 1).filter(|&j| j < self.s.len())]
            .into_iter()
            .flatten()
            .all(|j| self.s[i] - self.s[j] > error(i).hypot(error(j)))
    }
}

/// S(k) in the shells 1 … `shells` of `c`: the wave vectors of one half-space (S(−k) =
/// S(k)), each particle's phases built as powers of e^{−i2πx/L} along each axis (no
/// trigonometric call per mode), so a shell count K costs about (π/2) K² (d = 2) or
/// (2π/3) K³ (d = 3) complex products per particle.
pub fn structure_factor(c: &Configuration, shells: usize) -> Shells {
    let d = c.dim;
    let kk = shells as i64;
    // The half-space's wave vectors within |m| < K + ½, with their shell.
    let mut vectors: Vec<([i64; 3], usize)> = Vec::new();
    let z = if d == 3 { kk } else { 0 };
    for m3 in 0..=z {
        for m2 in -kk..=kk {
            for m1 in -kk..=kk {
                // One of each ±m: the first non-zero component positive.
                let first = if m3 != 0 {
                    m3
                } else if m2 != 0 {
                    m2
                } else {
                    m1
                };
                if first <= 0 {
                    continue;
                }
                let norm = ((m1 * m1 + m2 * m2 + m3 * m3) as f64).sqrt();
                let shell = norm.round() as usize;
                if (1..=shells).contains(&shell) {
                    vectors.push(([m1, m2, m3], shell));
                }
            }
        }
    }
    let width = 2 * shells + 1;
    let mut sum = vec![(0.0f64, 0.0f64); vectors.len()];
    // Per axis: e^{−i2π m r/L} for m = −K … K, at index m + K.
    let mut phase = vec![[(0.0f64, 0.0f64); 3]; width];
    for (r, _) in &c.particles {
        for (axis, &x) in r.iter().enumerate().take(d) {
            let t = -TAU * x / c.side;
            let unit = (t.cos(), t.sin());
            phase[shells][axis] = (1.0, 0.0);
            for m in 1..=shells {
                let (a, b) = phase[shells + m - 1][axis];
                let p = (a * unit.0 - b * unit.1, a * unit.1 + b * unit.0);
                phase[shells + m][axis] = p;
                phase[shells - m][axis] = (p.0, -p.1);
            }
        }
        for (acc, (m, _)) in sum.iter_mut().zip(&vectors) {
            let at = |axis: usize| phase[(m[axis] + kk) as usize][axis];
            let (a, b) = at(0);
            let (e, f) = at(1);
            let (mut re, mut im) = (a * e - b * f, a * f + b * e);
            if d == 3 {
                let (g, h) = at(2);
                (re, im) = (re * g - im * h, re * h + im * g);
            }
            acc.0 += re;
            acc.1 += im;
        }
    }
    let n = c.particles.len().max(1) as f64;
    let mut s = vec![0.0; shells];
    let mut modes = vec![0u32; shells];
    for ((re, im), (_, shell)) in sum.iter().zip(&vectors) {
        s[shell - 1] += (re * re + im * im) / n;
        modes[shell - 1] += 1;
    }
    for (v, &m) in s.iter_mut().zip(&modes) {
        *v /= f64::from(m.max(1));
    }
    Shells {
        side: c.side,
        k: (1..=shells).map(|s| TAU * s as f64 / c.side).collect(),
        s,
        modes,
    }
}

/// Which of a snapshot's lowest modes along y the profiles are aligned on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Crest {
    /// The density's (first: `Crest as usize` indexes [`ProfileSample::by_crest`]): |Σ e^{iky}|²/N.
    Density,
    /// u_x's: |Σ V_x e^{iky}|²/Σ V_x² (the shear band's velocity wave).
    Velocity,
}

impl Crest {
    pub fn name(self) -> &'static str {
        match self {
            Crest::Density => "density",
            Crest::Velocity => "uₓ",
        }
    }
}

/// The lowest mode along y, k = 2π/L, of the density and of V_x, each over its ideal-gas
/// value (as `model::Modes`), and the phase of each (its crest at y = L·phase/2π).
pub fn lowest_y_modes(c: &Configuration) -> [(f64, f64); 2] {
    let k = TAU / c.side;
    let (mut dc, mut ds, mut vc, mut vs, mut v2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (r, v) in &c.particles {
        let (s, co) = (k * r[1]).sin_cos();
        dc += co;
        ds += s;
        vc += v[0] * co;
        vs += v[0] * s;
        v2 += v[0] * v[0];
    }
    let n = c.particles.len().max(1) as f64;
    [
        ((dc * dc + ds * ds) / n, ds.atan2(dc)),
        (
            (vc * vc + vs * vs) / v2.max(f64::MIN_POSITIVE),
            vs.atan2(vc),
        ),
    ]
}

/// One configuration's profiles along y in `bins` slabs, the slab at y' = (y − y_c + L/2)
/// mod L where y_c is the crest of the mode of that `phase` (from [`lowest_y_modes`]):
/// density over the mean, temperature over the configuration's mean temperature,
/// (u_x − a y) over its square root (velocities are peculiar: u_x − a y is their slab mean).
fn profile(c: &Configuration, bins: usize, phase: f64) -> [Vec<f64>; 3] {
    let d = c.dim as f64;
    let yc = c.side * phase.rem_euclid(TAU) / TAU;
    let mut count = vec![0.0f64; bins];
    let mut mom = vec![[0.0f64; 3]; bins];
    let mut v2 = vec![0.0f64; bins];
    for (r, v) in &c.particles {
        let y = (r[1] - yc + 0.5 * c.side).rem_euclid(c.side);
        let b = ((y / c.side * bins as f64) as usize).min(bins - 1);
        count[b] += 1.0;
        for a in 0..3 {
            mom[b][a] += v[a];
        }
        v2[b] += v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    }
    let n = c.particles.len().max(1) as f64;
    // Each slab's temperature about its own mean velocity; the mean over the particles of
    // these (not of all peculiar speeds, which a velocity wave would raise) is the unit.
    let mut local = vec![f64::NAN; bins];
    let mut ux = vec![f64::NAN; bins];
    for b in 0..bins {
        let m = count[b];
        if m > 0.0 {
            let u: Vec<f64> = mom[b].iter().map(|p| p / m).collect();
            let u2: f64 = u.iter().map(|x| x * x).sum();
            local[b] = (v2[b] / m - u2) / d;
            ux[b] = u[0];
        }
    }
    let t_mean = (0..bins)
        .filter(|&b| count[b] > 0.0)
        .map(|b| count[b] * local[b])
        .sum::<f64>()
        / n;
    let t_unit = t_mean.max(f64::MIN_POSITIVE);
    let thermal = t_unit.sqrt();
    let density = count.iter().map(|m| m * bins as f64 / n).collect();
    let temperature = local.iter().map(|t| t / t_unit).collect();
    let ux = ux.iter().map(|u| u / thermal).collect();
    [density, temperature, ux]
}

/// What one configuration gives the time-averaged profiles: its lowest modes along y and
/// its profiles aligned on each of their crests (which one is used is known only once
/// every snapshot has been seen: see [`average`]), so that no configuration is kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProfileSample {
    pub modes: [f64; 2],
    pub by_crest: [[Vec<f64>; 3]; 2],
}

pub fn sample(c: &Configuration, bins: usize) -> ProfileSample {
    let modes = lowest_y_modes(c);
    ProfileSample {
        modes: [modes[0].0, modes[1].0],
        by_crest: [profile(c, bins, modes[0].1), profile(c, bins, modes[1].1)],
    }
}

/// Profiles averaged over snapshots, with error bars from batch means of consecutive
/// snapshots (successive ones are correlated: a band lives for many of them).
#[derive(Clone, Debug, PartialEq)]
pub struct Profiles {
    pub crest: Crest,
    pub snapshots: usize,
    /// Batches the error bars come from.
    pub batches: usize,
    /// Slab centres over L.
    pub y: Vec<f64>,
    /// (mean, standard error) per slab, for density, temperature, u_x − a y.
    pub fields: [Vec<(f64, f64)>; 3],
    /// The mean of the lowest modes along y over their ideal-gas values (density, u_x).
    pub modes: [f64; 2],
}

/// Batches of consecutive snapshots the error bars are taken over.
pub const BATCHES: usize = 6;

/// The time average of the samples of configurations in time order, aligned on the crest
/// of whichever of the two lowest modes along y stands higher over its ideal-gas value on
/// average (an aligned noise makes a bump of its own: compare with a homogeneous gas);
/// `None` for fewer than 2 × [`BATCHES`] samples. The last m mod [`BATCHES`] are left out.
pub fn average(samples: &[ProfileSample]) -> Option<Profiles> {
    let m = samples.len();
    let bins = samples.first()?.by_crest[0][0].len();
    if m < 2 * BATCHES || bins == 0 {
        return None;
    }
    let per = m / BATCHES;
    let used = &samples[..per * BATCHES];
    let mut modes = [0.0; 2];
    for s in used {
        modes[0] += s.modes[0] / used.len() as f64;
        modes[1] += s.modes[1] / used.len() as f64;
    }
    let crest = if modes[1] > modes[0] {
        Crest::Velocity
    } else {
        Crest::Density
    };
    let c = crest as usize;
    let fields = std::array::from_fn(|f| {
        (0..bins)
            .map(|b| {
                let means: Vec<f64> = used
                    .chunks(per)
                    .map(|part| part.iter().map(|s| s.by_crest[c][f][b]).sum::<f64>() / per as f64)
                    .collect();
                let mean = means.iter().sum::<f64>() / BATCHES as f64;
                let var =
                    means.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (BATCHES - 1) as f64;
                (mean, (var / BATCHES as f64).sqrt())
            })
            .collect()
    });
    Some(Profiles {
        crest,
        snapshots: used.len(),
        batches: BATCHES,
        y: (0..bins).map(|b| (b as f64 + 0.5) / bins as f64).collect(),
        fields,
        modes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// A peak is resolved only above each neighbour by more than their joint error S/√m.
    #[test]
    fn a_peak_stands_above_its_neighbours_by_more_than_their_error() {
        let shells = |s: [f64; 3], modes: [u32; 3]| Shells {
            side: 1.0,
            k: vec![1.0, 2.0, 3.0],
            s: s.to_vec(),
            modes: modes.to_vec(),
        };
        // 10 ± 5 against 3 ± 1.2: 7 above, the joint error 5.1.
        assert!(shells([10.0, 3.0, 2.0], [4, 6, 8]).peak_resolved());
        // 10 ± 5 against 6 ± 2.4: 4 above, within 5.5.
        assert!(!shells([10.0, 6.0, 2.0], [4, 6, 8]).peak_resolved());
        // In the middle, both neighbours count: 10 ± 2 above 2 ± 0.4 but not above 9 ± 1.8.
        assert!(!shells([2.0, 10.0, 9.0], [25, 25, 25]).peak_resolved());
        assert!(shells([2.0, 10.0, 3.0], [25, 25, 25]).peak_resolved());
    }

    fn ideal(dim: usize, n: usize, side: f64, seed: u64) -> Configuration {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        Configuration {
            dim,
            side,
            offset: 0.0,
            particles: (0..n)
                .map(|_| {
                    let mut r = [0.0; 3];
                    let mut v = [0.0; 3];
                    for a in 0..dim {
                        r[a] = side * rng.random::<f64>();
                        v[a] = rng.random::<f64>() - 0.5;
                    }
                    (r, v)
                })
                .collect(),
        }
    }

    /// An ideal gas has S(k) = 1 at every k: each shell's mean over its m modes scatters
    /// by 1/√m about it (|ρ_k|²/N is exponential with mean 1), so 5/√m bounds it.
    #[test]
    fn an_ideal_gas_has_a_flat_structure_factor() {
        for (dim, n, shells) in [(2, 4000, 12), (3, 4000, 6)] {
            let s = structure_factor(&ideal(dim, n, 50.0, 7), shells);
            for ((&k, &v), &m) in s.k.iter().zip(&s.s).zip(&s.modes) {
                println!("d = {dim}: k = {k:.3}, S = {v:.3} over {m} modes");
                assert!((v - 1.0).abs() < 5.0 / f64::from(m).sqrt(), "S({k}) = {v}");
            }
            // Every half-space vector counted once: shell 1 holds 2 (d = 2) or 3 (d = 3)
            // axis vectors and, in d = 2, the diagonal ones round to 1 too.
            assert_eq!(s.modes[0], if dim == 2 { 4 } else { 9 });
        }
    }

    /// Particles on planes 10 apart in a box of 50: the density repeats at k = 2π/10,
    /// shell 5, where S(k) is N for the wave vectors along the planes' normal.
    #[test]
    fn planes_put_the_peak_at_their_spacing() {
        let mut c = ideal(2, 2000, 50.0, 3);
        for (r, _) in &mut c.particles {
            r[0] = 10.0 * (r[0] / 10.0).floor() + 5.0;
        }
        let s = structure_factor(&c, 8);
        let (k, peak) = s.peak().unwrap();
        assert!((k - TAU / 10.0).abs() < 1e-12, "peak at k = {k}");
        assert!(peak > 100.0, "S at the peak: {peak}");
    }

    /// A sinusoidal density along y, its crest at a random place: aligned, the profile's
    /// maximum sits at the box's middle, and its amplitude is the wave's.
    #[test]
    fn profiles_align_the_crest_at_the_middle() {
        let side = 100.0;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let configs: Vec<Configuration> = (0..12)
            .map(|k| {
                let shift = side * rng.random::<f64>();
                let mut c = ideal(2, 20000, side, k);
                for (r, _) in &mut c.particles {
                    // Rejection to a density 1 + 0.5 cos(2π(y − shift)/L).
                    loop {
                        let y = side * rng.random::<f64>();
                        let w = 1.0 + 0.5 * (TAU * (y - shift) / side).cos();
                        if 1.5 * rng.random::<f64>() < w {
                            r[1] = y;
                            break;
                        }
                    }
                }
                c
            })
            .collect();
        let samples: Vec<ProfileSample> = configs.iter().map(|c| sample(c, 10)).collect();
        let p = average(&samples).unwrap();
        assert_eq!(p.crest, Crest::Density);
        let density: Vec<f64> = p.fields[0].iter().map(|x| x.0).collect();
        println!("{density:.3?}");
        let top = density
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0;
        assert!(top == 4 || top == 5, "crest in slab {top}");
        // The slab mean of 1 + 0.5 cos over the middle slabs (width L/10 about ±L/20):
        // 1 + 0.5 sinc(π/10) cos(π/10) ≈ 1.468; the bar is that of 12 × 2000 particles.
        let (mean, err) = p.fields[0][4];
        assert!((mean - 1.468).abs() < 4.0 * err.max(0.01), "{mean} ± {err}");
    }
}
