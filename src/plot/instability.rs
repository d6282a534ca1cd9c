//! The cooling state's instability by MD: the largest Fourier-mode ratio against the box side
//! over the critical side L_c of the shear mode (with the linear theory's enhancement of the
//! shear mode below L_c), and the modes' course in time for a few boxes.

use super::data::ScenePlot;
use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE, Series};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// MD scenes of the cooling state, grouped by (d, α), each group by increasing L/L_c.
fn groups<'a>(series: &'a [Series<'a>]) -> Vec<(String, Vec<(&'a ScenePlot, f64)>)> {
    let mut out: Vec<(String, Vec<(&ScenePlot, f64)>)> = Vec::new();
    for s in series {
        for p in &s.scenes {
            let Some(x) = p.critical_ratio() else {
                continue;
            };
            let key = format!("d = {}, α = {}", p.summary.dim, p.summary.alpha);
            match out.iter_mut().find(|(k, _)| *k == key) {
                Some((_, v)) => v.push((p, x)),
                None => out.push((key, vec![(p, x)])),
            }
        }
    }
    for (_, v) in &mut out {
        v.sort_by(|a, b| a.1.total_cmp(&b.1));
    }
    out
}

/// Whether any scene of `series` is MD of the cooling state.
pub fn any(series: &[Series]) -> bool {
    series
        .iter()
        .any(|s| s.scenes.iter().any(|p| p.critical_ratio().is_some()))
}

/// The largest mode ratio of each MD cooling-state scene against L/L_c.
pub struct Instability<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for Instability<'_> {
    fn stem(&self) -> String {
        "fig8-instability".into()
    }

    fn size(&self) -> (u32, u32) {
        (1600, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let (left, right) = root.split_horizontally(850);
        self.draw_modes(&left)?;
        self.draw_n_eps2(&right)
    }
}

impl Instability<'_> {
    fn draw_modes<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let groups = groups(self.series);
        let points: Vec<f64> = groups
            .iter()
            .flat_map(|(_, v)| v.iter().filter_map(|(p, _)| p.summary.structure.as_ref()))
            .map(|s| s.max_ratio.value)
            .collect();
        if points.is_empty() {
            return no_data(
                root,
                "No MD scenes of the cooling state with Fourier modes.",
            );
        }
        let x1 = groups
            .iter()
            .flat_map(|(_, v)| v.iter().map(|(_, x)| *x))
            .fold(1.2, f64::max)
            * 1.08;
        let y1 = points.iter().copied().fold(10.0, f64::max) * 2.0;
        let y0 = 0.5;
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Cooling state by MD: the largest Fourier mode against the box side",
                (FONT, CAPTION),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(
                0.0..x1,
                (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
            )
            .drawn()?;
        styled_mesh!(
            chart,
            "box side over the critical side of the shear mode (dilute linear theory)",
            "largest mode over its homogeneous value"
        );
        // The linear theory's enhancement of the shear mode below L_c, 1/(1 − (L/L_c)²).
        let theory: Vec<(f64, f64)> = (0..=90)
            .map(|i| 0.93 * i as f64 / 90.0)
            .map(|x| (x, 1.0 / (1.0 - x * x)))
            .collect();
        chart
            .draw_series(LineSeries::new(theory, BLACK.stroke_width(2)))
            .drawn()?
            .label("shear mode, linear theory: 1/(1 − x²)")
            .legend(legend_line(BLACK.stroke_width(2)));
        let threshold = self
            .series
            .iter()
            .flat_map(|s| &s.scenes)
            .find_map(|p| p.summary.structure.as_ref().map(|s| s.threshold))
            .unwrap_or(3.0);
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, threshold), (x1, threshold)],
                6,
                4,
                BLACK.mix(0.5).stroke_width(1),
            ))
            .drawn()?
            .label(format!("flagged inhomogeneous above {threshold}"))
            .legend(legend_dashed!(BLACK.mix(0.5).stroke_width(1), 6));
        chart
            .draw_series(DashedLineSeries::new(
                [(1.0, y0), (1.0, y1)],
                3,
                3,
                RED.mix(0.6).stroke_width(1),
            ))
            .drawn()?
            .label("box side = critical side")
            .legend(legend_dashed!(RED.mix(0.6).stroke_width(1), 3));
        for (k, (label, v)) in groups.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64, f64)> = v
                .iter()
                .filter_map(|(p, x)| {
                    let m = p.summary.structure.as_ref()?.max_ratio;
                    Some((*x, m.value, m.error))
                })
                .collect();
            // A mode without an error bar (too few degrees of freedom) is drawn without one.
            chart
                .draw_series(pts.iter().filter(|p| p.2.is_finite()).map(|&(x, y, e)| {
                    ErrorBar::new_vertical(x, (y - e).max(y0), y, y + e, color.stroke_width(1), 5)
                }))
                .drawn()?;
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|&(x, y, _)| (x, y)),
                    color.mix(0.5).stroke_width(1),
                ))
                .drawn()?;
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(x, y, _)| Circle::new((x, y), 5, color.filled())),
                )
                .drawn()?
                .label(label.clone())
                .legend(move |(x, y)| Circle::new((x, y), 5, color.filled()));
        }
        // Where the legend hides no point (nor the theory's curve, low on the left).
        let marks = groups
            .iter()
            .flat_map(|(_, v)| v.iter())
            .filter_map(|(p, x)| Some((*x, p.summary.structure.as_ref()?.max_ratio.value)))
            .chain([(0.0, 1.0), (0.93, 7.0)]);
        let corner = log_y_corner(marks, x1, (y0, y1), 0.3);
        finish_legend(&mut chart, corner)
    }
}

