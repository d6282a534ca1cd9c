//! Estimators of the energy fluctuations from many trajectories, with honest error bars.
//!
//! - [`SeriesStats`]: sufficient statistics of one trajectory's (or block's) energy samples,
//!   accumulated in one pass: moments and lagged products, all relative to a fixed reference
//!   energy so that nothing cancels catastrophically. Merging is concatenation, and every
//!   reduction runs in unit order, so results never depend on scheduling.
//! - [`Ensemble`]: ε = E/⟨E⟩ − 1 with ⟨E⟩ the ensemble mean; N⟨ε²⟩, skewness, kurtosis,
//!   C*(s) = ⟨ε(s)ε(0)⟩/⟨ε²⟩, each with a jackknife error over units (trajectories or blocks).
//! - [`fit_decay`]: the decay rate γ of C*(s) by weighted least squares of ln C* (faer),
//!   on a window between the short-time rounded top and the noise floor.

use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use serde::{Deserialize, Serialize};

/// One-pass statistics of an equally spaced series of energies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SeriesStats {
    /// The reference subtracted from every sample (the same for all units of a scene).
    pub reference: f64,
    pub count: u64,
    /// Σ x^p for p = 1..4, x = E − reference.
    pub power_sums: [f64; 4],
    /// Σ_t x_t x_{t+k} for k = 0..lags.
    pub lag_products: Vec<f64>,
    /// The first `lags` values of x (to correct lagged sums for the mean).
    pub head: Vec<f64>,
    /// The last `lags` values of x, oldest first, once complete.
    pub tail: Vec<f64>,
    #[serde(skip)]
    ring: Vec<f64>,
}

impl SeriesStats {
    pub fn new(reference: f64, lags: usize) -> SeriesStats {
        SeriesStats {
            reference,
            count: 0,
            power_sums: [0.0; 4],
            lag_products: vec![0.0; lags + 1],
            head: Vec::with_capacity(lags),
            tail: Vec::new(),
            ring: vec![0.0; lags + 1],
        }
    }

    pub fn lags(&self) -> usize {
        self.lag_products.len() - 1
    }

    /// Adds the next sample of the series.
    pub fn push(&mut self, energy: f64) {
        let x = energy - self.reference;
        let x2 = x * x;
        self.power_sums[0] += x;
        self.power_sums[1] += x2;
        self.power_sums[2] += x2 * x;
        self.power_sums[3] += x2 * x2;
        let len = self.ring.len();
        let n = self.count as usize;
        self.ring[n % len] = x;
        let reach = n.min(len - 1);
        for k in 0..=reach {
            self.lag_products[k] += x * self.ring[(n + len - k) % len];
        }
        if self.head.len() < self.lags() {
            self.head.push(x);
        }
        self.count += 1;
    }

    /// Seals the series: keeps the last `lags` samples for the mean correction.
    pub fn finish(&mut self) {
        let len = self.ring.len();
        let n = self.count as usize;
        let keep = self.lags().min(n);
        self.tail = (n - keep..n).map(|t| self.ring[t % len]).collect();
    }

    /// The statistics of this series followed by `next`, exactly as if one series had been
    /// pushed: the lagged products across the seam come from this one's tail and the next
    /// one's head. Blocks of a trajectory so rejoined are the trajectory's own unit, which is
    /// how one pool of blocks gives both the batch-means and the per-trajectory error bars.
    /// `None` if the two disagree on the reference or the lags, or if either is unfinished.
    pub fn concat(&self, next: &SeriesStats) -> Option<SeriesStats> {
        let lags = self.lags();
        let finished = |u: &SeriesStats| u.tail.len() == lags.min(u.count as usize);
        if self.reference != next.reference
            || next.lags() != lags
            || !finished(self)
            || !finished(next)
        {
            return None;
        }
        let (na, nb) = (self.count as usize, next.count as usize);
        let mut lag_products: Vec<f64> = self
            .lag_products
            .iter()
            .zip(&next.lag_products)
            .map(|(a, b)| a + b)
            .collect();
        for (k, product) in lag_products.iter_mut().enumerate().skip(1) {
            // Pairs (n_a − j, k − j) across the seam, j = 1..k, both inside their series.
            for j in 1..=k.min(na) {
                if k - j < nb {
                    *product += self.tail[self.tail.len() - j] * next.head[k - j];
                }
            }
        }
        let mut head = self.head.clone();
        head.extend(next.head.iter().take(lags - head.len()));
        let keep = lags.min(na + nb);
        let from_self = keep.saturating_sub(next.tail.len());
        let mut tail: Vec<f64> = self.tail[self.tail.len() - from_self..].to_vec();
        tail.extend(&next.tail);
        let mut power_sums = self.power_sums;
        for (a, b) in power_sums.iter_mut().zip(next.power_sums) {
            *a += b;
        }
        Some(SeriesStats {
            reference: self.reference,
            count: self.count + next.count,
            power_sums,
            lag_products,
            head,
            tail,
            ring: Vec::new(),
        })
    }

