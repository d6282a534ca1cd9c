//! summary.json as types: the one definition of a scene's entry, which
//! [`scene_result`](super::scene_result) fills and every reader (the run's final table, the
//! live board, the planner's evidence, the figures, `usf compare`) takes apart by field.
//!
//! The fields are in the order the file writes them (serde_json keeps it, with
//! `preserve_order`), and an entry reads back into the value it was written from. JSON has
//! no NaN or ∞: a non-finite figure is written null, and read back as NaN (or ∞, where an
//! open bound is meant).

use crate::planner::{Plan, Systematic};
use crate::scene::{ModelKind, Scene};
use crate::stats::Estimate;
use anyhow::{Context, Result};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::path::Path;

/// A figure that may be non-finite: null in the file, NaN here.
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Figures that may be non-finite, each null in the file and NaN here.
fn nans_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    Ok(Vec::<Option<f64>>::deserialize(d)?
        .into_iter()
        .map(|v| v.unwrap_or(f64::NAN))
        .collect())
}

/// A bound that may be open: null in the file, ∞ here.
fn infinite_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

/// summary.json: the run and its scenes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub name: String,
    pub seed: u64,
    /// The configuration's hash, 16 hex digits.
    pub config_hash: String,
    /// The partial's version the summary was derived at ([`super::PARTIAL_VERSION`]).
    pub format: u32,
    pub scenes: Vec<SceneSummary>,
}

impl Summary {
    /// DIR/summary.json.
    pub fn read(dir: &Path) -> Result<Summary> {
        let path = dir.join("summary.json");
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{} is not a usf results folder (no readable summary.json)",
                dir.display()
            )
        })?;
        serde_json::from_str(&text).with_context(|| {
            // A summary of another format names it: the partial beside it re-derives one
            // this binary reads.
            let format = serde_json::from_str::<serde_json::Value>(&text)
                .ok()
                .and_then(|v| v["format"].as_u64())
                .filter(|&f| f != u64::from(super::PARTIAL_VERSION));
            match format {
                Some(f) => format!(
                    "{} is a summary of format {f}, this usf reads {}: `usf merge {} -o {}` re-derives it from its partial",
                    path.display(),
                    super::PARTIAL_VERSION,
                    dir.join("partial.postcard").display(),
                    dir.display()
                ),
                None => format!("{} is not a usf summary", path.display()),
            }
        })
    }
}

/// One scene's entry: the scene, its statistics, the theory beside them, the planner's
/// choice, the detectors, the estimates and every flag.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneSummary {
    pub index: u32,
    pub model: ModelKind,
    pub dim: u32,
    pub particles: u64,
    pub density: f64,
    pub alpha: f64,
    pub shear_rate: f64,
    /// Finished trajectories (the failed ones are in `failures`).
    pub trajectories: u64,
    /// Units of statistics the error bars are the spread of (trajectories or batches).
    pub units: u64,
    pub samples: u64,
    /// Collisions (Langevin: steps) of every trajectory, failed ones included.
    pub collisions: u64,
    /// The theory of the scene's state: which state it is is decided here, once.
    pub theory: Theory,
    /// The model the planner names for the scene's accuracy, beside the one that ran.
    pub plan: PlanEntry,
    /// The Fourier modes (models with positions).
    pub structure: Option<super::detectors::Structure>,
    /// The collision rate against the sampling grid's (MD).
    pub collision_rate: Option<CollisionRate>,
    pub tc_guard: TcGuard,
    /// The measurement's sampling and halves: absent where there are no estimates.
    #[serde(flatten)]
    pub measurement: Option<Measurement>,
    #[serde(rename = "N_eps2")]
    pub n_eps2: Option<Estimate>,
    pub decay_rate: Option<DecayRate>,
    pub skewness: Option<Estimate>,
    pub excess_kurtosis: Option<Estimate>,
    pub steady: Option<Steady>,
    /// The stop rule's state (scenes with a target accuracy).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<TargetEntry>,
    /// The slowest transverse velocity mode (MD without shear).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transverse: Option<TransverseEntry>,
    /// No estimates: fewer than two units of statistics.
    pub failed: bool,
    pub flags: Vec<Flag>,
    pub failures: Vec<Failure>,
    /// The snapshots the workers wrote beside the results, relative to the folder.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub snapshots: Vec<String>,
}

