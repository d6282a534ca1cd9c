//! A running scene's estimates as `usf monitor` shows them: the numbers its summary would
//! report if the run stopped now (they are read off [`scene_result`], so the view and the
//! results cannot disagree), cut to a size that does not grow with the run — C*(s) thinned to
//! [`CURVE_POINTS`] lags, the history of N⟨ε²⟩ to [`HISTORY_POINTS`] points.
//!
//! Every number here counts finished trajectories only (in-flight statistics are neither
//! complete nor independent of where a trajectory stands); the progress counts of the board
//! (samples, collisions) include the trajectories in flight.

use super::SceneRecord;
use super::summary::scene_result;
use crate::scene::Scene;
use crate::stats::Estimate;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Lags of C*(s) on the board, at most.
pub const CURVE_POINTS: usize = 64;
/// Points of the N⟨ε²⟩ history on the board, at most (thinned by halves as it grows).
pub const HISTORY_POINTS: usize = 64;

/// The theory lines a scene's N⟨ε²⟩ and γ are set against.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TheoryLines {
    /// N⟨ε²⟩ of Eq. (4.6), or 4 a₃₃ of the cooling state.
    pub n_eps2: Option<f64>,
    /// N⟨ε²⟩ of the fluctuating moment equations (the cooling state's at a = 0).
    pub n_eps2_moments: Option<f64>,
    /// ζ̄₀ (sheared) or ζ̄₀/2 (cooling): the paper's decay rate.
    pub rate: Option<f64>,
    /// What the lines are: "Eq. (4.6)" or "cooling state".
    pub name: String,
}

/// The exponential the decay fit drew through its window: C* = amplitude · e^{−γ s}.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub rate: Estimate,
    pub amplitude: f64,
    pub window: [f64; 2],
}

/// One detector against its threshold: flagged where the summary would flag it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Detector {
    pub name: String,
    pub value: f64,
    pub threshold: f64,
    pub flagged: bool,
}

/// A scene's accuracy against its `target_error` (relative error of N⟨ε²⟩).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetProgress {
    pub wanted: f64,
    /// The relative error bar now; `None` before there is one.
    pub now: Option<f64>,
    /// Finished trajectories the 1/√T law says reach it: done · (now/wanted)².
    pub trajectories_needed: Option<f64>,
}

/// A scene's live estimates (finished trajectories only).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneEstimates {
    pub trajectories: u64,
    pub n_eps2: Option<Estimate>,
    pub theory: TheoryLines,
    pub fit: Option<Fit>,
    /// (s, C*, error), at most [`CURVE_POINTS`] lags, evenly thinned.
    pub correlation: Vec<[f64; 3]>,
    pub target: Option<TargetProgress>,
    pub detectors: Vec<Detector>,
    /// The summary's flags, by their names (the text before the colon).
    pub flags: Vec<String>,
    /// CPU seconds of the finished trajectories.
    pub cpu_seconds: f64,
    /// Why there is no estimate yet (too few trajectories, …).
    pub pending: Option<String>,
}

