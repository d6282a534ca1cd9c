//! A scene's summary entry and CSV files from its finished trajectories: the estimates
//! with their error bars, the theory beside them, the detectors and every flag.

use super::detectors::{
    COLLISION_GROWTH, COLLISION_RUNAWAY, INHOMOGENEOUS, MIN_MODE_DOF, STATIONARITY_SIGMAS,
    collapsed, collision_rate, half_difference, structure,
};
use super::format::{
    DecayRate, Failure, FirstStage, FitMethod, Flag, FlagKind, Measurement, NO_ESTIMATES,
    PlanEntry, SceneSummary, Stationarity, Steady, TargetEntry, TcGuard, Theory, TotalEntry,
};
use super::partial::{BINS, Histogram, SceneRecord, Z_MAX};
use crate::scene::{MIN_TRAJECTORIES_FOR_SPREAD, ModelKind, Scene};
use crate::stats::{Ensemble, Estimate, ExpectedRates, SeriesStats, WindowRule, fit_decay};
use crate::theory::stability::{NEAR_CRITICAL_ENHANCEMENT, shear_mode_enhancement};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Value and jackknife error of f(column means) over rows (trajectories).
pub(super) fn jackknife(rows: &[Vec<f64>], f: impl Fn(&[f64]) -> f64) -> Estimate {
    let m = rows.len();
    let cols = rows[0].len();
    let total: Vec<f64> = (0..cols).map(|c| rows.iter().map(|r| r[c]).sum()).collect();
    let value = f(&total.iter().map(|t| t / m as f64).collect::<Vec<_>>());
    let loo: Vec<f64> = rows
        .iter()
        .map(|r| {
            let means: Vec<f64> = (0..cols)
                .map(|c| (total[c] - r[c]) / (m - 1) as f64)
                .collect();
            f(&means)
        })
        .collect();
    let mean = loo.iter().sum::<f64>() / m as f64;
    let var = (m as f64 - 1.0) / m as f64 * loo.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    Estimate {
        value,
        error: var.sqrt(),
    }
}

/// The ensemble estimates of a scene's units with the lags in the paper's s (at the
/// measured steady temperature), that temperature and the sample interval in s.
pub fn ensemble(scene: &Scene, units: &[SeriesStats]) -> Result<(Ensemble, f64, f64), String> {
    let probe = Ensemble::new(units, scene.particles, 1.0).map_err(|e| e.to_string())?;
    let temperature = 2.0 * probe.mean_energy.value / scene.dim.f();
    let interval_s = match scene.model {
        ModelKind::Langevin => scene.sample_every,
        _ => scene.plan().interval * (2.0 * temperature).sqrt() / scene.mean_free_path(),
    };
    let e = Ensemble::new(units, scene.particles, interval_s).map_err(|e| e.to_string())?;
    Ok((e, temperature, interval_s))
}

/// C*(s) of a scene by lag, at the sample interval in s: what scene-NN-correlation.csv holds.
#[derive(Clone, Debug, PartialEq)]
pub struct Correlation {
    pub interval_s: f64,
    pub lags: Vec<Estimate>,
}

impl Correlation {
    /// (s, C*, error) by lag.
    pub fn points(&self) -> impl Iterator<Item = [f64; 3]> + '_ {
        self.lags
            .iter()
            .enumerate()
            .map(|(k, c)| [k as f64 * self.interval_s, c.value, c.error])
    }

    /// The CSV: lag, s, C, error.
    pub fn csv(&self) -> String {
        let mut out = String::from("lag,s,C,error\n");
        for (k, [s, c, e]) in self.points().enumerate() {
            let _ = writeln!(out, "{k},{s},{c},{e}");
        }
        out
    }
}

/// One scene's computed results: the summary entry and what its CSV files hold.
pub struct SceneResult {
    pub summary: SceneSummary,
    pub correlation: Option<Correlation>,
    pub histogram_csv: Option<String>,
    /// The Fourier modes' course over the first trajectories (models with positions).
    pub modes_csv: Option<String>,
    /// The transverse velocity mode's correlation (MD without shear).
    pub transverse_csv: Option<String>,
}