impl SceneSummary {
    /// Whether the scene is the homogeneous cooling state (its theory is the cooling one).
    pub fn is_cooling(&self) -> bool {
        matches!(self.theory, Theory::Cooling(_))
    }

    /// Whether the scene ran with the TC guard on.
    pub fn guarded(&self) -> bool {
        self.tc_guard.t_c > 0.0
    }

    /// The flags of one kind.
    pub fn flagged(&self, kind: FlagKind) -> impl Iterator<Item = &Flag> {
        self.flags.iter().filter(move |f| f.kind() == Some(kind))
    }

    /// Why there are no estimates, if there are none.
    pub fn no_estimates(&self) -> Option<&str> {
        self.flagged(FlagKind::SceneFailed)
            .find_map(|f| f.detail().strip_prefix(NO_ESTIMATES))
    }
}

/// How a [`FlagKind::SceneFailed`] flag says there is no estimate, before why.
pub(super) const NO_ESTIMATES: &str = "no_estimates: ";

/// The theory beside a scene: the cooling state has its own (4 a₃₃, ζ̄₀/2), which the
/// sheared lines would misrepresent (N⟨ε²⟩ of the moment equations 2.21 at α = 0.7, where the
/// cooling state gives 0.99). A scene is the cooling state when it has no shear and is not the
/// Langevin model ([`Scene::is_unsheared_gas`]), which is Eq. (4.5) whatever its shear.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Theory {
    Sheared(ShearedTheory),
    Cooling(CoolingTheory),
}

/// The lines a scene's N⟨ε²⟩ and decay rate are set against, whichever its state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lines {
    /// Eq. (4.6) (sheared) or 4 a₃₃ (cooling).
    pub n_eps2: f64,
    /// The fluctuating moment equations' N⟨ε²⟩.
    pub n_eps2_moments: f64,
    /// ζ̄₀ (sheared) or ζ̄₀/2 (cooling): the paper's decay rate.
    pub rate: f64,
    /// The moment equations' slowest rate.
    pub moments_rate: f64,
}

impl Theory {
    pub fn of(scene: &Scene) -> Theory {
        let th = scene.prediction();
        if scene.is_unsheared_gas() {
            return Theory::Cooling(CoolingTheory {
                zeta0_bar: th.zeta0_bar,
                hcs_n_eps2: th.hcs_n_eps2,
                hcs_decay_rate: th.hcs_decay_rate,
                hcs_n_eps2_moments: th.hcs_n_eps2_moments,
                hcs_moments_rate: th.hcs_moments_rate,
            });
        }
        Theory::Sheared(ShearedTheory {
            n_eps2_ns: th.n_eps2_ns,
            n_eps2_eta_g: th.n_eps2_eta_g,
            n_eps2_untruncated: th.n_eps2_untruncated,
            n_eps2_eta_g_untruncated: th.n_eps2_eta_g_untruncated,
            zeta0_bar: th.zeta0_bar,
            moment_rate: th.moment_rate,
            n_eps2_moments: th.n_eps2_moments,
            moments_slow_rate: th.moments_slow_rate,
            moments_slow_amplitude: th.moments_slow_amplitude,
            a_s_grad: th.a_s_grad,
            p_xx: th.p_xx,
            p_yy: th.p_yy,
            p_xy: th.p_xy,
            hcs_n_eps2: th.hcs_n_eps2,
            hcs_decay_rate: th.hcs_decay_rate,
            enskog: EnskogTheory::of(scene),
        })
    }

    pub fn lines(&self) -> Lines {
        match self {
            Theory::Sheared(t) => Lines {
                n_eps2: t.n_eps2_ns,
                n_eps2_moments: t.n_eps2_moments,
                rate: t.zeta0_bar,
                moments_rate: t.moments_slow_rate,
            },
            Theory::Cooling(t) => Lines {
                n_eps2: t.hcs_n_eps2,
                n_eps2_moments: t.hcs_n_eps2_moments,
                rate: t.hcs_decay_rate,
                moments_rate: t.hcs_moments_rate,
            },
        }
    }
}

