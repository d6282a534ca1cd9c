//! Detectors of results not to trust, computed from the finished trajectories: the Fourier
//! modes of an inhomogeneous flow, collapsed trajectories, the halves of the measurement.

use super::SceneRecord;
use crate::scene::Scene;
use crate::stats::Estimate;
use crate::trajectory::ModeBin;
use serde::{Deserialize, Serialize};

/// The detectors a running scene can already show (`usf monitor`), from its finished
/// trajectories: the largest Fourier-mode ratio, collapsed trajectories, the share of
/// collisions the TC guard made elastic, and the halves' difference in σ. Each item is
/// marked with "!" where the summary would flag it.
pub fn live_detectors(scene: &Scene, rec: &SceneRecord) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(s) = structure(rec, scene.dim.get(), scene.shear_rate != 0.0) {
        let mark = if s.max.value > INHOMOGENEOUS { "!" } else { "" };
        out.push(if s.max.error.is_finite() && !s.max.thin() {
            format!("{mark}modes {:.1} ± {:.1}×", s.max.value, s.max.error)
        } else {
            format!("{mark}modes {:.1}× (±: {:.0} dof)", s.max.value, s.max.dof)
        });
    }
    if let Some(rates) = collision_rates(scene, rec) {
        let max = rates.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mark = if max > COLLISION_RUNAWAY { "!" } else { "" };
        out.push(format!("{mark}collisions {max:.1}× the grid's"));
    }
    let courses = collision_courses(scene, rec);
    if !courses.is_empty() {
        let growth = max_growth(&courses);
        let mark = if growth > COLLISION_GROWTH { "!" } else { "" };
        out.push(format!("{mark}collision rate ×{growth:.1} within"));
    }
    let collapsed = collapsed(rec);
    if collapsed > 0 {
        out.push(format!("!collapsed {collapsed}"));
    }
    let (fired, collisions) = rec.done.values().fold((0u64, 0u64), |(f, c), t| {
        let tc = t
            .end
            .guards
            .iter()
            .find(|g| g.0 == "tc_elastic")
            .map_or(0, |g| g.1);
        (f + tc, c + t.end.collisions)
    });
    if fired > 0 {
        out.push(format!(
            "!TC {:.2}%",
            100.0 * fired as f64 / collisions.max(1) as f64
        ));
    }
    if let Some(d) = half_difference(rec)
        && d.error > 0.0
    {
        let sigmas = d.value / d.error;
        let mark = if rec.done.len() >= 8 && sigmas.abs() > STATIONARITY_SIGMAS {
            "!"
        } else {
            ""
        };
        out.push(format!("{mark}halves {sigmas:+.1}σ"));
    }
    out
}

/// Beyond this many counted collisions per particle per collision per particle of the
/// sampling grid (the homogeneous gas at the reference temperature), a trajectory's gas
/// collides so much more often than the gas the grid assumes that its dense regions are
/// approaching inelastic collapse (or the flow has heated it far past T_ref). A homogeneous
/// gas gives about 1; results/hcs-clusters-long 6.7 and 8.8 over 300 grid units, and the
/// trial past it 22–102 per grid unit.
pub(super) const COLLISION_RUNAWAY: f64 = 3.0;

/// Per finished MD trajectory, its measured collisions per particle (each collision
/// counting for both) over the grid's over the measurement, over the Enskog χ of the
/// scene's density: the collision rate against the homogeneous gas' at T_ref (a gas
/// heated to T collides √(T/T_ref) times as often), from a count the trajectory already
/// keeps — nothing is added to MD's hot path. `None` for models that count no
/// collisions of their own or a measurement of no length.
pub(super) fn collision_rates(scene: &Scene, rec: &SceneRecord) -> Option<Vec<f64>> {
    if scene.model != crate::scene::ModelKind::Md || scene.measure <= 0.0 {
        return None;
    }
    // The grid counts the dilute gas' collisions: the dense gas' χ is not a cluster.
    let chi = crate::theory::contact_value(scene.dim, scene.density);
    let rates: Vec<f64> = rec
        .done
        .values()
        .map(|t| {
            2.0 * t.end.measured_collisions as f64 / (scene.particles as f64 * scene.measure * chi)
        })
        .collect();
    (!rates.is_empty()).then_some(rates)
}

