//! What the figures read from a results folder: summary.json and the CSVs (the stable,
//! documented output), and, for the speed-versus-accuracy chart, partial.postcard, whose
//! per-trajectory records (with their CPU seconds) let the estimates be recomputed after
//! the first k trajectories.

use crate::results::{Partial, SceneRecord, scene_result};
use anyhow::{Context, Result, bail};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
pub struct Est {
    pub value: f64,
    /// NaN where the summary gives none (null: a mode from too few degrees of freedom).
    #[serde(deserialize_with = "null_as_nan")]
    pub error: f64,
}

fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl Est {
    pub fn relative_error(&self) -> f64 {
        (self.error / self.value).abs()
    }
}

#[derive(Clone, Debug, Deserialize)]
pub struct DecayFit {
    pub value: f64,
    pub error: f64,
    pub window: [f64; 2],
    /// The 1σ interval (the correlation time's image; null upper end: open). Absent in
    /// summaries written before it existed.
    #[serde(default)]
    pub interval: Option<[Option<f64>; 2]>,
}

impl DecayFit {
    /// The error bar's ends: the interval where there is one, else value ± error. An open
    /// upper end is drawn at twice the value.
    pub fn bar(&self) -> [f64; 2] {
        match self.interval {
            Some([Some(lo), hi]) => [lo, hi.unwrap_or(2.0 * self.value)],
            _ => [self.value - self.error, self.value + self.error],
        }
    }

    /// The value with its bar's reach above and below, as it is quoted in legends and tables.
    pub fn quoted(&self) -> String {
        let [lo, hi] = self.bar();
        format!(
            "{:.4} +{:.4} −{:.4}",
            self.value,
            hi - self.value,
            self.value - lo
        )
    }

    /// How many error bars `other` lies from the value, signed, measured with the interval's
    /// half on `other`'s side (∞ past an open upper end).
    pub fn sigmas_to(&self, other: f64) -> f64 {
        match self.interval {
            Some([Some(lo), _]) if other < self.value => (other - self.value) / (self.value - lo),
            Some([Some(_), Some(hi)]) => (other - self.value) / (hi - self.value),
            Some([Some(_), None]) => 0.0,
            _ => (other - self.value) / self.error,
        }
    }
}