/// The sheared gas' theory ([`crate::theory::Prediction`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShearedTheory {
    /// Eq. (4.6) with the Navier–Stokes viscosity.
    #[serde(rename = "N_eps2_NS", deserialize_with = "nan_if_null")]
    pub n_eps2_ns: f64,
    /// Eq. (4.6) with Grad's viscosity.
    #[serde(rename = "N_eps2_etaG", deserialize_with = "nan_if_null")]
    pub n_eps2_eta_g: f64,
    /// Eq. (4.5), not truncated.
    #[serde(rename = "N_eps2_untruncated", deserialize_with = "nan_if_null")]
    pub n_eps2_untruncated: f64,
    #[serde(rename = "N_eps2_etaG_untruncated", deserialize_with = "nan_if_null")]
    pub n_eps2_eta_g_untruncated: f64,
    /// The paper's decay rate ζ̄₀.
    #[serde(deserialize_with = "nan_if_null")]
    pub zeta0_bar: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub moment_rate: f64,
    /// The fluctuating moment equations' N⟨ε²⟩.
    #[serde(rename = "N_eps2_moments", deserialize_with = "nan_if_null")]
    pub n_eps2_moments: f64,
    /// Their slowest rate and its amplitude.
    #[serde(deserialize_with = "nan_if_null")]
    pub moments_slow_rate: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub moments_slow_amplitude: f64,
    /// The reduced shear rate of Grad's solution.
    #[serde(rename = "a_s_Grad", deserialize_with = "nan_if_null")]
    pub a_s_grad: f64,
    #[serde(rename = "P_xx", deserialize_with = "nan_if_null")]
    pub p_xx: f64,
    #[serde(rename = "P_yy", deserialize_with = "nan_if_null")]
    pub p_yy: f64,
    #[serde(rename = "P_xy", deserialize_with = "nan_if_null")]
    pub p_xy: f64,
    #[serde(rename = "hcs_N_eps2", deserialize_with = "nan_if_null")]
    pub hcs_n_eps2: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub hcs_decay_rate: f64,
    /// Grad's closure of the Enskog equation (MD and the Enskog DSMC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub enskog: Option<EnskogTheory>,
}

/// The homogeneous cooling state's theory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CoolingTheory {
    #[serde(deserialize_with = "nan_if_null")]
    pub zeta0_bar: f64,
    /// 4 a₃₃.
    #[serde(rename = "hcs_N_eps2", deserialize_with = "nan_if_null")]
    pub hcs_n_eps2: f64,
    /// ζ̄₀/2.
    #[serde(deserialize_with = "nan_if_null")]
    pub hcs_decay_rate: f64,
    /// The moment equations at a = 0 with the anti-drag.
    #[serde(rename = "hcs_N_eps2_moments", deserialize_with = "nan_if_null")]
    pub hcs_n_eps2_moments: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub hcs_moments_rate: f64,
}

/// The steady rheology of Grad's closure of the Enskog equation ([`crate::theory::enskog`])
/// for a sheared gas of finite particles: a_s, the total pressure tensor over p, p/(nT), and
/// the temperature at the scene's shear rate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnskogTheory {
    pub phi: f64,
    pub chi: f64,
    pub a_s: f64,
    pub temperature: f64,
    #[serde(rename = "P_xx")]
    pub p_xx: f64,
    #[serde(rename = "P_yy")]
    pub p_yy: f64,
    #[serde(rename = "P_xy")]
    pub p_xy: f64,
    #[serde(rename = "p_over_nT")]
    pub p_over_nt: f64,
    pub collisional_shear_share: f64,
    #[serde(rename = "P_zz", default, skip_serializing_if = "Option::is_none")]
    pub p_zz: Option<f64>,
}

impl EnskogTheory {
    /// MD and the Enskog DSMC of a sheared gas (DSMC is the dilute gas).
    fn of(scene: &Scene) -> Option<EnskogTheory> {
        if !scene.model.is_dense() || scene.shear_rate == 0.0 {
            return None;
        }
        let e = crate::theory::enskog::EnskogRheology::new(scene.alpha, scene.dim, scene.density)
            .ok()?;
        let v0 = scene.shear_rate * scene.mean_free_path() / e.a_s;
        Some(EnskogTheory {
            phi: e.phi,
            chi: e.chi,
            a_s: e.a_s,
            temperature: v0 * v0 / 2.0,
            p_xx: e.p_xx,
            p_yy: e.p_yy,
            p_xy: e.p_xy,
            p_over_nt: e.compressibility,
            collisional_shear_share: e.collisional_shear_share,
            p_zz: (scene.dim == crate::theory::Dim::Three).then_some(e.p_zz),
        })
    }
}

