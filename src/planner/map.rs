//! The model map: each cheaper model's systematic against MD as a smooth function of the
//! physical parameters, per observable, dimension and drive (sheared or cooling), fitted to
//! the committed evidence ([`super::evidence`]) with an error that is honest out of sample.
//!
//! The form. In x = 1 − α, the packing fraction φ and the box b (L/λ sheared, L/L_c
//! cooling), every term vanishes as α → 1 (equilibrium is exact for every model):
//! x (the inelastic gas' own departure), x·φ and x·φ² (the density correction: χ − 1 is
//! linear in φ at small φ), x² (the next order in the inelasticity), and the box — sheared,
//! x²b² ((L/L_c)² ∝ x b², the long waves' growth), x·b, x·b² (their share of the
//! fluctuations, which the boxes of 11–20 λ show growing nearer x than x² with the
//! inelasticity) and √x·b² (the box's own Reynolds number a L²/ν ∝ √(1 − α²)(L/λ)², the
//! steady shear rate being √(1 − α²) times the collision rate: the long waves' share in a
//! nearly elastic gas, which x·b² makes vanish too fast); cooling, x·b², where b already is
//! L/L_c. Of every subset of the terms
//! (x always in), the one with the best leave-one-out predictive score is kept (the log
//! density of each held-out point under its prediction).
//!
//! The fit: weighted least squares (faer's QR) with weights 1/(σᵢ² + τ²), τ the misfit —
//! the scatter beyond the points' own errors, solved for so that χ² equals the degrees of
//! freedom (Paule–Mandel); τ = 0 when the points scatter no more than their errors. τ is
//! one number per fit: a misfit τ·x, vanishing with the inelasticity as the terms do, left
//! the held-out points of α > 0.92 at a z r.m.s. of 1.36 (14 of 100 beyond 2). The
//! predictive error at a gas is √(fᵀCf + τ²): the fit's own error and the misfit.
//!
//! The check: each point left out, the rest refitted (τ too), the point predicted; the
//! held-out z = (y − ŷ)/√(σ² + s²) should have an r.m.s. near 1.
//!
//! The hull: a fit answers only inside the α its points span, and at a φ and a box no larger
//! than the largest measured (below them the density and box terms shrink toward the
//! dilute gas in a small box, which the form reaches, and the answer says so); a query
//! outside is "unknown", naming the axis and the range measured.

use super::evidence::{self, Input, Observable, Point};
use crate::scene::ModelKind;
use anyhow::{Result, bail};
use faer::Mat;
use faer::linalg::solvers::{Solve, SolveLstsq};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The map file's format; a file of another is refused with both numbers.
/// 2: the sheared forms have the box terms x·b and x·b² beside x²b²; 3: and √x·b².
pub const FORMAT: u32 = 3;

/// Where the map is read from unless `USF_MODEL_MAP` names another file.
pub const DEFAULT_PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/results/model-map/map.json");

/// The command that writes the map (recorded in it).
pub const COMMAND: &str = "usf map fit";

/// A relative slack on the hull's φ and box edges (two studies' densities written to four
/// digits are one line).
const EDGE: f64 = 0.05;

/// One term of a form, in x = 1 − α, φ and the box b.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Term {
    X,
    XPhi,
    XPhi2,
    X2,
    /// x²b²: the sheared box against the long waves' length ((L/L_c)² ∝ x b²), times x.
    X2Box2,
    /// x b²: the cooling box, b = L/L_c already, times x; sheared, the long waves' share
    /// growing as the box's area in mean free paths.
    XBox2,
    /// x b: the sheared box, the long waves' share growing as the box's side.
    XBox,
    /// √x b²: the sheared box's own Reynolds number a L²/ν ∝ √(1 − α²)(L/λ)² (a ∝ √(1 − α²)
    /// times the collision rate in the steady state, ν ∝ λ v), which vanishes more slowly
    /// than x as α → 1: the long waves' share in a nearly elastic gas.
    RootXBox2,
}

impl Term {
    fn eval(self, x: f64, phi: f64, b: f64) -> f64 {
        match self {
            Term::X => x,
            Term::XPhi => x * phi,
            Term::XPhi2 => x * phi * phi,
            Term::X2 => x * x,
            Term::X2Box2 => x * x * b * b,
            Term::XBox2 => x * b * b,
            Term::XBox => x * b,
            Term::RootXBox2 => x.sqrt() * b * b,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Term::X => "x",
            Term::XPhi => "xφ",
            Term::XPhi2 => "xφ²",
            Term::X2 => "x²",
            Term::X2Box2 => "x²b²",
            Term::XBox2 => "xb²",
            Term::XBox => "xb",
            Term::RootXBox2 => "√x b²",
        }
    }
}

