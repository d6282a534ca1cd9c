//! Which model a scene needs: for each model that can run it, its expected systematic error
//! on N⟨ε²⟩ at this scene and where that figure comes from, and the cheapest one whose
//! systematic is below the accuracy asked.
//!
//! The ladder, cheapest first: the Langevin equation (the paper's theory, a scalar SDE),
//! the Boltzmann DSMC, the Enskog DSMC (1.4× DSMC's cost per collision, χ times its
//! collisions), MD (8–21× DSMC's CPU to the same error bar: BENCHMARKS.md). The order is
//! the same at every scene, so the choice rests on the config alone — never on a timing —
//! and a run is byte-identical whatever the machine.
//!
//! The systematic of a model is its N⟨ε²⟩ over MD's in the same gas, minus one (and its
//! decay rate's, where the config asks the decay rate to an accuracy). MD is the reference
//! (the scene itself: its N, its box). The others' figures come from theory where theory
//! can give them — the Langevin equation is Eq. (4.5), whose distance from the fluctuating
//! moment equations is computed; a homogeneous model in a cooling box near or past the
//! critical side L_c misses the shear mode's enhancement (linear theory) — and from the
//! model map where it cannot ([`map`]: each model's systematic fitted over (d, α, φ, box)
//! to the committed studies, [`evidence`]), inside the ranges it measured only.
//!
//! The rule is on the total error of the result against the target δ. A cheaper model's
//! result carries its systematic, bounded by b = |bias| + error (the bias even at one
//! predictive error of the map), and its own statistical error s, added in quadrature; so
//! it qualifies where b < δ, runs to the statistical share s = √(δ² − b²), and is chosen
//! only if that costs less than MD to δ: its nominal CPU per trajectory times (δ/s)² below
//! MD's. A model whose systematic takes most of the target thus needs so many trajectories
//! that MD is cheaper. The cheapest that qualifies runs; where none does, or none is known,
//! MD runs, and the plan says why.

pub mod evidence;
pub mod map;

use crate::scene::{ModelKind, Scene};
use crate::theory::{Dim, Prediction, packing_fraction, stability};
use evidence::Observable;
use map::Answer;

/// The ladder, cheapest first.
pub const LADDER: [ModelKind; 5] = [
    ModelKind::Langevin,
    ModelKind::Dsmc,
    ModelKind::Enskog,
    ModelKind::Spatial,
    ModelKind::Md,
];

/// The fluctuating moment equations follow DSMC to about this much on N⟨ε²⟩ (r.m.s.
/// 2.1% in the cooling state, within 1% in the paper's sheared gas: docs/study.md); the
/// Langevin equation's systematic adds it to the computed distance of Eq. (4.5).
const MOMENTS_VS_DSMC: f64 = 0.01;

/// Nominal throughputs for the costs a summary records (AMD EPYC, BENCHMARKS.md): collisions
/// per CPU second (MD and the spatial Enskog DSMC per dimension: `usf bench md`, `usf bench
/// spatial`), and the aggregator's samples per second with the
/// default 120 lags (which bounds a Langevin run).
const MD_RATE: [f64; 2] = [0.55e6, 0.3e6];
const DSMC_RATE: f64 = 9.8e6;
const ENSKOG_RATE: f64 = 6.9e6;
const SPATIAL_RATE: [f64; 2] = [2.9e6, 2.5e6];
const LANGEVIN_SAMPLES: f64 = 4.0e6;

/// What a plan is asked: the gas, the accuracy, and what the config restricts.
#[derive(Clone, Debug)]
pub struct PlanInput {
    pub dim: Dim,
    pub particles: u64,
    pub density: f64,
    pub alpha: f64,
    pub sheared: bool,
    /// Relative error asked of N⟨ε²⟩.
    pub target: f64,
    /// Whether `target` is the config's `target_error` (else the scene's own statistics').
    pub target_given: bool,
    /// Relative error asked of the decay rate (`target_rate_error`), which a model must
    /// then also meet.
    pub rate_target: Option<f64>,
    /// A key only MD takes, which restricts the choice to it.
    pub md_only: Option<&'static str>,
    /// Collisions per particle of one trajectory (warm-up and measure) and the sample
    /// interval in s: what the models' relative costs per trajectory depend on.
    pub collisions_per_particle: f64,
    pub sample_every: f64,
    /// The scene's cap on its rounds (`max_trajectories`), where it runs to a target: a
    /// cheaper model's smaller share must be reachable within it.
    pub cap: Option<TrajectoryCap>,
}