/// The planner's choice for the scene ([`crate::planner::plan`]): a function of the scene
/// alone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanEntry {
    /// The relative error of N⟨ε²⟩ planned for (∞: none reachable).
    #[serde(deserialize_with = "infinite_if_null")]
    pub target: f64,
    /// "target_error" or "the scene's planned trajectories".
    pub target_from: String,
    pub choice: ModelKind,
    pub reason: String,
    pub trajectories_to_target: u64,
    pub candidates: Vec<CandidateEntry>,
}

impl PlanEntry {
    pub fn of(plan: &Plan, scene: &Scene) -> PlanEntry {
        let trajectories = crate::planner::trajectories_to(scene, plan.input.target);
        PlanEntry {
            target: plan.input.target,
            target_from: if plan.input.target_given {
                "target_error"
            } else {
                "the scene's planned trajectories"
            }
            .into(),
            choice: plan.choice,
            reason: plan.reason.clone(),
            trajectories_to_target: trajectories,
            candidates: plan
                .candidates
                .iter()
                .map(|c| {
                    // A cheaper model's cost is to its statistical share of the target.
                    let share = c.share(&plan.input);
                    let n = share.map_or(trajectories, |s| {
                        crate::planner::trajectories_to(scene, s.n_eps2)
                    });
                    CandidateEntry {
                        model: c.model,
                        systematic: SystematicEntry::of(&c.systematic),
                        rate_systematic: c.rate.as_ref().map(SystematicEntry::of),
                        statistical_target: share.map(|s| s.n_eps2),
                        rate_statistical_target: share.and_then(|s| s.rate),
                        cost_over_md: share.map(|s| s.cost_over_md),
                        nominal_cpu_seconds: (!matches!(c.systematic, Systematic::CannotRun(_)))
                            .then(|| {
                                n as f64
                                    * crate::planner::nominal_cpu_per_trajectory(scene, c.model)
                            }),
                    }
                })
                .collect(),
        }
    }
}

/// One rung of the planner's ladder at the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateEntry {
    pub model: ModelKind,
    /// On N⟨ε²⟩.
    pub systematic: SystematicEntry,
    /// On the decay rate, where a rate target is asked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_systematic: Option<SystematicEntry>,
    /// The statistical error of N⟨ε²⟩ a cheaper model runs to: the share its systematic
    /// leaves of the target (absent for MD, and where the systematic is unknown or not below
    /// the target).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub statistical_target: Option<f64>,
    /// The decay rate's share, where a rate target is asked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_statistical_target: Option<f64>,
    /// Nominal CPU to the shares over MD's to the targets (below 1: cheaper than MD).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost_over_md: Option<f64>,
    /// What the target's trajectories (a cheaper model's: its share's) would cost it (absent
    /// where it cannot run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nominal_cpu_seconds: Option<f64>,
}

/// A model's expected systematic ([`Systematic`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SystematicEntry {
    Reference {
        source: String,
    },
    Known {
        bias: f64,
        error: f64,
        source: String,
    },
    Unknown {
        why: String,
    },
    CannotRun {
        why: String,
    },
}

impl SystematicEntry {
    fn of(s: &Systematic) -> SystematicEntry {
        match s {
            Systematic::Reference => SystematicEntry::Reference {
                source: s.why().into(),
            },
            Systematic::Known {
                bias,
                error,
                source,
            } => SystematicEntry::Known {
                bias: *bias,
                error: *error,
                source: source.clone(),
            },
            Systematic::Unknown(w) => SystematicEntry::Unknown { why: w.clone() },
            Systematic::CannotRun(w) => SystematicEntry::CannotRun { why: w.clone() },
        }
    }
}

/// The collision rate of each finished MD trajectory over the homogeneous gas' at T_ref.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollisionRate {
    pub mean: f64,
    pub max: f64,
    pub per_trajectory: Vec<f64>,
    /// Beyond it: `collisions_run_away`.
    pub threshold: f64,
    /// The rate's course within each trajectory, where its mode history kept the grid's
    /// collisions (partials of format 7).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub within: Option<CollisionsWithin>,
}