/// The emptiest corner for a legend over points on a linear x axis from 0 to `x1` and a
/// log y axis over `y`.
fn log_y_corner(
    points: impl Iterator<Item = (f64, f64)> + Clone,
    x1: f64,
    y: (f64, f64),
    height: f64,
) -> SeriesLabelPosition {
    let span = (y.1 / y.0).ln();
    emptiest_corner_of(
        points.map(move |(x, v)| (x / x1, (v.max(y.0) / y.0).ln() / span)),
        height,
    )
}

impl Instability<'_> {
    /// N⟨ε²⟩ over the cooling state's 4 a₃₃ against L/L_c, with DSMC's ratio (no box) as a
    /// dashed line where the folders hold it for the same (d, α).
    fn draw_n_eps2<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let groups = groups(self.series);
        let ratio = |p: &ScenePlot| -> Option<(f64, f64)> {
            let th = prediction(
                p.summary.alpha,
                crate::theory::Dim::new(p.summary.dim).ok()?,
            )?;
            let e = p.summary.n_eps2?;
            Some((e.value / th.hcs_n_eps2, e.error / th.hcs_n_eps2))
        };
        let pts: Vec<Vec<(f64, f64, f64)>> = groups
            .iter()
            .map(|(_, v)| {
                v.iter()
                    .filter_map(|(p, x)| ratio(p).map(|(r, e)| (*x, r, e)))
                    .collect()
            })
            .collect();
        let dsmc: Vec<Option<(f64, f64)>> = groups
            .iter()
            .map(|(_, v)| {
                let (d, a) = (v[0].0.summary.dim, v[0].0.summary.alpha);
                self.series
                    .iter()
                    .filter(|s| s.model == "dsmc" && s.hcs)
                    .flat_map(|s| &s.scenes)
                    .find(|p| p.summary.dim == d && p.summary.alpha == a)
                    .and_then(|p| ratio(p))
            })
            .collect();
        let x1 = groups
            .iter()
            .flat_map(|(_, v)| v.iter().map(|(_, x)| *x))
            .fold(1.2, f64::max)
            * 1.08;
        let ys: Vec<f64> = pts.iter().flatten().map(|p| p.1).collect();
        if ys.is_empty() {
            return no_data(root, "No N⟨ε²⟩ of MD cooling-state scenes.");
        }
        let y1 = ys.iter().copied().fold(1.2, f64::max) * 1.3;
        let y0 = ys.iter().copied().fold(0.8, f64::min) * 0.9;
        let mut chart = ChartBuilder::on(root)
            .caption("N⟨ε²⟩ over the cooling state's 4 a₃₃", (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(
                0.0..x1,
                (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
            )
            .drawn()?;
        styled_mesh!(chart, "box side / critical side", "N⟨ε²⟩ / 4 a₃₃");
        chart
            .draw_series(DashedLineSeries::new(
                [(1.0, y0), (1.0, y1)],
                3,
                3,
                RED.mix(0.6).stroke_width(1),
            ))
            .drawn()?;
        for (k, ((label, _), p)) in groups.iter().zip(&pts).enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            if let Some((r, _)) = dsmc[k] {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(0.0, r), (x1, r)],
                        8,
                        5,
                        color.stroke_width(2),
                    ))
                    .drawn()?
                    .label(format!("DSMC (no box), {label}"))
                    .legend(legend_dashed!(color.stroke_width(2), 7));
            }
            chart
                .draw_series(p.iter().map(|&(x, y, e)| {
                    ErrorBar::new_vertical(x, (y - e).max(y0), y, y + e, color.stroke_width(1), 5)
                }))
                .drawn()?;
            chart
                .draw_series(
                    p.iter()
                        .map(|&(x, y, _)| Circle::new((x, y), 5, color.filled())),
                )
                .drawn()?
                .label(format!("MD, {label}"))
                .legend(move |(x, y)| Circle::new((x, y), 5, color.filled()));
        }
        let marks = pts.iter().flatten().map(|&(x, y, _)| (x, y));
        let corner = log_y_corner(marks, x1, (y0, y1), 0.2);
        finish_legend(&mut chart, corner)
    }
}

/// The modes' course over the trajectory: the largest velocity (shear) mode and the largest
/// density mode, averaged over the trajectories the modes CSV holds, for each box of a few
/// (d, α).
pub struct ModeHistory<'a> {
    pub series: &'a [Series<'a>],
}

