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
    /// C*(k · interval) for k = 0..lags.
    pub correlation: Vec<Estimate>,
    /// Leave-one-out correlations, kept to propagate errors through the fit.
    jackknife_correlation: Vec<Vec<f64>>,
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
        let m = units.len() as f64;
        let jack = |f: &dyn Fn(&Point) -> f64, value: f64| {
            let vals: Vec<f64> = leave_out.iter().map(f).collect();
            let mean = vals.iter().sum::<f64>() / m;
            let var = (m - 1.0) / m * vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
            Estimate {
                value,
                error: var.sqrt(),
            }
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
            jackknife_correlation: leave_out.into_iter().map(|p| p.correlation).collect(),
        })
    }
}

/// Where to fit: between the rounded top and the noise floor.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowRule {
    /// The window starts at the first lag where C* falls below this (past the rounded top
    /// that the coloured noise causes; e^{−1.5} leaves < 1% of the fast part at α = 0.7).
    pub start_below: f64,
    /// ... and ends before C* falls below this,
    pub end_below: f64,
    /// ... or before the relative error of C* exceeds this (the noise floor).
    pub max_relative_error: f64,
}

impl Default for WindowRule {
    fn default() -> Self {
        WindowRule {
            start_below: (-1.5f64).exp(),
            end_below: (-4.0f64).exp(),
            max_relative_error: 0.2,
        }
    }
}

/// The decay rate of C*(s) and how it was obtained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecayFit {
    pub rate: Estimate,
    /// [s_start, s_end] of the window, in the unit of the sample interval.
    pub window: [f64; 2],
    pub points: usize,
    /// χ² per degree of freedom of the weighted fit (correlated points: only a guide).
    pub chi2_per_dof: f64,
    /// The same window fitted by Gauss–Newton on C* itself (not its logarithm), with its
    /// jackknife error; `None` if it did not converge.
    pub nonlinear: Option<Estimate>,
}

/// Weighted least squares of ln C*(s) = c − γ s on the window; error by jackknife.
pub fn fit_decay(ens: &Ensemble, rule: WindowRule) -> Result<DecayFit, StatsError> {
    let c = &ens.correlation;
    let start = c
        .iter()
        .position(|e| e.value < rule.start_below)
        .ok_or_else(|| {
            StatsError::NoWindow(format!(
                "never falls below {:.3}: measure longer lags",
                rule.start_below
            ))
        })?;
    let mut end = start;
    while end + 1 < c.len() {
        let e = c[end + 1];
        if e.value < rule.end_below || e.value <= 0.0 || e.error > rule.max_relative_error * e.value
        {
            break;
        }
        end += 1;
    }
    let points = end - start + 1;
    if points < 3 {
        return Err(StatsError::NoWindow(format!(
            "has only {points} usable points between {:.3} and the noise floor",
            rule.start_below
        )));
    }
    let s: Vec<f64> = (start..=end).map(|k| k as f64 * ens.interval).collect();
    let solve_with =
        |weights: &[f64], corr: &dyn Fn(usize) -> f64| -> Result<(f64, f64, f64), StatsError> {
            let a = Mat::from_fn(points, 2, |i, j| {
                weights[i] * if j == 0 { 1.0 } else { -s[i] }
            });
            let b = Mat::from_fn(points, 1, |i, _| {
                let v = corr(start + i);
                weights[i] * if v > 0.0 { v.ln() } else { f64::NAN }
            });
            let x = a.qr().solve_lstsq(&b);
            let (c0, gamma) = (x[(0, 0)], x[(1, 0)]);
            if !(gamma.is_finite() && c0.is_finite()) {
                return Err(StatsError::Fit(
                    "non-finite solution (a non-positive C* in the window)".into(),
                ));
            }
            let chi2 = (0..points)
                .map(|i| (b[(i, 0)] - weights[i] * (c0 - gamma * s[i])).powi(2))
                .sum::<f64>();
            Ok((gamma, c0, chi2))
        };
    // σ(ln C*) = σ(C*)/C*. Weights built from the measured C* favour points that fluctuate
    // upwards and flatten the fit; so a first unweighted pass gives a smooth C*, and the
    // weights use it instead.
    let (gamma0, c00, _) = solve_with(&vec![1.0; points], &|k| c[k].value)?;
    let weights: Vec<f64> = (0..points)
        .map(|i| (c00 - gamma0 * s[i]).exp() / c[start + i].error.max(1e-300))
        .collect();
    let solve = |corr: &dyn Fn(usize) -> f64| solve_with(&weights, corr).map(|(g, _, x)| (g, x));
    let (gamma, chi2) = solve(&|k| c[k].value)?;
    let m = ens.jackknife_correlation.len() as f64;
    let mut rates = Vec::with_capacity(ens.jackknife_correlation.len());
    for jc in &ens.jackknife_correlation {
        rates.push(solve(&|k| jc[k])?.0);
    }
    let mean = rates.iter().sum::<f64>() / m;
    let var = (m - 1.0) / m * rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>();
    let sigma: Vec<f64> = (start..=end).map(|k| c[k].error.max(1e-300)).collect();
    let nonlinear = (|| {
        let gn = |corr: &dyn Fn(usize) -> f64| {
            let y: Vec<f64> = (start..=end).map(corr).collect();
            gauss_newton(&s, &y, &sigma, (c00.exp(), gamma))
        };
        let value = gn(&|k| c[k].value)?;
        let rates: Vec<f64> = ens
            .jackknife_correlation
            .iter()
            .map(|jc| gn(&|k| jc[k]))
            .collect::<Option<_>>()?;
        let mean = rates.iter().sum::<f64>() / m;
        let var = (m - 1.0) / m * rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>();
        Some(Estimate {
            value,
            error: var.sqrt(),
        })
    })();
    Ok(DecayFit {
        rate: Estimate {
            value: gamma,
            error: var.sqrt(),
        },
        window: [s[0], s[points - 1]],
        points,
        chi2_per_dof: chi2 / (points as f64 - 2.0),
        nonlinear,
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;
    use rand::RngExt;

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
