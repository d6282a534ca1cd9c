//! When a scene with a target accuracy stops: the sequential rule, a function of the
//! finished trajectories alone (so that a resumed, re-sharded or re-run scene stops where an
//! uninterrupted one does).
//!
//! Stopping at the first round whose error bar comes out below the target keeps the rounds
//! whose error was underestimated: with 4 units the quoted bars of 300 target-stopped
//! Langevin runs gave z-scores of sd 1.61. The rule here is the two-stage design of Stein
//! (Ann. Math. Stat. 16, 243 (1945)) followed by the fixed-width sequential check of Chow &
//! Robbins (Ann. Math. Stat. 36, 457 (1965)):
//!
//! 1. No decision before the finished trajectories hold [`MIN_STOP_UNITS`] units of
//!    statistics: the first stage is the shortest prefix of whole rounds that does. Its
//!    error bar e₁ from n₁ trajectories plans n = ⌈n₁ (e₁/target)²⌉ trajectories.
//! 2. The scene stops at the first round end at or after the planned count whose error bar
//!    is within the target (or at `max_trajectories`).
//!
//! The plan is set by the first stage alone, so the later rounds are run whatever their own
//! error bars say, and the error quoted at the stop rests on at least 32 units: the early
//! stops that biased the bar are gone (results/stop-coverage.txt measures it).

use super::partial::SceneRecord;
use super::summary::{decay_rate, ensemble};
use crate::scene::{BATCH_UNITS, Scene, Target};
use crate::stats::SeriesStats;

/// Units of statistics the finished trajectories must hold before any stop is decided. The
/// jackknife's relative error is then about 1/√(2 · 31) = 13%, and z-scores have Student's
/// t with 31 degrees of freedom (sd 1.03).
pub const MIN_STOP_UNITS: usize = BATCH_UNITS as usize;

/// The relative error bars a target is judged on, of the estimates the summary reports.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Errors {
    pub n_eps2: Option<f64>,
    pub rate: Option<f64>,
}

impl Errors {
    /// The relative errors of N⟨ε²⟩ and of the decay rate of `rec`'s finished trajectories
    /// (only the estimates a target asks for are computed).
    pub fn of(scene: &Scene, target: &Target, rec: &SceneRecord) -> Errors {
        let units: Vec<SeriesStats> = rec.units().cloned().collect();
        Errors::of_units(scene, target, &units)
    }

    /// The same of these units of statistics.
    pub fn of_units(scene: &Scene, target: &Target, units: &[SeriesStats]) -> Errors {
        if units.len() < 2 {
            return Errors::default();
        }
        let Ok((e, _, _)) = ensemble(scene, units) else {
            return Errors::default();
        };
        let relative = |value: f64, error: f64| (value != 0.0).then(|| error / value.abs());
        let n_eps2 = relative(e.n_eps2.value, e.n_eps2.error);
        let rate = target.rate.and_then(|_| {
            let mut ignored = Vec::new();
            let d = decay_rate(&e, scene.expected_decay_rates(), &mut ignored)?;
            relative(d.value, d.error)
        });
        Errors { n_eps2, rate }
    }

    /// Within the target on every error it asks for (an error that could not be computed is
    /// not within it).
    pub fn within(&self, target: &Target) -> bool {
        let ok = |want: Option<f64>, got: Option<f64>| {
            want.is_none_or(|w| got.is_some_and(|e| e.is_finite() && e <= w))
        };
        ok(target.n_eps2, self.n_eps2) && ok(target.rate, self.rate)
    }

    /// Trajectories that `trajectories` of them, with these errors, say the target needs:
    /// errors fall as 1/√n.
    fn needed(&self, target: &Target, trajectories: u64) -> u64 {
        let scale = |want: Option<f64>, got: Option<f64>| match (want, got) {
            (Some(w), Some(e)) if e.is_finite() => (e / w).powi(2),
            (Some(_), _) => f64::INFINITY,
            (None, _) => 0.0,
        };
        let s = scale(target.n_eps2, self.n_eps2).max(scale(target.rate, self.rate));
        let n = (trajectories as f64 * s).ceil();
        if n.is_finite() { n as u64 } else { u64::MAX }
    }
}

/// The rule's state for a scene's finished trajectories.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// The first stage: its trajectories (whole rounds), units and errors; None while the
    /// finished trajectories hold fewer than [`MIN_STOP_UNITS`] units.
    pub first_stage: Option<(u64, usize, Errors)>,
    /// Trajectories the first stage planned (at most `max_trajectories`).
    pub planned: Option<u64>,
    pub units: usize,
    /// The scene may stop: planned count reached and every error within the target.
    pub reached: bool,
}

/// The rule applied to the trajectories of `rec` (finished and failed alike count as run).
/// The errors of all finished trajectories are computed only once the planned count has
/// run: until then the first stage alone decides.
pub fn verdict(scene: &Scene, rec: &SceneRecord) -> Option<Verdict> {
    let target = scene.target?;
    let round = scene.trajectories.max(1);
    let ran = (rec.done.len() + rec.failed.len()) as u64;
    let units = rec.units().count();
    let first_stage = first_stage(scene, &target, rec, round, ran);
    let planned = first_stage.map(|(n, _, e)| {
        e.needed(&target, n)
            .max(n)
            .div_ceil(round)
            .saturating_mul(round)
            .min(target.max_trajectories)
    });
    let reached =
        planned.is_some_and(|p| ran >= p) && Errors::of(scene, &target, rec).within(&target);
    Some(Verdict {
        first_stage,
        planned,
        units,
        reached,
    })
}

/// The shortest prefix of whole rounds whose finished trajectories hold the minimum units,
/// and the errors of their units (counted first, copied only for the prefix that decides).
fn first_stage(
    scene: &Scene,
    target: &Target,
    rec: &SceneRecord,
    round: u64,
    ran: u64,
) -> Option<(u64, usize, Errors)> {
    let mut n = round;
    while n <= ran {
        let prefix = || rec.done.range(..n).flat_map(|(_, t)| &t.units);
        let units = prefix().count();
        if units >= MIN_STOP_UNITS {
            let stage: Vec<SeriesStats> = prefix().cloned().collect();
            return Some((n, units, Errors::of_units(scene, target, &stage)));
        }
        n += round;
    }
    None
}

/// Whether a scene's finished trajectories let it stop (a scene without a target: always).
pub fn target_reached(scene: &Scene, rec: &SceneRecord) -> bool {
    verdict(scene, rec).is_none_or(|v| v.reached)
}