/// Each trajectory's collision rate over the grid's over χ within its run
/// ([`super::detectors::collision_course`]), by trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollisionsWithin {
    pub trajectories: Vec<u64>,
    /// Over the first quarter of the measurement.
    #[serde(deserialize_with = "nans_if_null")]
    pub early: Vec<f64>,
    /// Over the last.
    #[serde(deserialize_with = "nans_if_null")]
    pub late: Vec<f64>,
    /// The grid's collisions per particle `early` and `late` were measured between.
    pub early_span: Vec<[f64; 2]>,
    pub late_span: Vec<[f64; 2]>,
    /// `late` over `early`.
    #[serde(deserialize_with = "nans_if_null")]
    pub growth: Vec<f64>,
    #[serde(deserialize_with = "nan_if_null")]
    pub max_growth: f64,
    /// Beyond it: `collisions_accelerating`.
    pub threshold: f64,
    /// [start, end, rate] of each stretch between looks, of the first trajectories (as many
    /// as modes.csv keeps).
    pub stretches: Vec<Vec<[f64; 3]>>,
}

/// The TC guard: its t_c (0: off), how often it made a collision elastic, and per collision.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TcGuard {
    pub t_c: f64,
    pub fired: u64,
    pub per_collision: f64,
}

/// What the estimates were sampled at: the halves of the measurement and the interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// None with fewer than two finished trajectories.
    pub stationarity: Option<Stationarity>,
    /// The sample interval in the paper's s.
    pub sample_interval_s: f64,
}

/// The mean energy's second half against its first, relative, over the trajectories.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stationarity {
    pub half_difference: Estimate,
    /// Its distance from 0 in error bars (NaN where the error is 0).
    #[serde(deserialize_with = "nan_if_null")]
    pub sigmas: f64,
}

/// How a decay rate was fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FitMethod {
    /// The weighted least squares of ln C* (the reported value, always).
    LogLinear,
}

/// The decay rate γ of C*(s) ([`crate::stats::fit_decay`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecayRate {
    pub value: f64,
    pub error: f64,
    pub method: FitMethod,
    /// The 1σ interval, the image of the correlation time's (null upper end: open).
    pub interval: Option<[Option<f64>; 2]>,
    pub correlation_time: Option<Estimate>,
    /// The fit window in s.
    pub window: [f64; 2],
    pub points: usize,
    /// The rate the window was placed by.
    pub window_scale_rate: f64,
    pub recentred: bool,
    pub noise_limited: bool,
    #[serde(deserialize_with = "nan_if_null")]
    pub chi2_per_dof: f64,
    /// κ/γ² of ln C* over the window.
    pub curvature: Option<Estimate>,
    pub log_linear: Estimate,
    /// Gauss–Newton on C* over the same window, beside it (never chosen).
    pub gauss_newton: Option<Estimate>,
}

impl DecayRate {
    pub fn estimate(&self) -> Estimate {
        Estimate {
            value: self.value,
            error: self.error,
        }
    }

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

/// The steady state's temperature and, but for the Langevin model, its rheology: a_s and
/// the pressure tensor over p, the latter's errors from the trajectories.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Steady {
    pub temperature: Estimate,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_s: Option<Estimate>,
    #[serde(rename = "P_xx", default, skip_serializing_if = "Option::is_none")]
    pub p_xx: Option<Estimate>,
    #[serde(rename = "P_yy", default, skip_serializing_if = "Option::is_none")]
    pub p_yy: Option<Estimate>,
    #[serde(rename = "P_xy", default, skip_serializing_if = "Option::is_none")]
    pub p_xy: Option<Estimate>,
}

/// A target accuracy and where the stop rule ([`super::target`]) stands.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetEntry {
    #[serde(rename = "N_eps2_relative_error")]
    pub n_eps2_relative_error: Option<f64>,
    pub rate_relative_error: Option<f64>,
    pub max_trajectories: u64,
    /// Trajectories per round.
    pub round: u64,
    pub rounds: u64,
    pub min_units: usize,
    pub first_stage: Option<FirstStage>,
    /// Trajectories the first stage planned.
    pub planned: Option<u64>,
    pub reached: bool,
    /// Where the planner chose a model cheaper than MD: the total errors the config asked,
    /// of which the relative errors above are the statistical shares.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub total: Option<TotalEntry>,
}

/// The total relative errors a config asked of a scene whose model the planner chose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TotalEntry {
    #[serde(rename = "N_eps2_relative_error")]
    pub n_eps2_relative_error: f64,
    pub rate_relative_error: Option<f64>,
}

/// The stop rule's first stage: its trajectories, units and relative errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FirstStage {
    pub trajectories: u64,
    pub units: usize,
    #[serde(rename = "N_eps2_relative_error")]
    pub n_eps2_relative_error: Option<f64>,
    pub rate_relative_error: Option<f64>,
}