/// Fewer units than this and the jackknife error bar is itself uncertain by more than 18%
/// (1/√(2(k − 1))), and its z-scores spread as Student's t with k − 1 degrees of freedom,
/// wider than a normal's by √((k − 1)/(k − 3)) (1.18 at 8 units; results/md-coverage
/// measured 1.55 for MD's 8 trajectories as units, 1.06 for 32 blocks of them).
pub(super) const FEW_UNITS: usize = 16;

/// χ − 1 beyond which a dilute model's scene is flagged: 5% (the paper's n = 0.02 in d = 2
/// gives 2.5%, where DSMC and MD agree to 2% on N⟨ε²⟩ at α ≥ 0.9).
pub(super) const DENSE_FOR_DILUTE: f64 = 0.05;
/// The packing fraction beyond which the Enskog DSMC's energy fluctuations are flagged:
/// results/density found its N⟨ε²⟩ with MD's at φ = 0.016 (+1.2%, α = 0.9) and 3.3% below
/// it at φ = 0.05, 9–23% below from φ = 0.1 on, while its rheology stayed within 3%; the
/// same bound flags the Enskog DSMC with positions (results/spatial: 5–21% below from 0.1).
pub(super) const ENSKOG_FLUCTUATIONS: f64 = 0.03;
/// How far Eq. (4.5) may be from the fluctuating-moment line before a Langevin scene is
/// flagged as outside its range.
pub(super) const THEORY_OFF: f64 = 0.05;
/// Relaxation times of the measured decay rate a warm-up must last.
pub(super) const WARMUP_RELAXATIONS: f64 = 5.0;

/// What the finished trajectories estimate (two units of statistics at least).
struct Estimates {
    measurement: Measurement,
    n_eps2: Estimate,
    decay_rate: Option<DecayRate>,
    skewness: Estimate,
    excess_kurtosis: Estimate,
    steady: Steady,
    correlation: Correlation,
    histogram_csv: String,
}