/// One scene's entry of summary.json, the fields the figures use.
#[derive(Clone, Debug, Deserialize)]
pub struct SceneSummary {
    pub index: u32,
    pub model: String,
    pub dim: u32,
    pub particles: u64,
    pub density: f64,
    pub alpha: f64,
    pub shear_rate: f64,
    pub trajectories: u64,
    #[serde(rename = "N_eps2")]
    pub n_eps2: Option<Est>,
    pub decay_rate: Option<DecayFit>,
    pub skewness: Option<Est>,
    pub excess_kurtosis: Option<Est>,
    #[serde(default)]
    pub flags: Vec<String>,
    /// The lowest Fourier modes over their homogeneous values (MD, format 4 on).
    #[serde(default)]
    pub structure: Option<StructureSummary>,
    #[serde(default)]
    pub tc_guard: Option<TcGuardSummary>,
    /// The slowest transverse velocity mode's decay (MD without shear, format 6 on).
    #[serde(default)]
    pub transverse: Option<TransverseSummary>,
    /// The steady state's temperature and rheology.
    #[serde(default)]
    pub steady: Option<SteadySummary>,
    /// The planner's choice for the scene's accuracy (src/planner).
    #[serde(default)]
    pub plan: Option<PlanSummary>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct PlanSummary {
    pub choice: String,
    pub reason: String,
}

#[derive(Clone, Debug, Deserialize)]
pub struct SteadySummary {
    pub a_s: Option<Est>,
    /// P_xx/p: the x share of the temperature (fig13's noise level).
    #[serde(rename = "P_xx", default)]
    pub p_xx: Option<Est>,
    #[serde(rename = "P_xy")]
    pub p_xy: Option<Est>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct TransverseSummary {
    pub k_lambda: f64,
    pub theory_rate: f64,
    pub viscous_rate: f64,
    pub anti_drag_rate: f64,
    pub rate: Option<Est>,
}

#[derive(Clone, Debug, Deserialize)]
pub struct StructureSummary {
    pub max_ratio: Est,
    pub max_mode: String,
    pub threshold: f64,
}

#[derive(Clone, Copy, Debug, Deserialize)]
pub struct TcGuardSummary {
    #[serde(default)]
    pub t_c: f64,
    pub per_collision: f64,
}

impl SceneSummary {
    /// Whether the scene ran with the TC guard on.
    pub fn guarded(&self) -> bool {
        self.tc_guard.is_some_and(|g| g.t_c > 0.0)
    }
}

#[derive(Deserialize)]
struct SummaryFile {
    name: String,
    scenes: Vec<SceneSummary>,
}

/// A histogram bin of √N ε.
#[derive(Clone, Copy, Debug)]
pub struct Bin {
    pub low: f64,
    pub high: f64,
    pub count: f64,
    pub pdf: f64,
}

/// A scene as the figures see it.
#[derive(Clone, Debug)]
pub struct ScenePlot {
    pub summary: SceneSummary,
    /// (s, C*, error) by lag.
    pub correlation: Vec<[f64; 3]>,
    pub histogram: Vec<Bin>,
    /// The error bars after the first k trajectories, k = 4, 8, 16, ... and all: empty
    /// when the folder has no readable partial.
    pub convergence: Vec<ConvergencePoint>,
    /// The Fourier modes' course (scene-NN-modes.csv: trajectory, from and to in collisions
    /// per particle, looks, density x y z, velocity x y z); empty without one.
    pub modes: Vec<[f64; 10]>,
    /// The transverse velocity mode's correlation (scene-NN-transverse.csv: s, C, error);
    /// empty without one.
    pub transverse: Vec<[f64; 3]>,
}

/// The estimates from the first `trajectories` trajectories and the CPU they took.
#[derive(Clone, Copy, Debug)]
pub struct ConvergencePoint {
    pub trajectories: usize,
    pub cpu_seconds: f64,
    pub n_eps2: Option<Est>,
    pub decay_rate: Option<Est>,
}

/// One results folder.
#[derive(Clone, Debug)]
pub struct ResultsSet {
    pub dir: PathBuf,
    pub name: String,
    pub scenes: Vec<ScenePlot>,
    /// Why the speed chart has nothing from this folder, if it has not.
    pub convergence_note: Option<String>,
}

impl ScenePlot {
    /// The box side over the cooling state's critical side (MD without shear, α < 1).
    pub fn critical_ratio(&self) -> Option<f64> {
        let s = &self.summary;
        if !(self.is_hcs() && s.model == "md") {
            return None;
        }
        let dim = crate::theory::Dim::new(s.dim).ok()?;
        let lc = crate::theory::stability::hcs_critical_side(s.alpha, dim, s.density)?;
        Some((s.particles as f64 / s.density).powf(1.0 / dim.f()) / lc)
    }

    /// A scene without shear: the homogeneous cooling state (the Langevin model has no
    /// shear rate of its own and follows the sheared theory).
    pub fn is_hcs(&self) -> bool {
        self.summary.shear_rate == 0.0 && self.summary.model != "langevin"
    }

    /// Same physical scene (model aside): what a bias is measured against.
    pub fn same_scene(&self, other: &ScenePlot) -> bool {
        let (a, b) = (&self.summary, &other.summary);
        a.dim == b.dim
            && a.particles == b.particles
            && a.alpha == b.alpha
            && a.density == b.density
            && a.shear_rate == b.shear_rate
    }
}

fn read_csv(path: &Path, columns: usize) -> Result<Vec<Vec<f64>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut rows = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let row: Vec<f64> = line
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("{} line {}: not a row of numbers", path.display(), n + 1))?;
        if row.len() != columns {
            bail!(
                "{} line {}: {} columns, expected {columns}",
                path.display(),
                n + 1,
                row.len()
            );
        }
        rows.push(row);
    }
    Ok(rows)
}

/// The first k done trajectories of a scene, k = 4, 8, 16, ... and all of them.
fn convergence(partial: &Partial, j: usize) -> Vec<ConvergencePoint> {
    let (scene, rec) = (&partial.scenes[j], &partial.records[j]);
    let all = rec.done.len();
    let mut ks: Vec<usize> = std::iter::successors(Some(4usize), |k| Some(k * 2))
        .take_while(|&k| k < all)
        .collect();
    ks.push(all);
    ks.into_iter()
        .filter(|&k| k >= 2)
        .map(|k| {
            let done = rec.done.iter().take(k).map(|(i, t)| (*i, t.clone()));
            let sub = SceneRecord {
                done: done.collect(),
                failed: Default::default(),
            };
            let cpu_seconds = sub.done.values().map(|t| t.end.cpu_seconds).sum();
            let summary = scene_result(scene, &sub).summary;
            let est = |key: &str| serde_json::from_value::<Est>(summary[key].clone()).ok();
            ConvergencePoint {
                trajectories: k,
                cpu_seconds,
                n_eps2: est("N_eps2"),
                decay_rate: est("decay_rate"),
            }
        })
        .collect()
}