/// The slowest transverse velocity mode's correlation against fluctuating hydrodynamics'
/// νk² − ζ/2 ([`super::transverse`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransverseEntry {
    pub k_lambda: f64,
    pub theory_rate: f64,
    pub viscous_rate: f64,
    pub anti_drag_rate: f64,
    pub lag_step_s: f64,
    pub lags: usize,
    pub trajectories: usize,
    pub rate: Option<Estimate>,
    #[serde(flatten)]
    pub fit: Option<TransverseFit>,
    /// Why there is no rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit_failed: Option<String>,
}

/// The transverse mode's fit beside its rate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransverseFit {
    pub rate_interval: Option<[Option<f64>; 2]>,
    pub window: [f64; 2],
    pub points: usize,
    pub curvature: Option<Estimate>,
    pub recentred: bool,
    pub noise_limited: bool,
}

/// A failed trajectory and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub trajectory: u64,
    pub error: Option<String>,
}

/// What a flag says is not to trust: each kind's name, written before its colon, and its
/// meaning, defined here once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum FlagKind {
    /// DSMC at a density whose Enskog factor χ exceeds 1 + 5%.
    DenseForADiluteModel,
    /// The Enskog DSMC's fluctuations or the Langevin model's N⟨ε²⟩ where they are known to
    /// miss the gas.
    ModelOutsideItsRange,
    /// Some trajectories stopped early.
    FailedTrajectories,
    /// Fewer trajectories finished than asked for (scenes without a target).
    Incomplete,
    /// The error bars come from blocks of trajectories.
    BatchMeans,
    /// Fewer than 16 units behind the error bars.
    FewUnits,
    /// A guard of the engine fired (`guard NAME`).
    Guard,
    /// Trajectories collapsed inelastically.
    InelasticCollapse,
    /// An MD cooling box past its critical side.
    PastCriticalSide,
    /// An MD cooling box near it: N⟨ε²⟩ enhanced.
    NearCriticalSide,
    /// A Fourier mode far above its homogeneous value.
    Inhomogeneous,
    /// The largest mode's error bar rests on too few degrees of freedom.
    FewModeErrorUnits,
    /// A trajectory collided far more often than the grid's gas.
    CollisionsRunAway,
    /// A trajectory's collision rate grew more than 2-fold within its measurement.
    CollisionsAccelerating,
    /// The warm-up lasted fewer than 5 measured relaxation times.
    WarmupShort,
    /// The steady temperature is more than 10% from T_ref.
    TemperatureOffPrediction,
    /// Samples outside the histogram's range.
    HistogramOverflow,
    /// The measurement's halves differ beyond 4σ.
    NotStationary,
    /// No estimates at all.
    SceneFailed,
    /// The stop rule did not reach the target.
    TargetNotReached,
    /// The decay fit failed.
    DecayFitFailed,
    /// Fewer than 5 points in the fit window.
    ShortFitWindow,
    /// The fit window was placed by the fitted rate, far from the theory's.
    FitWindowRecentred,
    /// C* reached its noise floor early in the window.
    NoisyFitWindow,
    /// ln C* is curved over the window: more than one exponential.
    FitRejected,
}