    /// Σ_{t<n−k} x_t and Σ_{t≥k} x_t: the sums paired at lag k.
    fn paired_sums(&self, k: usize) -> (f64, f64) {
        let total = self.power_sums[0];
        let tail_k: f64 = self.tail.iter().rev().take(k).sum();
        let head_k: f64 = self.head.iter().take(k).sum();
        (total - tail_k, total - head_k)
    }
}

/// A series cut into consecutive blocks of `block_len` samples (the last takes the rest),
/// each its own unit: batch means, for scenes with too few trajectories for their spread
/// alone to give an error bar. Blocks should span many correlation times.
#[derive(Clone, Debug)]
pub struct BlockedSeries {
    block_len: u64,
    blocks_wanted: usize,
    done: Vec<SeriesStats>,
    current: SeriesStats,
}

impl BlockedSeries {
    pub fn new(reference: f64, lags: usize, blocks: usize, block_len: u64) -> BlockedSeries {
        BlockedSeries {
            block_len: block_len.max(1),
            blocks_wanted: blocks.max(1),
            done: Vec::new(),
            current: SeriesStats::new(reference, lags),
        }
    }

    pub fn push(&mut self, energy: f64) {
        if self.current.count == self.block_len && self.done.len() + 1 < self.blocks_wanted {
            let fresh = SeriesStats::new(self.current.reference, self.current.lags());
            let mut full = std::mem::replace(&mut self.current, fresh);
            full.finish();
            self.done.push(full);
        }
        self.current.push(energy);
    }

    /// The blocks, in order.
    pub fn finish(mut self) -> Vec<SeriesStats> {
        self.current.finish();
        self.done.push(self.current);
        self.done
    }
}

/// Totals over a set of units, from which every estimate is a smooth function.
#[derive(Clone, Debug, Default)]
struct Totals {
    count: f64,
    power_sums: [f64; 4],
    /// Per lag: (Σ products, Σ head, Σ tail, pairs).
    lags: Vec<[f64; 4]>,
}

impl Totals {
    fn of(unit: &SeriesStats, lags: usize) -> Totals {
        let n = unit.count as usize;
        let lags = (0..=lags)
            .map(|k| {
                if k >= n {
                    return [0.0; 4];
                }
                let (h, t) = unit.paired_sums(k);
                [unit.lag_products[k], h, t, (n - k) as f64]
            })
            .collect();
        Totals {
            count: unit.count as f64,
            power_sums: unit.power_sums,
            lags,
        }
    }

    fn add(&mut self, other: &Totals, sign: f64) {
        self.count += sign * other.count;
        for p in 0..4 {
            self.power_sums[p] += sign * other.power_sums[p];
        }
        if self.lags.is_empty() {
            self.lags = vec![[0.0; 4]; other.lags.len()];
        }
        for (a, b) in self.lags.iter_mut().zip(&other.lags) {
            for i in 0..4 {
                a[i] += sign * b[i];
            }
        }
    }

    /// Mean of x and central moments m2, m3, m4.
    fn moments(&self) -> (f64, [f64; 3]) {
        let n = self.count;
        let [s1, s2, s3, s4] = self.power_sums.map(|s| s / n);
        let m = s1;
        let m2 = s2 - m * m;
        let m3 = s3 - 3.0 * m * s2 + 2.0 * m.powi(3);
        let m4 = s4 - 4.0 * m * s3 + 6.0 * m * m * s2 - 3.0 * m.powi(4);
        (m, [m2, m3, m4])
    }

    /// Autocovariance of x at each lag, about the ensemble mean.
    fn autocovariance(&self) -> Vec<f64> {
        let (m, _) = self.moments();
        self.lags
            .iter()
            .map(|&[p, h, t, pairs]| {
                if pairs > 0.0 {
                    (p - m * (h + t) + m * m * pairs) / pairs
                } else {
                    f64::NAN
                }
            })
            .collect()
    }

    fn estimate(&self, reference: f64, particles: f64) -> Point {
        let (m, [m2, m3, m4]) = self.moments();
        let mean = reference + m;
        let cov = self.autocovariance();
        Point {
            mean_energy: mean,
            n_eps2: particles * m2 / (mean * mean),
            skewness: m3 / m2.powf(1.5),
            excess_kurtosis: m4 / (m2 * m2) - 3.0,
            correlation: cov.iter().map(|c| c / cov[0]).collect(),
        }
    }
}

/// The estimates that one set of totals gives.
#[derive(Clone, Debug)]
struct Point {
    mean_energy: f64,
    n_eps2: f64,
    skewness: f64,
    excess_kurtosis: f64,
    correlation: Vec<f64>,
}

/// A value with its standard error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    pub value: f64,
    pub error: f64,
}

impl Estimate {
    /// How many standard errors `value` lies from `other`.
    pub fn sigmas_from(&self, other: f64) -> f64 {
        (self.value - other).abs() / self.error
    }
}

