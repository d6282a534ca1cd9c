//! Every key a config file may use, each defined once: its name, where it goes, its type,
//! how a scene inherits it from `[defaults]`, its built-in default, the rule its value must
//! keep and its documentation. The scene's struct, the merge, the list of keys (and the
//! message naming them), the check of unknown keys and docs/configuration.md's table of
//! keys are all made from these definitions.

use super::error::ConfigError;
use super::{ModelChoice, OneOrMany, PAPER_DENSITY, PAPER_PARTICLES, PAPER_SHEAR_RATE};
use serde::Deserialize;

/// Where a key is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// The top level of the file.
    Top,
    /// A `[[scene]]` or `[defaults]`.
    Scene,
}

/// The rule a key's value must keep, where it holds for the value alone; keys whose
/// validity depends on the model or on other keys are checked where the scene is resolved.
#[derive(Clone, Copy, Debug)]
pub enum Rule {
    /// A finite number > 0.
    Positive,
    /// A finite number ≥ 0, in the unit named (with its leading space).
    NonNegative(&'static str),
    /// A count of at least 2, and why.
    AtLeastTwo(Option<&'static str>),
    /// A relative error bar, in (0, 1).
    Relative,
    /// Checked with the scene it belongs to (the model's limits, the theory's).
    Resolved,
}

/// One key: its name and place, the rule its value keeps, and its row of the table.
#[derive(Debug)]
pub struct Key {
    pub name: &'static str,
    pub place: Place,
    pub rule: Rule,
    pub unit: &'static str,
    /// The default as the table says it (computed defaults in words).
    pub default: &'static str,
    pub allowed: &'static str,
    pub meaning: &'static str,
}

impl Key {
    const fn top(
        name: &'static str,
        unit: &'static str,
        default: &'static str,
        allowed: &'static str,
        meaning: &'static str,
    ) -> Key {
        Key {
            name,
            place: Place::Top,
            rule: Rule::Resolved,
            unit,
            default,
            allowed,
            meaning,
        }
    }

    /// `value` if it keeps this key's rule.
    pub(super) fn check(&self, value: f64) -> Result<f64, ConfigError> {
        let key = self.name;
        let ok = match self.rule {
            Rule::Positive => value.is_finite() && value > 0.0,
            Rule::NonNegative(_) => value.is_finite() && value >= 0.0,
            Rule::Relative => value.is_finite() && value > 0.0 && value < 1.0,
            Rule::AtLeastTwo(_) | Rule::Resolved => true,
        };
        if ok {
            return Ok(value);
        }
        Err(match self.rule {
            Rule::NonNegative(unit) => ConfigError::Negative { key, value, unit },
            Rule::Relative => ConfigError::NotRelative { key, value },
            _ => ConfigError::NotPositive { key, value },
        })
    }

    /// A count `value` if it keeps this key's rule.
    pub(super) fn check_count(&self, value: u64) -> Result<u64, ConfigError> {
        match self.rule {
            Rule::AtLeastTwo(why) if value < 2 => Err(ConfigError::BelowTwo {
                key: self.name,
                value,
                why,
            }),
            _ => Ok(value),
        }
    }

    /// This key's row of docs/configuration.md's table.
    pub fn row(&self) -> String {
        let place = match self.place {
            Place::Top => "top",
            Place::Scene => "scene",
        };
        format!(
            "| `{}` | {place} | {} | {} | {} | {} |",
            self.name, self.unit, self.default, self.allowed, self.meaning
        )
    }
}

/// The top level's keys (the fields of [`super::RunConfig`]; a unit test holds the two
/// together).
pub const TOP: &[Key] = &[
    Key::top(
        "name",
        "—",
        "required",
        "letters, digits, `-`, `_`",
        "names the results folder OUT/NAME",
    ),
    Key::top(
        "seed",
        "—",
        "required",
        "integer ≥ 0",
        "master seed: trajectory k of scene j draws from (seed, j, k) only, so results do not depend on the number of workers or shards",
    ),
    Key::top(
        "checkpoint_every",
        "minutes",
        "15",
        "number ≥ 0; 0 turns them off",
        "wall time between periodic checkpoints of the finished trajectories (OUT/NAME/checkpoint.postcard, the one before kept as checkpoint.prev.postcard), on the monotonic clock; `usf run --checkpoint-every` overrides it. Not part of the physics: changing it does not change the config hash, so a run resumes under another interval",
    ),
    Key::top(
        "defaults",
        "—",
        "empty",
        "a table of scene keys",
        "inherited by every `[[scene]]`",
    ),
    Key::top(
        "scene",
        "—",
        "one scene of the defaults",
        "`[[scene]]` tables",
        "the scenes, in sweep order",
    ),
];

/// Declares the keys of a scene: [`SceneSpec`], its merge with `[defaults]`, a constant of
/// each key in [`key`], the built-in defaults in [`default`] and [`SCENE`].
///
/// `merge: inherit` takes the `[defaults]` value where the scene has none; `merge:
/// unless(other)` does so only where the scene does not give `other` either (two ways of
/// saying one thing: a scene that names one does not inherit the other).
macro_rules! scene_keys {
    ($(
        $field:ident : $ty:ty {
            merge: $merge:ident $(($other:ident))?,
            $(default: $default:expr,)?
            rule: $rule:expr,
            unit: $unit:literal,
            default_doc: $doc_default:literal,
            allowed: $allowed:literal,
            meaning: $meaning:literal $(,)?
        }
    )*) => {
        /// Keys of a scene; each falls back to `[defaults]`, then to the built-in default.
        #[derive(Clone, Debug, Default, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct SceneSpec {
            $(pub $field: Option<$ty>,)*
        }

        impl SceneSpec {
            /// This scene's keys, the missing ones from `defaults`.
            pub(super) fn or(&self, defaults: &SceneSpec) -> SceneSpec {
                SceneSpec {
                    $($field: scene_keys!(@merge self, defaults, $field, $merge $(($other))?),)*
                }
            }
        }

        /// Each scene key's definition, by the key's name.
        #[allow(non_upper_case_globals)]
        pub mod key {
            use super::{Key, Place, Rule};
            $(pub const $field: Key = Key {
                name: stringify!($field),
                place: Place::Scene,
                rule: $rule,
                unit: $unit,
                default: $doc_default,
                allowed: $allowed,
                meaning: $meaning,
            };)*
        }

        /// The built-in defaults that are constants (the others follow from the theory
        /// and the scene, where it is resolved).
        pub mod default {
            #[allow(unused_imports)]
            use super::*;
            $($(pub fn $field() -> $ty {
                $default
            })?)*
        }

        /// A scene's keys, in the order of the table.
        pub const SCENE: &[Key] = &[$(key::$field),*];
    };
    (@merge $own:ident, $defaults:ident, $field:ident, inherit) => {
        $own.$field.clone().or_else(|| $defaults.$field.clone())
    };
    (@merge $own:ident, $defaults:ident, $field:ident, unless($other:ident)) => {
        if $own.$other.is_some() {
            $own.$field.clone()
        } else {
            $own.$field.clone().or_else(|| $defaults.$field.clone())
        }
    };
}

scene_keys! {
    model: ModelChoice {
        merge: inherit,
        default: ModelChoice::Md,
        rule: Rule::Resolved,
        unit: "—",
        default_doc: "`\"md\"`",
        allowed: "`\"md\"`, `\"dsmc\"`, `\"langevin\"`, `\"enskog\"`, `\"spatial\"`, `\"auto\"`",
        meaning: "event-driven MD with Lees–Edwards boundaries; homogeneous DSMC of the Boltzmann equation; the paper's Langevin equation (Eq. 3.2); homogeneous DSMC of the Enskog equation (χ times the collision rate, the partner a diameter away across the shear, the collisional transfer in the stress: the dense rung between DSMC and MD); the same Enskog DSMC with positions in the Lees–Edwards box (Bird's cells sized for 20 particles, src/spatial.rs: the box's long waves at the Enskog level, not the dense gas' structure); `auto`: the cheapest of them whose result's total error on N⟨ε²⟩ (its systematic's bound and its statistics in quadrature) is within the scene's `target_error` (needed) at less CPU than MD, run to the statistical share that leaves; MD where none is (docs/planner.md; `usf plan` shows the choice)",
    }
    dim: u32 {
        merge: inherit,
        default: 2,
        rule: Rule::Resolved,
        unit: "—",
        default_doc: "2",
        allowed: "2 (disks), 3 (spheres)",
        meaning: "dimension",
    }
    particles: u64 {
        merge: inherit,
        default: PAPER_PARTICLES,
        rule: Rule::AtLeastTwo(None),
        unit: "—",
        default_doc: "2000",
        allowed: "≥ 2",
        meaning: "N",
    }
    density: f64 {
        merge: inherit,
        default: PAPER_DENSITY,
        rule: Rule::Positive,
        unit: "σ^−d",
        default_doc: "0.02",
        allowed: "> 0; MD: a packing fraction random insertion reaches and a box ≥ 3σ",
        meaning: "number density n (not used by `langevin`)",
    }
    alpha: OneOrMany {
        merge: inherit,
        default: OneOrMany::One(0.9),
        rule: Rule::Resolved,
        unit: "—",
        default_doc: "0.9",
        allowed: "in (0, 1], or a non-empty list of such",
        meaning: "coefficient of normal restitution; a list makes one scene per value",
    }
    shear_rate: f64 {
        merge: unless(steady_temperature),
        default: PAPER_SHEAR_RATE,
        rule: Rule::NonNegative(""),
        unit: "(T(0)/m)^{1/2}/σ",
        default_doc: "6.32e-3",
        allowed: "≥ 0; > 0 for α = 1 is refused (heats forever)",
        meaning: "the shear rate a; 0 with α < 1 is the homogeneous cooling state, held steady at `initial_temperature` by an anti-drag (DSMC and MD; MD runs it exactly, docs/design.md)",
    }
    steady_temperature: f64 {
        merge: unless(shear_rate),
        rule: Rule::Positive,
        unit: "T(0)",
        default_doc: "—",
        allowed: "> 0, α < 1",
        meaning: "instead of `shear_rate`: the a whose Grad steady temperature this is, a = a_s(α)(2T)^{1/2} n σ^{d−1} (keeps T, hence the time scales, fixed across a sweep); for `md`, `enskog` and `spatial` the dense gas' Grad temperature: the dilute one at density χn times the collisional transfer's factor (`theory::enskog`, +3% at n = 0.02, ×1.8 at φ = 0.2, α = 0.9, d = 2)",
    }
    initial_temperature: f64 {
        merge: inherit,
        rule: Rule::Positive,
        unit: "T(0)",
        default_doc: "the predicted (Grad) steady temperature",
        allowed: "> 0",
        meaning: "T at t = 0",
    }
    trajectories: u64 {
        merge: inherit,
        default: 8,
        rule: Rule::AtLeastTwo(Some("error bars come from their spread")),
        unit: "—",
        default_doc: "8",
        allowed: "≥ 2",
        meaning: "independent trajectories (error bars come from their spread; with fewer than 32, from batch means: each trajectory cut into blocks of ≥ 5 × `max_lag`, 32 units in all)",
    }
    warmup: f64 {
        merge: inherit,
        rule: Rule::NonNegative(" collisions per particle"),
        unit: "collisions per particle",
        default_doc: "10 relaxation times of the energy (the theory's rate), at least 50",
        allowed: "≥ 0",
        meaning: "run before sampling starts",
    }
    measure: f64 {
        merge: inherit,
        rule: Rule::Positive,
        unit: "collisions per particle",
        default_doc: "400/ζ̄0 in s",
        allowed: "> 0, at least twice `max_lag`",
        meaning: "sampled part of each trajectory",
    }
    sample_every: f64 {
        merge: inherit,
        rule: Rule::Positive,
        unit: "s",
        default_doc: "1/(20 ζ̄0)",
        allowed: "> 0, at least 10 samples",
        meaning: "sample interval",
    }
    max_lag: f64 {
        merge: inherit,
        rule: Rule::Positive,
        unit: "s",
        default_doc: "6/ζ̄0, or 10% past the end of the fit window the theory places",
        allowed: "> 0, ≤ measure/2, ≤ 10⁵ sample intervals",
        meaning: "longest lag of C*(s)",
    }
    tc_guard: f64 {
        merge: inherit,
        default: 0.0,
        rule: Rule::NonNegative(" (in s)"),
        unit: "s",
        default_doc: "0 (off)",
        allowed: "≥ 0; `md` only",
        meaning: "the TC model (Luding & McNamara): a collision of a particle that collided less than `tc_guard` ago is elastic; prevents inelastic collapse at small α; such collisions are counted and flagged",
    }
    target_error: f64 {
        merge: inherit,
        rule: Rule::Relative,
        unit: "relative",
        default_doc: "none",
        allowed: "in (0, 1)",
        meaning: "run rounds of `trajectories` until N⟨ε²⟩'s error bar is this (0.02 for 2%; with `model = \"auto\"` the total error, of which the chosen model's statistics get the share its systematic leaves); the decision looks only at finished rounds in trajectory order, so results do not depend on the number of workers",
    }
    target_rate_error: f64 {
        merge: inherit,
        rule: Rule::Relative,
        unit: "relative",
        default_doc: "none",
        allowed: "in (0, 1)",
        meaning: "the same for the decay rate of C*(s); with both, both must be reached",
    }
    max_trajectories: u64 {
        merge: inherit,
        rule: Rule::Resolved,
        unit: "—",
        default_doc: "50 rounds",
        allowed: "≥ `trajectories`",
        meaning: "cap on the rounds (summary.json flags `target_not_reached`)",
    }
    snapshots: Vec<f64> {
        merge: inherit,
        rule: Rule::Resolved,
        unit: "collisions per particle",
        default_doc: "none",
        allowed: "increasing, within 0 … `warmup + measure`; `md` only",
        meaning: "times at which the particles of the trajectories named are written as extended XYZ (OVITO, ASE) to OUT/NAME/snapshots/scene-SS-traj-TTT-cpp-CCCCCCC.xyz, atomically; summary.json lists them, `usf plot` pictures up to 6 a trajectory (`snapshot-…`) and draws fig12 (cooling state, 3 or more) or fig13 (sheared, 12 or more) from a series (docs/results.md). Output only: not part of the scene's physics, hash or partial",
    }
    snapshot_trajectories: Vec<u64> {
        merge: inherit,
        default: vec![0],
        rule: Rule::Resolved,
        unit: "—",
        default_doc: "[0]",
        allowed: "trajectories the scene runs",
        meaning: "whose snapshots are taken",
    }
}

/// Every key, the top level's first.
pub fn all() -> impl Iterator<Item = &'static Key> {
    TOP.iter().chain(SCENE)
}