impl FlagKind {
    pub const ALL: [FlagKind; 25] = [
        FlagKind::DenseForADiluteModel,
        FlagKind::ModelOutsideItsRange,
        FlagKind::FailedTrajectories,
        FlagKind::Incomplete,
        FlagKind::BatchMeans,
        FlagKind::FewUnits,
        FlagKind::Guard,
        FlagKind::InelasticCollapse,
        FlagKind::PastCriticalSide,
        FlagKind::NearCriticalSide,
        FlagKind::Inhomogeneous,
        FlagKind::FewModeErrorUnits,
        FlagKind::CollisionsRunAway,
        FlagKind::CollisionsAccelerating,
        FlagKind::WarmupShort,
        FlagKind::TemperatureOffPrediction,
        FlagKind::HistogramOverflow,
        FlagKind::NotStationary,
        FlagKind::SceneFailed,
        FlagKind::TargetNotReached,
        FlagKind::DecayFitFailed,
        FlagKind::ShortFitWindow,
        FlagKind::FitWindowRecentred,
        FlagKind::NoisyFitWindow,
        FlagKind::FitRejected,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FlagKind::DenseForADiluteModel => "dense_for_a_dilute_model",
            FlagKind::ModelOutsideItsRange => "model_outside_its_range",
            FlagKind::FailedTrajectories => "failed_trajectories",
            FlagKind::Incomplete => "incomplete",
            FlagKind::BatchMeans => "batch_means",
            FlagKind::FewUnits => "few_units",
            FlagKind::Guard => "guard",
            FlagKind::InelasticCollapse => "inelastic_collapse",
            FlagKind::PastCriticalSide => "past_critical_side",
            FlagKind::NearCriticalSide => "near_critical_side",
            FlagKind::Inhomogeneous => "inhomogeneous",
            FlagKind::FewModeErrorUnits => "few_mode_error_units",
            FlagKind::CollisionsRunAway => "collisions_run_away",
            FlagKind::CollisionsAccelerating => "collisions_accelerating",
            FlagKind::WarmupShort => "warmup_short",
            FlagKind::TemperatureOffPrediction => "temperature_off_prediction",
            FlagKind::HistogramOverflow => "histogram_overflow",
            FlagKind::NotStationary => "not_stationary",
            FlagKind::SceneFailed => "scene_failed",
            FlagKind::TargetNotReached => "target_not_reached",
            FlagKind::DecayFitFailed => "decay_fit_failed",
            FlagKind::ShortFitWindow => "short_fit_window",
            FlagKind::FitWindowRecentred => "fit_window_recentred",
            FlagKind::NoisyFitWindow => "noisy_fit_window",
            FlagKind::FitRejected => "fit_rejected",
        }
    }

    /// What only an ended scene can be (failed for want of trajectories, incomplete, short
    /// of its target): no flag while it runs.
    pub fn at_the_end(self) -> bool {
        matches!(
            self,
            FlagKind::SceneFailed | FlagKind::Incomplete | FlagKind::TargetNotReached
        )
    }

    /// The kind a flag's name (the text before its colon) is; a guard's name carries the
    /// guard's after a space.
    fn of_name(name: &str) -> Option<FlagKind> {
        let name = name.split(' ').next().unwrap_or(name);
        FlagKind::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// One flag: its kind and its sentence, "name: what and by how much". Written as the
/// sentence; a flag of a kind this binary does not know reads back without one.
#[derive(Clone, Debug, PartialEq)]
pub struct Flag {
    kind: Option<FlagKind>,
    text: String,
}

impl Flag {
    pub fn new(kind: FlagKind, detail: impl std::fmt::Display) -> Flag {
        Flag {
            kind: Some(kind),
            text: format!("{}: {detail}", kind.name()),
        }
    }

    /// The guard `name` fired `count` times.
    pub fn guard(name: &str, count: u64) -> Flag {
        Flag {
            kind: Some(FlagKind::Guard),
            text: format!("{} {name}: fired {count} times", FlagKind::Guard.name()),
        }
    }

    fn parse(text: String) -> Flag {
        let name = text.split(':').next().unwrap_or(&text);
        Flag {
            kind: FlagKind::of_name(name),
            text,
        }
    }

    pub fn kind(&self) -> Option<FlagKind> {
        self.kind
    }

    /// The text before the colon: the kind's name (a guard's with the guard's).
    pub fn name(&self) -> &str {
        self.text.split(':').next().unwrap_or(&self.text)
    }

    /// The text after the name.
    pub fn detail(&self) -> &str {
        self.text.split_once(": ").map_or("", |(_, detail)| detail)
    }

    pub fn text(&self) -> &str {
        &self.text
    }
}

impl std::fmt::Display for Flag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

impl Serialize for Flag {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.text)
    }
}

impl<'de> Deserialize<'de> for Flag {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Flag, D::Error> {
        Ok(Flag::parse(String::deserialize(d)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The summary.json files under `dir`, at any depth.
    fn summaries(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                summaries(&p, out);
            } else if p.file_name().is_some_and(|n| n == "summary.json") {
                out.push(p);
            }
        }
    }

    /// Every committed summary reads into the types and writes back byte for byte: the
    /// types are the format, with no key, order or number lost.
    #[test]
    fn every_committed_summary_reads_back_byte_for_byte() {
        let mut found = Vec::new();
        summaries(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("results"),
            &mut found,
        );
        assert!(found.len() >= 20, "{found:?}");
        let mut kinds = std::collections::BTreeSet::new();
        for path in &found {
            let text = std::fs::read_to_string(path).unwrap();
            let summary: Summary =
                serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let again = serde_json::to_string_pretty(&summary).unwrap() + "\n";
            assert!(
                again == text,
                "{} does not write back as read",
                path.display()
            );
            for s in &summary.scenes {
                assert!(s.flags.iter().all(|f| f.kind().is_some()), "{:?}", s.flags);
                kinds.insert((s.is_cooling(), s.failed, s.measurement.is_some()));
            }
        }
        // Both theories, and scenes with estimates and without, were among them.
        println!(
            "{} summaries; (cooling, failed, measured): {kinds:?}",
            found.len()
        );
        assert!(kinds.contains(&(true, false, true)) && kinds.contains(&(false, false, true)));
    }