/// The summary's `collision_rate`: the rates of [`collision_rates`], their mean and largest,
/// and where the trajectories' mode histories kept the grid's collisions, their course
/// within the run (`within`: [`collision_courses`]).
pub(super) fn collision_rate(
    rates: Vec<f64>,
    courses: &[(u64, CollisionCourse)],
) -> super::CollisionRate {
    super::CollisionRate {
        mean: rates.iter().sum::<f64>() / rates.len() as f64,
        max: rates.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        per_trajectory: rates,
        threshold: COLLISION_RUNAWAY,
        within: (!courses.is_empty()).then(|| super::CollisionsWithin {
            trajectories: courses.iter().map(|c| c.0).collect(),
            early: courses.iter().map(|c| c.1.early).collect(),
            late: courses.iter().map(|c| c.1.late).collect(),
            early_span: courses.iter().map(|c| c.1.early_span).collect(),
            late_span: courses.iter().map(|c| c.1.late_span).collect(),
            growth: courses.iter().map(|c| c.1.growth()).collect(),
            max_growth: max_growth(courses),
            threshold: COLLISION_GROWTH,
            stretches: courses
                .iter()
                .take(MODES_CSV_TRAJECTORIES)
                .map(|c| c.1.stretches.clone())
                .collect(),
        }),
    }
}

/// Beyond this ratio of a trajectory's collision rate over the last quarter of its
/// measurement to its rate over the first quarter, the rate runs away within the run: the
/// gas collides twice as often as it did, where a steady state (sheared, or the cooling
/// state held at T_ref) keeps its rate within the few per cent its temperature wanders by
/// (counted collisions per quarter: millions, their own noise far below). A cooling state
/// gathering into clusters, on its way to inelastic collapse, crosses it.
pub(super) const COLLISION_GROWTH: f64 = 2.0;

/// One trajectory's collision rate within its run, from the looks of its mode history
/// (`ModeBin::grid` beside `from`/`to`): per stretch between successive looks, [grid
/// collisions per particle at its start, at its end, the counted collisions per particle
/// over the grid's over χ]; and the rate over the first and the last quarter of the span.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct CollisionCourse {
    pub(super) stretches: Vec<[f64; 3]>,
    pub(super) early: f64,
    pub(super) late: f64,
    /// The grid's collisions per particle `early` and `late` were measured between: the
    /// looks nearest the quarters.
    pub(super) early_span: [f64; 2],
    pub(super) late_span: [f64; 2],
}

impl CollisionCourse {
    pub(super) fn growth(&self) -> f64 {
        self.late / self.early
    }
}

/// The course of a history's collision rate over `chi` (the dense gas' own factor, not a
/// cluster's); `None` without the grid's collisions (partials of format 6 and before) or
/// with fewer than three distinct looks (no first and last quarter to compare).
pub(super) fn collision_course(history: &[ModeBin], chi: f64) -> Option<CollisionCourse> {
    let mut points: Vec<(f64, f64)> = Vec::new();
    for b in history {
        let g = b.grid?;
        for p in [(g[0] as f64, b.from as f64), (g[1] as f64, b.to as f64)] {
            if points.last().is_none_or(|q| p.0 > q.0) {
                points.push(p);
            }
        }
    }
    let n = points.len();
    if n < 3 {
        return None;
    }
    let rate = |a: (f64, f64), b: (f64, f64)| (b.1 - a.1) / (b.0 - a.0) / chi;
    let (g0, g1) = (points[0].0, points[n - 1].0);
    let quarter = 0.25 * (g1 - g0);
    let nearest = |g: f64| {
        (0..n)
            .min_by(|&a, &b| (points[a].0 - g).abs().total_cmp(&(points[b].0 - g).abs()))
            .expect("three points")
    };
    let early = nearest(g0 + quarter).clamp(1, n - 1);
    let late = nearest(g1 - quarter).clamp(0, n - 2);
    Some(CollisionCourse {
        stretches: points
            .windows(2)
            .map(|w| [w[0].0, w[1].0, rate(w[0], w[1])])
            .collect(),
        early: rate(points[0], points[early]),
        late: rate(points[late], points[n - 1]),
        early_span: [g0, points[early].0],
        late_span: [points[late].0, g1],
    })
}

/// [`collision_course`] of every finished MD trajectory that has one, by trajectory.
pub(super) fn collision_courses(scene: &Scene, rec: &SceneRecord) -> Vec<(u64, CollisionCourse)> {
    if scene.model != crate::scene::ModelKind::Md {
        return Vec::new();
    }
    let chi = crate::theory::contact_value(scene.dim, scene.density);
    rec.done
        .iter()
        .filter_map(|(k, t)| {
            Some((
                *k,
                collision_course(&t.end.structure.as_ref()?.history, chi)?,
            ))
        })
        .collect()
}