/// The forms tried: x and every subset of the other terms of the drive, fewest terms first
/// (of two forms that score alike the first found is kept).
fn forms(sheared: bool) -> Vec<Vec<Term>> {
    use Term::*;
    let extra: &[Term] = if sheared {
        &[XPhi, X2, X2Box2, XPhi2, XBox, XBox2, RootXBox2]
    } else {
        &[X2, XBox2, XPhi]
    };
    let mut out: Vec<Vec<Term>> = (0..1u32 << extra.len())
        .map(|mask| {
            let mut f = vec![X];
            f.extend(
                extra
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| mask & (1 << j) != 0)
                    .map(|(_, t)| *t),
            );
            f
        })
        .collect();
    out.sort_by_key(|f| f.len());
    out
}

/// The measured ranges of one fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hull {
    pub alpha: [f64; 2],
    pub phi: [f64; 2],
    pub side: [f64; 2],
}

/// The leave-one-out check of a fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Loo {
    /// The held-out z of each point, in the order of `Fit::points`.
    pub z: Vec<f64>,
    /// √(mean z²): 1 for honest errors.
    pub rms: f64,
    pub max_abs: f64,
}

/// One fit: a model's systematic on one observable, in one dimension and drive.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    pub model: ModelKind,
    pub observable: Observable,
    pub dim: u32,
    pub sheared: bool,
    pub terms: Vec<Term>,
    pub coefficients: Vec<f64>,
    /// The coefficients' covariance, row by row.
    pub covariance: Vec<Vec<f64>>,
    /// τ, the scatter beyond the points' own errors.
    pub misfit: f64,
    /// χ² at τ = 0, and the degrees of freedom M − k.
    pub chi2: f64,
    pub dof: usize,
    /// Indices into `ModelMap::points`.
    pub points: Vec<usize>,
    pub hull: Hull,
    pub loo: Option<Loo>,
}

/// A group of evidence too small to fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Unfitted {
    pub model: ModelKind,
    pub observable: Observable,
    pub dim: u32,
    pub sheared: bool,
    pub points: Vec<usize>,
    pub why: String,
}

/// The map as committed in results/model-map/map.json.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelMap {
    pub format: u32,
    /// The command that wrote it, and the code that ran that command.
    pub command: String,
    pub code: String,
    /// The summary format (partial version) this binary writes; an input of another is
    /// flagged.
    pub summary_format: u64,
    pub inputs: Vec<Input>,
    /// map-* folders not yet run when it was fitted.
    pub skipped: Vec<String>,
    pub points: Vec<Point>,
    pub fits: Vec<Fit>,
    pub unfitted: Vec<Unfitted>,
}

/// Where on the map a query lies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gas {
    pub dim: u32,
    pub sheared: bool,
    pub alpha: f64,
    pub phi: f64,
    /// L/λ sheared, L/L_c cooling.
    pub side: f64,
}

/// What the map says of a model's systematic at one gas.
#[derive(Clone, Debug, PartialEq)]
pub enum Answer {
    Known {
        bias: f64,
        error: f64,
        /// The fit and the points behind the figure.
        source: String,
    },
    Unknown(String),
}

/// The weighted least squares of one form: (coefficients, covariance, residuals).
fn wls(f: &[Vec<f64>], y: &[f64], var: &[f64]) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    let (m, k) = (y.len(), f[0].len());
    if m < k {
        return None;
    }
    let w: Vec<f64> = var.iter().map(|v| v.powf(-0.5)).collect();
    let a = Mat::from_fn(m, k, |i, j| f[i][j] * w[i]);
    let rhs = Mat::from_fn(m, 1, |i, _| y[i] * w[i]);
    // Rank: the normal matrix with unit columns must be well conditioned (a term the
    // evidence does not vary, such as x² along one α, is left out of that form).
    let norms: Vec<f64> = (0..k)
        .map(|j| (0..m).map(|i| a[(i, j)].powi(2)).sum::<f64>().sqrt())
        .collect();
    if norms.iter().any(|n| *n == 0.0 || !n.is_finite()) {
        return None;
    }
    let mut g = vec![vec![0.0; k]; k];
    for (p, row) in g.iter_mut().enumerate() {
        for (q, cell) in row.iter_mut().enumerate() {
            *cell = (0..m).map(|i| a[(i, p)] * a[(i, q)]).sum::<f64>() / (norms[p] * norms[q]);
        }
    }
    if !cholesky_ok(&g) {
        return None;
    }
    let coef = a.qr().solve_lstsq(&rhs);
    let normal = Mat::from_fn(k, k, |p, q| {
        (0..m).map(|i| a[(i, p)] * a[(i, q)]).sum::<f64>()
    });
    let inv = normal.partial_piv_lu().solve(Mat::<f64>::identity(k, k));
    let c: Vec<f64> = (0..k).map(|j| coef[(j, 0)]).collect();
    let cov: Vec<Vec<f64>> = (0..k)
        .map(|p| (0..k).map(|q| inv[(p, q)]).collect())
        .collect();
    (c.iter().all(|x| x.is_finite())).then_some((c, cov))
}

