//! The committed studies as evidence for the model map ([`super::map`]): each cheaper
//! model's N⟨ε²⟩, decay rate and a_s against MD's in the same gas (d, N, n, α, sheared or
//! cooling), read from the summaries of the results folders `usf map fit` is given.
//!
//! Every scene of a source folder is pooled with the scenes of the same gas and model from
//! all the sources (inverse-variance mean), and each non-MD pool is paired with the MD pool
//! of its gas: bias = x/MD − 1, its error from both. The points carry where they lie on the
//! map's axes — 1 − α, the packing fraction φ, the box (L/λ sheared, L/L_c cooling) — and
//! the folders they come from.
//!
//! Only the studies made to measure these observables are sources: results/stability runs
//! short trajectories on purpose (its estimators' behaviour), and its N⟨ε²⟩ carry that
//! bias; results/d3 has no cheaper model beside its MD.

use crate::results::{SceneSummary, Summary};
use crate::scene::ModelKind;
use crate::theory::{Dim, packing_fraction, stability};
use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

/// The folders under results/ that are read, in this order: every committed study that
/// holds MD beside a cheaper model (or more MD of such a gas), and the map's own evidence
/// runs (configs/map-*.toml), which are skipped, and said so, until they have run.
pub const SOURCES: [&str; 13] = [
    "paper-fig1",
    "models",
    "density",
    "density-3d",
    "hcs",
    "hcs-md",
    "planner-evidence",
    "auto-sweep",
    "md-coverage",
    "map-2d",
    "map-3d",
    "map-cooling",
    "map-098",
];

/// The observables the map judges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observable {
    /// N⟨ε²⟩.
    NEps2,
    /// The decay rate γ of C*(s).
    DecayRate,
    /// The reduced shear rate a_s (sheared gases only).
    AShear,
}

impl Observable {
    pub const ALL: [Observable; 3] = [Observable::NEps2, Observable::DecayRate, Observable::AShear];

    pub fn label(self) -> &'static str {
        match self {
            Observable::NEps2 => "N⟨ε²⟩",
            Observable::DecayRate => "γ",
            Observable::AShear => "a_s",
        }
    }

    /// (value, error) of this observable in one summary scene.
    fn of(self, s: &SceneSummary) -> Option<(f64, f64)> {
        let v = match self {
            Observable::NEps2 => s.n_eps2,
            Observable::DecayRate => s.decay_rate.as_ref().map(|d| d.estimate()),
            Observable::AShear => s.steady.and_then(|st| st.a_s),
        }?;
        let (x, e) = (v.value, v.error);
        (x.is_finite() && x > 0.0 && e.is_finite() && e > 0.0).then_some((x, e))
    }
}

/// One gas where a model and MD were both measured, for one observable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub model: ModelKind,
    pub observable: Observable,
    pub dim: u32,
    pub sheared: bool,
    pub particles: u64,
    pub density: f64,
    pub alpha: f64,
    pub phi: f64,
    /// The box on the map's box axis: L/λ (λ = 1/(nσ^{d−1})) sheared, L/L_c cooling.
    pub side: f64,
    pub bias: f64,
    pub error: f64,
    /// The results folders of both sides.
    pub sources: Vec<String>,
}

/// One source folder as read: its summary format and the code that ran it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Input {
    pub folder: String,
    /// summary.json's `format` (the partial version it was derived at).
    pub format: u64,
    /// timing.json's `code` (version and commit of the binary that ran it).
    pub code: String,
    pub scenes: usize,
}

/// The map's box coordinate of a gas: L/λ if sheared, L/L_c if cooling.
pub fn box_axis(dim: Dim, particles: u64, density: f64, alpha: f64, sheared: bool) -> f64 {
    let side = crate::scene::box_side(dim, particles, density);
    if sheared {
        density * side
    } else {
        stability::hcs_critical_side(alpha, dim, density).map_or(0.0, |lc| side / lc)
    }
}

#[derive(Clone, Debug)]
struct Pool {
    model: ModelKind,
    observable: Observable,
    dim: Dim,
    particles: u64,
    density: f64,
    alpha: f64,
    sheared: bool,
    /// Σ x/σ², Σ 1/σ².
    weighted: f64,
    weight: f64,
    sources: Vec<String>,
}

impl Pool {
    fn same_gas(&self, o: &Pool) -> bool {
        self.observable == o.observable
            && self.dim == o.dim
            && self.particles == o.particles
            && self.density == o.density
            && self.alpha == o.alpha
            && self.sheared == o.sheared
    }

    fn mean(&self) -> (f64, f64) {
        (self.weighted / self.weight, self.weight.powf(-0.5))
    }
}

