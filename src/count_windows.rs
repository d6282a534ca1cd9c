//! The collision count over windows of a few lengths: its Fano factor and its correlation
//! with the energy at the window's start.
//!
//! A window is `length` consecutive sample intervals of one trajectory; ΔC the collisions
//! in it and E the energy per particle at its first sample. Over the windows of every unit,
//!
//!   F = Var(ΔC)/⟨ΔC⟩,   ρ = Cov(ΔC, E)/(Var(ΔC) Var(E))^{1/2},
//!
//! the variances about the pooled means. F is 1 for a Poisson count at a fixed rate; a rate
//! that wanders adds ⟨ΔC⟩ Var(rate)/rate² on windows short beside the rate's correlation
//! time, and the rate's integrated correlation on long ones. In a homogeneous DSMC the rate
//! is a function of the velocities alone, so it follows the energy (ρ near its largest);
//! in MD it can also follow the positions (the pairs at contact) at a fixed energy,
//! which raises F and lowers ρ. Windows are those a trajectory completes, each counted in
//! the unit (trajectory or block) that is current when it ends; errors are jackknives over
//! units, as [`crate::parts`]'.

use crate::stats::{Estimate, jackknife_of};

/// Why a sample or an estimate is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WindowsError {
    #[error("a sample holds a non-finite energy")]
    NonFinite,
    #[error("the collision count went backwards between two samples")]
    Backwards,
    #[error("a window must span at least one sample interval")]
    EmptyWindow,
}

/// A window under way.
#[derive(Clone, Copy, Debug)]
struct Open {
    collisions: u64,
    energy: f64,
    intervals: u64,
}

/// One unit's sums over the windows of one length, about fixed shifts (the first window's
/// count and energy) so that the variances do not cancel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Sums {
    windows: f64,
    c: f64,
    c2: f64,
    e: f64,
    e2: f64,
    ce: f64,
}

impl Sums {
    fn add(&mut self, o: &Sums, sign: f64) {
        self.windows += sign * o.windows;
        self.c += sign * o.c;
        self.c2 += sign * o.c2;
        self.e += sign * o.e;
        self.e2 += sign * o.e2;
        self.ce += sign * o.ce;
    }

    /// [⟨ΔC⟩, F, ρ] with `shift` the count's shift.
    fn point(&self, shift: f64) -> Option<[f64; 3]> {
        let n = self.windows;
        if n < 2.0 {
            return None;
        }
        let (mc, me) = (self.c / n, self.e / n);
        let vc = self.c2 / n - mc * mc;
        let ve = self.e2 / n - me * me;
        let cov = self.ce / n - mc * me;
        let mean = mc + shift;
        (mean > 0.0 && vc > 0.0 && ve > 0.0).then(|| [mean, vc / mean, cov / (vc * ve).sqrt()])
    }
}

/// The windows of one length.
#[derive(Clone, Debug)]
struct Series {
    length: u64,
    open: Option<Open>,
    /// The shifts (count, energy), set by the first window.
    shift: Option<(f64, f64)>,
    current: Sums,
    units: Vec<Sums>,
}

/// The collision counts of a scene over windows of several lengths.
#[derive(Clone, Debug)]
pub struct CountWindows {
    particles: usize,
    series: Vec<Series>,
}

/// One length's estimates over `units` units.
#[derive(Clone, Debug)]
pub struct WindowStats {
    /// Sample intervals a window spans.
    pub length: u64,
    pub units: usize,
    /// Windows in all.
    pub windows: u64,
    /// ⟨ΔC⟩ in collisions per particle, 2⟨ΔC⟩/N.
    pub per_particle: Estimate,
    /// Var(ΔC)/⟨ΔC⟩.
    pub fano: Estimate,
    /// The correlation coefficient of ΔC with the energy at the window's start.
    pub correlation: Estimate,
}

impl CountWindows {
    /// Windows of each of `lengths` sample intervals, in a gas of `particles`.
    pub fn new(particles: usize, lengths: &[u64]) -> Result<CountWindows, WindowsError> {
        if lengths.contains(&0) {
            return Err(WindowsError::EmptyWindow);
        }
        Ok(CountWindows {
            particles,
            series: lengths
                .iter()
                .map(|&length| Series {
                    length,
                    open: None,
                    shift: None,
                    current: Sums::default(),
                    units: Vec::new(),
                })
                .collect(),
        })
    }

    /// One sample: the collisions so far and the energy per particle now.
    pub fn push(&mut self, collisions: u64, energy: f64) -> Result<(), WindowsError> {
        if !energy.is_finite() {
            return Err(WindowsError::NonFinite);
        }
        if self
            .series
            .iter()
            .any(|s| s.open.is_some_and(|o| collisions < o.collisions))
        {
            return Err(WindowsError::Backwards);
        }
        for s in &mut self.series {
            if let Some(o) = &mut s.open {
                o.intervals += 1;
                if o.intervals == s.length {
                    let count = (collisions - o.collisions) as f64;
                    let (kc, ke) = *s.shift.get_or_insert((count, o.energy));
                    let (c, e) = (count - kc, o.energy - ke);
                    let u = &mut s.current;
                    u.windows += 1.0;
                    u.c += c;
                    u.c2 += c * c;
                    u.e += e;
                    u.e2 += e * e;
                    u.ce += c * e;
                    s.open = None;
                }
            }
            if s.open.is_none() {
                s.open = Some(Open {
                    collisions,
                    energy,
                    intervals: 0,
                });
            }
        }
        Ok(())
    }