    #[test]
    fn every_flag_kind_reads_back_from_its_sentence() {
        for kind in FlagKind::ALL {
            let f = Flag::new(kind, "why: and how much");
            let back: Flag = serde_json::from_value(serde_json::to_value(&f).unwrap()).unwrap();
            assert_eq!(back, f);
            assert_eq!(
                (back.name(), back.detail()),
                (kind.name(), "why: and how much")
            );
        }
        let g = Flag::guard("tc_elastic", 3);
        assert_eq!(g.text(), "guard tc_elastic: fired 3 times");
        assert_eq!(Flag::parse(g.text().into()), g);
        assert_eq!(Flag::parse("unheard_of: x".into()).kind(), None);
    }

    /// A scene without a finished trajectory: no estimates, their keys null, no sampling
    /// keys, the failure flagged; and it reads back as written.
    #[test]
    fn a_scene_without_estimates_reads_back() {
        let config = crate::config::RunConfig::from_toml(
            "name = \"e\"\nseed = 1\n[[scene]]\nmodel = \"langevin\"\nalpha = 0.9\ntrajectories = 4\n",
        )
        .unwrap();
        let scene = &config.scenes().unwrap()[0];
        let r = super::super::scene_result(scene, &super::super::SceneRecord::default());
        let text = serde_json::to_string_pretty(&r.summary).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert!(v["N_eps2"].is_null() && v["steady"].is_null() && v["failed"] == true);
        assert!(v.get("sample_interval_s").is_none() && v.get("stationarity").is_none());
        let back: SceneSummary = serde_json::from_str(&text).unwrap();
        assert_eq!(serde_json::to_string_pretty(&back).unwrap(), text);
        assert!(back.measurement.is_none() && !back.is_cooling());
        assert!(back.no_estimates().unwrap().starts_with("fewer than 2"));
        assert!(r.correlation.is_none() && r.histogram_csv.is_none());
    }

    fn rate(interval: Option<[Option<f64>; 2]>) -> DecayRate {
        let e = Estimate {
            value: 0.5,
            error: 0.05,
        };
        DecayRate {
            value: 0.5,
            error: 0.05,
            method: FitMethod::LogLinear,
            interval,
            correlation_time: None,
            window: [1.0, 3.0],
            points: 20,
            window_scale_rate: 0.5,
            recentred: false,
            noise_limited: false,
            chi2_per_dof: f64::NAN,
            curvature: None,
            log_linear: e,
            gauss_newton: None,
        }
    }

    #[test]
    fn the_decay_rate_bar_is_its_interval() {
        // τ = 2 ± 0.2: γ in [1/2.2, 1/1.8], further up than down.
        let f = rate(Some([Some(1.0 / 2.2), Some(1.0 / 1.8)]));
        assert_eq!(f.bar(), [1.0 / 2.2, 1.0 / 1.8]);
        assert!((f.sigmas_to(1.0 / 1.8) - 1.0).abs() < 1e-12);
        assert!((f.sigmas_to(1.0 / 2.2) + 1.0).abs() < 1e-12);
        // No interval (no correlation time): the symmetric error.
        let old = rate(None);
        assert_eq!(old.bar(), [0.45, 0.55]);
        assert!((old.sigmas_to(0.6) - 2.0).abs() < 1e-12);
        // An open upper end: nothing above is excluded.
        let open = rate(Some([Some(0.3), None]));
        assert_eq!(open.sigmas_to(10.0), 0.0);
        assert_eq!(open.bar(), [0.3, 1.0]);
        // A χ² that is not a number goes out as null and comes back as NaN.
        let text = serde_json::to_string(&open).unwrap();
        assert!(text.contains("\"chi2_per_dof\":null"), "{text}");
        let back: DecayRate = serde_json::from_str(&text).unwrap();
        assert!(back.chi2_per_dof.is_nan() && back.interval == open.interval);
    }
}