/// Ensemble estimates with jackknife errors over units.
#[derive(Clone, Debug)]
pub struct Ensemble {
    pub units: usize,
    pub samples: u64,
    /// Sample interval in the time unit of the lags (the paper's s for the fit).
    pub interval: f64,
    pub mean_energy: Estimate,
    pub n_eps2: Estimate,
    pub skewness: Estimate,
    pub excess_kurtosis: Estimate,
    /// C*(k · interval) for k = 0..lags, bias-corrected.
    pub correlation: Vec<Estimate>,
    /// C* of all units before the bias correction, and leave-one-out, kept to propagate
    /// errors (and the bias correction) through the fit.
    full_correlation: Vec<f64>,
    jackknife_correlation: Vec<Vec<f64>>,
    jackknife_n_eps2: Vec<f64>,
}

/// Why an ensemble estimate cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    #[error("need at least {need} units (trajectories or blocks) for error bars, got {got}")]
    TooFewUnits { need: usize, got: usize },
    #[error("units disagree on the reference energy or the number of lags")]
    Inconsistent,
    #[error("the energy does not fluctuate (zero variance): nothing to estimate")]
    NoFluctuations,
    #[error("no usable fit window: C*(s) {0}")]
    NoWindow(String),
    #[error("the least-squares fit failed: {0}")]
    Fit(String),
}

impl Ensemble {
    /// Combines units in the order given; `particles` turns ⟨ε²⟩ into N⟨ε²⟩.
    pub fn new(
        units: &[SeriesStats],
        particles: u64,
        interval: f64,
    ) -> Result<Ensemble, StatsError> {
        if units.len() < 2 {
            return Err(StatsError::TooFewUnits {
                need: 2,
                got: units.len(),
            });
        }
        let (reference, lags) = (units[0].reference, units[0].lags());
        if units
            .iter()
            .any(|u| u.reference != reference || u.lags() != lags)
        {
            return Err(StatsError::Inconsistent);
        }
        let each: Vec<Totals> = units.iter().map(|u| Totals::of(u, lags)).collect();
        let mut total = Totals::default();
        for t in &each {
            total.add(t, 1.0);
        }
        if total.moments().1[0] <= 0.0 {
            return Err(StatsError::NoFluctuations);
        }
        let n = particles as f64;
        let full = total.estimate(reference, n);
        let leave_out: Vec<Point> = each
            .iter()
            .map(|t| {
                let mut rest = total.clone();
                rest.add(t, -1.0);
                rest.estimate(reference, n)
            })
            .collect();
        // Bias-corrected: every estimate here is a smooth function of means whose leading
        // bias is O(1/units) (the ensemble mean subtracted from the samples lowers ⟨ε²⟩ and
        // the tail of C* by the variance of that mean); the jackknife removes that term.
        let jack = |f: &dyn Fn(&Point) -> f64, value: f64| {
            let vals: Vec<f64> = leave_out.iter().map(f).collect();
            jackknife_of(value, &vals)
        };
        let correlation = (0..=lags)
            .map(|k| jack(&|p: &Point| p.correlation[k], full.correlation[k]))
            .collect();
        Ok(Ensemble {
            units: units.len(),
            samples: units.iter().map(|u| u.count).sum(),
            interval,
            mean_energy: jack(&|p| p.mean_energy, full.mean_energy),
            n_eps2: jack(&|p| p.n_eps2, full.n_eps2),
            skewness: jack(&|p| p.skewness, full.skewness),
            excess_kurtosis: jack(&|p| p.excess_kurtosis, full.excess_kurtosis),
            correlation,
            full_correlation: full.correlation,
            jackknife_n_eps2: leave_out.iter().map(|p| p.n_eps2).collect(),
            jackknife_correlation: leave_out.into_iter().map(|p| p.correlation).collect(),
        })
    }
}

/// A correlation function as the decay fit reads it: the bias-corrected estimates, the
/// value of all units and each leave-one-out value, on lags `interval` apart.
#[derive(Clone, Copy, Debug)]
pub struct CorrelationView<'a> {
    pub interval: f64,
    pub correlation: &'a [Estimate],
    pub full: &'a [f64],
    pub jackknife: &'a [Vec<f64>],
}

impl Ensemble {
    pub fn view(&self) -> CorrelationView<'_> {
        CorrelationView {
            interval: self.interval,
            correlation: &self.correlation,
            full: &self.full_correlation,
            jackknife: &self.jackknife_correlation,
        }
    }

    /// N⟨ε²⟩ of every unit left out in turn, in unit order: the values its jackknife error
    /// comes from (`usf refit --units` shows which unit sets it).
    pub fn leave_one_out_n_eps2(&self) -> &[f64] {
        &self.jackknife_n_eps2
    }
}