/// Whether a symmetric matrix with unit diagonal is positive definite with room to spare
/// (each pivot of its Cholesky factor above 10⁻⁸).
fn cholesky_ok(g: &[Vec<f64>]) -> bool {
    let k = g.len();
    let mut l = vec![vec![0.0; k]; k];
    for i in 0..k {
        for j in 0..=i {
            let s: f64 = (0..j).map(|p| l[i][p] * l[j][p]).sum();
            if i == j {
                let d = g[i][i] - s;
                if d < 1e-8 {
                    return false;
                }
                l[i][i] = d.sqrt();
            } else {
                l[i][j] = (g[i][j] - s) / l[j][j];
            }
        }
    }
    true
}

fn quad(f: &[f64], cov: &[Vec<f64>]) -> f64 {
    let mut s = 0.0;
    for (p, fp) in f.iter().enumerate() {
        for (q, fq) in f.iter().enumerate() {
            s += fp * cov[p][q] * fq;
        }
    }
    s
}

/// A form tried: its score, terms, solution and held-out z.
type Candidate = (f64, Vec<Term>, Solved, Option<Vec<f64>>);

/// A fit with its misfit: (coefficients, covariance, τ, χ² at τ = 0).
struct Solved {
    coef: Vec<f64>,
    cov: Vec<Vec<f64>>,
    tau: f64,
    chi2: f64,
}

fn solve(f: &[Vec<f64>], y: &[f64], s: &[f64]) -> Option<Solved> {
    let (m, k) = (y.len(), f[0].len());
    if m <= k {
        return None;
    }
    let dof = (m - k) as f64;
    let chi2_at = |tau: f64| -> Option<(f64, Vec<f64>, Vec<Vec<f64>>)> {
        let var: Vec<f64> = s.iter().map(|e| e * e + tau * tau).collect();
        let (c, cov) = wls(f, y, &var)?;
        let chi2 = (0..m)
            .map(|i| {
                let r = y[i] - f[i].iter().zip(&c).map(|(a, b)| a * b).sum::<f64>();
                r * r / var[i]
            })
            .sum();
        Some((chi2, c, cov))
    };
    let (chi2, c0, cov0) = chi2_at(0.0)?;
    if chi2 <= dof {
        return Some(Solved {
            coef: c0,
            cov: cov0,
            tau: 0.0,
            chi2,
        });
    }
    // χ²(τ) falls with τ: bisect for χ²(τ) = dof.
    let spread = y.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1e-6);
    let (mut lo, mut hi) = (0.0, 10.0 * spread);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if chi2_at(mid)?.0 > dof {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (_, c, cov) = chi2_at(hi)?;
    Some(Solved {
        coef: c,
        cov,
        tau: hi,
        chi2,
    })
}

fn row(terms: &[Term], p: &Point) -> Vec<f64> {
    terms
        .iter()
        .map(|t| t.eval(1.0 - p.alpha, p.phi, p.side))
        .collect()
}

/// The held-out z of each point under `terms`, or None where a refit is impossible.
fn leave_one_out(terms: &[Term], pts: &[&Point]) -> Option<Vec<f64>> {
    let mut z = Vec::with_capacity(pts.len());
    for i in 0..pts.len() {
        let rest: Vec<&Point> = pts
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, p)| *p)
            .collect();
        let f: Vec<Vec<f64>> = rest.iter().map(|p| row(terms, p)).collect();
        let y: Vec<f64> = rest.iter().map(|p| p.bias).collect();
        let s: Vec<f64> = rest.iter().map(|p| p.error).collect();
        let fit = solve(&f, &y, &s)?;
        let fi = row(terms, pts[i]);
        let pred: f64 = fi.iter().zip(&fit.coef).map(|(a, b)| a * b).sum();
        let var = quad(&fi, &fit.cov) + fit.tau * fit.tau + pts[i].error.powi(2);
        z.push((pts[i].bias - pred) / var.sqrt());
    }
    Some(z)
}