pub fn scene_result(scene: &Scene, rec: &SceneRecord) -> SceneResult {
    let th = scene.prediction();
    let mut flags: Vec<Flag> = Vec::new();
    let units: Vec<SeriesStats> = rec.units().cloned().collect();
    let collisions: u64 = rec.done.values().map(|t| t.end.collisions).sum::<u64>()
        + rec.failed.values().map(|t| t.collisions).sum::<u64>();
    // DSMC is the Boltzmann gas: it accepts any density, but at a density where hard
    // particles would collide χ times more often it describes another gas than MD does.
    let chi = crate::theory::contact_value(scene.dim, scene.density);
    if scene.model == ModelKind::Dsmc && chi - 1.0 > DENSE_FOR_DILUTE {
        flags.push(Flag::new(
            FlagKind::DenseForADiluteModel,
            format!(
                "at n = {} the Enskog factor χ = {chi:.3} would raise the collision rate by {:.0}%, which DSMC (the dilute Boltzmann gas) leaves out; model = \"enskog\" keeps it",
                scene.density,
                100.0 * (chi - 1.0)
            ),
        ));
    }
    // The Enskog gas collides without correlations: its collisional stress is white noise,
    // where a dense gas' has memory, and the energy's variance that the stress feeds is lost.
    let phi = crate::theory::packing_fraction(scene.dim, scene.density);
    if scene.model == ModelKind::Enskog && scene.shear_rate > 0.0 && phi > ENSKOG_FLUCTUATIONS {
        flags.push(Flag::new(
            FlagKind::ModelOutsideItsRange,
            format!(
                "at φ = {phi:.3} the Enskog DSMC's rheology follows MD's within 3% but its N⟨ε²⟩ does not (results/density: 3% below MD at φ = 0.05, 9–23% below from φ = 0.1): its collisions are uncorrelated, and so is its collisional stress"
            ),
        ));
    }
    // With positions the Enskog gas has the box's long waves and MD's temperature, but its
    // pairs are as uncorrelated at contact as the homogeneous one's, and its hydrodynamics
    // lives on cells of 20 particles, several mean free paths wide in the dense gas.
    if scene.model == ModelKind::Spatial && scene.shear_rate > 0.0 && phi > ENSKOG_FLUCTUATIONS {
        flags.push(Flag::new(
            FlagKind::ModelOutsideItsRange,
            format!(
                "at φ = {phi:.3} the Enskog DSMC with positions has MD's temperature within 2% but not its N⟨ε²⟩ (results/spatial: 5–21% below MD at φ = 0.1–0.2, d = 2 and 3, in boxes of 3–13 λ): its collision rate does not fluctuate as MD's, and its long waves live on cells of 20 particles, several mean free paths wide"
            ),
        ));
    }
    // The Langevin model is Eq. (4.5) itself: where that is more than 5% from the
    // fluctuating-moment line (which is within about 1% of DSMC) it models another gas.
    let off = th.n_eps2_untruncated / th.n_eps2_moments - 1.0;
    if scene.model == ModelKind::Langevin && off.abs() > THEORY_OFF {
        flags.push(Flag::new(
            FlagKind::ModelOutsideItsRange,
            format!(
                "the Langevin model's N⟨ε²⟩ is Eq. (4.5), {:+.0}% from the fluctuating moment equations at α = {} (they agree with DSMC to about 1%): this scene measures the theory, not the gas",
                100.0 * off,
                scene.alpha
            ),
        ));
    }
    if !rec.failed.is_empty() {
        flags.push(Flag::new(
            FlagKind::FailedTrajectories,
            format!(
                "{} of {} stopped early and are not averaged in",
                rec.failed.len(),
                rec.failed.len() + rec.done.len()
            ),
        ));
    }
    // A scene with a target runs a variable number of trajectories: its failures are
    // flagged above, and whether it reached the target below.
    if scene.target.is_none() && (rec.done.len() as u64) < scene.trajectories {
        flags.push(Flag::new(
            FlagKind::Incomplete,
            format!(
                "{} of {} trajectories finished",
                rec.done.len(),
                scene.trajectories
            ),
        ));
    }
    // Batch means are the rule below BATCH_UNITS trajectories; the flag is for the pressure
    // tensor, whose error bars rest on the trajectories alone.
    if units.len() > rec.done.len() && (rec.done.len() as u64) < MIN_TRAJECTORIES_FOR_SPREAD {
        flags.push(Flag::new(
            FlagKind::BatchMeans,
            format!(
                "error bars from {} blocks of {} trajectories (blocks of ≥ 5 × max_lag); P_ij/p errors from the trajectories alone",
                units.len(),
                rec.done.len()
            ),
        ));
    }
    if units.len() < FEW_UNITS && units.len() >= 2 {
        let k = units.len() as f64;
        let wider = if k > 3.0 {
            format!(
                "z-scores spread {:.2} times a normal's",
                ((k - 1.0) / (k - 3.0)).sqrt()
            )
        } else {
            "z-scores without a finite spread".into()
        };
        flags.push(Flag::new(
            FlagKind::FewUnits,
            format!(
                "error bars from the spread of only {} units ({} degrees of freedom: the bar itself is uncertain by {:.0}%, {wider}); read them as rough",
                units.len(),
                units.len() - 1,
                100.0 / (2.0 * (k - 1.0)).sqrt()
            ),
        ));
    }
    let mut guards: BTreeMap<String, u64> = BTreeMap::new();
    for t in rec.done.values() {
        for (name, count) in &t.end.guards {
            *guards.entry(name.clone()).or_default() += count;
        }
    }
    for (name, count) in &guards {
        if *count > 0 {
            flags.push(Flag::guard(name, *count));
        }
    }
    let collapsed = collapsed(rec);
    if collapsed > 0 {
        flags.push(Flag::new(
            FlagKind::InelasticCollapse,
            format!(
                "{collapsed} of {} trajectories collapsed (not averaged in); the TC guard (tc_guard) or a higher α avoids it",
                rec.failed.len() + rec.done.len()
            ),
        ));
    }
    // MD of the cooling state: the shear mode's fluctuations grow as the box nears the
    // critical side (linear theory: 1/(1 − (L/L_c)²)-fold), and with them N⟨ε²⟩, before
    // any mode is large enough for the detector below (results/hcs-md: +6.5% against DSMC
    // at L/L_c = 0.77, α = 0.9, with the largest mode at 2.8).
    if let Some(lc) =
        crate::theory::stability::hcs_critical_side(scene.alpha, scene.dim, scene.density)
            .filter(|_| scene.model == ModelKind::Md && scene.anti_drag() > 0.0)
    {
        let x = scene.box_side() / lc;
        if x > 1.0 {
            flags.push(Flag::new(
                FlagKind::PastCriticalSide,
                format!(
                    "the box (L = {:.1}σ) is {x:.2} times the cooling state's critical side L_c = {lc:.1}σ: its shear mode grows into vortices, then clusters; this is no homogeneous cooling state",
                    scene.box_side()
                ),
            ));
        } else if shear_mode_enhancement(x) > NEAR_CRITICAL_ENHANCEMENT {
            flags.push(Flag::new(
                FlagKind::NearCriticalSide,
                format!(
                    "the box is {x:.2} L_c (L_c = {lc:.1}σ): the linear theory enhances the shear mode's fluctuations {:.1}-fold, which raises N⟨ε²⟩ above the homogeneous gas'",
                    shear_mode_enhancement(x)
                ),
            ));
        }
    }
    let structure = structure(rec, scene.dim.get(), scene.shear_rate != 0.0);
    if let Some(s) = &structure
        && s.max.value > INHOMOGENEOUS
    {
        flags.push(Flag::new(
            FlagKind::Inhomogeneous,
            format!(
                "the {} Fourier mode is {} times its value in a homogeneous gas (the flow layers, clusters or bands; the theory and the dilute models assume it does not)",
                s.max_name,
                s.max.text()
            ),
        ));
    }
    if let Some(s) = &structure
        && s.max.thin()
    {
        flags.push(Flag::new(
            FlagKind::FewModeErrorUnits,
            format!(
                "the largest mode's error bar rests on {:.1} degrees of freedom (from {}, {} trajectories; {} wanted){}",
                s.max.dof,
                s.max.from.name(),
                s.max.trajectories,
                MIN_MODE_DOF,
                if s.max.error.is_finite() { "" } else { ": none is given" }
            ),
        ));
    }
    let courses = super::detectors::collision_courses(scene, rec);
    let collision_rate =
        super::detectors::collision_rates(scene, rec).map(|r| collision_rate(r, &courses));
    if let Some(rates) = &collision_rate
        && rates.max > COLLISION_RUNAWAY
    {
        flags.push(Flag::new(
            FlagKind::CollisionsRunAway,
            format!(
                "a trajectory collided {:.1} times per collision of the sampling grid's homogeneous gas (threshold {COLLISION_RUNAWAY}): dense clusters (or a flow heated past T_ref) on the way to inelastic collapse; a run past this point wants tc_guard",
                rates.max
            ),
        ));
    }
    let growth = super::detectors::max_growth(&courses);
    if growth > COLLISION_GROWTH {
        flags.push(Flag::new(
            FlagKind::CollisionsAccelerating,
            format!(
                "a trajectory's collision rate grew {growth:.1}-fold from the first to the last quarter of its measurement (threshold {COLLISION_GROWTH}): the gas gathering towards inelastic collapse; a run past this point wants tc_guard"
            ),
        ));
    }
    let fired = guards.get("tc_elastic").copied().unwrap_or(0);
    let tc_guard = TcGuard {
        t_c: scene.tc_guard,
        fired,
        per_collision: fired as f64 / collisions.max(1) as f64,
    };
    let estimates = if units.len() < 2 {
        Err("fewer than 2 finished trajectories: no estimates".to_string())
    } else {
        estimates(scene, rec, &units, &mut flags)
    };
    let estimates = match estimates {
        Ok(e) => Some(e),
        Err(why) => {
            let cause = rec
                .failed
                .values()
                .find_map(|e| e.error.as_deref())
                .map_or(String::new(), |e| format!(" (first failure: {e})"));
            flags.push(Flag::new(
                FlagKind::SceneFailed,
                format!("{NO_ESTIMATES}{why}{cause}"),
            ));
            None
        }
    };
    let target = scene.target.zip(super::target::verdict(scene, rec)).map(|(t, v)| {
        let ran = (rec.done.len() + rec.failed.len()) as u64;
        if !v.reached {
            let why = match v.planned {
                None => format!(
                    "its {} finished trajectories hold {} units of statistics, fewer than the {} a stop is decided on",
                    rec.done.len(),
                    v.units,
                    super::target::MIN_STOP_UNITS
                ),
                Some(p) if ran < p => format!(
                    "it stopped after {ran} of the {p} trajectories its first stage planned: interrupted, or run by an earlier rule that stopped at the first round within the target"
                ),
                Some(_) => format!(
                    "the error bars are still above it at max_trajectories = {}",
                    t.max_trajectories
                ),
            };
            flags.push(Flag::new(
                FlagKind::TargetNotReached,
                format!("the accuracy asked for was not reached by the stop rule ({why})"),
            ));
        }
        TargetEntry {
            n_eps2_relative_error: t.n_eps2,
            rate_relative_error: t.rate,
            max_trajectories: t.max_trajectories,
            round: scene.trajectories,
            rounds: ran.div_ceil(scene.trajectories),
            min_units: super::target::MIN_STOP_UNITS,
            first_stage: v.first_stage.map(|(trajectories, units, e)| FirstStage {
                trajectories,
                units,
                n_eps2_relative_error: e.n_eps2,
                rate_relative_error: e.rate,
            }),
            planned: v.planned,
            reached: v.reached,
            // A model the planner chose ran to the statistical share of the total error asked.
            total: t.total.map(|total| TotalEntry {
                n_eps2_relative_error: total.n_eps2,
                rate_relative_error: total.rate,
            }),
        }
    });
    let (transverse, transverse_csv) = super::transverse::transverse(scene, rec).unzip();
    let summary = SceneSummary {
        index: scene.index,
        model: scene.model,
        dim: scene.dim.get() as u32,
        particles: scene.particles,
        density: scene.density,
        alpha: scene.alpha,
        shear_rate: scene.shear_rate,
        trajectories: rec.done.len() as u64,
        units: units.len() as u64,
        samples: units.iter().map(|u| u.count).sum::<u64>(),
        collisions,
        theory: Theory::of(scene),
        // Which model the scene needs at its accuracy (the choice of model = "auto"), beside
        // the one it ran: a function of the scene alone.
        plan: PlanEntry::of(
            &crate::planner::plan(&crate::planner::PlanInput::of_scene(scene)),
            scene,
        ),
        structure,
        collision_rate,
        tc_guard,
        measurement: estimates.as_ref().map(|e| e.measurement),
        n_eps2: estimates.as_ref().map(|e| e.n_eps2),
        decay_rate: estimates.as_ref().and_then(|e| e.decay_rate.clone()),
        skewness: estimates.as_ref().map(|e| e.skewness),
        excess_kurtosis: estimates.as_ref().map(|e| e.excess_kurtosis),
        steady: estimates.as_ref().map(|e| e.steady),
        target,
        transverse,
        failed: estimates.is_none(),
        flags,
        failures: rec
            .failed
            .iter()
            .map(|(k, e)| Failure {
                trajectory: *k,
                error: e.error.clone(),
            })
            .collect(),
        snapshots: Vec::new(),
    };
    let (correlation, histogram_csv) = estimates.map(|e| (e.correlation, e.histogram_csv)).unzip();
    SceneResult {
        summary,
        correlation,
        histogram_csv,
        modes_csv: super::detectors::modes_csv(rec),
        transverse_csv,
    }
}