/// Where to fit, in units of the correlation time 1/γ_p that the caller expects (the theory's
/// rate of the scene). The window is fixed before the data are looked at, except for its
/// end, which stops short of the noise floor.
///
/// Why a prior scale and not the data's own C*: a window whose end is found point by point
/// on the noisy C* (stop where C* falls below a level or its relative error exceeds one)
/// selects on the noise — a stretch that fluctuates upward lengthens the window and flattens
/// the fit, and on 41 seeds of an exact Langevin scene that bias reached −0.45σ on average
/// and −3σ on the seeds with long windows. A window set by 1/γ_p depends on no fluctuation,
/// and the noise floor is judged on the jackknife error against the *smooth* curve
/// C*(s_start) e^{−γ_p (s − s_start)}, not against the measured value. The prior sets only
/// where to look: if the fitted rate is more than `recentre` and 3 error bars away from it
/// (a theory far off), the window is recentred once on the fitted rate, and the fit says so.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowRule {
    /// The window starts at s = fast_clear/(κ_p − γ_p), where the fast mode that rounds the
    /// top (rate κ_p, the pressure tensor's relaxation) has fallen to e^{−fast_clear} of the
    /// slow one. On the exact Langevin C*, a window [1.5, 4]/γ_p biases γ by −1.5% at
    /// α = 0.6 (half the error bar of a long run); this start with fast_clear = 3 by −0.9% at
    /// most for α ≥ 0.5 (−0.5% at 0.8, < 0.05% from 0.9 up). fast_clear = 4 cuts that to
    /// −0.3% but starts so late at α ≤ 0.7 (2/γ_p) that the error bar doubles;
    pub fast_clear: f64,
    /// ... but not before s = start/γ_p (C* ≈ e^{−start}): near α = 1 the modes are far
    /// apart, and the earliest lags carry little information on γ.
    pub start: f64,
    /// ... and spans `span`/γ_p,
    pub span: f64,
    /// ... or earlier, before the first lag whose jackknife error exceeds this fraction of
    /// the smooth curve (the noise floor).
    pub max_relative_error: f64,
    /// Relative distance between the fitted and the prior rate beyond which the window is
    /// recentred on the fitted rate.
    pub recentre: f64,
}

impl WindowRule {
    /// The nominal window [s_start, s_end] for the `expected` rates (before the noise floor
    /// may end it early).
    pub fn place(&self, expected: ExpectedRates) -> [f64; 2] {
        let scale = expected.slow;
        let start = match expected.fast {
            Some(fast) if fast > scale => {
                (self.start / scale).max(self.fast_clear / (fast - scale))
            }
            _ => self.start / scale,
        };
        [start, start + self.span / scale]
    }
}

impl Default for WindowRule {
    fn default() -> Self {
        WindowRule {
            start: 0.5,
            fast_clear: 3.0,
            span: 2.5,
            max_relative_error: 0.25,
            recentre: 0.3,
        }
    }
}

/// The decay rate of C*(s) and how it was obtained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecayFit {
    /// γ with its jackknife error; the value is jackknife bias-corrected (the subtraction of
    /// the ensemble mean lowers the tail of C* by O(1/(γ M T)) with M units of length T).
    pub rate: Estimate,
    /// The correlation time τ = 1/γ, jackknifed from the same leave-one-out fits; `None`
    /// where a fit gave γ ≤ 0. Its symmetric error bar is the one that covers, so the
    /// interval of γ is the image of τ ± σ_τ (see `rate_interval`): the jackknife error of γ
    /// grows faster than γ itself (as γ^1.1–1.8 over 400 seeds of exact Langevin scenes: a
    /// fit whose tail fluctuates low gets both a larger γ and larger relative errors of
    /// ln C* there), so γ̂ ± σ_γ is too short on the low side and z = (γ̂ − γ)/σ_γ has a
    /// negative mean of about the relative error (−0.26 at α = 0.6, −0.34 with 24
    /// trajectories of 14 correlation times). On the scale of τ the error bar no longer
    /// follows the fluctuation: over 13 cases of 400 seeds the z means of τ are −0.13 to
    /// +0.11 and |z| ≤ 3.6 but for one seed at 4.1 (`results/coverage.txt`). ln γ, the other
    /// candidate, only halves the bias (z means −0.05 to −0.22 on the same seeds, −0.20 at
    /// α = 0.6).
    #[serde(default)]
    pub time: Option<Estimate>,
    /// [s_start, s_end] of the window, in the unit of the sample interval.
    pub window: [f64; 2],
    pub points: usize,
    /// The scale 1/γ_p the window was set from.
    pub scale_rate: f64,
    /// The window was recentred on the fitted rate (the prior was far off).
    pub recentred: bool,
    /// The window ended before its full span, at the noise floor.
    pub noise_limited: bool,
    /// χ² per degree of freedom of the weighted fit. It *ignores* the correlations between
    /// lags (neighbouring lags are almost fully correlated), so it is a guide to the shape,
    /// not a test: values far below 1 are the rule. A χ² with the jackknife covariance of
    /// ln C* on thinned lags was tried and rejected (it refused a quarter of the fits of
    /// exact single-exponential data at 40 × 400 correlation times); the error bar of γ
    /// itself comes from the jackknife, which needs no such model.
    pub chi2_per_dof: f64,
    /// The test that does account for the correlations between lags: the curvature κ of
    /// ln C*(s) = c − γ (s − s̄) + κ (s − s̄)² over the window, in units of γ², with its
    /// jackknife error over units (which carries the lags' covariance). A single
    /// exponential has κ = 0; a fast mode left at the window's start makes κ > 0, a noise
    /// floor or a drift in the tail makes it either sign. `None` with fewer than 4 points.
    pub curvature: Option<Estimate>,
    /// The same window fitted by Gauss–Newton on C* itself (not its logarithm), with its
    /// jackknife error, bias-corrected likewise; `None` if it did not converge.
    pub nonlinear: Option<Estimate>,
    /// γ of every unit left out in turn (same window and weights), in unit order: the values
    /// `rate` is jackknifed from. Not written to summaries.
    #[serde(skip)]
    pub leave_one_out: Vec<f64>,
}