/// The largest [`CollisionCourse::growth`] of the courses.
pub(super) fn max_growth(courses: &[(u64, CollisionCourse)]) -> f64 {
    courses
        .iter()
        .map(|c| c.1.growth())
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Trajectories that stopped in an inelastic collapse.
pub(super) fn collapsed(rec: &SceneRecord) -> usize {
    rec.failed
        .values()
        .filter(|e| e.error.as_deref().is_some_and(|m| m.contains(COLLAPSE)))
        .count()
}

/// How a collapsed trajectory's error reads (`ModelError::Collapse`).
pub(super) const COLLAPSE: &str = "inelastic collapse";

/// A mode ratio beyond which a scene is flagged inhomogeneous. A homogeneous gas gives
/// about 1 (S(k) of the hard-disk fluid at n = 0.02 is 0.94; the sheared gas' long-range
/// correlations raise the lowest modes somewhat); a cluster or band of the box's size
/// gives tens to hundreds.
pub(super) const INHOMOGENEOUS: f64 = 3.0;

/// Fewer degrees of freedom than this behind a mode's error bar and the summary says so
/// (`few_mode_error_units`): a standard error from 7 spreads is itself uncertain by ±27%.
pub(super) const MIN_MODE_DOF: f64 = 7.0;

/// Where a mode's error bar comes from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ErrorFrom {
    /// The spread of the trajectories' means: independent by construction.
    #[serde(rename = "trajectories")]
    Trajectories,
    /// Batch means over each trajectory's looks (its mode history), their lag-1
    /// correlation carried.
    #[serde(rename = "batches of looks")]
    Batches,
    /// Neither gives two degrees of freedom: no error bar.
    #[serde(rename = "none")]
    Nothing,
}

impl ErrorFrom {
    pub(super) fn name(self) -> &'static str {
        match self {
            ErrorFrom::Trajectories => "trajectories",
            ErrorFrom::Batches => "batches of looks",
            ErrorFrom::Nothing => "none",
        }
    }
}

/// A mode's mean over the ensemble with its standard error (NaN where there is none,
/// written null) and the degrees of freedom behind that error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeEstimate {
    pub value: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub error: f64,
    pub dof: f64,
    pub from: ErrorFrom,
    /// Trajectories behind it: one alone rests on its looks decorrelating within a batch.
    pub trajectories: usize,
}

fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl ModeEstimate {
    /// Whether the summary flags its error bar: too few degrees of freedom, or one
    /// trajectory's looks alone.
    pub(super) fn thin(&self) -> bool {
        self.dof < MIN_MODE_DOF || self.trajectories < 2
    }

    /// "102.7 ± 6.2" with an error bar of enough degrees of freedom, else the value and
    /// what its error rests on.
    pub(super) fn text(&self) -> String {
        if self.trajectories < 2 && self.error.is_finite() {
            format!(
                "{:.1} ± {:.1} (one trajectory's looks, {:.1} degrees of freedom)",
                self.value, self.error, self.dof
            )
        } else if !self.error.is_finite() {
            format!(
                "{:.1} (no error bar: {:.0} degrees of freedom)",
                self.value, self.dof
            )
        } else if self.dof < MIN_MODE_DOF {
            format!(
                "{:.1} ± {:.1} (from {:.1} degrees of freedom only)",
                self.value, self.error, self.dof
            )
        } else {
            format!("{:.1} ± {:.1}", self.value, self.error)
        }
    }
}

/// The ensemble's Fourier modes over their homogeneous values: per axis and kind, the mean
/// over trajectories with its standard error, and the largest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Structure {
    pub density: Vec<ModeEstimate>,
    pub velocity: Vec<ModeEstimate>,
    /// Looks over all trajectories.
    pub looks: u64,
    #[serde(rename = "max_ratio")]
    pub max: ModeEstimate,
    /// "density along x", …
    #[serde(rename = "max_mode")]
    pub max_name: String,
    /// Beyond it: `inhomogeneous` ([`INHOMOGENEOUS`]).
    pub threshold: f64,
}

/// Batches a trajectory's looks are cut into, at most: as many as keep each batch long
/// against the looks' correlation in a trajectory of a few hundred looks.
const BATCHES: u64 = 16;

