//! Initial states shared by both MD engines: random non-overlapping positions (random
//! sequential insertion, checked on a grid so it costs O(1) per attempt) and Maxwellian
//! peculiar velocities with zero total momentum and exactly the requested temperature.

use super::params::MdParams;
use crate::model::{ModelError, check_scene};
use crate::rng::TrajectoryRng;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};

pub fn validate(p: &MdParams) -> Result<(), ModelError> {
    check_scene(
        "MD",
        p.particles,
        p.restitution,
        &[
            ("density", p.density, true),
            ("temperature", p.temperature, true),
            ("shear rate", p.shear_rate, false),
            ("tc", p.tc, false),
            ("anti-drag rate", p.anti_drag, false),
        ],
    )?;
    if p.anti_drag > 0.0 && p.shear_rate > 0.0 {
        return Err(ModelError::InvalidScene(
            "the anti-drag holds the unsheared gas steady: give it with shear_rate = 0 only".into(),
        ));
    }
    Ok(())
}

/// Random sequential insertion cannot fill more of the box than its jamming coverage:
/// 0.547 for disks, 0.385 for spheres.
const JAMMING: [f64; 2] = [0.547, 0.385];

/// Whether `particles` hard disks (d = 2) or spheres (d = 3) of unit diameter can be placed
/// at `density` by random insertion in a box of at least 3σ: refused before a run starts
/// rather than failing every trajectory.
pub fn check_placement(d: crate::theory::Dim, particles: u64, density: f64) -> Result<(), String> {
    let df = d.f();
    let l = (particles as f64 / density).powf(1.0 / df);
    if l < 3.0 {
        return Err(format!(
            "{particles} particles at density {density} fill a box of side {l:.2}σ, below the 3σ MD needs: use more particles or a lower density"
        ));
    }
    let (phi, jam) = match d {
        crate::theory::Dim::Two => (std::f64::consts::PI / 4.0 * density, JAMMING[0]),
        crate::theory::Dim::Three => (std::f64::consts::PI / 6.0 * density, JAMMING[1]),
    };
    if phi >= jam {
        return Err(format!(
            "{density} is a packing fraction of {phi:.3}, beyond the {jam} that random insertion of {} can reach: MD cannot place the particles; lower the density",
            if d == crate::theory::Dim::Two {
                "disks"
            } else {
                "spheres"
            }
        ));
    }
    Ok(())
}

/// Box side, positions in [0, L)^d and lab-frame velocities (peculiar + a y x̂).
pub type State<const D: usize> = (f64, Vec<[f64; D]>, Vec<[f64; D]>);

pub fn initial_state<const D: usize>(
    p: &MdParams,
    rng: &mut TrajectoryRng,
) -> Result<State<D>, ModelError> {
    validate(p)?;
    let n = p.particles;
    let l = (n as f64 / p.density).powf(1.0 / D as f64);
    if l < 3.0 {
        return Err(ModelError::InvalidScene(format!(
            "box side {l:.2}σ is too small: use more particles"
        )));
    }
    // Grid of cells of side ≥ 1 (an overlap can only be with the 3^d neighbouring cells)
    // and about one particle each, as linked lists: 8 bytes a particle whatever the
    // density (a list per cell of side σ took 1.2 kB a particle in the paper's dilute gas).
    let side = (1.0 / p.density).powf(1.0 / D as f64).max(1.0);
    let g = (((l / side).floor() as usize).max(1)).min(1 << (60 / D));
    let side = l / g as f64;
    let cell_of = |r: &[f64; D]| -> [usize; D] {
        std::array::from_fn(|k| ((r[k] / side) as usize).min(g - 1))
    };
    let index = |c: &[usize; D]| c.iter().fold(0usize, |acc, &ck| acc * g + ck);
    const END: u32 = u32::MAX;
    let mut head: Vec<u32> = vec![END; g.pow(D as u32)];
    let mut next: Vec<u32> = Vec::with_capacity(n);
    let mut pos: Vec<[f64; D]> = Vec::with_capacity(n);
    let mut attempts = 0u64;
    while pos.len() < n {
        attempts += 1;
        if attempts > 1000 * n as u64 {
            let phi = if D == 2 {
                std::f64::consts::PI / 4.0 * p.density
            } else {
                std::f64::consts::PI / 6.0 * p.density
            };
            return Err(ModelError::InvalidScene(format!(
                "could not place {n} non-overlapping particles at density {} (packing fraction {phi:.3}) by random insertion; random insertion jams near 0.55 (disks) and 0.38 (spheres)",
                p.density
            )));
        }
        let r: [f64; D] = std::array::from_fn(|_| l * rng.random::<f64>());
        let c = cell_of(&r);
        let mut free = true;
        let span = if g >= 3 { 3usize } else { g };
        'search: for k in 0..span.pow(D as u32) {
            let mut nb = [0usize; D];
            let mut rem = k;
            for (d, slot) in nb.iter_mut().enumerate() {
                let off = (rem % span) as isize - if g >= 3 { 1 } else { 0 };
                rem /= span;
                *slot = ((c[d] as isize + off).rem_euclid(g as isize)) as usize;
            }
            let mut j = head[index(&nb)];
            while j != END {
                if min_image_distance2(&r, &pos[j as usize], l) < 1.0 {
                    free = false;
                    break 'search;
                }
                j = next[j as usize];
            }
        }
        if free {
            let h = &mut head[index(&c)];
            next.push(*h);
            *h = pos.len() as u32;
            pos.push(r);
        }
    }
    let mut vel: Vec<[f64; D]> = (0..n)
        .map(|_| std::array::from_fn(|_| Distribution::<f64>::sample(&StandardNormal, &mut *rng)))
        .collect();
    let mut mean = [0.0; D];
    vel.iter()
        .for_each(|v| (0..D).for_each(|k| mean[k] += v[k] / n as f64));
    vel.iter_mut()
        .for_each(|v| (0..D).for_each(|k| v[k] -= mean[k]));
    let kinetic: f64 = vel
        .iter()
        .map(|v| v.iter().map(|c| c * c).sum::<f64>())
        .sum::<f64>()
        / (D * n) as f64;
    let scale = (p.temperature / kinetic).sqrt();
    for (v, r) in vel.iter_mut().zip(&pos) {
        v.iter_mut().for_each(|c| *c *= scale);
        v[0] += p.shear_rate * r[1]; // the lab frame carries the shear profile
    }
    Ok((l, pos, vel))
}

pub fn min_image_distance2<const D: usize>(a: &[f64; D], b: &[f64; D], l: f64) -> f64 {
    (0..D)
        .map(|k| {
            let d = a[k] - b[k];
            let d = d - l * (d / l).round();
            d * d
        })
        .sum()
}