impl DecayFit {
    /// The 1σ interval of γ: the image [1/(τ + σ_τ), 1/(τ − σ_τ)] of the correlation time's
    /// (see `time`), with an open upper end (∞) where τ − σ_τ ≤ 0; `None` without a τ.
    pub fn rate_interval(&self) -> Option<[f64; 2]> {
        let t = self.time?;
        let hi = if t.value > t.error {
            1.0 / (t.value - t.error)
        } else {
            f64::INFINITY
        };
        Some([1.0 / (t.value + t.error), hi])
    }
}

/// The rates the theory expects for C*(s): the slow γ_p that is measured, and the fast κ_p
/// that rounds the top (`None` where no such mode is known).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExpectedRates {
    pub slow: f64,
    pub fast: Option<f64>,
}

/// The decay rate γ of C*(s) by weighted least squares of ln C*(s) = c − γ s (faer) on the
/// window that `rule` places for the `expected` rates; errors by jackknife over units.
///
/// Candidates measured against each other on exact Langevin scenes (400 seeds per case,
/// `tests/coverage.rs`): Gauss–Newton on C* over the same window gives z means within 0.05
/// of this fit's, never consistently better; a free two-exponential fit from s = 0
/// (Levenberg–Marquardt on A e^{−γs} + (1 − A) e^{−κs}) failed to converge for 75% of the
/// seeds at α = 0.95 with 24 trajectories of 14 correlation times, and for all at α = 0.6,
/// where the two modes are close. So the log-linear fit is the value, Gauss–Newton its check.
pub fn fit_decay(
    ens: &Ensemble,
    rule: WindowRule,
    expected: ExpectedRates,
) -> Result<DecayFit, StatsError> {
    fit_correlation(ens.view(), rule, expected)
}

/// [`fit_decay`] on any correlation function with its leave-one-out values (the energy's,
/// or the transverse velocity mode's of `results::transverse`).
pub fn fit_correlation(
    ens: CorrelationView,
    rule: WindowRule,
    expected: ExpectedRates,
) -> Result<DecayFit, StatsError> {
    if !(expected.slow.is_finite() && expected.slow > 0.0) {
        return Err(StatsError::NoWindow(format!(
            "needs a positive expected rate to place the window, got {}",
            expected.slow
        )));
    }
    let fit = fit_window(ens, rule, expected)?;
    // Recentre only where the data show the theory off, beyond noise: a recentring on a
    // 2σ fluctuation would make the window follow the noise again.
    let off = fit.rate.value / expected.slow - 1.0;
    let significant = (fit.rate.value - expected.slow).abs() > 3.0 * fit.rate.error;
    if off.abs() <= rule.recentre
        || !significant
        || fit.rate.value.is_nan()
        || fit.rate.value <= 0.0
    {
        return Ok(fit);
    }
    let recentred = ExpectedRates {
        slow: fit.rate.value,
        ..expected
    };
    let mut again = fit_window(ens, rule, recentred)?;
    again.recentred = true;
    Ok(again)
}

/// Value, bias-corrected value and error of a statistic from its full-sample value and its
/// leave-one-out values.
pub fn jackknife_of(full: f64, loo: &[f64]) -> Estimate {
    let m = loo.len() as f64;
    let mean = loo.iter().sum::<f64>() / m;
    let var = (m - 1.0) / m * loo.iter().map(|r| (r - mean).powi(2)).sum::<f64>();
    Estimate {
        value: m * full - (m - 1.0) * mean,
        error: var.sqrt(),
    }
}