/// The run's name and its scenes' summaries, from DIR/summary.json.
pub fn read_summary(dir: &Path) -> Result<(String, Vec<SceneSummary>)> {
    let path = dir.join("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} is not a usf results folder (no readable summary.json)",
            dir.display()
        )
    })?;
    let file: SummaryFile = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a usf summary", path.display()))?;
    Ok((file.name, file.scenes))
}

impl ResultsSet {
    /// Reads a results folder written by `usf run`.
    pub fn read(dir: &Path) -> Result<ResultsSet> {
        let (name, summaries) = read_summary(dir)?;
        let file = SummaryFile {
            name,
            scenes: summaries,
        };
        let (partial, convergence_note) = match Partial::read(&dir.join("partial.postcard")) {
            Ok(p) if p.scenes.len() == file.scenes.len() => (Some(p), None),
            Ok(_) => (
                None,
                Some("partial.postcard does not match summary.json".into()),
            ),
            Err(e) => (None, Some(format!("{e:#}"))),
        };
        let mut scenes = Vec::new();
        for (j, summary) in file.scenes.into_iter().enumerate() {
            let file_of = |what: &str| dir.join(format!("scene-{:02}-{what}.csv", summary.index));
            let correlation = match read_csv(&file_of("correlation"), 4) {
                Ok(rows) => rows.iter().map(|r| [r[1], r[2], r[3]]).collect(),
                Err(_) if summary.n_eps2.is_none() => Vec::new(),
                Err(e) => return Err(e),
            };
            let histogram = match read_csv(&file_of("histogram"), 4) {
                Ok(rows) => rows
                    .iter()
                    .map(|r| Bin {
                        low: r[0],
                        high: r[1],
                        count: r[2],
                        pdf: r[3],
                    })
                    .collect(),
                Err(_) if summary.n_eps2.is_none() => Vec::new(),
                Err(e) => return Err(e),
            };
            let convergence = partial
                .as_ref()
                .map_or_else(Vec::new, |p| convergence(p, j));
            let modes = if file_of("modes").exists() {
                read_csv(&file_of("modes"), 10)?
                    .iter()
                    .map(|r| std::array::from_fn(|k| r[k]))
                    .collect()
            } else {
                Vec::new()
            };
            let transverse = if file_of("transverse").exists() {
                read_csv(&file_of("transverse"), 3)?
                    .iter()
                    .map(|r| [r[0], r[1], r[2]])
                    .collect()
            } else {
                Vec::new()
            };
            scenes.push(ScenePlot {
                summary,
                correlation,
                histogram,
                convergence,
                modes,
                transverse,
            });
        }
        Ok(ResultsSet {
            dir: dir.to_path_buf(),
            name: file.name,
            scenes,
            convergence_note,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_decay_rate_bar_is_its_interval() {
        let fit = |interval| DecayFit {
            value: 0.5,
            error: 0.05,
            window: [1.0, 3.0],
            interval,
        };
        // τ = 2 ± 0.2: γ in [1/2.2, 1/1.8], further up than down.
        let f = fit(Some([Some(1.0 / 2.2), Some(1.0 / 1.8)]));
        assert_eq!(f.bar(), [1.0 / 2.2, 1.0 / 1.8]);
        assert!((f.sigmas_to(1.0 / 1.8) - 1.0).abs() < 1e-12);
        assert!((f.sigmas_to(1.0 / 2.2) + 1.0).abs() < 1e-12);
        // A summary from before the interval: the symmetric error.
        let old = fit(None);
        assert_eq!(old.bar(), [0.45, 0.55]);
        assert!((old.sigmas_to(0.6) - 2.0).abs() < 1e-12);
        // An open upper end: nothing above is excluded.
        let open = fit(Some([Some(0.3), None]));
        assert_eq!(open.sigmas_to(10.0), 0.0);
        assert_eq!(open.bar(), [0.3, 1.0]);
    }
}