/// Reads every folder of [`SOURCES`] under `results` that exists: the points, and what was
/// read (a missing map-* folder is skipped; a missing committed study is an error).
pub fn read(results: &Path) -> Result<(Vec<Point>, Vec<Input>, Vec<String>)> {
    let mut pools: Vec<Pool> = Vec::new();
    let mut inputs = Vec::new();
    let mut skipped = Vec::new();
    for folder in SOURCES {
        let dir = results.join(folder);
        let path = dir.join("summary.json");
        if !path.exists() {
            if folder.starts_with("map-") {
                skipped.push(folder.to_string());
                continue;
            }
            bail!(
                "{} is missing: the model map is fitted from the committed studies",
                path.display()
            );
        }
        let summary = Summary::read(&dir)?;
        let code = std::fs::read_to_string(dir.join("timing.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Value>(&t).ok())
            .and_then(|t| t["code"].as_str().map(String::from))
            .unwrap_or_else(|| "unknown".into());
        inputs.push(Input {
            folder: folder.into(),
            format: summary.format as u64,
            code,
            scenes: summary.scenes.len(),
        });
        for s in &summary.scenes {
            let model = s.model;
            let Ok(dim) = Dim::new(s.dim) else {
                continue;
            };
            if s.failed {
                continue;
            }
            let sheared = s.shear_rate > 0.0;
            for observable in Observable::ALL {
                if observable == Observable::AShear && !sheared {
                    continue;
                }
                let Some((v, e)) = observable.of(s) else {
                    continue;
                };
                let pool = Pool {
                    model,
                    observable,
                    dim,
                    particles: s.particles,
                    density: s.density,
                    alpha: s.alpha,
                    sheared,
                    weighted: v / (e * e),
                    weight: 1.0 / (e * e),
                    sources: vec![folder.into()],
                };
                match pools
                    .iter_mut()
                    .find(|p| p.model == model && p.same_gas(&pool))
                {
                    Some(p) => {
                        p.weighted += pool.weighted;
                        p.weight += pool.weight;
                        if !p.sources.iter().any(|f| f == folder) {
                            p.sources.push(folder.into());
                        }
                    }
                    None => pools.push(pool),
                }
            }
        }
    }
    let mut points = Vec::new();
    // The Langevin equation's systematic is computed from the moment line (the planner's
    // sharper rule), so results/models' Langevin scenes are not fitted.
    for p in pools
        .iter()
        .filter(|p| !matches!(p.model, ModelKind::Md | ModelKind::Langevin))
    {
        let Some(md) = pools
            .iter()
            .find(|m| m.model == ModelKind::Md && m.same_gas(p))
        else {
            continue;
        };
        // A cooling box past the near-critical side is the sharper rule's (only MD has its
        // enhanced shear mode): not evidence of a homogeneous model's smooth systematic.
        let side = box_axis(p.dim, p.particles, p.density, p.alpha, p.sheared);
        if !p.sheared
            && stability::shear_mode_enhancement(side) > stability::NEAR_CRITICAL_ENHANCEMENT
        {
            continue;
        }
        let ((x, sx), (y, sy)) = (p.mean(), md.mean());
        let ratio = x / y;
        let mut sources = md.sources.clone();
        for f in &p.sources {
            if !sources.contains(f) {
                sources.push(f.clone());
            }
        }
        points.push(Point {
            model: p.model,
            observable: p.observable,
            dim: p.dim.get() as u32,
            sheared: p.sheared,
            particles: p.particles,
            density: p.density,
            alpha: p.alpha,
            phi: packing_fraction(p.dim, p.density),
            side,
            bias: ratio - 1.0,
            error: ratio * ((sx / x).powi(2) + (sy / y).powi(2)).sqrt(),
            sources,
        });
    }
    Ok((points, inputs, skipped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_gas_has_dsmc_beside_md() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("results");
        let (points, inputs, _) = read(&root).unwrap();
        assert!(inputs.iter().any(|i| i.folder == "paper-fig1"));
        let pts: Vec<&Point> = points
            .iter()
            .filter(|p| p.model == ModelKind::Dsmc && p.dim == 2 && p.sheared)
            .filter(|p| p.observable == Observable::NEps2)
            .filter(|p| (p.phi - 0.0157).abs() < 1e-3)
            .collect();
        for p in &pts {
            println!(
                "α = {}: dsmc {:+.2}% ± {:.2}% ({:?})",
                p.alpha,
                100.0 * p.bias,
                100.0 * p.error,
                p.sources
            );
        }
        // results/models and planner-evidence: α = 0.7 ... 0.99, with MD from paper-fig1.
        assert!(pts.len() >= 9);
        let at = |a: f64| pts.iter().find(|p| p.alpha == a).unwrap();
        assert!(at(0.7).bias < -0.03 && at(0.7).sources.iter().any(|s| s == "paper-fig1"));
        assert!(at(0.9).bias.abs() < 0.02);
        assert!((at(0.9).side - 40f64.sqrt()).abs() < 1e-9);
    }
}