/// The estimates of two units or more, and their flags.
fn estimates(
    scene: &Scene,
    rec: &SceneRecord,
    units: &[SeriesStats],
    flags: &mut Vec<Flag>,
) -> Result<Estimates, String> {
    let (e, temperature, interval_s) = ensemble(scene, units)?;
    let d = scene.dim.f();
    let decay = decay_rate(&e, scene.expected_decay_rates(), flags);
    // The warm-up against the relaxation time actually measured: fewer than 5 of them
    // leave more than e^-5 of the initial offset in the first samples. (The Langevin
    // model starts in its stationary state.)
    if let (Some(rate), false) = (
        decay.as_ref().map(|d| d.value),
        scene.model == ModelKind::Langevin,
    ) {
        let warmup_s = scene.warmup / crate::scene::collisions_per_unit_s(scene.dim);
        if rate > 0.0 && rate * warmup_s < WARMUP_RELAXATIONS {
            flags.push(Flag::new(
                FlagKind::WarmupShort,
                format!(
                    "the warm-up of {:.1} collisions per particle (about {warmup_s:.1} s) is {:.1} relaxation times of the measured γ = {rate:.4}; fewer than {WARMUP_RELAXATIONS} leave e^-{:.1} = {:.2} of the initial offset",
                    scene.warmup,
                    rate * warmup_s,
                    rate * warmup_s,
                    (-rate * warmup_s).exp()
                ),
            ));
        }
    }
    // Energy by unit (trajectory or batch; units have equal length but for the last
    // batch's few extra samples), stresses by trajectory.
    let energies: Vec<Vec<f64>> = units
        .iter()
        .map(|u| vec![u.reference + u.power_sums[0] / u.count as f64])
        .collect();
    let rows: Vec<Vec<f64>> = rec
        .done
        .values()
        .map(|t| {
            let p = t.end.pressure_over_density;
            vec![p[0], p[1], p[2], p[3]]
        })
        .collect();
    let t_est = jackknife(&energies, |m| 2.0 * m[0] / d);
    let steady = if scene.model == ModelKind::Langevin {
        Steady {
            temperature: t_est,
            a_s: None,
            p_xx: None,
            p_yy: None,
            p_xy: None,
        }
    } else {
        let lambda = scene.mean_free_path();
        let a = scene.shear_rate;
        let p_of = |m: &[f64]| (m[0] + m[1] + if d == 3.0 { m[2] } else { 0.0 }) / d;
        Steady {
            temperature: t_est,
            a_s: Some(jackknife(&energies, |m| {
                a * lambda / (2.0 * (2.0 * m[0] / d)).sqrt()
            })),
            p_xx: Some(jackknife(&rows, |m| m[0] / p_of(m))),
            p_yy: Some(jackknife(&rows, |m| m[1] / p_of(m))),
            p_xy: Some(jackknife(&rows, |m| m[3] / p_of(m))),
        }
    };
    let off = temperature / scene.reference_temperature - 1.0;
    if off.abs() > 0.1 {
        flags.push(Flag::new(
            FlagKind::TemperatureOffPrediction,
            format!(
                "steady T = {temperature:.4} is {:+.1}% from the T_ref = {:.4} that set the sampling grid",
                100.0 * off,
                scene.reference_temperature
            ),
        ));
    }
    let mut hist = Histogram::new(scene.energy_reference(), scene.particles);
    for t in rec.done.values() {
        hist.add(&t.histogram);
    }
    let mut hcsv = String::from("x_low,x_high,count,pdf\n");
    let (sqrt_n, total) = ((scene.particles as f64).sqrt(), hist.total() as f64);
    // x = √N ε with ε relative to the ensemble mean: a linear map of z.
    let scale = hist.reference / e.mean_energy.value;
    let x_of = |z: f64| sqrt_n * ((1.0 + z / sqrt_n) * scale - 1.0);
    for (k, &count) in hist.counts.iter().enumerate() {
        let z0 = -Z_MAX + 2.0 * Z_MAX * k as f64 / BINS as f64;
        let z1 = z0 + 2.0 * Z_MAX / BINS as f64;
        let (x0, x1) = (x_of(z0), x_of(z1));
        let _ = writeln!(
            hcsv,
            "{x0},{x1},{count},{}",
            count as f64 / (total * (x1 - x0))
        );
    }
    if hist.below + hist.above > 0 {
        flags.push(Flag::new(
            FlagKind::HistogramOverflow,
            format!(
                "{} samples outside the histogram's range",
                hist.below + hist.above
            ),
        ));
    }
    let stationarity = half_difference(rec);
    // With fewer than 8 trajectories the spread is too uncertain for a 4σ test; and a
    // difference at round-off is no drift (the elastic gas conserves E exactly).
    if let Some(d) = stationarity
        && rec.done.len() >= 8
        && d.sigmas_from(0.0) > STATIONARITY_SIGMAS
        && d.value.abs() > 1e-12
    {
        flags.push(Flag::new(
            FlagKind::NotStationary,
            format!(
                "the mean energy of the second half of the measurement differs from the first by {:+.3}% ± {:.3}% ({:.1}σ): the warm-up was too short or the state drifts",
                100.0 * d.value,
                100.0 * d.error,
                d.value / d.error
            ),
        ));
    }
    Ok(Estimates {
        measurement: Measurement {
            stationarity: stationarity.map(|d| Stationarity {
                half_difference: d,
                sigmas: d.value / d.error,
            }),
            sample_interval_s: interval_s,
        },
        n_eps2: e.n_eps2,
        decay_rate: decay,
        skewness: e.skewness,
        excess_kurtosis: e.excess_kurtosis,
        steady,
        correlation: Correlation {
            interval_s,
            lags: e.correlation.clone(),
        },
        histogram_csv: hcsv,
    })
}