fn fit_window(
    ens: CorrelationView,
    rule: WindowRule,
    expected: ExpectedRates,
) -> Result<DecayFit, StatsError> {
    let c = ens.correlation;
    let dt = ens.interval;
    let last = c.len() - 1;
    let scale = expected.slow;
    let [s_start, s_end] = rule.place(expected);
    let start = (s_start / dt).ceil() as usize;
    let nominal_end = ((s_end / dt).floor() as usize).min(last);
    if start + 2 > nominal_end {
        let why = if (s_end / dt).floor() as usize <= last {
            format!("it holds fewer than 3 lags at the sample interval {dt:.4}: sample more often")
        } else {
            format!(
                "the lags end at s = {:.3} with sample interval {dt:.4}: raise max_lag or sample more often",
                last as f64 * dt
            )
        };
        return Err(StatsError::NoWindow(format!(
            "is needed from s = {s_start:.3} to {s_end:.3} (for an expected rate {scale:.4}), but {why}"
        )));
    }
    let top = c[start].value;
    if top.is_nan() || top <= 0.0 {
        return Err(StatsError::NoWindow(format!(
            "is not positive at the window's start s = {:.3}: far too noisy",
            start as f64 * dt
        )));
    }
    let smooth = |k: usize| top * (-scale * (k - start) as f64 * dt).exp();
    // The logarithm needs C* > 0 in every leave-one-out sample too: with many short units
    // one unit can hold C* up by more than its jackknife error, and a fit that reached that
    // lag failed outright (1 seed in 400 of 200 trajectories of 12 correlation times).
    let positive = |k: usize| ens.full[k] > 0.0 && ens.jackknife.iter().all(|jc| jc[k] > 0.0);
    let mut end = start;
    while end < nominal_end {
        let e = c[end + 1];
        if e.value <= 0.0
            || e.error > rule.max_relative_error * smooth(end + 1)
            || !positive(end + 1)
        {
            break;
        }
        end += 1;
    }
    let points = end - start + 1;
    if points < 3 {
        return Err(StatsError::NoWindow(format!(
            "has only {points} points above the noise floor from s = {:.3}: measure longer or more trajectories",
            start as f64 * dt
        )));
    }
    let s: Vec<f64> = (start..=end).map(|k| k as f64 * dt).collect();
    // σ(ln C*) = σ(C*)/C*, with the smooth curve for C*: weights from the measured C* would
    // favour points that fluctuate upwards.
    let weights: Vec<f64> = (start..=end)
        .map(|k| smooth(k) / c[k].error.max(1e-300))
        .collect();
    let a = Mat::from_fn(points, 2, |i, j| {
        weights[i] * if j == 0 { 1.0 } else { -s[i] }
    });
    let qr = a.qr();
    let solve = |corr: &dyn Fn(usize) -> f64| -> Result<(f64, f64), StatsError> {
        let x = qr.solve_lstsq(&weighted_log(corr, start, &weights));
        let (c0, gamma) = (x[(0, 0)], x[(1, 0)]);
        if !(gamma.is_finite() && c0.is_finite()) {
            return Err(StatsError::Fit(
                "non-finite solution (a non-positive C* in the window of a leave-one-out sample: too few or too short units)".into(),
            ));
        }
        Ok((gamma, c0))
    };
    let full = &ens.full;
    let (gamma, c0) = solve(&|k| full[k])?;
    let chi2 = (0..points)
        .map(|i| (weights[i] * (full[start + i].ln() - (c0 - gamma * s[i]))).powi(2))
        .sum::<f64>();
    let mut loo = Vec::with_capacity(ens.jackknife.len());
    for jc in ens.jackknife {
        loo.push(solve(&|k| jc[k])?.0);
    }
    let rate = jackknife_of(gamma, &loo);
    let time = (gamma > 0.0 && loo.iter().all(|&g| g > 0.0)).then(|| {
        let inverse: Vec<f64> = loo.iter().map(|g| 1.0 / g).collect();
        jackknife_of(1.0 / gamma, &inverse)
    });
    let curvature = curvature(ens, &s, &weights, start, gamma);
    let sigma: Vec<f64> = (start..=end).map(|k| c[k].error.max(1e-300)).collect();
    let nonlinear = (|| {
        let gn = |corr: &dyn Fn(usize) -> f64| {
            let y: Vec<f64> = (start..=end).map(corr).collect();
            gauss_newton(&s, &y, &sigma, (c0.exp(), gamma))
        };
        let value = gn(&|k| full[k])?;
        let loo: Vec<f64> = ens
            .jackknife
            .iter()
            .map(|jc| gn(&|k| jc[k]))
            .collect::<Option<_>>()?;
        Some(jackknife_of(value, &loo))
    })();
    Ok(DecayFit {
        rate,
        time,
        window: [s[0], s[points - 1]],
        points,
        scale_rate: scale,
        recentred: false,
        noise_limited: end < nominal_end,
        chi2_per_dof: chi2 / (points as f64 - 2.0),
        curvature,
        nonlinear,
        leave_one_out: loo,
    })
}

/// The right-hand side of the weighted log-linear fits: w_i ln C*(start + i), NaN where C*
/// is not positive (the fit then fails, as it must).
fn weighted_log(corr: &dyn Fn(usize) -> f64, start: usize, weights: &[f64]) -> Mat<f64> {
    Mat::from_fn(weights.len(), 1, |i, _| {
        let v = corr(start + i);
        weights[i] * if v > 0.0 { v.ln() } else { f64::NAN }
    })
}