/// Which terms the evidence can tell apart from x: x² needs three α or more, the density
/// terms two densities a factor 2 apart or more (three for xφ² beside xφ), the box terms
/// two boxes a factor 1.5 apart or more.
fn varying(pts: &[&Point]) -> impl Fn(Term) -> bool {
    let distinct = |f: &dyn Fn(&Point) -> f64| {
        let mut v: Vec<f64> = pts.iter().map(|p| f(p)).collect();
        v.sort_by(f64::total_cmp);
        v.dedup_by(|a, b| (*a / *b - 1.0).abs() < EDGE);
        v
    };
    let alphas = distinct(&|p| p.alpha).len();
    let phis = distinct(&|p| p.phi);
    let sides = distinct(&|p| p.side);
    let ratio = |v: &[f64]| v.last().copied().unwrap_or(0.0) / v.first().copied().unwrap_or(1.0);
    let (phi_ratio, side_ratio, nphi) = (ratio(&phis), ratio(&sides), phis.len());
    move |t| match t {
        Term::X => true,
        Term::X2 => alphas >= 3,
        Term::XPhi => nphi >= 2 && phi_ratio >= 2.0,
        Term::XPhi2 => nphi >= 3 && phi_ratio >= 2.0,
        Term::X2Box2 | Term::XBox2 | Term::XBox | Term::RootXBox2 => side_ratio >= 1.5,
    }
}

fn hull(pts: &[&Point]) -> Hull {
    let range = |f: &dyn Fn(&Point) -> f64| {
        let lo = pts.iter().map(|p| f(p)).fold(f64::INFINITY, f64::min);
        let hi = pts.iter().map(|p| f(p)).fold(f64::NEG_INFINITY, f64::max);
        [lo, hi]
    };
    Hull {
        alpha: range(&|p| p.alpha),
        phi: range(&|p| p.phi),
        side: range(&|p| p.side),
    }
}

/// Fits every (model, observable, d, drive) group of `points`.
pub fn fit_all(points: &[Point]) -> (Vec<Fit>, Vec<Unfitted>) {
    let mut groups: Vec<(ModelKind, Observable, u32, bool)> = Vec::new();
    for p in points {
        let key = (p.model, p.observable, p.dim, p.sheared);
        if !groups.contains(&key) {
            groups.push(key);
        }
    }
    let mut fits = Vec::new();
    let mut unfitted = Vec::new();
    for (model, observable, dim, sheared) in groups {
        let idx: Vec<usize> = (0..points.len())
            .filter(|&i| {
                let p = &points[i];
                (p.model, p.observable, p.dim, p.sheared) == (model, observable, dim, sheared)
            })
            .collect();
        let pts: Vec<&Point> = idx.iter().map(|&i| &points[i]).collect();
        let mut best: Option<Candidate> = None;
        let varies = varying(&pts);
        for terms in forms(sheared) {
            // A term whose variable the evidence does not vary would only alias another
            // (x²b² along one box is x² times a constant) and extrapolate that constant.
            if !terms.iter().all(|t| varies(*t)) {
                continue;
            }
            let f: Vec<Vec<f64>> = pts.iter().map(|p| row(&terms, p)).collect();
            let y: Vec<f64> = pts.iter().map(|p| p.bias).collect();
            let s: Vec<f64> = pts.iter().map(|p| p.error).collect();
            let Some(solved) = solve(&f, &y, &s) else {
                continue;
            };
            let z = leave_one_out(&terms, &pts);
            // A form is judged by its held-out residuals (mean z², from the refits), and
            // a form whose refits are impossible only where no other form is possible.
            let score = z
                .as_ref()
                .map_or(f64::INFINITY, |z| log_score(z, &terms, &pts));
            let better = match &best {
                None => true,
                Some((b, ..)) => score < *b,
            };
            if better {
                best = Some((score, terms, solved, z));
            }
        }
        match best {
            Some((_, terms, solved, z)) => {
                let loo = z.map(|z| Loo {
                    rms: (z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64).sqrt(),
                    max_abs: z.iter().map(|v| v.abs()).fold(0.0, f64::max),
                    z,
                });
                fits.push(Fit {
                    model,
                    observable,
                    dim,
                    sheared,
                    dof: pts.len() - terms.len(),
                    terms,
                    coefficients: solved.coef,
                    covariance: solved.cov,
                    misfit: solved.tau,
                    chi2: solved.chi2,
                    points: idx,
                    hull: hull(&pts),
                    loo,
                });
            }
            None => unfitted.push(Unfitted {
                model,
                observable,
                dim,
                sheared,
                why: format!(
                    "{} point{}: a fit and its misfit need two or more",
                    pts.len(),
                    if pts.len() == 1 { "" } else { "s" }
                ),
                points: idx,
            }),
        }
    }
    (fits, unfitted)
}

