//! The committed studies as evidence: each cheaper model's N⟨ε²⟩ against MD's in the same
//! gas (d, N, n, α, sheared or cooling), read from the summaries this binary was built with.
//!
//! Every scene of a source folder is pooled with the scenes of the same gas and model from
//! all the sources (inverse-variance mean), and each non-MD pool is paired with the MD pool
//! of its gas: bias = x/MD − 1, its error from both. A query interpolates these points
//! linearly — in α along a density, then in φ between two densities that both cover the
//! query's α — and never past them: outside the measured α, φ or box, it is unknown. One
//! bound is taken: a gas more dilute than the lowest density measured, in a box no larger
//! in mean free paths, inherits that density's figure (what the homogeneous models leave
//! out, the density correction and the flow's long waves, both shrink there), and says so.
//!
//! Only the studies made to measure N⟨ε²⟩ are sources: results/stability runs short
//! trajectories on purpose (its estimators' behaviour), and its N⟨ε²⟩ carry that bias.

use crate::scene::ModelKind;
use crate::theory::Dim;
use serde_json::Value;
use std::sync::OnceLock;

/// (folder under results/, its summary.json).
const SOURCES: [(&str, &str); 7] = [
    (
        "paper-fig1",
        include_str!("../../results/paper-fig1/summary.json"),
    ),
    ("models", include_str!("../../results/models/summary.json")),
    (
        "density",
        include_str!("../../results/density/summary.json"),
    ),
    (
        "density-3d",
        include_str!("../../results/density-3d/summary.json"),
    ),
    ("hcs", include_str!("../../results/hcs/summary.json")),
    ("hcs-md", include_str!("../../results/hcs-md/summary.json")),
    (
        "planner-evidence",
        include_str!("../../results/planner-evidence/summary.json"),
    ),
];

/// Densities closer than this (relative) are one line of the evidence.
const SAME_DENSITY: f64 = 0.05;

/// One gas where a model and MD were both measured.
#[derive(Clone, Debug)]
pub struct Point {
    pub model: ModelKind,
    pub dim: Dim,
    pub sheared: bool,
    pub alpha: f64,
    pub phi: f64,
    /// The box side in mean free paths, L/λ.
    pub side: f64,
    pub bias: f64,
    pub error: f64,
    pub folders: Vec<&'static str>,
}

/// What the evidence says of a model at one gas.
#[derive(Clone, Debug, PartialEq)]
pub enum Lookup {
    Known {
        bias: f64,
        error: f64,
        /// Where the figure comes from and how it was interpolated.
        source: String,
    },
    Unknown(String),
}

#[derive(Clone, Debug)]
struct Pool {
    model: ModelKind,
    dim: Dim,
    particles: u64,
    density: f64,
    alpha: f64,
    sheared: bool,
    /// Σ x/σ², Σ 1/σ².
    weighted: f64,
    weight: f64,
    folders: Vec<&'static str>,
}

impl Pool {
    fn same_gas(&self, o: &Pool) -> bool {
        self.dim == o.dim
            && self.particles == o.particles
            && self.density == o.density
            && self.alpha == o.alpha
            && self.sheared == o.sheared
    }

    fn mean(&self) -> (f64, f64) {
        (self.weighted / self.weight, self.weight.powf(-0.5))
    }
}