/// Consecutive stretches of a trajectory's mode history joined into batches of about the
/// longest stretch's looks (the history keeps its first looks one by one and the later ones
/// in stretches of equal length), and of at least 1/[`BATCHES`] of them, as (looks, mean). A
/// last batch shorter than half the others joins the one before it.
fn batches(history: &[ModeBin], of: &dyn Fn(&ModeBin) -> f64) -> Vec<(f64, f64)> {
    let looks: u64 = history.iter().map(|b| b.looks as u64).sum();
    let longest = history.iter().map(|b| b.looks as u64).max().unwrap_or(0);
    let size = longest.max(looks.div_ceil(BATCHES)).max(1) as f64;
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open = (0.0, 0.0);
    for b in history.iter().filter(|b| b.looks > 0) {
        let n = b.looks as f64;
        open = (open.0 + n, open.1 + n * of(b));
        if open.0 >= size {
            out.push(open);
            open = (0.0, 0.0);
        }
    }
    if open.0 > 0.0 {
        match out.last_mut() {
            Some(last) if open.0 < 0.5 * size => *last = (last.0 + open.0, last.1 + open.1),
            _ => out.push(open),
        }
    }
    out.into_iter().map(|(n, s)| (n, s / n)).collect()
}

/// The error of the mean of trajectory means from batch means within each trajectory: the
/// batches' looks-weighted spread about their trajectory's mean, pooled, estimates the
/// looks' variance times their correlation time; a positive lag-1 correlation of
/// successive batches (batches not much longer than that time) widens it by (1 + r)/(1 − r)
/// and shrinks the degrees of freedom as much; r is first freed of its bias from the
/// subtracted means, −(1 + 4r)/B in B batches (on a synthetic series of looks correlated at
/// 0.33 the one-σ coverage is 0.63 without it and 0.70 with it). `None` where a trajectory kept no history
/// (partials of format 4) or the batches give no degree of freedom. Returns (standard
/// error, degrees of freedom).
pub(super) fn batch_error(
    histories: &[&[ModeBin]],
    of: &dyn Fn(&ModeBin) -> f64,
) -> Option<(f64, f64)> {
    if histories.is_empty() || histories.iter().any(|h| h.is_empty()) {
        return None;
    }
    let (mut ss, mut lag1, mut dof, mut inverse_looks, mut count) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for h in histories {
        let b = batches(h, of);
        count += b.len() as f64;
        let looks: f64 = b.iter().map(|x| x.0).sum();
        let mean = b.iter().map(|x| x.0 * x.1).sum::<f64>() / looks;
        let d: Vec<(f64, f64)> = b.iter().map(|&(n, m)| (n, m - mean)).collect();
        ss += d.iter().map(|&(n, x)| n * x * x).sum::<f64>();
        lag1 += d
            .windows(2)
            .map(|w| (w[0].0 * w[1].0).sqrt() * w[0].1 * w[1].1)
            .sum::<f64>();
        dof += (b.len() - 1) as f64;
        inverse_looks += 1.0 / looks;
    }
    if dof < 1.0 || ss.is_nan() || ss <= 0.0 {
        return None;
    }
    let per_trajectory = count / histories.len() as f64;
    let r = lag1 / ss;
    let r = if per_trajectory > 8.0 {
        (r * per_trajectory + 1.0) / (per_trajectory - 4.0)
    } else {
        r
    };
    let r = r.clamp(0.0, 0.9);
    let widen = (1.0 + r) / (1.0 - r);
    let m = histories.len() as f64;
    let error = (ss / dof * widen * inverse_looks).sqrt() / m;
    Some((error, dof / widen))
}

/// Beyond this ratio of the trajectories' variance of the mean to the one their looks
/// predict, the trajectories differ by more than their own noise (a growing instability
/// that settles differently in each) and only their spread measures the error. On
/// stationary synthetic looks (the coverage test's) it is crossed in 1–4% of ensembles.
const TRAJECTORIES_DIFFER: f64 = 4.0;