/// −2 log predictive density of the held-out points, up to a constant: Σ (z² + ln v),
/// v each point's predictive variance. Here v is recomputed from the refits' residuals.
fn log_score(z: &[f64], terms: &[Term], pts: &[&Point]) -> f64 {
    let mut total = 0.0;
    for (i, zi) in z.iter().enumerate() {
        let rest: Vec<&Point> = pts
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, p)| *p)
            .collect();
        let f: Vec<Vec<f64>> = rest.iter().map(|p| row(terms, p)).collect();
        let y: Vec<f64> = rest.iter().map(|p| p.bias).collect();
        let s: Vec<f64> = rest.iter().map(|p| p.error).collect();
        let Some(fit) = solve(&f, &y, &s) else {
            return f64::INFINITY;
        };
        let fi = row(terms, pts[i]);
        let v = quad(&fi, &fit.cov) + fit.tau * fit.tau + pts[i].error.powi(2);
        total += zi * zi + v.ln();
    }
    total
}

impl ModelMap {
    /// The map of the studies under `results`.
    pub fn fit(results: &Path) -> Result<ModelMap> {
        let (points, inputs, skipped) = evidence::read(results)?;
        let (fits, unfitted) = fit_all(&points);
        Ok(ModelMap {
            format: FORMAT,
            command: COMMAND.into(),
            code: crate::CODE.into(),
            summary_format: crate::results::PARTIAL_VERSION as u64,
            inputs,
            skipped,
            points,
            fits,
            unfitted,
        })
    }