    /// Closes the current unit; a unit in which no window of a length ended is dropped for
    /// that length.
    pub fn end_unit(&mut self) {
        for s in &mut self.series {
            if s.current.windows > 0.0 {
                s.units.push(s.current);
            }
            s.current = Sums::default();
        }
    }

    /// The trajectory ended: its unfinished windows are dropped.
    pub fn end_trajectory(&mut self) {
        self.end_unit();
        self.series.iter_mut().for_each(|s| s.open = None);
    }

    /// Each length's estimates; `None` for a length with fewer than 2 units of windows, or
    /// a count or an energy that never varied.
    pub fn split(&self) -> Vec<Option<WindowStats>> {
        self.series.iter().map(|s| self.one(s)).collect()
    }

    fn one(&self, s: &Series) -> Option<WindowStats> {
        if s.units.len() < 2 {
            return None;
        }
        let shift = s.shift.map_or(0.0, |(kc, _)| kc);
        let mut all = Sums::default();
        s.units.iter().for_each(|u| all.add(u, 1.0));
        let full = all.point(shift)?;
        let loo = s
            .units
            .iter()
            .map(|u| {
                let mut rest = all;
                rest.add(u, -1.0);
                rest.point(shift)
            })
            .collect::<Option<Vec<_>>>()?;
        let jack = |k: usize| {
            let vals: Vec<f64> = loo.iter().map(|p| p[k]).collect();
            jackknife_of(full[k], &vals)
        };
        let per = 2.0 / self.particles as f64;
        let mean = jack(0);
        Some(WindowStats {
            length: s.length,
            units: s.units.len(),
            windows: all.windows as u64,
            per_particle: Estimate {
                value: per * mean.value,
                error: per * mean.error,
            },
            fano: jack(1),
            correlation: jack(2),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;
    use rand_distr::{Distribution, Poisson, StandardNormal};

    use crate::stats::assert_within as within;

    /// Counts per sample interval Poisson of mean λ(1 + A x), x an AR(1) of unit variance
    /// and lag-one correlation r (the slow process, standing for the energy, and handed in
    /// as the energy); A = 0 is a fixed rate. 32 units of `per` samples.
    fn series(lambda: f64, amp: f64, r: f64, per: usize, lengths: &[u64]) -> Vec<WindowStats> {
        let mut rng = seeded(31);
        let mut w = CountWindows::new(50, lengths).unwrap();
        let mut x: f64 = StandardNormal.sample(&mut rng);
        let mut c = 0u64;
        for _unit in 0..32 {
            for _ in 0..per {
                w.push(c, x).unwrap();
                let mean = lambda * (1.0 + amp * x);
                c += Poisson::new(mean).unwrap().sample(&mut rng) as u64;
                let xi: f64 = StandardNormal.sample(&mut rng);
                x = r * x + (1.0 - r * r).sqrt() * xi;
            }
            w.end_trajectory();
        }
        w.split().into_iter().map(Option::unwrap).collect()
    }

    #[test]
    fn poisson_counts_at_a_fixed_rate_have_fano_one_and_no_correlation() {
        let stats = series(20.0, 0.0, 0.9, 3000, &[1, 10, 100]);
        for s in &stats {
            let what = format!("{} intervals", s.length);
            within(&s.fano, 1.0, &format!("{what}: Fano"));
            within(&s.correlation, 0.0, &format!("{what}: ρ"));
            within(
                &s.per_particle,
                2.0 * 20.0 * s.length as f64 / 50.0,
                &format!("{what}: per particle"),
            );
            assert_eq!(s.units, 32);
        }
    }

    /// The known excess: with the rate λ(1 + A x_k) over interval k (x at its start), a
    /// window of L intervals from x_0 has Var(ΔC) = ⟨ΔC⟩ + λ²A² S_L with
    /// S_L = Σ_{i,j<L} r^{|i−j|} = L(1 + r)/(1 − r) − 2r(1 − r^L)/(1 − r)², and
    /// Cov(ΔC, x_0) = λA (1 − r^L)/(1 − r).
    #[test]
    fn counts_modulated_by_a_slow_process_have_the_known_excess_and_correlation() {
        let (lambda, amp, r) = (20.0, 0.1, 0.9);
        let stats = series(lambda, amp, r, 3000, &[1, 10, 100]);
        for s in &stats {
            let l = s.length as f64;
            let sl = l * (1.0 + r) / (1.0 - r) - 2.0 * r * (1.0 - r.powf(l)) / (1.0 - r).powi(2);
            let mean = lambda * l;
            let var = mean + (lambda * amp).powi(2) * sl;
            let cov = lambda * amp * (1.0 - r.powf(l)) / (1.0 - r);
            let what = format!("{} intervals", s.length);
            within(&s.fano, var / mean, &format!("{what}: Fano"));
            within(&s.correlation, cov / var.sqrt(), &format!("{what}: ρ"));
        }
        // The excess is resolved where it is large: 100 intervals give F ≈ 4.4.
        assert!(stats[2].fano.sigmas_from(1.0) > 8.0);
    }

    #[test]
    fn bad_input_is_refused() {
        assert_eq!(
            CountWindows::new(10, &[1, 0]).unwrap_err(),
            WindowsError::EmptyWindow
        );
        let mut w = CountWindows::new(10, &[2]).unwrap();
        assert_eq!(w.push(0, f64::NAN), Err(WindowsError::NonFinite));
        w.push(5, 1.0).unwrap();
        assert_eq!(w.push(4, 1.0), Err(WindowsError::Backwards));
        w.push(6, 1.0).unwrap();
        w.push(7, 1.0).unwrap();
        w.end_trajectory();
        // One unit only: no error bar, no estimate.
        assert!(w.split()[0].is_none());
    }
}