/// How far a scene's trajectories can take its error: the error of one trajectory (the
/// estimate of [`expected_error`], the same for every model at the scene) and the cap.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryCap {
    pub one_trajectory: f64,
    pub max_trajectories: u64,
}

impl TrajectoryCap {
    /// Trajectories to a relative error `share` of N⟨ε²⟩ (at least one).
    fn needed(&self, share: f64) -> u64 {
        let n = (self.one_trajectory / share).powi(2).ceil();
        if n.is_finite() {
            (n as u64).max(1)
        } else {
            u64::MAX
        }
    }
}

/// A model's expected systematic on N⟨ε²⟩ at one scene.
#[derive(Clone, Debug, PartialEq)]
pub enum Systematic {
    /// MD: the scene itself.
    Reference,
    Known {
        bias: f64,
        error: f64,
        source: String,
    },
    Unknown(String),
    /// The model cannot run this scene at all.
    CannotRun(String),
}

impl Systematic {
    /// The bound on the systematic, |bias| + error, where known.
    pub fn bound(&self) -> Option<f64> {
        match self {
            Systematic::Known { bias, error, .. } => Some(bias.abs() + error),
            _ => None,
        }
    }

    /// The statistical error left to a run of this model for a total error `target`:
    /// √(target² − bound²), where the bound is below the target.
    pub fn statistical_share(&self, target: f64) -> Option<f64> {
        let b = self.bound()?;
        (b < target).then(|| (target * target - b * b).sqrt())
    }

    /// One phrase for tables: "+0.4% ± 0.8%", "reference", "unknown", "cannot run".
    pub fn short(&self) -> String {
        match self {
            Systematic::Reference => "reference".into(),
            Systematic::Known { bias, error, .. } => {
                format!("{:+.1}% ± {:.1}%", 100.0 * bias, 100.0 * error)
            }
            Systematic::Unknown(_) => "unknown".into(),
            Systematic::CannotRun(_) => "cannot run".into(),
        }
    }

    /// Where the figure comes from, or why there is none.
    pub fn why(&self) -> &str {
        match self {
            Systematic::Reference => "MD is the scene itself: its N, its box",
            Systematic::Known { source, .. } => source,
            Systematic::Unknown(w) | Systematic::CannotRun(w) => w,
        }
    }
}

/// One rung of the ladder at one scene.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub model: ModelKind,
    /// On N⟨ε²⟩.
    pub systematic: Systematic,
    /// On the decay rate, where the config asks it to an accuracy.
    pub rate: Option<Systematic>,
}

/// What a cheaper model must run to for the total errors asked: its statistical shares
/// and its nominal CPU against MD's at the targets themselves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Share {
    /// The statistical error of N⟨ε²⟩ to run to.
    pub n_eps2: f64,
    /// The decay rate's, where the config asks the decay rate to an accuracy.
    pub rate: Option<f64>,
    /// Nominal CPU to the shares over MD's to the targets (below 1: the model is cheaper).
    pub cost_over_md: f64,
    /// Trajectories the share needs and the scene's cap, where the scene has one and the
    /// share needs more than it allows: the model cannot reach its share there.
    pub past_cap: Option<(u64, u64)>,
}

impl Candidate {
    /// The shares of `target` (and `rate_target`) left to this model's statistics, and
    /// their cost against MD's; `None` where a systematic is unknown or not below its target.
    pub fn share(&self, input: &PlanInput) -> Option<Share> {
        if self.model == ModelKind::Md {
            return None;
        }
        let n_eps2 = self.systematic.statistical_share(input.target)?;
        let mut effort = (input.target / n_eps2).powi(2);
        let rate = match (&self.rate, input.rate_target) {
            (Some(r), Some(t)) => {
                let s = r.statistical_share(t)?;
                effort = effort.max((t / s).powi(2));
                Some(s)
            }
            _ => None,
        };
        // The effort multiplies what the whole target needs; on N⟨ε²⟩ alone it is the
        // share's own count.
        let past_cap = input.cap.and_then(|c| {
            let need = c.needed(input.target / effort.sqrt());
            (need > c.max_trajectories).then_some((need, c.max_trajectories))
        });
        Some(Share {
            n_eps2,
            rate,
            cost_over_md: effort * relative_cost(input, self.model),
            past_cap,
        })
    }