/// The time axis starts here (collisions per particle): the first stretches start at 0, and
/// a log axis shows the early growth as well as the late course.
const T0: f64 = 5.0;

/// (collisions per particle, largest velocity mode, largest density mode) per stretch.
type Course = Vec<(f64, f64, f64)>;

/// The mean course over the trajectories of the modes CSV: each axis averaged over them
/// first, then the largest axis (the largest of noisy values would sit above 1 in a
/// homogeneous gas: 1.5 for two exponential variables).
fn course(p: &ScenePlot) -> Course {
    // Per stretch: Σ time, Σ density per axis, Σ velocity per axis, trajectories.
    let mut by_bin: Vec<(f64, [f64; 3], [f64; 3], usize)> = Vec::new();
    let mut last_traj = f64::NAN;
    let mut k = 0;
    for r in &p.modes {
        if r[0] != last_traj {
            last_traj = r[0];
            k = 0;
        }
        if by_bin.len() <= k {
            by_bin.push((0.0, [0.0; 3], [0.0; 3], 0));
        }
        let b = &mut by_bin[k];
        b.0 += 0.5 * (r[1] + r[2]);
        for a in 0..3 {
            b.1[a] += r[4 + a];
            b.2[a] += r[7 + a];
        }
        b.3 += 1;
        k += 1;
    }
    let largest = |x: [f64; 3], n: f64| x.iter().fold(0.0f64, |m, v| m.max(v / n));
    by_bin
        .into_iter()
        .map(|(t, d, v, n)| {
            let n = n as f64;
            (t / n, largest(v, n), largest(d, n))
        })
        .collect()
}

/// At most this many boxes per panel: more lines than the palette has colours are a tangle.
const BOXES_SHOWN: usize = 5;

/// Up to [`BOXES_SHOWN`] of the boxes (sorted by L/L_c), spread evenly from the smallest to
/// the largest.
fn spread<T: Copy>(v: Vec<T>) -> Vec<T> {
    if v.len() <= BOXES_SHOWN {
        return v;
    }
    let last = v.len() - 1;
    let mut picked: Vec<usize> = (0..BOXES_SHOWN)
        .map(|i| (i * last + (BOXES_SHOWN - 1) / 2) / (BOXES_SHOWN - 1))
        .collect();
    picked.dedup();
    picked.into_iter().map(|i| v[i]).collect()
}

impl Figure for ModeHistory<'_> {
    fn stem(&self) -> String {
        "fig9-mode-history".into()
    }

    fn size(&self) -> (u32, u32) {
        (1400, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let groups: Vec<(String, Vec<(&ScenePlot, f64)>)> = groups(self.series)
            .into_iter()
            .map(|(k, v)| {
                (
                    k,
                    spread(
                        v.into_iter()
                            .filter(|(p, _)| !p.modes.is_empty())
                            .collect::<Vec<_>>(),
                    ),
                )
            })
            .filter(|(_, v)| !v.is_empty())
            .take(3)
            .collect();
        if groups.is_empty() {
            return no_data(
                root,
                "No Fourier-mode histories of MD cooling-state scenes.",
            );
        }
        let root = root
            .titled(
                "Homogeneous cooling state by MD: the largest velocity mode (solid) and density mode (dashed) over time",
                (FONT, CAPTION),
            )
            .drawn()?;
        let panels = root.split_evenly((1, groups.len()));
        for ((label, v), panel) in groups.iter().zip(panels.iter()) {
            let courses: Vec<(f64, Course)> = v.iter().map(|(p, x)| (*x, course(p))).collect();
            let t1 = courses
                .iter()
                .flat_map(|(_, c)| c.iter().map(|r| r.0))
                .fold(10.0 * T0, f64::max)
                * 1.2;
            let y1 = courses
                .iter()
                .flat_map(|(_, c)| c.iter().map(|r| r.1.max(r.2)))
                .fold(10.0, f64::max)
                * 2.0;
            let y0 = 0.3;
            let mut chart = ChartBuilder::on(panel)
                .caption(label, (FONT, 18))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(
                    (T0..t1).log_scale().with_key_points(log_ticks(T0, t1)),
                    (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
                )
                .drawn()?;
            styled_mesh!(
                chart,
                "collisions per particle (counted)",
                "mode over its homogeneous value"
            );
            for (k, (x, c)) in courses.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                chart
                    .draw_series(LineSeries::new(
                        c.iter().map(|r| (r.0.max(T0), r.1.max(y0))),
                        color.stroke_width(2),
                    ))
                    .drawn()?
                    .label(format!("box side {x:.2} × critical"))
                    .legend(legend_line(color.stroke_width(2)));
                chart
                    .draw_series(DashedLineSeries::new(
                        c.iter()
                            .map(|r| (r.0.max(T0), r.2.max(y0)))
                            .collect::<Vec<_>>(),
                        6,
                        4,
                        color.stroke_width(2),
                    ))
                    .drawn()?;
            }
            finish_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
        Ok(())
    }
}