/// κ/γ² of the weighted quadratic fit of ln C* over the window (see `DecayFit::curvature`),
/// jackknifed over units; `None` with fewer than 4 points or a non-positive C* in a sample.
fn curvature(
    ens: CorrelationView,
    s: &[f64],
    weights: &[f64],
    start: usize,
    gamma: f64,
) -> Option<Estimate> {
    let points = s.len();
    if points < 4 || gamma.is_nan() || gamma <= 0.0 {
        return None;
    }
    let mid = s.iter().sum::<f64>() / points as f64;
    let a = Mat::from_fn(points, 3, |i, j| {
        let u = s[i] - mid;
        weights[i] * [1.0, -u, u * u][j]
    });
    let qr = a.qr();
    let kappa = |corr: &dyn Fn(usize) -> f64| -> Option<f64> {
        let x = qr.solve_lstsq(&weighted_log(corr, start, weights));
        let k = x[(2, 0)] / (gamma * gamma);
        k.is_finite().then_some(k)
    };
    let full = kappa(&|k| ens.full[k])?;
    let loo: Vec<f64> = ens
        .jackknife
        .iter()
        .map(|jc| kappa(&|k| jc[k]))
        .collect::<Option<_>>()?;
    Some(jackknife_of(full, &loo))
}

/// Weighted least squares of y = A e^{−γ s} by Gauss–Newton steps (each a faer least-squares
/// solve of the linearized problem), from `start` = (A, γ); the converged γ.
fn gauss_newton(s: &[f64], y: &[f64], sigma: &[f64], start: (f64, f64)) -> Option<f64> {
    let (mut amp, mut gamma) = start;
    let n = s.len();
    for _ in 0..50 {
        let jac = Mat::from_fn(n, 2, |i, j| {
            let e = (-gamma * s[i]).exp() / sigma[i];
            if j == 0 { e } else { -amp * s[i] * e }
        });
        let res = Mat::from_fn(n, 1, |i, _| (y[i] - amp * (-gamma * s[i]).exp()) / sigma[i]);
        let step = jac.qr().solve_lstsq(&res);
        let (da, dg) = (step[(0, 0)], step[(1, 0)]);
        if !(da.is_finite() && dg.is_finite()) {
            return None;
        }
        amp += da;
        gamma += dg;
        if dg.abs() <= 1e-12 * gamma.abs().max(1e-12) {
            return (gamma.is_finite() && gamma > 0.0).then_some(gamma);
        }
    }
    None
}