    fn qualifies(&self, input: &PlanInput) -> bool {
        self.share(input)
            .is_some_and(|s| s.cost_over_md < 1.0 && s.past_cap.is_none())
    }
}

/// The plan of one scene.
#[derive(Clone, Debug)]
pub struct Plan {
    pub input: PlanInput,
    pub candidates: Vec<Candidate>,
    pub choice: ModelKind,
    pub reason: String,
}

impl PlanInput {
    /// The plan's view of a resolved scene (its target, or the error its planned
    /// trajectories would give).
    pub fn of_scene(scene: &Scene) -> PlanInput {
        // A scene the planner chose for runs to the statistical share of the total error the
        // config asked: the plan is of that total.
        let total = scene.target.and_then(|t| t.total);
        let given = total
            .map(|t| t.n_eps2)
            .or_else(|| scene.target.and_then(|t| t.n_eps2));
        PlanInput {
            dim: scene.dim,
            particles: scene.particles,
            density: scene.density,
            alpha: scene.alpha,
            sheared: scene.shear_rate > 0.0,
            target: given.unwrap_or_else(|| expected_error(scene, scene.trajectories)),
            target_given: given.is_some(),
            rate_target: match total {
                Some(t) => t.rate,
                None => scene.target.and_then(|t| t.rate),
            },
            md_only: (scene.tc_guard > 0.0).then_some("tc_guard"),
            collisions_per_particle: scene.warmup + scene.measure,
            sample_every: scene.sample_every,
            cap: scene.target.is_some().then(|| TrajectoryCap {
                one_trajectory: expected_error(scene, 1),
                max_trajectories: scene.max_trajectories(),
            }),
        }
    }

    fn phi(&self) -> f64 {
        packing_fraction(self.dim, self.density)
    }

    /// The box on the map's box axis: L/λ sheared, L/L_c cooling.
    fn box_axis(&self) -> f64 {
        evidence::box_axis(
            self.dim,
            self.particles,
            self.density,
            self.alpha,
            self.sheared,
        )
    }
}