fn pools() -> Vec<Pool> {
    let mut out: Vec<Pool> = Vec::new();
    for (folder, text) in SOURCES {
        let summary: Value = serde_json::from_str(text).expect("a committed summary parses");
        for s in summary["scenes"].as_array().into_iter().flatten() {
            let model = match s["model"].as_str() {
                Some("md") => ModelKind::Md,
                Some("dsmc") => ModelKind::Dsmc,
                Some("enskog") => ModelKind::Enskog,
                Some("langevin") => ModelKind::Langevin,
                _ => continue,
            };
            let (Some(v), Some(e)) = (s["N_eps2"]["value"].as_f64(), s["N_eps2"]["error"].as_f64())
            else {
                continue;
            };
            let Some(dim) = s["dim"].as_u64().and_then(|d| Dim::new(d as u32).ok()) else {
                continue;
            };
            if !(e.is_finite() && e > 0.0) || s["failed"].as_bool() == Some(true) {
                continue;
            }
            let pool = Pool {
                model,
                dim,
                particles: s["particles"].as_u64().unwrap_or(0),
                density: s["density"].as_f64().unwrap_or(0.0),
                alpha: s["alpha"].as_f64().unwrap_or(0.0),
                sheared: s["shear_rate"].as_f64().unwrap_or(0.0) > 0.0,
                weighted: v / (e * e),
                weight: 1.0 / (e * e),
                folders: vec![folder],
            };
            match out
                .iter_mut()
                .find(|p| p.model == model && p.same_gas(&pool))
            {
                Some(p) => {
                    p.weighted += pool.weighted;
                    p.weight += pool.weight;
                    if !p.folders.contains(&folder) {
                        p.folders.push(folder);
                    }
                }
                None => out.push(pool),
            }
        }
    }
    out
}

/// Every (model, gas) pair with MD, from the committed sources.
pub fn points() -> &'static [Point] {
    static POINTS: OnceLock<Vec<Point>> = OnceLock::new();
    POINTS.get_or_init(|| {
        let pools = pools();
        let mut out = Vec::new();
        for p in pools.iter().filter(|p| p.model != ModelKind::Md) {
            let Some(md) = pools
                .iter()
                .find(|m| m.model == ModelKind::Md && m.same_gas(p))
            else {
                continue;
            };
            let ((x, sx), (y, sy)) = (p.mean(), md.mean());
            let ratio = x / y;
            let mut folders = md.folders.clone();
            for f in &p.folders {
                if !folders.contains(f) {
                    folders.push(f);
                }
            }
            out.push(Point {
                model: p.model,
                dim: p.dim,
                sheared: p.sheared,
                alpha: p.alpha,
                phi: crate::theory::packing_fraction(p.dim, p.density),
                side: p.density * crate::scene::box_side(p.dim, p.particles, p.density),
                bias: ratio - 1.0,
                error: ratio * ((sx / x).powi(2) + (sy / y).powi(2)).sqrt(),
                folders,
            });
        }
        out
    })
}

/// One density line: its points by increasing α.
struct Line<'a> {
    phi: f64,
    points: Vec<&'a Point>,
}

impl Line<'_> {
    /// The points of this line by increasing α, one per α: where several boxes were
    /// measured at one α, the one closest in side to `side`.
    fn by_alpha(&self, side: f64) -> Vec<&Point> {
        let mut out: Vec<&Point> = Vec::new();
        for &p in &self.points {
            match out.iter_mut().find(|q| q.alpha == p.alpha) {
                Some(q) => {
                    if (p.side / side).ln().abs() < (q.side / side).ln().abs() {
                        *q = p;
                    }
                }
                None => out.push(p),
            }
        }
        out.sort_by(|a, b| a.alpha.total_cmp(&b.alpha));
        out
    }

    /// (bias, error, the α bracket, the points used) at `alpha`, linear between the two
    /// measured neighbours.
    fn at(&self, alpha: f64, side: f64) -> Option<(f64, f64, String, Vec<&Point>)> {
        let eps = 1e-9;
        let pts = self.by_alpha(side);
        if let Some(p) = pts.iter().find(|p| (p.alpha - alpha).abs() < eps) {
            return Some((
                p.bias,
                p.error,
                format!("α = {}, L = {:.1} λ", p.alpha, p.side),
                vec![*p],
            ));
        }
        let hi = pts.iter().position(|p| p.alpha > alpha)?;
        if hi == 0 {
            return None;
        }
        let (a, b) = (pts[hi - 1], pts[hi]);
        let t = (alpha - a.alpha) / (b.alpha - a.alpha);
        Some((
            a.bias + t * (b.bias - a.bias),
            a.error + t * (b.error - a.error),
            format!("linear in α between {} and {}", a.alpha, b.alpha),
            vec![a, b],
        ))
    }

    fn alphas(&self) -> String {
        let v: Vec<String> = self
            .by_alpha(1.0)
            .iter()
            .map(|p| p.alpha.to_string())
            .collect();
        v.join(", ")
    }
}