// A trajectory's statistics in flight, saved exactly (`crate::state`): the ring of recent
// values that serde skips (a finished trajectory needs it no more) is part of it.
crate::state_struct!(SeriesStats {
    reference,
    count,
    power_sums,
    lag_products,
    head,
    tail,
    ring
});
crate::state_struct!(BlockedSeries {
    block_len,
    blocks_wanted,
    done,
    current
});
/// What the unit tests of the estimators share: an estimate that has a finite error bar and
/// lies within 3.5 of its σ from what it should be.
#[cfg(test)]
pub(crate) fn assert_within(e: &Estimate, want: f64, what: &str) {
    println!("{what}: {:.5} ± {:.5} (want {want:.5})", e.value, e.error);
    assert!(e.error > 0.0 && e.error.is_finite(), "{what}: no error bar");
    assert!(
        e.sigmas_from(want) < 3.5,
        "{what}: {} ± {} is {:.1}σ from {want}",
        e.value,
        e.error,
        e.sigmas_from(want)
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;
    use rand::RngExt;

    #[test]
    fn concatenated_blocks_are_the_whole_series() {
        let mut rng = seeded(11);
        let values: Vec<f64> = (0..400).map(|_| rng.random::<f64>() - 0.3).collect();
        let lags = 12;
        let whole = series(&values, lags);
        // Cuts inside, at and below the lag count: the seam's pairs reach across short blocks.
        for cuts in [
            vec![200],
            vec![5, 230],
            vec![12, 24, 31, 390],
            vec![1, 2, 3],
        ] {
            let mut bounds = vec![0];
            bounds.extend(&cuts);
            bounds.push(values.len());
            let blocks: Vec<SeriesStats> = bounds
                .windows(2)
                .map(|w| series(&values[w[0]..w[1]], lags))
                .collect();
            let joined = blocks[1..]
                .iter()
                .try_fold(blocks[0].clone(), |a, b| a.concat(b))
                .expect("blocks of one scene join");
            assert_eq!(joined.count, whole.count, "cuts {cuts:?}");
            assert_eq!(joined.head, whole.head, "cuts {cuts:?}");
            assert_eq!(joined.tail, whole.tail, "cuts {cuts:?}");
            for (a, b) in joined.lag_products.iter().zip(&whole.lag_products) {
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                    "cuts {cuts:?}: {a} vs {b}"
                );
            }
            for (a, b) in joined.power_sums.iter().zip(&whole.power_sums) {
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                    "cuts {cuts:?}: {a} vs {b}"
                );
            }
        }
        let mut other = series(&values[..50], lags);
        other.reference = 2.0;
        assert!(
            whole.concat(&other).is_none(),
            "another reference is refused"
        );
    }

    fn series(values: &[f64], lags: usize) -> SeriesStats {
        let mut s = SeriesStats::new(1.0, lags);
        for &v in values {
            s.push(v);
        }
        s.finish();
        s
    }

    #[test]
    fn lagged_sums_match_brute_force() {
        let mut rng = seeded(3);
        let x: Vec<f64> = (0..50).map(|_| 1.0 + rng.random::<f64>()).collect();
        let s = series(&x, 7);
        for k in 0..=7 {
            let brute: f64 = (0..x.len() - k)
                .map(|t| (x[t] - 1.0) * (x[t + k] - 1.0))
                .sum();
            assert!((s.lag_products[k] - brute).abs() < 1e-12);
            let (h, t) = s.paired_sums(k);
            let bh: f64 = x[..x.len() - k].iter().map(|v| v - 1.0).sum();
            let bt: f64 = x[k..].iter().map(|v| v - 1.0).sum();
            assert!((h - bh).abs() < 1e-12 && (t - bt).abs() < 1e-12);
        }
    }

    #[test]
    fn ensemble_of_iid_noise() {
        // White noise of variance v around E = 2: N⟨ε²⟩ = N v/4, C*(k>0) = 0.
        let mut rng = seeded(11);
        let v = 0.01f64;
        let units: Vec<SeriesStats> = (0..40)
            .map(|_| {
                let x: Vec<f64> = (0..2000)
                    .map(|_| 2.0 + v.sqrt() * (rng.random::<f64>() - 0.5) * 12f64.sqrt())
                    .collect();
                let mut s = SeriesStats::new(2.0, 5);
                x.iter().for_each(|&e| s.push(e));
                s.finish();
                s
            })
            .collect();
        let e = Ensemble::new(&units, 100, 1.0).unwrap();
        println!(
            "N<eps^2> = {:?} (exact 0.25), C*(1) = {:?}, kurtosis {:?} (exact -1.2)",
            e.n_eps2, e.correlation[1], e.excess_kurtosis
        );
        assert!(e.n_eps2.sigmas_from(0.25) < 3.0);
        assert!(e.correlation[1].sigmas_from(0.0) < 3.0);
        assert!(e.excess_kurtosis.sigmas_from(-1.2) < 3.0);
    }

    #[test]
    fn correlation_time_and_the_rate_interval() {
        // AR(1) with C*(k) = φ^k, γ = −ln φ per sample: 12 short units, so that the
        // relative error is large enough (≈ 10%) for the interval's asymmetry to show.
        let (phi, units) = (0.8f64, 12);
        let mut rng = seeded(5);
        let normal = |rng: &mut crate::rng::TrajectoryRng| {
            let (u, v): (f64, f64) = (rng.random(), rng.random());
            (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let all: Vec<SeriesStats> = (0..units)
            .map(|_| {
                let mut x = 0.0;
                let mut s = SeriesStats::new(10.0, 30);
                for _ in 0..600 {
                    x = phi * x + (1.0 - phi * phi).sqrt() * normal(&mut rng);
                    s.push(10.0 + 0.1 * x);
                }
                s.finish();
                s
            })
            .collect();
        let e = Ensemble::new(&all, 100, 1.0).unwrap();
        let gamma = -phi.ln();
        let expected = ExpectedRates {
            slow: gamma,
            fast: None,
        };
        let f = fit_decay(&e, WindowRule::default(), expected).unwrap();
        let t = f.time.expect("every γ positive");
        let [lo, hi] = f.rate_interval().unwrap();
        let r = f.rate.error / f.rate.value;
        println!(
            "γ = {:?} (exact {gamma:.4}), τ = {t:?}, interval [{lo:.4}, {hi:.4}], relative error {r:.3}",
            f.rate
        );
        // τ is jackknifed from the same fits as γ: 1/τ and γ differ only at second order
        // in the relative error, and so do the two error bars.
        assert!((t.value * f.rate.value - 1.0).abs() < 2.0 * r * r);
        assert!((t.error / t.value / r - 1.0).abs() < 2.0 * r);
        // The interval holds γ̂, reaches further up than down, and covers the exact rate.
        assert!(lo < f.rate.value && f.rate.value < hi);
        assert!(hi - f.rate.value > f.rate.value - lo);
        assert!(lo - 3.0 * (f.rate.value - lo) < gamma && gamma < hi + 3.0 * (hi - f.rate.value));
    }

    #[test]
    fn blocks_partition_the_series() {
        let mut b = BlockedSeries::new(1.0, 2, 3, 4);
        (0..14).for_each(|k| b.push(1.0 + k as f64));
        let blocks = b.finish();
        let counts: Vec<u64> = blocks.iter().map(|s| s.count).collect();
        assert_eq!(counts, vec![4, 4, 6]);
        assert_eq!(blocks[1].power_sums[0], 4.0 + 5.0 + 6.0 + 7.0);
    }

    #[test]
    fn too_few_units() {
        let s = series(&[1.0, 2.0], 1);
        assert!(matches!(
            Ensemble::new(&[s], 1, 1.0),
            Err(StatsError::TooFewUnits { .. })
        ));
    }
}