/// The relative error of N⟨ε²⟩ that `trajectories` of `scene` give, for a Gaussian energy
/// whose C*(s) is one exponential at the theory's rate γ: δ² = 2/(γ S), S the total measured
/// s (the variance of a variance estimate over a correlated series).
pub fn expected_error(scene: &Scene, trajectories: u64) -> f64 {
    let gamma = scene.expected_decay_rates().slow;
    let measured = scene.measure / crate::scene::collisions_per_unit_s(scene.dim);
    if gamma > 0.0 && measured > 0.0 {
        (2.0 / (gamma * measured * trajectories as f64)).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Trajectories `scene` needs to reach `target` by the same estimate, in whole rounds and
/// within its cap.
pub fn trajectories_to(scene: &Scene, target: f64) -> u64 {
    let round = scene.trajectories.max(1);
    let one = expected_error(scene, 1);
    let need = if one.is_finite() {
        (one / target).powi(2).ceil() as u64
    } else {
        round
    };
    let rounds = need.div_ceil(round).max(1);
    (rounds * round).min(scene.max_trajectories().max(round))
}

/// Nominal CPU seconds of one trajectory of `scene` run by `model` (the nominal
/// throughputs above; `usf plan` measures instead).
pub fn nominal_cpu_per_trajectory(scene: &Scene, model: ModelKind) -> f64 {
    nominal_cpu(
        scene.dim,
        scene.particles,
        scene.density,
        scene.warmup + scene.measure,
        scene.sample_every,
        model,
    )
}

fn nominal_cpu(
    dim: Dim,
    particles: u64,
    density: f64,
    cpp: f64,
    sample_every: f64,
    model: ModelKind,
) -> f64 {
    let chi = crate::theory::contact_value(dim, density);
    let collisions = 0.5 * particles as f64 * cpp;
    match model {
        ModelKind::Md => chi * collisions / MD_RATE[if dim == Dim::Two { 0 } else { 1 }],
        ModelKind::Enskog => chi * collisions / ENSKOG_RATE,
        ModelKind::Spatial => chi * collisions / SPATIAL_RATE[if dim == Dim::Two { 0 } else { 1 }],
        ModelKind::Dsmc => collisions / DSMC_RATE,
        ModelKind::Langevin => {
            let s = cpp / crate::scene::collisions_per_unit_s(dim);
            s / sample_every / LANGEVIN_SAMPLES
        }
    }
}

/// A trajectory of `model` over one of MD, by the nominal throughputs.
fn relative_cost(input: &PlanInput, model: ModelKind) -> f64 {
    let cpu = |m| {
        nominal_cpu(
            input.dim,
            input.particles,
            input.density,
            input.collisions_per_particle,
            input.sample_every,
            m,
        )
    };
    cpu(model) / cpu(ModelKind::Md)
}

/// The homogeneous cooling state's box against its critical side: `Some(why)` where a
/// model without positions misses the shear mode's growth or enhancement that MD has.
fn cooling_box_too_wide(input: &PlanInput) -> Option<String> {
    if input.sheared {
        return None;
    }
    let lc = stability::hcs_critical_side(input.alpha, input.dim, input.density)?;
    let x = crate::scene::box_side(input.dim, input.particles, input.density) / lc;
    if x >= 1.0 {
        Some(format!(
            "the box is {x:.2} L_c (L_c = {lc:.0}σ): its shear mode grows, which only a model with positions has"
        ))
    } else if stability::shear_mode_enhancement(x) > stability::NEAR_CRITICAL_ENHANCEMENT {
        Some(format!(
            "the box is {x:.2} L_c (L_c = {lc:.0}σ): the linear theory enhances its shear mode {:.1}-fold, which only a model with positions has",
            stability::shear_mode_enhancement(x)
        ))
    } else {
        None
    }
}

fn from_answer(a: Answer) -> Systematic {
    match a {
        Answer::Known {
            bias,
            error,
            source,
        } => Systematic::Known {
            bias,
            error,
            source,
        },
        Answer::Unknown(w) => Systematic::Unknown(w),
    }
}

/// The map's figure for `model` on `observable` at `input`, or why there is none.
fn from_map(
    map: &std::result::Result<&map::ModelMap, String>,
    model: ModelKind,
    observable: Observable,
    input: &PlanInput,
) -> Systematic {
    match map {
        Ok(m) => from_answer(m.predict(
            model,
            observable,
            &map::Gas {
                dim: input.dim.get() as u32,
                sheared: input.sheared,
                alpha: input.alpha,
                phi: input.phi(),
                side: input.box_axis(),
            },
        )),
        Err(e) => Systematic::Unknown(e.clone()),
    }
}

/// The systematic of each rung at `input` on `observable`.
fn systematic(
    model: ModelKind,
    observable: Observable,
    input: &PlanInput,
    th: &Prediction,
    map: &std::result::Result<&map::ModelMap, String>,
) -> Systematic {
    if model == ModelKind::Md {
        return Systematic::Reference;
    }
    if let Some(key) = input.md_only {
        return Systematic::CannotRun(format!("{key} is a key of model = \"md\" only"));
    }
    if model == ModelKind::Langevin && !input.sheared {
        return Systematic::CannotRun("the paper's Langevin equation is of the sheared gas".into());
    }
    if model == ModelKind::Langevin && input.alpha == 1.0 {
        return Systematic::CannotRun("the Langevin model needs α < 1".into());
    }
    if let Some(why) = cooling_box_too_wide(input).filter(|_| !model.has_positions()) {
        return Systematic::Unknown(why);
    }
    let lookup = |m| from_map(map, m, observable, input);
    match model {
        ModelKind::Langevin => {
            // Eq. (4.5) against the moment equations is computed (N⟨ε²⟩ from the untruncated
            // line, γ = ζ̄0 against the moment equations' slow rate); DSMC's own distance
            // from MD comes from the map.
            let (theory, what) = match observable {
                Observable::NEps2 => (th.n_eps2_untruncated / th.n_eps2_moments - 1.0, "N⟨ε²⟩"),
                Observable::DecayRate => (th.zeta0_bar / th.moment_rate - 1.0, "γ"),
                Observable::AShear => (f64::NAN, "a_s"),
            };
            if !theory.is_finite() {
                return Systematic::Unknown(format!(
                    "the Langevin equation has no {what} of its own"
                ));
            }
            match lookup(ModelKind::Dsmc) {
                Systematic::Known {
                    bias,
                    error,
                    source,
                } => Systematic::Known {
                    bias: (1.0 + theory) * (1.0 + bias) - 1.0,
                    error: (error * error + MOMENTS_VS_DSMC * MOMENTS_VS_DSMC).sqrt(),
                    source: format!(
                        "Eq. (4.5)'s {what} is {:+.1}% from the fluctuating moment equations (computed), which follow DSMC to {:.0}%, and DSMC is {:+.1}% from MD: {source}",
                        100.0 * theory,
                        100.0 * MOMENTS_VS_DSMC,
                        100.0 * bias
                    ),
                },
                other => Systematic::Unknown(format!(
                    "Eq. (4.5)'s {what} is {:+.1}% from the fluctuating moment equations (computed), but the dilute gas' distance from MD here is not known: {}",
                    100.0 * theory,
                    other.why()
                )),
            }
        }
        // Without shear the Enskog gas is the Boltzmann gas with every rate times χ: its
        // dimensionless fluctuations are DSMC's, where the map has no fit of its own.
        ModelKind::Enskog if !input.sheared => match lookup(ModelKind::Enskog) {
            known @ Systematic::Known { .. } => known,
            _ => match lookup(ModelKind::Dsmc) {
                Systematic::Known {
                    bias,
                    error,
                    source,
                } => Systematic::Known {
                    bias,
                    error,
                    source: format!(
                        "at a = 0 the Enskog gas is the Boltzmann gas with rates × χ, so DSMC's: {source}"
                    ),
                },
                other => other,
            },
        },
        m => lookup(m),
    }
}

/// The plan of one scene. A map that cannot be read leaves every cheaper model unknown
/// (MD runs, and the plan says why); [`try_plan`] refuses instead.
pub fn plan(input: &PlanInput) -> Plan {
    plan_with(input, &map::global())
}

/// The plan of one scene, refused in one line naming the map file where the model map is
/// missing, damaged or of another format: what `model = "auto"` and `usf plan` call, so
/// that a choice never silently falls back to MD.
pub fn try_plan(input: &PlanInput) -> anyhow::Result<Plan> {
    let m = map::global().map_err(|e| anyhow::anyhow!(e))?;
    Ok(plan_with(input, &Ok(m)))
}

/// The plan of one scene by a given map, with the theory at its (α, d) given (the map
/// figure plans a grid of scenes, many at one α).
pub fn plan_by(input: &PlanInput, map: &map::ModelMap, th: &Prediction) -> Plan {
    plan_with_theory(input, &Ok(map), th)
}

fn plan_with(input: &PlanInput, map: &std::result::Result<&map::ModelMap, String>) -> Plan {
    let th = Prediction::new(input.alpha, input.dim).expect("a resolved scene's α and d");
    plan_with_theory(input, map, &th)
}

fn plan_with_theory(
    input: &PlanInput,
    map: &std::result::Result<&map::ModelMap, String>,
    th: &Prediction,
) -> Plan {
    let candidates: Vec<Candidate> = LADDER
        .iter()
        .map(|&model| Candidate {
            model,
            systematic: systematic(model, Observable::NEps2, input, th, map),
            rate: input
                .rate_target
                .map(|_| systematic(model, Observable::DecayRate, input, th, map)),
        })
        .collect();
    let target = input.target;
    let pct = |x: f64| format!("{:.1}%", 100.0 * x);
    let chosen = candidates.iter().find(|c| c.qualifies(input));
    let others = |upto: ModelKind| -> String {
        let v: Vec<String> = candidates
            .iter()
            .take_while(|c| c.model != upto)
            .map(|c| {
                let rate = match &c.rate {
                    Some(r) if !matches!(r, Systematic::CannotRun(_)) => {
                        format!(", γ {}", r.short())
                    }
                    _ => String::new(),
                };
                format!("{} {}{rate}", c.model.name(), c.systematic.short())
            })
            .collect();
        v.join(", ")
    };
    let (choice, reason) = match chosen {
        Some(c) => {
            let cheaper = others(c.model);
            let share = c.share(input).expect("a qualified model has its share");
            (
                c.model,
                format!(
                    "{}: its systematic {} leaves {} of the {} target to its statistics, at {:.2}× MD's CPU{}",
                    c.model.name(),
                    c.systematic.short(),
                    pct(share.n_eps2),
                    pct(target),
                    share.cost_over_md,
                    if cheaper.is_empty() {
                        String::new()
                    } else {
                        format!(" (cheaper: {cheaper})")
                    }
                ),
            )
        }
        None => {
            // The sharpest error the map gives a cheaper model here: a target below it
            // cannot be certified whatever the bias.
            let sharpest = candidates
                .iter()
                .filter(|c| c.model != ModelKind::Md)
                .filter_map(|c| match c.systematic {
                    Systematic::Known { error, .. } => Some(error),
                    _ => None,
                })
                .fold(f64::INFINITY, f64::min);
            // The cheapest model whose systematic is below the target but whose statistics
            // would then cost more than MD, or need more trajectories than the cap allows.
            let dearer = candidates
                .iter()
                .find_map(|c| c.share(input).map(|s| (c, s)));
            let why = if let Some(key) = input.md_only {
                format!("{key} restricts the choice to md")
            } else if let Some((c, s, (need, max))) = dearer.and_then(|(c, s)| {
                s.past_cap
                    .filter(|_| s.cost_over_md < 1.0)
                    .map(|p| (c, s, p))
            }) {
                format!(
                    "{}'s systematic {} leaves {} of the {} target to its statistics, which needs {need} trajectories, past max_trajectories = {max} ({})",
                    c.model.name(),
                    c.systematic.short(),
                    pct(s.n_eps2),
                    pct(target),
                    others(ModelKind::Md)
                )
            } else if let Some((c, s)) = dearer {
                format!(
                    "{}'s systematic {} leaves {} of the {} target to its statistics, which costs {:.1}× MD's CPU ({})",
                    c.model.name(),
                    c.systematic.short(),
                    pct(s.n_eps2),
                    pct(target),
                    s.cost_over_md,
                    others(ModelKind::Md)
                )
            } else if sharpest > target && sharpest.is_finite() {
                format!(
                    "no model cheaper than MD is certified at {} here: the map's error is {} ({})",
                    pct(target),
                    pct(sharpest),
                    others(ModelKind::Md)
                )
            } else {
                format!(
                    "no cheaper model is known to be within the {} target ({})",
                    pct(target),
                    others(ModelKind::Md)
                )
            };
            (ModelKind::Md, format!("md: {why}"))
        }
    };
    Plan {
        input: input.clone(),
        candidates,
        choice,
        reason,
    }
}

impl Plan {
    /// The statistical shares the chosen model runs to: `None` for MD, whose error is all
    /// statistical.
    pub fn chosen_share(&self) -> Option<Share> {
        self.candidates
            .iter()
            .find(|c| c.model == self.choice)
            .and_then(|c| c.share(&self.input))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(alpha: f64, target: f64) -> PlanInput {
        PlanInput {
            dim: Dim::Two,
            particles: 2000,
            density: 0.02,
            alpha,
            sheared: true,
            target,
            target_given: true,
            rate_target: None,
            md_only: None,
            collisions_per_particle: 4000.0,
            sample_every: 0.05,
            cap: None,
        }
    }

    fn show(p: &Plan) {
        for c in &p.candidates {
            println!(
                "  {:8} {:>16}  {}",
                c.model.name(),
                c.systematic.short(),
                c.systematic.why()
            );
        }
        println!("  → {}", p.reason);
    }

    #[test]
    fn the_paper_gas_at_two_and_five_percent() {
        // α = 0.9: the committed map puts DSMC within 1% of MD, but the map's own error
        // there (its misfit, 2.3%) is above 2%: its bound leaves nothing to the statistics,
        // and MD runs, the plan saying why (a bound below the target that still costs more
        // than MD: a_bound_near_the_target_costs_more_than_md).
        let p = plan(&paper(0.9, 0.02));
        show(&p);
        assert_eq!(p.choice, ModelKind::Md);
        assert!(
            p.reason.starts_with(
                "md: no model cheaper than MD is certified at 2.0% here: the map's error is"
            ),
            "{}",
            p.reason
        );
        assert!(p.candidates[1].share(&p.input).is_none());
        // At 5% the same bound leaves DSMC most of the target: DSMC runs, to its share.
        let p = plan(&paper(0.9, 0.05));
        show(&p);
        assert_eq!(p.choice, ModelKind::Dsmc);
        let share = p.chosen_share().expect("a cheaper model's share");
        let bound = p.candidates[1].systematic.bound().unwrap();
        // The total error, bound and statistics in quadrature, is the target.
        let total = (bound * bound + share.n_eps2 * share.n_eps2).sqrt();
        assert!((total - 0.05).abs() < 1e-12, "{total}");
        assert!(share.n_eps2 < 0.05 && share.cost_over_md < 1.0, "{share:?}");
        // α = 0.7: the dilute gas is 5.6% below MD by the committed map (MD's excess over the dilute gas, unexplained): MD.
        let p = plan(&paper(0.7, 0.02));
        show(&p);
        assert_eq!(p.choice, ModelKind::Md);
        assert!(p.reason.contains("dsmc -"), "{}", p.reason);
    }

    #[test]
    fn a_bound_near_the_target_costs_more_than_md() {
        // A systematic whose bound takes nearly all of the target leaves almost nothing to
        // the statistics: the trajectories it needs grow as 1/(δ² − b²).
        let c = |bias: f64| Candidate {
            model: ModelKind::Dsmc,
            systematic: Systematic::Known {
                bias,
                error: 0.01,
                source: String::new(),
            },
            rate: None,
        };
        let input = paper(0.9, 0.05);
        let far = c(0.01).share(&input).unwrap();
        let near = c(0.0399).share(&input).unwrap();
        assert!(
            near.cost_over_md > 1.0 && far.cost_over_md < 1.0,
            "{far:?} {near:?}"
        );
        assert!(
            c(0.04).share(&input).is_none(),
            "a bound at the target leaves nothing"
        );
    }

    #[test]
    fn a_target_below_every_known_systematic_runs_md() {
        let p = plan(&paper(0.9, 0.002));
        show(&p);
        assert_eq!(p.choice, ModelKind::Md);
        assert!(
            p.reason
                .starts_with("md: no model cheaper than MD is certified at 0.2% here"),
            "{}",
            p.reason
        );
    }

    #[test]
    fn a_cooling_box_past_the_critical_side_needs_md() {
        // α = 0.7, n = 0.02: L_c = 260σ; N = 4000 disks make L = 447σ.
        let p = plan(&PlanInput {
            sheared: false,
            particles: 4000,
            ..paper(0.7, 0.05)
        });
        show(&p);
        assert_eq!(p.choice, ModelKind::Md);
        let dsmc = &p.candidates[1].systematic;
        assert!(dsmc.why().contains("L_c"), "{}", dsmc.why());
        // The small box of results/hcs-md (N = 500, 0.61 L_c at α = 0.7 ... 0.38 at 0.9).
        let p = plan(&PlanInput {
            sheared: false,
            particles: 500,
            ..paper(0.9, 0.05)
        });
        show(&p);
        // Well below L_c the critical side's rule is silent: the map answers (or says it has
        // no fit of the cooling state yet).
        let dsmc = &p.candidates[1].systematic;
        assert!(!dsmc.why().contains("L_c ="), "{}", dsmc.why());
    }

    #[test]
    fn a_share_past_the_trajectory_cap_is_refused() {
        // The paper's gas at 5%, where a cheaper model qualifies (tests/planner.rs); one
        // trajectory gives 14%, so that MD's own 5% takes 8.
        let free = plan(&paper(0.9, 0.05));
        show(&free);
        assert_ne!(free.choice, ModelKind::Md, "{}", free.reason);
        let share = free.chosen_share().expect("a cheaper model's share").n_eps2;
        let one_trajectory = 0.05 * 8f64.sqrt();
        let need = (one_trajectory / share).powi(2).ceil() as u64;
        assert!(
            need > 8,
            "a share below the target needs more than MD's 8: {need}"
        );
        let capped = |max_trajectories| {
            plan(&PlanInput {
                cap: Some(TrajectoryCap {
                    one_trajectory,
                    max_trajectories,
                }),
                ..paper(0.9, 0.05)
            })
        };
        let within = capped(need);
        assert_eq!(within.choice, free.choice, "{}", within.reason);
        let past = capped(need - 1);
        show(&past);
        assert_eq!(past.choice, ModelKind::Md);
        assert!(
            past.reason.contains(&format!(
                "needs {need} trajectories, past max_trajectories = {}",
                need - 1
            )),
            "{}",
            past.reason
        );
    }

    #[test]
    fn a_dense_gas_and_a_key_of_md() {
        // φ = 0.1 at α = 0.9: DSMC +0.1% ± 1.9%, Enskog −7.8% ± 2.8% by the committed map.
        let p = plan(&PlanInput {
            density: 0.127,
            particles: 315,
            ..paper(0.9, 0.05)
        });
        show(&p);
        let p = plan(&PlanInput {
            md_only: Some("tc_guard"),
            ..paper(0.9, 0.02)
        });
        show(&p);
        assert_eq!(p.choice, ModelKind::Md);
        assert!(p.reason.contains("tc_guard restricts"));
    }
}