    /// Reads a map file: a missing or damaged file, or one of another format, is refused in
    /// one line naming it.
    pub fn load(path: &Path) -> Result<ModelMap> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => bail!(
                "the model map {} is missing: `{COMMAND}` writes it from the committed studies",
                path.display()
            ),
            Err(e) => bail!("the model map {} cannot be read: {e}", path.display()),
        };
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            anyhow::anyhow!(
                "the model map {} is damaged (not JSON: {e}); `{COMMAND}` rewrites it",
                path.display()
            )
        })?;
        let format = v["format"].as_u64();
        if format != Some(FORMAT as u64) {
            bail!(
                "the model map {} is of format {}; this binary reads format {FORMAT}: refit it with `{COMMAND}`",
                path.display(),
                format.map_or("(none)".to_string(), |f| f.to_string())
            );
        }
        let map: ModelMap = serde_json::from_value(v).map_err(|e| {
            anyhow::anyhow!(
                "the model map {} is damaged ({e}); `{COMMAND}` rewrites it",
                path.display()
            )
        })?;
        for f in &map.fits {
            if f.points.iter().any(|&i| i >= map.points.len())
                || f.coefficients.len() != f.terms.len()
                || f.covariance.len() != f.terms.len()
                || f.covariance.iter().any(|r| r.len() != f.terms.len())
                || !f.coefficients.iter().all(|c| c.is_finite())
                || !f.misfit.is_finite()
            {
                bail!(
                    "the model map {} is damaged (the {} fit of {} in d = {} is inconsistent); `{COMMAND}` rewrites it",
                    path.display(),
                    f.observable.label(),
                    f.model.name(),
                    f.dim
                );
            }
        }
        Ok(map)
    }

    pub fn write(&self, path: &Path) -> Result<()> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let mut text = serde_json::to_string_pretty(self)?;
        text.push('\n');
        // The planner refuses a torn map, but a kill mid-write should leave the old one.
        crate::atomic::write(path, text.as_bytes())
    }

    /// The inputs whose summary format differs from this binary's: what a plan flags.
    pub fn stale_inputs(&self) -> Vec<String> {
        let now = crate::results::PARTIAL_VERSION as u64;
        self.inputs
            .iter()
            .filter(|i| i.format != now)
            .map(|i| {
                format!(
                    "results/{} (summary format {}, now {now})",
                    i.folder, i.format
                )
            })
            .collect()
    }

    pub fn fit_of(
        &self,
        model: ModelKind,
        observable: Observable,
        dim: u32,
        sheared: bool,
    ) -> Option<&Fit> {
        self.fits.iter().find(|f| {
            (f.model, f.observable, f.dim, f.sheared) == (model, observable, dim, sheared)
        })
    }

    /// The systematic of `model` on `observable` at one gas.
    pub fn predict(&self, model: ModelKind, observable: Observable, at: &Gas) -> Answer {
        let Gas {
            dim,
            sheared,
            alpha,
            phi,
            side,
        } = *at;
        let gas = if sheared { "sheared" } else { "cooling" };
        let Some(fit) = self.fit_of(model, observable, dim, sheared) else {
            let why = self
                .unfitted
                .iter()
                .find(|u| {
                    (u.model, u.observable, u.dim, u.sheared) == (model, observable, dim, sheared)
                })
                .map_or_else(
                    || "no study of the map compares it with MD there".to_string(),
                    |u| u.why.clone(),
                );
            return Answer::Unknown(format!(
                "the map has no fit of {}'s {} in the {gas} gas in d = {dim}: {why}",
                model.name(),
                observable.label()
            ));
        };
        let h = &fit.hull;
        let box_name = if sheared { "L/λ" } else { "L/L_c" };
        let outside = |name: &str, v: f64, r: [f64; 2], slack: f64, digits: usize| {
            (v < r[0] * (1.0 - slack) - 1e-12 || v > r[1] * (1.0 + slack) + 1e-12).then(|| {
                format!(
                    "{name} = {v:.digits$} is outside the map of {}'s {} (d = {dim}, {gas}), measured for {name} in {:.digits$}–{:.digits$}",
                    model.name(),
                    observable.label(),
                    r[0],
                    r[1]
                )
            })
        };
        // Below the measured φ and box the map reaches down to the dilute gas in a small
        // box: both terms a homogeneous model leaves out (the density correction, the long
        // waves) shrink there, and the form goes to its dilute limit with them.
        if let Some(w) = outside("α", alpha, h.alpha, 0.0, 2)
            .or_else(|| outside("φ", phi, [0.0, h.phi[1]], EDGE, 3))
            .or_else(|| outside(box_name, side, [0.0, h.side[1]], EDGE, 1))
        {
            return Answer::Unknown(w);
        }
        let mut below = Vec::new();
        if phi < h.phi[0] * (1.0 - EDGE) {
            below.push(format!("φ = {phi:.3} below the {:.3} measured", h.phi[0]));
        }
        if side < h.side[0] * (1.0 - EDGE) {
            below.push(format!(
                "{box_name} = {side:.1} below the {:.1} measured",
                h.side[0]
            ));
        }
        let f: Vec<f64> = fit
            .terms
            .iter()
            .map(|t| t.eval(1.0 - alpha, phi, side))
            .collect();
        let bias: f64 = f.iter().zip(&fit.coefficients).map(|(a, b)| a * b).sum();
        let error = (quad(&f, &fit.covariance) + fit.misfit * fit.misfit).sqrt();
        let mut folders: Vec<&str> = Vec::new();
        for &i in &fit.points {
            for s in &self.points[i].sources {
                if !folders.contains(&s.as_str()) {
                    folders.push(s);
                }
            }
        }
        let folders: Vec<String> = folders.iter().map(|f| format!("results/{f}")).collect();
        let mut source = format!(
            "map fit of {}'s {} (d = {dim}, {gas}; terms {}; {} points, misfit {:.1}%{}) from {}",
            model.name(),
            observable.label(),
            fit.terms
                .iter()
                .map(|t| t.label())
                .collect::<Vec<_>>()
                .join(", "),
            fit.points.len(),
            100.0 * fit.misfit,
            fit.loo.as_ref().map_or(String::new(), |l| format!(
                ", held-out z r.m.s. {:.2}",
                l.rms
            )),
            folders.join(", ")
        );
        if !below.is_empty() {
            source.push_str(&format!(
                "; toward the dilute gas in a small box ({}), where the density and box terms vanish",
                below.join(", ")
            ));
        }
        let stale = self.stale_inputs();
        if !stale.is_empty() {
            source.push_str(&format!("; flagged: fitted from {}", stale.join(", ")));
        }
        Answer::Known {
            bias,
            error,
            source,
        }
    }

    /// The fits and their leave-one-out check as a table.
    pub fn table(&self) -> String {
        let mut out = String::new();
        out.push_str(&format!(
            "model map (format {}): {} points from {}{}\n",
            self.format,
            self.points.len(),
            self.inputs
                .iter()
                .map(|i| format!("results/{}", i.folder))
                .collect::<Vec<_>>()
                .join(", "),
            if self.skipped.is_empty() {
                String::new()
            } else {
                format!(" (not yet run: {})", self.skipped.join(", "))
            }
        ));
        out.push_str("| model | observable | d | drive | points | form | misfit | χ²/dof (τ = 0) | held-out z r.m.s. | chance's 95% | largest |z| | α | φ | box |\n");
        out.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for f in &self.fits {
            let (rms, max) = f.loo.as_ref().map_or(("—".into(), "—".into()), |l| {
                (format!("{:.2}", l.rms), format!("{:.1}", l.max_abs))
            });
            let [lo, hi] = rms_by_chance(f.points.len());
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {:.2}% | {:.2} | {rms} | {lo:.2}–{hi:.2} | {max} | {}–{} | {:.3}–{:.3} | {:.2}–{:.2} {} |\n",
                f.model.name(),
                f.observable.label(),
                f.dim,
                if f.sheared { "sheared" } else { "cooling" },
                f.points.len(),
                f.form(),
                100.0 * f.misfit,
                f.chi2 / f.dof.max(1) as f64,
                f.hull.alpha[0],
                f.hull.alpha[1],
                f.hull.phi[0],
                f.hull.phi[1],
                f.hull.side[0],
                f.hull.side[1],
                if f.sheared { "L/λ" } else { "L/L_c" },
            ));
        }
        for u in &self.unfitted {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | not fitted: {} | | | | | | | | |\n",
                u.model.name(),
                u.observable.label(),
                u.dim,
                if u.sheared { "sheared" } else { "cooling" },
                u.points.len(),
                u.why
            ));
        }
        for (label, keep) in [
            ("all fits", None),
            ("sheared fits", Some(true)),
            ("cooling fits", Some(false)),
        ] {
            let z: Vec<f64> = self
                .fits
                .iter()
                .filter(|f| keep.is_none_or(|k| f.sheared == k))
                .filter_map(|f| f.loo.as_ref())
                .flat_map(|l| l.z.iter().copied())
                .collect();
            if z.is_empty() {
                continue;
            }
            let rms = (z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64).sqrt();
            let out2 = z.iter().filter(|z| z.abs() > 2.0).count();
            let [lo, hi] = rms_by_chance(z.len());
            out.push_str(&format!(
                "{label}: {} held-out points, z r.m.s. {rms:.2} (chance's 95%: {lo:.2}–{hi:.2}), {out2} beyond 2 (chance: {:.1})\n",
                z.len(),
                0.0455 * z.len() as f64
            ));
        }
        out
    }
}