/// The evidence's figure for `model` at (d, sheared, α, φ) in a box of side `side` mean free
/// paths.
pub fn lookup(
    model: ModelKind,
    dim: Dim,
    sheared: bool,
    alpha: f64,
    phi: f64,
    side: f64,
) -> Lookup {
    let pts: Vec<&Point> = points()
        .iter()
        .filter(|p| p.model == model && p.dim == dim && p.sheared == sheared)
        .collect();
    let gas = if sheared { "sheared" } else { "cooling" };
    if pts.is_empty() {
        return Lookup::Unknown(format!(
            "no committed study compares {} with MD in the {gas} gas in d = {dim}",
            model.name()
        ));
    }
    let largest = pts.iter().map(|p| p.side).fold(0.0, f64::max);
    if side > largest * (1.0 + SAME_DENSITY) {
        return Lookup::Unknown(format!(
            "the box (L = {side:.1} λ) is larger than any where {} was compared with MD (≤ {largest:.1} λ): the flow's bands and clusters grow with the box",
            model.name()
        ));
    }
    let mut lines: Vec<Line> = Vec::new();
    for p in pts {
        match lines
            .iter_mut()
            .find(|l| (p.phi / l.phi - 1.0).abs() < SAME_DENSITY)
        {
            Some(l) => l.points.push(p),
            None => lines.push(Line {
                phi: p.phi,
                points: vec![p],
            }),
        }
    }
    for l in &mut lines {
        l.points.sort_by(|a, b| a.alpha.total_cmp(&b.alpha));
    }
    lines.sort_by(|a, b| a.phi.total_cmp(&b.phi));
    let folders = |used: &[&Point]| -> String {
        let mut f: Vec<&str> = Vec::new();
        for p in used {
            for x in &p.folders {
                if !f.contains(x) {
                    f.push(x);
                }
            }
        }
        let v: Vec<String> = f.iter().map(|x| format!("results/{x}")).collect();
        v.join(", ")
    };
    if let Some(l) = lines
        .iter()
        .find(|l| (phi / l.phi - 1.0).abs() < SAME_DENSITY)
    {
        return match l.at(alpha, side) {
            Some((bias, error, how, used)) => Lookup::Known {
                bias,
                error,
                source: format!("{} ({how}, φ = {:.3})", folders(&used), l.phi),
            },
            None => Lookup::Unknown(format!(
                "{} was compared with MD at φ = {:.3} for α = {} only",
                model.name(),
                l.phi,
                l.alphas()
            )),
        };
    }
    let above = lines.iter().position(|l| l.phi > phi);
    let measured: Vec<String> = lines.iter().map(|l| format!("{:.3}", l.phi)).collect();
    let unknown = || {
        Lookup::Unknown(format!(
            "{} was compared with MD at φ = {} only",
            model.name(),
            measured.join(", ")
        ))
    };
    // Below the lowest density measured, in a box no larger (in mean free paths) than its:
    // both things a homogeneous model leaves out — the density correction and the flow's
    // long waves — shrink there, so the lowest line's figure bounds the bias.
    if above == Some(0) {
        let low = &lines[0];
        let smallest = low
            .points
            .iter()
            .map(|p| p.side)
            .fold(f64::INFINITY, f64::min);
        if side <= smallest * (1.0 + SAME_DENSITY)
            && let Some((bias, error, how, used)) = low.at(alpha, side)
        {
            return Lookup::Known {
                bias,
                error,
                source: format!(
                    "{} ({how}, φ = {:.3}; a bound: this gas is more dilute, in a box no larger in mean free paths)",
                    folders(&used),
                    low.phi
                ),
            };
        }
    }
    let Some(hi) = above.filter(|&h| h > 0) else {
        return unknown();
    };
    let (a, b) = (&lines[hi - 1], &lines[hi]);
    match (a.at(alpha, side), b.at(alpha, side)) {
        (Some((ba, ea, _, mut used)), Some((bb, eb, _, more))) => {
            used.extend(more);
            let t = (phi - a.phi) / (b.phi - a.phi);
            Lookup::Known {
                bias: ba + t * (bb - ba),
                error: ea + t * (eb - ea),
                source: format!(
                    "{} (linear in φ between {:.3} and {:.3})",
                    folders(&used),
                    a.phi,
                    b.phi
                ),
            }
        }
        _ => Lookup::Unknown(format!(
            "{} was compared with MD at φ = {:.3} (α = {}) and {:.3} (α = {}): not both at α = {alpha}",
            model.name(),
            a.phi,
            a.alphas(),
            b.phi,
            b.alphas()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_gas_has_dsmc_beside_md() {
        let pts: Vec<&Point> = points()
            .iter()
            .filter(|p| p.model == ModelKind::Dsmc && p.dim == Dim::Two && p.sheared)
            .filter(|p| (p.phi - 0.0157).abs() < 1e-3)
            .collect();
        for p in &pts {
            println!(
                "α = {}: dsmc {:+.2}% ± {:.2}% ({:?})",
                p.alpha,
                100.0 * p.bias,
                100.0 * p.error,
                p.folders
            );
        }
        // results/models: α = 0.7, 0.8, 0.9, 0.97, with MD from it and paper-fig1.
        assert!(pts.len() >= 4);
        let at = |a: f64| pts.iter().find(|p| p.alpha == a).unwrap();
        assert!(at(0.7).bias < -0.03 && at(0.7).folders.contains(&"paper-fig1"));
        assert!(at(0.9).bias.abs() < 0.02);
    }

    #[test]
    fn lookups_interpolate_inside_and_refuse_outside() {
        let l = |m, a, phi, side| lookup(m, Dim::Two, true, a, phi, side);
        let paper = (0.0157, 6.32);
        let Lookup::Known { bias: b7, .. } = l(ModelKind::Dsmc, 0.7, paper.0, paper.1) else {
            panic!("α = 0.7 is measured");
        };
        let Lookup::Known { bias: b75, .. } = l(ModelKind::Dsmc, 0.75, paper.0, paper.1) else {
            panic!("α = 0.75 is measured (planner-evidence)");
        };
        match l(ModelKind::Dsmc, 0.725, paper.0, paper.1) {
            Lookup::Known { bias, source, .. } => {
                println!("α = 0.725: {bias:+.4} from {source}");
                assert!((bias - 0.5 * (b7 + b75)).abs() < 1e-12);
                assert!(source.contains("between 0.7 and 0.75"));
            }
            other => panic!("{other:?}"),
        }
        // Past the measured α, density or box: unknown, with the reason.
        for (alpha, phi, side) in [
            (0.5, paper.0, paper.1),
            (0.9, 0.4, 6.0),
            (0.9, paper.0, 30.0),
        ] {
            match l(ModelKind::Dsmc, alpha, phi, side) {
                Lookup::Unknown(why) => println!("α = {alpha}, φ = {phi}, L = {side} λ: {why}"),
                other => panic!("{other:?}"),
            }
        }
        // Between two densities both measured at α = 0.9.
        match l(ModelKind::Enskog, 0.9, 0.075, 6.3) {
            Lookup::Known { source, .. } => assert!(source.contains("linear in φ"), "{source}"),
            other => panic!("{other:?}"),
        }
    }
}
