//! Detectors of results not to trust, computed from the finished trajectories: the Fourier
//! modes of an inhomogeneous flow, collapsed trajectories, the halves of the measurement.

use super::SceneRecord;
use super::est;
use crate::scene::Scene;
use crate::stats::Estimate;
use serde_json::{Value, json};

/// The detectors a running scene can already show (`usf monitor`), from its finished
/// trajectories: the largest Fourier-mode ratio, collapsed trajectories, the share of
/// collisions the TC guard made elastic, and the halves' difference in σ. Each item is
/// marked with "!" where the summary would flag it.
pub fn live_detectors(scene: &Scene, rec: &SceneRecord) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(s) = structure(rec, scene.dim.get()) {
        let mark = if s.max.value > INHOMOGENEOUS { "!" } else { "" };
        out.push(format!("{mark}modes {:.1}×", s.max.value));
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

/// The ensemble's Fourier modes: per axis and kind, the mean over trajectories with its
/// standard error, and the largest.
pub(super) struct Structure {
    density: Vec<Estimate>,
    velocity: Vec<Estimate>,
    looks: u64,
    pub(super) max: Estimate,
    pub(super) max_name: String,
}

impl Structure {
    pub(super) fn json(&self) -> Value {
        json!({
            "density": self.density.iter().map(|e| est(*e)).collect::<Vec<_>>(),
            "velocity": self.velocity.iter().map(|e| est(*e)).collect::<Vec<_>>(),
            "looks": self.looks,
            "max_ratio": est(self.max),
            "max_mode": self.max_name,
            "threshold": INHOMOGENEOUS,
        })
    }
}

/// The Fourier modes over the finished trajectories that measured them; `None` for models
/// without positions.
pub(super) fn structure(rec: &SceneRecord, dims: usize) -> Option<Structure> {
    let rows: Vec<&crate::trajectory::Structure> = rec
        .done
        .values()
        .filter_map(|t| t.end.structure.as_ref())
        .collect();
    if rows.is_empty() {
        return None;
    }
    let m = rows.len() as f64;
    let of = |x: &dyn Fn(&crate::trajectory::Structure) -> f64| {
        let mean = rows.iter().map(|r| x(r)).sum::<f64>() / m;
        let var = if rows.len() > 1 {
            rows.iter().map(|r| (x(r) - mean).powi(2)).sum::<f64>() / (m - 1.0)
        } else {
            f64::NAN
        };
        Estimate {
            value: mean,
            error: (var / m).sqrt(),
        }
    };
    let density: Vec<Estimate> = (0..dims).map(|a| of(&|r| r.mean.density[a])).collect();
    let velocity: Vec<Estimate> = (0..dims).map(|a| of(&|r| r.mean.velocity[a])).collect();
    const AXES: [&str; 3] = ["x (sheared)", "y", "z"];
    let (max_name, max) = density
        .iter()
        .enumerate()
        .map(|(a, e)| (format!("density along {}", AXES[a]), *e))
        .chain(
            velocity
                .iter()
                .enumerate()
                .map(|(a, e)| (format!("velocity along {}", AXES[a]), *e)),
        )
        .max_by(|a, b| a.1.value.total_cmp(&b.1.value))
        .expect("at least two modes");
    Some(Structure {
        density,
        velocity,
        looks: rows.iter().map(|r| r.samples).sum(),
        max,
        max_name,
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