/// The range that the r.m.s. of n independent unit normals falls in 95 times in 100:
/// √(χ²_n/n) at its 2.5% and 97.5% points (Wilson–Hilferty's cube, within 3% of the exact
/// quantile from n = 5): what a fit's held-out z r.m.s. is read against, since with 6
/// points 0.8–1.3 is a narrower band than chance keeps.
pub fn rms_by_chance(n: usize) -> [f64; 2] {
    let n = n.max(1) as f64;
    let c = 2.0 / (9.0 * n);
    [-1.959_964, 1.959_964].map(|z: f64| (1.0 - c + z * c.sqrt()).max(0.0).powi(3).sqrt())
}

impl Fit {
    /// "b = −0.15 x + 0.9 xφ" with each coefficient's error.
    pub fn form(&self) -> String {
        let v: Vec<String> = self
            .terms
            .iter()
            .enumerate()
            .map(|(j, t)| {
                format!(
                    "{:+.3}({:.3}) {}",
                    self.coefficients[j],
                    self.covariance[j][j].sqrt(),
                    t.label()
                )
            })
            .collect();
        format!("b = {}", v.join(" "))
    }
}

/// The path the planner reads: `USF_MODEL_MAP`, else [`DEFAULT_PATH`].
pub fn path() -> PathBuf {
    std::env::var_os("USF_MODEL_MAP").map_or_else(|| PathBuf::from(DEFAULT_PATH), PathBuf::from)
}