/// Beyond this many standard errors the curvature of ln C* over the window rejects one
/// exponential.
pub(super) const FIT_REJECTED_SIGMAS: f64 = 4.0;
/// ... and beyond this κ/γ²: over the window's 2.5/γ the local rate −d ln C*/ds then
/// changes by more than 10% (5κ). Smaller curvatures, such as the −0.004 that the pooled
/// mean's bias leaves on the exact Langevin model at 0.1% precision, are no reason to doubt γ.
pub(super) const FIT_REJECTED_CURVATURE: f64 = 0.02;

/// The decay rate of C*(s): the single-exponential fit of the tail on the window the theory's
/// rates place (`stats::fit_decay` says why), always by the log-linear least squares — the
/// Gauss–Newton fit of C* on the same window is reported beside it, never chosen by its
/// error bar (a choice by the smaller error would select on the noise again). Every reason
/// to doubt the result becomes a flag.
pub(super) fn decay_rate(
    e: &Ensemble,
    expected: ExpectedRates,
    flags: &mut Vec<Flag>,
) -> Option<DecayRate> {
    let f = match fit_decay(e, WindowRule::default(), expected) {
        Ok(f) => f,
        Err(err) => {
            flags.push(Flag::new(FlagKind::DecayFitFailed, err));
            return None;
        }
    };
    if f.points < 5 {
        flags.push(Flag::new(
            FlagKind::ShortFitWindow,
            format!("only {} points", f.points),
        ));
    }
    if f.recentred {
        flags.push(Flag::new(FlagKind::FitWindowRecentred, format!(
            "the fitted rate is more than 30% and 3σ from the theory's; the window was placed by the fitted rate {:.4}",
            f.scale_rate
        )));
    }
    // A short window is no reason to distrust γ (its jackknife error says how well it is
    // known); one shorter than half a correlation time rests on the curvature of a few lags.
    let span = (f.window[1] - f.window[0]) * f.scale_rate;
    if f.noise_limited && span < 0.5 {
        flags.push(Flag::new(FlagKind::NoisyFitWindow, format!(
            "C* reaches its noise floor at s = {:.3}, {span:.2} correlation times into the window: the rate rests on a short stretch",
            f.window[1]
        )));
    }
    // The data reject one exponential over the window: its logarithm is curved beyond its
    // jackknife error (which carries the correlations between lags), and by enough to matter.
    if let Some(k) = f.curvature
        && k.sigmas_from(0.0) > FIT_REJECTED_SIGMAS
        && k.value.abs() > FIT_REJECTED_CURVATURE
    {
        flags.push(Flag::new(FlagKind::FitRejected, format!(
            "ln C*(s) is curved over the fit window, κ/γ² = {:.3} ± {:.3} ({:.1}σ): {}",
            k.value,
            k.error,
            k.value / k.error,
            "more than one exponential in the window (a fast mode left at its start, or a tail that drifts from the slow one)"
        )));
    }
    // JSON has no ∞: an open upper end is null.
    let interval = f
        .rate_interval()
        .map(|[lo, hi]| [Some(lo), hi.is_finite().then_some(hi)]);
    Some(DecayRate {
        value: f.rate.value,
        error: f.rate.error,
        method: FitMethod::LogLinear,
        interval,
        correlation_time: f.time,
        window: f.window,
        points: f.points,
        window_scale_rate: f.scale_rate,
        recentred: f.recentred,
        noise_limited: f.noise_limited,
        chi2_per_dof: f.chi2_per_dof,
        curvature: f.curvature,
        log_linear: f.rate,
        gauss_newton: f.nonlinear,
    })
}