/// Every key's name, the top level's first.
pub fn names() -> Vec<&'static str> {
    all().map(|k| k.name).collect()
}

/// docs/configuration.md's table of keys, as the definitions make it.
pub fn markdown_table() -> String {
    let mut t = String::from(
        "| key | where | unit | default | allowed | meaning |\n|---|---|---|---|---|---|\n",
    );
    for k in all() {
        t.push_str(&k.row());
        t.push('\n');
    }
    t
}

/// The first key of the file, in the order written, that is not a key of its place:
/// (its byte offset, its name).
pub(super) fn first_unknown(doc: &toml::de::DeTable) -> Option<(usize, String)> {
    use toml::de::DeValue;
    let known = |place: Place, name: &str| all().any(|k| k.place == place && k.name == name);
    let mut unknown = Vec::new();
    let mut scene_table = |table: &toml::de::DeTable| {
        for (k, _) in table.iter() {
            if !known(Place::Scene, k.get_ref()) {
                unknown.push((k.span().start, k.get_ref().to_string()));
            }
        }
    };
    let mut top = Vec::new();
    for (k, v) in doc.iter() {
        let name: &str = k.get_ref();
        if !known(Place::Top, name) {
            top.push((k.span().start, name.to_string()));
            continue;
        }
        match (name, v.get_ref()) {
            ("defaults", DeValue::Table(t)) => scene_table(t),
            ("scene", DeValue::Array(a)) => {
                for s in a.iter() {
                    if let DeValue::Table(t) = s.get_ref() {
                        scene_table(t);
                    }
                }
            }
            _ => {}
        }
    }
    unknown.extend(top);
    unknown.into_iter().min()
}

/// Edit distance (insertions, deletions, substitutions, adjacent swaps).
fn distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, cell) in d[0].iter_mut().enumerate() {
        *cell = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            d[i][j] = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                d[i][j] = d[i][j].min(d[i - 2][j - 2] + 1);
            }
        }
    }
    d[a.len()][b.len()]
}

/// The candidate nearest to `given`, if it is near enough to be a typo of it.
pub(super) fn nearest<'a>(
    given: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    candidates
        .into_iter()
        .map(|k| (distance(given, k), k))
        .min()
        .filter(|(d, k)| *d <= 2.max(k.len() / 4))
        .map(|(_, k)| k)
}

/// The error for unknown key `key` at `line`: the key it is a typo of, or the list.
pub(super) fn unknown_key(line: Option<usize>, key: String) -> ConfigError {
    match nearest(&key, names()) {
        Some(nearest) => ConfigError::UnknownKeyLike { line, key, nearest },
        None => ConfigError::UnknownKey { line, key },
    }
}