impl SceneEstimates {
    pub fn of(scene: &Scene, rec: &SceneRecord) -> SceneEstimates {
        let r = scene_result(scene, rec);
        let s = &r.summary;
        let est = |v: &Value| -> Option<Estimate> {
            Some(Estimate {
                value: v["value"].as_f64()?,
                error: v["error"].as_f64()?,
            })
        };
        let th = &s["theory"];
        let hcs = th.get("N_eps2_NS").is_none();
        let theory = if hcs {
            TheoryLines {
                n_eps2: th["hcs_N_eps2"].as_f64(),
                n_eps2_moments: th["hcs_N_eps2_moments"].as_f64(),
                rate: th["hcs_decay_rate"].as_f64(),
                name: "cooling state".into(),
            }
        } else {
            TheoryLines {
                n_eps2: th["N_eps2_NS"].as_f64(),
                n_eps2_moments: th["N_eps2_moments"].as_f64(),
                rate: th["zeta0_bar"].as_f64(),
                name: "Eq. (4.6)".into(),
            }
        };
        let correlation = r.correlation_csv.as_deref().map(curve).unwrap_or_default();
        let fit = est(&s["decay_rate"]).and_then(|rate| {
            let w = s["decay_rate"]["window"].as_array()?;
            let window = [w.first()?.as_f64()?, w.get(1)?.as_f64()?];
            Some(Fit {
                rate,
                amplitude: amplitude(&correlation, rate.value, window)?,
                window,
            })
        });
        let n_eps2 = est(&s["N_eps2"]);
        let done = rec.done.len() as u64;
        let target = scene.target.and_then(|t| t.n_eps2).map(|wanted| {
            let now = n_eps2.map(|e| e.error / e.value.abs());
            TargetProgress {
                wanted,
                now,
                trajectories_needed: now.map(|r| done as f64 * (r / wanted).powi(2)),
            }
        });
        let mut detectors = Vec::new();
        if let Some(v) = s["structure"]["max_ratio"]["value"].as_f64() {
            let threshold = s["structure"]["threshold"].as_f64().unwrap_or(f64::NAN);
            // The error bar beside the value where it rests on enough degrees of freedom,
            // else what it rests on: a mode from one or two trajectories scatters by ±100%.
            let m = &s["structure"]["max_ratio"];
            let dof = m["dof"].as_f64().unwrap_or(0.0);
            let several = m["trajectories"].as_u64().unwrap_or(0) > 1;
            let name = match m["error"].as_f64() {
                Some(e) if several && dof >= super::detectors::MIN_MODE_DOF => {
                    format!("modes (± {e:.2})")
                }
                _ => format!("modes (±: {dof:.0} dof)"),
            };
            detectors.push(Detector {
                name,
                value: v,
                threshold,
                flagged: v > threshold,
            });
        }
        if let Some(max) = s["collision_rate"]["max"].as_f64() {
            let threshold = super::detectors::COLLISION_RUNAWAY;
            detectors.push(Detector {
                name: "collisions × grid".into(),
                value: max,
                threshold,
                flagged: max > threshold,
            });
        }
        if let Some(growth) = s["collision_rate"]["within"]["max_growth"].as_f64() {
            let threshold = super::detectors::COLLISION_GROWTH;
            detectors.push(Detector {
                name: "collision rate growth".into(),
                value: growth,
                threshold,
                flagged: growth > threshold,
            });
        }
        if let Some(sig) = s["stationarity"]["sigmas"].as_f64() {
            let threshold = super::detectors::STATIONARITY_SIGMAS;
            detectors.push(Detector {
                name: "halves σ".into(),
                value: sig,
                threshold,
                flagged: done >= 8 && sig.abs() > threshold,
            });
        }
        if let Some(tc) = s["tc_guard"]["per_collision"].as_f64()
            && tc > 0.0
        {
            detectors.push(Detector {
                name: "TC elastic".into(),
                value: tc,
                threshold: 0.0,
                flagged: true,
            });
        }
        let all: Vec<&str> = s["flags"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|f| f.as_str())
            .collect();
        // What only an ended scene can be (failed for want of trajectories, incomplete, short
        // of its target) is not a flag while it runs.
        const AT_THE_END: [&str; 3] = ["scene_failed", "incomplete", "target_not_reached"];
        let pending = all
            .iter()
            .find_map(|f| f.strip_prefix("scene_failed: no_estimates: "))
            .map(String::from)
            .or_else(|| n_eps2.is_none().then(|| "no estimate yet".to_string()));
        let flags = all
            .iter()
            .map(|f| f.split(':').next().unwrap_or(f).to_string())
            .filter(|name| !AT_THE_END.contains(&name.as_str()))
            .collect();
        SceneEstimates {
            trajectories: done,
            pending,
            n_eps2,
            theory,
            fit,
            correlation,
            target,
            detectors,
            flags,
            cpu_seconds: rec.done.values().map(|t| t.end.cpu_seconds).sum(),
        }
    }
}

/// C*(s) from the correlation CSV (lag,s,C,error), evenly thinned to [`CURVE_POINTS`].
fn curve(csv: &str) -> Vec<[f64; 3]> {
    let rows: Vec<[f64; 3]> = csv
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<f64> = l.split(',').filter_map(|x| x.parse().ok()).collect();
            (f.len() == 4).then(|| [f[1], f[2], f[3]])
        })
        .collect();
    let step = rows.len().div_ceil(CURVE_POINTS).max(1);
    rows.into_iter().step_by(step).collect()
}