#[cfg(test)]
mod tests {
    use super::decay_rate;
    use crate::results::format::{Flag, FlagKind};
    use crate::rng::seeded;
    use crate::stats::{Ensemble, ExpectedRates, SeriesStats};
    use rand_distr::{Distribution, StandardNormal};

    /// `units` series of `len` samples: the sum of independent AR(1) processes, one per
    /// (weight, rate) mode, each with C(k) = e^{−rate k} (unit interval), around 1.
    fn units(seed: u64, units: usize, len: usize, modes: &[(f64, f64)]) -> Vec<SeriesStats> {
        let mut rng = seeded(seed);
        (0..units)
            .map(|_| {
                let mut s = SeriesStats::new(1.0, 60);
                let mut x: Vec<f64> = modes.iter().map(|_| 0.0).collect();
                for _ in 0..len {
                    let mut e = 1.0;
                    for (m, &(w, r)) in modes.iter().enumerate() {
                        let phi = (-r).exp();
                        let z: f64 = StandardNormal.sample(&mut rng);
                        x[m] = phi * x[m] + (1.0 - phi * phi).sqrt() * z;
                        e += 0.01 * w.sqrt() * x[m];
                    }
                    s.push(e);
                }
                s.finish();
                s
            })
            .collect()
    }

    fn fit_flags(units: &[SeriesStats], expected: ExpectedRates) -> Vec<Flag> {
        let e = Ensemble::new(units, 1000, 1.0).unwrap();
        let mut flags = Vec::new();
        decay_rate(&e, expected, &mut flags);
        flags
    }

