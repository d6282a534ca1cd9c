//! A running scene's estimates as `usf monitor` shows them: the numbers its summary would
//! report if the run stopped now (they are read off [`scene_result`], so the view and the
//! results cannot disagree), cut to a size that does not grow with the run — C*(s) thinned to
//! [`CURVE_POINTS`] lags, the history of N⟨ε²⟩ to [`HISTORY_POINTS`] points.
//!
//! Every number here counts finished trajectories only (in-flight statistics are neither
//! complete nor independent of where a trajectory stands); the progress counts of the board
//! (samples, collisions) include the trajectories in flight.

use super::SceneRecord;
use super::format::FlagKind;
use super::summary::scene_result;
use crate::scene::Scene;
use crate::stats::Estimate;
use serde::{Deserialize, Serialize};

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
    /// Whether they are the cooling state's (the summary's theory decides); on the board as
    /// the lines' name, "cooling state" or "Eq. (4.6)", as before.
    #[serde(rename = "name", with = "lines_name")]
    pub cooling: bool,
}

mod lines_name {
    use serde::{Deserialize, Deserializer, Serializer};

    const COOLING: &str = "cooling state";
    const SHEARED: &str = "Eq. (4.6)";

    pub(super) fn serialize<S: Serializer>(cooling: &bool, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(if *cooling { COOLING } else { SHEARED })
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<bool, D::Error> {
        Ok(String::deserialize(d)? == COOLING)
    }
}

impl TheoryLines {
    /// What the lines are.
    pub fn name(&self) -> &'static str {
        if self.cooling {
            "cooling state"
        } else {
            "Eq. (4.6)"
        }
    }

    /// What the rate line is.
    pub fn rate_name(&self) -> &'static str {
        if self.cooling { "ζ̄₀/2" } else { "ζ̄₀" }
    }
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
        let lines = s.theory.lines();
        // A figure that is not a number is no line, no fit and no estimate on the board.
        let finite = |x: f64| x.is_finite().then_some(x);
        let finite_estimate =
            |e: &Estimate| (e.value.is_finite() && e.error.is_finite()).then_some(*e);
        let theory = TheoryLines {
            n_eps2: finite(lines.n_eps2),
            n_eps2_moments: finite(lines.n_eps2_moments),
            rate: finite(lines.rate),
            cooling: s.is_cooling(),
        };
        let correlation = r.correlation.as_ref().map(curve).unwrap_or_default();
        let fit = s.decay_rate.as_ref().and_then(|d| {
            Some(Fit {
                rate: finite_estimate(&d.estimate())?,
                amplitude: amplitude(&correlation, d.value, d.window)?,
                window: d.window,
            })
        });
        let n_eps2 = s.n_eps2.as_ref().and_then(finite_estimate);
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
        if let Some(st) = &s.structure {
            // The error bar beside the value where it rests on enough degrees of freedom,
            // else what it rests on: a mode from one or two trajectories scatters by ±100%.
            let m = &st.max;
            let name = if m.error.is_finite()
                && m.trajectories > 1
                && m.dof >= super::detectors::MIN_MODE_DOF
            {
                format!("modes (± {:.2})", m.error)
            } else {
                format!("modes (±: {:.0} dof)", m.dof)
            };
            detectors.push(Detector {
                name,
                value: m.value,
                threshold: st.threshold,
                flagged: m.value > st.threshold,
            });
        }
        if let Some(c) = &s.collision_rate {
            detectors.push(Detector {
                name: "collisions × grid".into(),
                value: c.max,
                threshold: c.threshold,
                flagged: c.max > c.threshold,
            });
        }
        if let Some(w) = s.collision_rate.as_ref().and_then(|c| c.within.as_ref())
            && w.max_growth.is_finite()
        {
            detectors.push(Detector {
                name: "collision rate growth".into(),
                value: w.max_growth,
                threshold: w.threshold,
                flagged: w.max_growth > w.threshold,
            });
        }
        if let Some(st) = s.measurement.and_then(|m| m.stationarity)
            && st.sigmas.is_finite()
        {
            let threshold = super::detectors::STATIONARITY_SIGMAS;
            detectors.push(Detector {
                name: "halves σ".into(),
                value: st.sigmas,
                threshold,
                flagged: done >= 8 && st.sigmas.abs() > threshold,
            });
        }
        if s.tc_guard.per_collision > 0.0 {
            detectors.push(Detector {
                name: "TC elastic".into(),
                value: s.tc_guard.per_collision,
                threshold: 0.0,
                flagged: true,
            });
        }
        let pending = s
            .no_estimates()
            .map(String::from)
            .or_else(|| n_eps2.is_none().then(|| "no estimate yet".to_string()));
        // What only an ended scene can be is not a flag while it runs.
        let flags = s
            .flags
            .iter()
            .filter(|f| !f.kind().is_some_and(FlagKind::at_the_end))
            .map(|f| f.name().to_string())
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

/// C*(s) as (s, C*, error), evenly thinned to [`CURVE_POINTS`].
fn curve(c: &super::Correlation) -> Vec<[f64; 3]> {
    let step = c.lags.len().div_ceil(CURVE_POINTS).max(1);
    c.points().step_by(step).collect()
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
        let lags = (0..=400)
            .map(|k| Estimate {
                value: 0.9 * (-0.5 * 0.05 * k as f64).exp(),
                error: 0.001,
            })
            .collect();
        let c = curve(&crate::results::Correlation {
            interval_s: 0.05,
            lags,
        });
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