/// The amplitude of e^{−γ s} through the window: the mean of ln C* + γ s over its lags.
fn amplitude(curve: &[[f64; 3]], rate: f64, window: [f64; 2]) -> Option<f64> {
    let logs: Vec<f64> = curve
        .iter()
        .filter(|p| p[0] >= window[0] && p[0] <= window[1] && p[1] > 0.0)
        .map(|p| p[1].ln() + rate * p[0])
        .collect();
    (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
}

/// One point of a scene's history: its N⟨ε²⟩ when so much had been spent.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HistoryPoint {
    pub trajectories: u64,
    pub collisions: u64,
    pub cpu_seconds: f64,
    pub wall_seconds: f64,
    pub n_eps2: Estimate,
}

/// A history bounded whatever the run's length: every point until [`HISTORY_POINTS`], then
/// every other one is dropped (the first and the newest kept) and so on — a monitor joining
/// late sees the whole course, at a resolution that halves each time the history fills.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct History {
    pub points: Vec<HistoryPoint>,
}

impl History {
    pub fn push(&mut self, p: HistoryPoint) {
        self.points.push(p);
        if self.points.len() > HISTORY_POINTS {
            let last = *self.points.last().expect("just pushed");
            let mut kept: Vec<HistoryPoint> = self.points.iter().step_by(2).copied().collect();
            if kept.last() != Some(&last) {
                kept.push(last);
            }
            self.points = kept;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(k: u64) -> HistoryPoint {
        HistoryPoint {
            trajectories: k,
            collisions: k,
            cpu_seconds: k as f64,
            wall_seconds: k as f64,
            n_eps2: Estimate {
                value: 1.0,
                error: 0.1,
            },
        }
    }

    #[test]
    fn a_history_stays_bounded_and_keeps_its_ends() {
        let mut h = History::default();
        for k in 0..10_000 {
            h.push(point(k));
            assert!(h.points.len() <= HISTORY_POINTS);
            assert_eq!(h.points[0].trajectories, 0);
            assert_eq!(h.points.last().unwrap().trajectories, k);
        }
        assert!(h.points.len() > HISTORY_POINTS / 3, "{}", h.points.len());
        assert!(
            h.points
                .windows(2)
                .all(|w| w[0].trajectories < w[1].trajectories)
        );
    }

    #[test]
    fn the_curve_is_thinned_and_the_fit_runs_through_it() {
        let mut csv = String::from("lag,s,C,error\n");
        for k in 0..=400 {
            let s = 0.05 * k as f64;
            csv += &format!("{k},{s},{},0.001\n", 0.9 * (-0.5 * s).exp());
        }
        let c = curve(&csv);
        assert!(
            c.len() <= CURVE_POINTS && c.len() > CURVE_POINTS / 2,
            "{}",
            c.len()
        );
        assert_eq!(c[0][0], 0.0);
        let a = amplitude(&c, 0.5, [2.0, 8.0]).unwrap();
        assert!((a - 0.9).abs() < 1e-12, "{a}");
    }
}

/// A scene's live estimates kept current: recomputed only when a trajectory has ended since
/// (they count finished trajectories only), each time adding a point to the history.
#[derive(Clone, Debug, Default)]
pub struct LiveEstimates {
    counts: Option<(usize, usize)>,
    pub estimates: SceneEstimates,
    /// [`live_detectors`](super::live_detectors)' one-line texts.
    pub detectors: Vec<String>,
    pub history: History,
}

impl LiveEstimates {
    pub fn update(&mut self, scene: &Scene, rec: &SceneRecord, wall_seconds: f64) {
        let counts = (rec.done.len(), rec.failed.len());
        if self.counts == Some(counts) {
            return;
        }
        self.counts = Some(counts);
        self.estimates = SceneEstimates::of(scene, rec);
        self.detectors = super::live_detectors(scene, rec);
        if let Some(n_eps2) = self.estimates.n_eps2 {
            self.history.push(HistoryPoint {
                trajectories: self.estimates.trajectories,
                collisions: rec.done.values().map(|t| t.end.collisions).sum(),
                cpu_seconds: self.estimates.cpu_seconds,
                wall_seconds,
                n_eps2,
            });
        }
    }
}