    /// White noise where the theory expects a rate of 0.2: no seed may pass a clean rate.
    #[test]
    fn a_fit_on_pure_noise_is_flagged() {
        let expected = ExpectedRates {
            slow: 0.2,
            fast: None,
        };
        let mut kinds = std::collections::BTreeMap::<String, usize>::new();
        for seed in 0..20 {
            let flags = fit_flags(&units(seed, 40, 2000, &[(1.0, 50.0)]), expected);
            assert!(
                !flags.is_empty(),
                "seed {seed}: a rate from pure noise passed unflagged"
            );
            for f in flags {
                *kinds.entry(f.name().to_string()).or_default() += 1;
            }
        }
        println!("pure noise, 20 seeds: {kinds:?}");
    }

    /// Two modes of equal weight at rates 0.2 and 0.6, fitted as if the slow one were alone
    /// (no fast rate known): the window starts at s = 2.5, where the fast mode still holds
    /// 1/3 of C*, and the curvature test rejects the fit. One mode alone passes.
    #[test]
    fn a_window_on_two_modes_is_rejected_and_one_mode_passes() {
        let expected = ExpectedRates {
            slow: 0.2,
            fast: None,
        };
        let (mut rejected, mut false_alarms) = (0, 0);
        for seed in 0..10 {
            let two = fit_flags(
                &units(seed, 40, 20_000, &[(1.0, 0.2), (1.0, 0.6)]),
                expected,
            );
            rejected += two.iter().any(|f| f.kind() == Some(FlagKind::FitRejected)) as usize;
            let one = fit_flags(&units(100 + seed, 40, 20_000, &[(1.0, 0.2)]), expected);
            false_alarms += one.iter().any(|f| f.kind() == Some(FlagKind::FitRejected)) as usize;
        }
        println!("two modes: {rejected}/10 rejected; one mode: {false_alarms}/10 rejected");
        assert!(rejected >= 9, "two modes rejected only {rejected}/10 times");
        assert!(
            false_alarms <= 1,
            "one mode rejected {false_alarms}/10 times"
        );
    }
}