/// One mode over the ensemble: the mean of the trajectories' means, its error from the
/// trajectories where there are enough of them ([`MIN_MODE_DOF`]) or where they differ
/// beyond their looks' noise ([`TRAJECTORIES_DIFFER`]), else from whichever of the
/// trajectories and the batches of looks gives more degrees of freedom; no error at all
/// below two.
fn mode_estimate(
    rows: &[&crate::trajectory::Structure],
    mean: &dyn Fn(&crate::trajectory::Structure) -> f64,
    bin: &dyn Fn(&ModeBin) -> f64,
) -> ModeEstimate {
    let m = rows.len() as f64;
    let value = rows.iter().map(|r| mean(r)).sum::<f64>() / m;
    let between = (rows.len() > 1).then(|| {
        let var = rows.iter().map(|r| (mean(r) - value).powi(2)).sum::<f64>() / (m - 1.0);
        ((var / m).sqrt(), m - 1.0)
    });
    let histories: Vec<&[ModeBin]> = rows.iter().map(|r| r.history.as_slice()).collect();
    let within = batch_error(&histories, bin);
    let chosen = match (between, within) {
        (Some(b), _) if b.1 >= MIN_MODE_DOF => Some((b, ErrorFrom::Trajectories)),
        (Some(b), Some(w)) if b.1 >= w.1 || b.0 * b.0 > TRAJECTORIES_DIFFER * w.0 * w.0 => {
            Some((b, ErrorFrom::Trajectories))
        }
        (_, Some(w)) => Some((w, ErrorFrom::Batches)),
        (Some(b), None) => Some((b, ErrorFrom::Trajectories)),
        (None, None) => None,
    };
    match chosen {
        Some(((error, dof), from)) if dof >= 2.0 => ModeEstimate {
            value,
            error,
            dof,
            from,
            trajectories: rows.len(),
        },
        other => ModeEstimate {
            value,
            error: f64::NAN,
            dof: other.map_or(0.0, |((_, dof), _)| dof),
            from: ErrorFrom::Nothing,
            trajectories: rows.len(),
        },
    }
}

/// The Fourier modes over the finished trajectories that measured them; `None` for models
/// without positions. `sheared`: whether x is the sheared axis (the mode's name says so).
pub(super) fn structure(rec: &SceneRecord, dims: usize, sheared: bool) -> Option<Structure> {
    let rows: Vec<&crate::trajectory::Structure> = rec
        .done
        .values()
        .filter_map(|t| t.end.structure.as_ref())
        .collect();
    if rows.is_empty() {
        return None;
    }
    let density: Vec<ModeEstimate> = (0..dims)
        .map(|a| mode_estimate(&rows, &|r| r.mean.density[a], &|b| b.density[a] as f64))
        .collect();
    let velocity: Vec<ModeEstimate> = (0..dims)
        .map(|a| mode_estimate(&rows, &|r| r.mean.velocity[a], &|b| b.velocity[a] as f64))
        .collect();
    let axes: [&str; 3] = [if sheared { "x (sheared)" } else { "x" }, "y", "z"];
    let (max_name, max) = density
        .iter()
        .enumerate()
        .map(|(a, e)| (format!("density along {}", axes[a]), *e))
        .chain(
            velocity
                .iter()
                .enumerate()
                .map(|(a, e)| (format!("velocity along {}", axes[a]), *e)),
        )
        .max_by(|a, b| a.1.value.total_cmp(&b.1.value))
        .expect("at least two modes");
    Some(Structure {
        density,
        velocity,
        looks: rows.iter().map(|r| r.samples).sum(),
        max,
        max_name,
        threshold: INHOMOGENEOUS,
    })
}

/// Beyond this many standard errors the two halves of the measurement disagree (a false
/// alarm in 16 000 healthy scenes).
pub(super) const STATIONARITY_SIGMAS: f64 = 4.0;

/// (second-half mean energy − first-half mean)/mean over the finished trajectories, with its
/// standard error from their spread; `None` with fewer than 2.
pub(super) fn half_difference(rec: &SceneRecord) -> Option<Estimate> {
    let d: Vec<f64> = rec
        .done
        .values()
        .map(|t| (t.half_means[1] - t.half_means[0]) / (0.5 * (t.half_means[0] + t.half_means[1])))
        .collect();
    let m = d.len() as f64;
    if d.len() < 2 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / m;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0);
    Some(Estimate {
        value: mean,
        error: (var / m).sqrt(),
    })
}

/// Trajectories whose mode history the modes CSV keeps: enough to see an instability grow in
/// a few of them, few enough that a scene of hundreds stays a small file.
pub const MODES_CSV_TRAJECTORIES: usize = 8;