/// The map the planner uses, read once per process; the error is the one line of
/// [`ModelMap::load`].
pub fn global() -> std::result::Result<&'static ModelMap, String> {
    static MAP: OnceLock<std::result::Result<ModelMap, String>> = OnceLock::new();
    MAP.get_or_init(|| ModelMap::load(&path()).map_err(|e| format!("{e:#}")))
        .as_ref()
        .map_err(|e| e.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gas(alpha: f64, phi: f64) -> Gas {
        Gas {
            dim: 2,
            sheared: true,
            alpha,
            phi,
            side: 5.0,
        }
    }

    fn normal(rng: &mut crate::rng::TrajectoryRng) -> f64 {
        use rand_distr::{Distribution, StandardNormal};
        StandardNormal.sample(rng)
    }

    fn point(alpha: f64, phi: f64, side: f64, bias: f64, error: f64) -> Point {
        Point {
            model: ModelKind::Dsmc,
            observable: Observable::NEps2,
            dim: 2,
            sheared: true,
            particles: 1000,
            density: 0.02,
            alpha,
            phi,
            side,
            bias,
            error,
            sources: vec!["test".into()],
        }
    }

    /// Points drawn from a known form with their own Gaussian errors: the fit's prediction
    /// covers the truth within its predictive error across the measured range, and the
    /// held-out z have an r.m.s. near 1.
    #[test]
    fn a_known_form_is_recovered_and_its_errors_are_honest() {
        let mut rng = crate::rng::seeded(7);
        let truth = |x: f64, phi: f64| -0.12 * x + 1.5 * x * phi;
        let mut pts = Vec::new();
        for &a in &[0.6, 0.7, 0.8, 0.9, 0.95] {
            for &phi in &[0.01, 0.05, 0.1, 0.15] {
                let e = 0.012;
                let b = truth(1.0 - a, phi) + e * normal(&mut rng);
                pts.push(point(a, phi, 5.0, b, e));
            }
        }
        let (fits, unfitted) = fit_all(&pts);
        assert!(unfitted.is_empty());
        let f = &fits[0];
        println!(
            "{} τ = {:.4}, loo {:?}",
            f.form(),
            f.misfit,
            f.loo.as_ref().map(|l| l.rms)
        );
        let map = ModelMap {
            format: FORMAT,
            command: COMMAND.into(),
            code: String::new(),
            summary_format: crate::results::PARTIAL_VERSION as u64,
            inputs: Vec::new(),
            skipped: Vec::new(),
            points: pts.clone(),
            fits: fits.clone(),
            unfitted,
        };
        let mut worst: f64 = 0.0;
        for &a in &[0.62, 0.75, 0.85, 0.93] {
            for &phi in &[0.02, 0.08, 0.14] {
                let Answer::Known { bias, error, .. } =
                    map.predict(ModelKind::Dsmc, Observable::NEps2, &gas(a, phi))
                else {
                    panic!("({a}, {phi}) is inside the hull");
                };
                worst = worst.max((bias - truth(1.0 - a, phi)).abs() / error);
            }
        }
        println!("largest |prediction − truth| / predictive error: {worst:.2}");
        assert!(worst < 3.0, "{worst}");
        let rms = f.loo.as_ref().unwrap().rms;
        assert!((0.6..1.5).contains(&rms), "{rms}");
        // Outside the hull: unknown, naming the axis and the range.
        match map.predict(ModelKind::Dsmc, Observable::NEps2, &gas(0.5, 0.05)) {
            Answer::Unknown(w) => assert!(w.contains("measured for α in 0.60–0.95"), "{w}"),
            other => panic!("{other:?}"),
        }
    }

    /// Scatter beyond the points' errors is found as misfit, so the predictive error covers
    /// it: a form that is wrong stays honest.
    #[test]
    fn the_chance_range_of_a_z_rms_is_the_chi_distributions() {
        // √(χ²_n/n) at 2.5% and 97.5%, from the exact quantiles of χ² (n = 6: 1.2373 and
        // 14.449; n = 50: 32.357 and 71.420).
        for (n, lo, hi) in [(6, 1.2373, 14.449), (50, 32.357, 71.420)] {
            let [a, b] = rms_by_chance(n);
            let exact = [(lo / n as f64).sqrt(), (hi / n as f64).sqrt()];
            println!(
                "n = {n}: {a:.4}–{b:.4} against {:.4}–{:.4}",
                exact[0], exact[1]
            );
            assert!((a / exact[0] - 1.0).abs() < 0.03 && (b / exact[1] - 1.0).abs() < 0.03);
        }
    }

    #[test]
    fn scatter_beyond_the_errors_becomes_misfit() {
        let mut rng = crate::rng::seeded(11);
        let mut pts = Vec::new();
        for k in 0..24 {
            let a = 0.6 + 0.015 * k as f64;
            let b = -0.1 * (1.0 - a) + 0.03 * normal(&mut rng) + 0.005 * normal(&mut rng);
            pts.push(point(a, 0.02, 5.0, b, 0.005));
        }
        let (fits, _) = fit_all(&pts);
        let f = &fits[0];
        println!("{} τ = {:.4}", f.form(), f.misfit);
        assert!((0.015..0.05).contains(&f.misfit), "{}", f.misfit);
        let rms = f.loo.as_ref().unwrap().rms;
        assert!((0.6..1.5).contains(&rms), "{rms}");
    }
}
