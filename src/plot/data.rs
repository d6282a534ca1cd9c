//! What the figures read from a results folder: summary.json and the CSVs (the stable,
//! documented output), and, for the speed-versus-accuracy chart, partial.postcard, whose
//! per-trajectory records (with their CPU seconds) let the estimates be recomputed after
//! the first k trajectories.

use crate::results::{self, Partial, SceneRecord, scene_result};
use crate::stats::Estimate;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// An estimate as the figures draw it; NaN where the summary gives no error (a mode from
/// too few degrees of freedom).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Est {
    pub value: f64,
    pub error: f64,
}

impl Est {
    pub fn relative_error(&self) -> f64 {
        (self.error / self.value).abs()
    }
}

impl From<Estimate> for Est {
    fn from(e: Estimate) -> Est {
        Est {
            value: e.value,
            error: e.error,
        }
    }
}

/// The summary's decay rate, with its error bar's ends.
pub type DecayFit = results::DecayRate;

/// One scene's entry of summary.json ([`results::SceneSummary`]), the fields the figures use.
#[derive(Clone, Debug)]
pub struct SceneSummary {
    pub index: u32,
    pub model: String,
    pub dim: u32,
    pub particles: u64,
    pub density: f64,
    pub alpha: f64,
    pub shear_rate: f64,
    pub trajectories: u64,
    /// The homogeneous cooling state (the summary's theory says).
    pub cooling: bool,
    pub n_eps2: Option<Est>,
    pub decay_rate: Option<DecayFit>,
    pub skewness: Option<Est>,
    pub excess_kurtosis: Option<Est>,
    pub flags: Vec<String>,
    /// The lowest Fourier modes over their homogeneous values (MD).
    pub structure: Option<StructureSummary>,
    pub tc_guard: Option<TcGuardSummary>,
    /// The slowest transverse velocity mode's decay (MD without shear).
    pub transverse: Option<TransverseSummary>,
    /// The steady state's temperature and rheology.
    pub steady: Option<SteadySummary>,
    /// The planner's choice for the scene's accuracy (src/planner).
    pub plan: Option<PlanSummary>,
}

impl From<&results::SceneSummary> for SceneSummary {
    fn from(s: &results::SceneSummary) -> SceneSummary {
        let est = |e: Option<Estimate>| e.map(Est::from);
        SceneSummary {
            index: s.index,
            model: s.model.name().into(),
            dim: s.dim,
            particles: s.particles,
            density: s.density,
            alpha: s.alpha,
            shear_rate: s.shear_rate,
            trajectories: s.trajectories,
            cooling: s.is_cooling(),
            n_eps2: est(s.n_eps2),
            decay_rate: s.decay_rate.clone(),
            skewness: est(s.skewness),
            excess_kurtosis: est(s.excess_kurtosis),
            flags: s.flags.iter().map(|f| f.text().to_string()).collect(),
            structure: s.structure.as_ref().map(|st| StructureSummary {
                max_ratio: Est {
                    value: st.max.value,
                    error: st.max.error,
                },
                max_mode: st.max_name.clone(),
                threshold: st.threshold,
            }),
            tc_guard: Some(TcGuardSummary {
                t_c: s.tc_guard.t_c,
                per_collision: s.tc_guard.per_collision,
            }),
            transverse: s.transverse.as_ref().map(|t| TransverseSummary {
                k_lambda: t.k_lambda,
                theory_rate: t.theory_rate,
                viscous_rate: t.viscous_rate,
                anti_drag_rate: t.anti_drag_rate,
                rate: est(t.rate),
            }),
            steady: s.steady.map(|st| SteadySummary {
                a_s: est(st.a_s),
                p_xx: est(st.p_xx),
                p_xy: est(st.p_xy),
            }),
            plan: Some(PlanSummary {
                choice: s.plan.choice.name().into(),
                reason: s.plan.reason.clone(),
            }),
        }
    }
}

#[derive(Clone, Debug)]
pub struct PlanSummary {
    pub choice: String,
    pub reason: String,
}

#[derive(Clone, Debug)]
pub struct SteadySummary {
    pub a_s: Option<Est>,
    /// P_xx/p: the x share of the temperature (fig13's noise level).
    pub p_xx: Option<Est>,
    pub p_xy: Option<Est>,
}

#[derive(Clone, Debug)]
pub struct TransverseSummary {
    pub k_lambda: f64,
    pub theory_rate: f64,
    pub viscous_rate: f64,
    pub anti_drag_rate: f64,
    pub rate: Option<Est>,
}

#[derive(Clone, Debug)]
pub struct StructureSummary {
    pub max_ratio: Est,
    pub max_mode: String,
    pub threshold: f64,
}

#[derive(Clone, Copy, Debug)]
pub struct TcGuardSummary {
    pub t_c: f64,
    pub per_collision: f64,
}

impl SceneSummary {
    /// Whether the scene ran with the TC guard on.
    pub fn guarded(&self) -> bool {
        self.tc_guard.is_some_and(|g| g.t_c > 0.0)
    }
}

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

    /// The homogeneous cooling state, as the summary's theory says (the Langevin model has
    /// no shear rate of its own and follows the sheared theory).
    pub fn is_hcs(&self) -> bool {
        self.summary.cooling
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
            // A figure that is not a number is no point of the chart.
            let finite = |e: Estimate| (e.value.is_finite() && e.error.is_finite()).then_some(e);
            ConvergencePoint {
                trajectories: k,
                cpu_seconds,
                n_eps2: summary.n_eps2.and_then(finite).map(Est::from),
                decay_rate: summary
                    .decay_rate
                    .map(|d| d.estimate())
                    .and_then(finite)
                    .map(Est::from),
            }
        })
        .collect()
}

/// The run's name and its scenes' summaries, from DIR/summary.json.
pub fn read_summary(dir: &Path) -> Result<(String, Vec<SceneSummary>)> {
    let file = results::Summary::read(dir)?;
    Ok((
        file.name,
        file.scenes.iter().map(SceneSummary::from).collect(),
    ))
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