/// The course of the Fourier modes over the first [`MODES_CSV_TRAJECTORIES`] finished
/// trajectories that kept one: a row per stretch (`trajectory::ModeBin`), `None` if none did.
pub(super) fn modes_csv(rec: &SceneRecord) -> Option<String> {
    let rows: Vec<(u64, &crate::trajectory::ModeBin)> = rec
        .done
        .iter()
        .filter_map(|(k, t)| Some((*k, &t.end.structure.as_ref()?.history)))
        .filter(|(_, h)| !h.is_empty())
        .take(MODES_CSV_TRAJECTORIES)
        .flat_map(|(k, h)| h.iter().map(move |b| (k, b)))
        .collect();
    if rows.is_empty() {
        return None;
    }
    let mut out = String::from(
        "trajectory,from_cpp,to_cpp,looks,density_x,density_y,density_z,velocity_x,velocity_y,velocity_z\n",
    );
    for (k, b) in rows {
        let (d, v) = (&b.density, &b.velocity);
        out.push_str(&format!(
            "{k},{},{},{},{},{},{},{},{},{}\n",
            b.from, b.to, b.looks, d[0], d[1], d[2], v[0], v[1], v[2]
        ));
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;
    use rand_distr::{Distribution, StandardNormal};

    /// A mode's looks as the MD measures them: |z|² of a complex amplitude z that renews as
    /// an AR(1) process, so that successive looks correlate at `c` and spread as much as
    /// their mean (a Gaussian mode's), scaled to a mean of 100.
    fn looks(rng: &mut crate::rng::TrajectoryRng, n: usize, c: f64) -> Vec<f64> {
        let rho = c.sqrt();
        let mut draw = || {
            let re: f64 = StandardNormal.sample(rng);
            let im: f64 = StandardNormal.sample(rng);
            [re / 2f64.sqrt(), im / 2f64.sqrt()]
        };
        let mut z = draw();
        (0..n)
            .map(|_| {
                let e = draw();
                let s = (1.0 - rho * rho).sqrt();
                z = [rho * z[0] + s * e[0], rho * z[1] + s * e[1]];
                100.0 * (z[0] * z[0] + z[1] * z[1])
            })
            .collect()
    }

    /// The history a trajectory keeps of them (`trajectory::ModeSums`): the first 16 looks
    /// one by one, the rest in at most 16 stretches of a power of two.
    fn history(x: &[f64]) -> Vec<ModeBin> {
        let bin = |c: &[f64]| ModeBin {
            looks: c.len() as u32,
            velocity: [0.0, (c.iter().sum::<f64>() / c.len() as f64) as f32, 0.0],
            ..ModeBin::default()
        };
        let (early, rest) = x.split_at(x.len().min(16));
        let mut per = 1;
        while rest.len().div_ceil(per) > 16 {
            per *= 2;
        }
        let mut out: Vec<ModeBin> = early.chunks(1).map(bin).collect();
        out.extend(rest.chunks(per).map(bin));
        out
    }

    /// (share within one error bar, within two, mean degrees of freedom) of the batch
    /// error over `replicas` ensembles of `trajectories` × `n` looks.
    fn coverage(
        seed: u64,
        replicas: usize,
        trajectories: usize,
        n: usize,
        c: f64,
    ) -> (f64, f64, f64) {
        let mut rng = seeded(seed);
        let (mut one, mut two, mut dofs) = (0, 0, 0.0);
        for _ in 0..replicas {
            let xs: Vec<Vec<f64>> = (0..trajectories).map(|_| looks(&mut rng, n, c)).collect();
            let value = xs
                .iter()
                .map(|x| x.iter().sum::<f64>() / n as f64)
                .sum::<f64>()
                / trajectories as f64;
            let hs: Vec<Vec<ModeBin>> = xs.iter().map(|x| history(x)).collect();
            let refs: Vec<&[ModeBin]> = hs.iter().map(|h| h.as_slice()).collect();
            let (error, dof) = batch_error(&refs, &|b| b.velocity[1] as f64).unwrap();
            one += ((value - 100.0).abs() < error) as usize;
            two += ((value - 100.0).abs() < 2.0 * error) as usize;
            dofs += dof;
        }
        let r = replicas as f64;
        (one as f64 / r, two as f64 / r, dofs / r)
    }

    /// The batch error covers the true mean as often as a standard error should: two
    /// trajectories of 148 looks (results/shear-band's), the looks correlated at 0.33 and
    /// at 0.7, and four of 30 (results/stability/size's largest box). Tolerances: 3σ of the
    /// binomial share over 400 replicas (±0.07 at one σ, ±0.03 at two), about the t
    /// distribution's coverage at the dof the batches give (0.67 and 0.93 at 12).
    #[test]
    fn batch_errors_cover_a_correlated_mode() {
        for (seed, trajectories, n, c) in [(1, 2, 148, 0.33), (2, 2, 148, 0.7), (3, 4, 30, 0.33)] {
            let (one, two, dof) = coverage(seed, 400, trajectories, n, c);
            println!(
                "{trajectories} × {n} looks, c = {c}: {one:.3} within 1σ, {two:.3} within 2σ, {dof:.1} dof"
            );
            assert!((0.60..=0.76).contains(&one), "1σ coverage {one}");
            assert!((0.89..=0.98).contains(&two), "2σ coverage {two}");
            assert!(dof >= MIN_MODE_DOF, "dof {dof}");
        }
    }

    /// The spread of two trajectory means alone (one degree of freedom, the former error)
    /// covers far less often than a standard error should: what the batches replace.
    #[test]
    fn two_trajectory_means_alone_are_no_error_bar() {
        let mut rng = seeded(4);
        let mut hits = 0;
        for _ in 0..400 {
            let m: Vec<f64> = (0..2)
                .map(|_| looks(&mut rng, 148, 0.33).iter().sum::<f64>() / 148.0)
                .collect();
            let (v, e) = (0.5 * (m[0] + m[1]), 0.5 * (m[0] - m[1]).abs());
            hits += ((v - 100.0).abs() < e) as usize;
        }
        // 1σ of one degree of freedom covers 50%, not 68%.
        println!("two trajectory means: {hits}/400 within one error");
        assert!(hits < 240, "{hits}/400");
    }

    /// A single look gives no error bar; a single trajectory's error is flagged by its
    /// dof; a scene of old partials without histories falls back on the trajectories.
    #[test]
    fn too_few_looks_or_trajectories_give_no_number() {
        let one = crate::trajectory::Structure {
            samples: 1,
            mean: crate::model::Modes {
                density: [1.0; 3],
                velocity: [1.0, 50.0, 1.0],
            },
            history: history(&[50.0]),
        };
        let e = mode_estimate(&[&one], &|r| r.mean.velocity[1], &|b| b.velocity[1] as f64);
        assert!(e.error.is_nan() && e.from == ErrorFrom::Nothing, "{e:?}");
        assert!(e.text().contains("no error bar"));

        let mut rng = seeded(5);
        let x = looks(&mut rng, 148, 0.33);
        let long = crate::trajectory::Structure {
            samples: 148,
            mean: crate::model::Modes {
                density: [1.0; 3],
                velocity: [1.0, x.iter().sum::<f64>() / 148.0, 1.0],
            },
            history: history(&x),
        };
        let e = mode_estimate(&[&long], &|r| r.mean.velocity[1], &|b| b.velocity[1] as f64);
        assert_eq!(e.from, ErrorFrom::Batches);
        assert!(e.error.is_finite() && e.thin(), "{e:?}");
        assert!(e.text().contains("one trajectory"));

        let old = |v: f64| crate::trajectory::Structure {
            samples: 30,
            mean: crate::model::Modes {
                density: [1.0; 3],
                velocity: [1.0, v, 1.0],
            },
            history: Vec::new(),
        };
        let rows = [old(100.0), old(120.0), old(90.0), old(130.0)];
        let refs: Vec<&crate::trajectory::Structure> = rows.iter().collect();
        let e = mode_estimate(&refs, &|r| r.mean.velocity[1], &|b| b.velocity[1] as f64);
        assert_eq!((e.from, e.dof), (ErrorFrom::Trajectories, 3.0));
        // Four trajectories each steady in its looks but at its own level (an instability
        // settled differently): their spread, not their looks, is the error.
        let mut steady = |v: f64| crate::trajectory::Structure {
            samples: 160,
            mean: crate::model::Modes {
                density: [1.0; 3],
                velocity: [1.0, v, 1.0],
            },
            history: history(
                &looks(&mut rng, 160, 0.33)
                    .iter()
                    .map(|x| v + 0.01 * x)
                    .collect::<Vec<_>>(),
            ),
        };
        let rows = [
            steady(1000.0),
            steady(2000.0),
            steady(3000.0),
            steady(1500.0),
        ];
        let refs: Vec<&crate::trajectory::Structure> = rows.iter().collect();
        let e = mode_estimate(&refs, &|r| r.mean.velocity[1], &|b| b.velocity[1] as f64);
        assert_eq!((e.from, e.dof), (ErrorFrom::Trajectories, 3.0), "{e:?}");
        let two = [old(100.0), old(120.0)];
        let refs: Vec<&crate::trajectory::Structure> = two.iter().collect();
        let e = mode_estimate(&refs, &|r| r.mean.velocity[1], &|b| b.velocity[1] as f64);
        assert!(
            e.error.is_nan(),
            "one degree of freedom gives no error: {e:?}"
        );
    }

    /// A mode history as a trajectory keeps it, looked at every `every` grid collisions per
    /// particle over `span`, the gas colliding `rate(g)` times as often as the grid's
    /// (times χ): the first 16 looks one by one, the rest in stretches that double.
    fn collision_history(
        span: f64,
        every: f64,
        chi: f64,
        rate: &dyn Fn(f64) -> f64,
    ) -> Vec<ModeBin> {
        let looks = (span / every) as usize;
        let (mut counted, mut points) = (0.0, Vec::new());
        for j in 0..=looks {
            let g = j as f64 * every;
            if j > 0 {
                // The midpoint rule over the look's interval, in ten steps.
                counted += (0..10)
                    .map(|i| rate(g - every + (i as f64 + 0.5) * every / 10.0) * chi * every / 10.0)
                    .sum::<f64>();
            }
            points.push((g, counted));
        }
        let bin = |c: &[(f64, f64)]| ModeBin {
            from: c[0].1 as f32,
            to: c[c.len() - 1].1 as f32,
            looks: c.len() as u32,
            grid: Some([c[0].0 as f32, c[c.len() - 1].0 as f32]),
            ..ModeBin::default()
        };
        let (early, rest) = points.split_at(16);
        let mut per = 1;
        while rest.len().div_ceil(per) > 16 {
            per *= 2;
        }
        let mut out: Vec<ModeBin> = early.chunks(1).map(bin).collect();
        out.extend(rest.chunks(per).map(bin));
        out
    }

    #[test]
    fn a_steady_collision_rate_is_not_flagged_a_run_away_is() {
        let chi = 1.025;
        // A homogeneous gas, its rate wandering by ±3% as its temperature does.
        let steady = collision_history(300.0, 1.5, chi, &|g| 1.0 + 0.03 * (g / 17.0).sin());
        let c = collision_course(&steady, chi).expect("a course");
        assert!(
            (c.early - 1.0).abs() < 0.03 && (c.late - 1.0).abs() < 0.03,
            "{c:?}"
        );
        assert!(c.growth() < COLLISION_GROWTH, "{c:?}");
        // A sheared gas heated to 16 T_ref collides 4 times as often, steadily: the run
        // average's detector fires, this one does not.
        let heated = collision_history(300.0, 1.5, chi, &|_| 4.0);
        let c = collision_course(&heated, chi).unwrap();
        assert!((c.growth() - 1.0).abs() < 1e-3, "{c:?}");
        // Clusters gathering: the rate doubling every 50 grid units (hcs-clusters-long goes
        // from about 1 to about 20 in 300).
        let away = collision_history(300.0, 1.5, chi, &|g| (g * 2f64.ln() / 50.0).exp());
        let c = collision_course(&away, chi).unwrap();
        // Each quarter's rate is the mean of 2^(g/50) over the looks it spans (about 0–75
        // and 225–300, to the history's stretches; 1.31 and 23.5 over the exact quarters).
        let mean = |s: [f64; 2]| {
            let k = 2f64.ln() / 50.0;
            ((k * s[1]).exp() - (k * s[0]).exp()) / (k * (s[1] - s[0]))
        };
        assert!((c.early_span[1] - 75.0).abs() < 15.0, "{c:?}");
        assert!((c.late_span[0] - 225.0).abs() < 15.0, "{c:?}");
        assert!((c.early / mean(c.early_span) - 1.0).abs() < 1e-3, "{c:?}");
        assert!((c.late / mean(c.late_span) - 1.0).abs() < 1e-3, "{c:?}");
        assert!(c.growth() > 10.0, "{c:?}");
        // The stretches follow the rate: the last one is the rate near the end.
        let last = c.stretches.last().unwrap();
        assert!(
            last[1] > 299.0
                && (last[2] / 2f64.powf(0.5 * (last[0] + last[1]) / 50.0) - 1.0).abs() < 0.05
        );
        // Without the grid's collisions (a partial of format 6) there is no course.
        let old: Vec<ModeBin> = away.iter().map(|b| ModeBin { grid: None, ..*b }).collect();
        assert!(collision_course(&old, chi).is_none());
    }
}
