//! The inhomogeneity detector: the largest Fourier-mode ratio against α or N.

use super::data::ScenePlot;
use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE, Series};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The detector of an inhomogeneous flow: the largest of each scene's lowest Fourier modes
/// over its homogeneous value (1), against α, or against N where a folder holds the same α
/// at several N; with the threshold beyond which summary.json flags the scene.
pub struct Structure<'a> {
    pub sets: &'a [super::data::ResultsSet],
    pub series: &'a [Series<'a>],
    pub by_n: bool,
}

impl Figure for Structure<'_> {
    fn stem(&self) -> String {
        "fig7-structure".into()
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        // Against N: one series per (folder, model, d, α, guard), by increasing N.
        let regrouped: Vec<Series> = if self.by_n {
            let mut out: Vec<Series> = Vec::new();
            for set in self.sets {
                let mut keys: Vec<(String, u32, u64, bool)> = Vec::new();
                for p in set.scenes.iter().filter(|p| p.summary.structure.is_some()) {
                    let s = &p.summary;
                    let k = (s.model.clone(), s.dim, s.alpha.to_bits(), s.guarded());
                    if !keys.contains(&k) {
                        keys.push(k);
                    }
                }
                for (model, dim, alpha, guarded) in keys {
                    let mut scenes: Vec<&ScenePlot> = set
                        .scenes
                        .iter()
                        .filter(|p| {
                            let s = &p.summary;
                            s.structure.is_some()
                                && s.model == model
                                && s.dim == dim
                                && s.alpha.to_bits() == alpha
                                && s.guarded() == guarded
                        })
                        .collect();
                    scenes.sort_by_key(|p| p.summary.particles);
                    let mut label = format!("{model}, d = {dim}, α = {}", f64::from_bits(alpha));
                    if self.sets.len() > 1 {
                        label = format!("{label} ({})", set.name);
                    }
                    if guarded {
                        label = format!("{label}, TC guard");
                    }
                    out.push(Series {
                        set,
                        marker: if dim == 2 {
                            super::Marker::Circle
                        } else {
                            super::Marker::Square
                        },
                        model,
                        dim,
                        hcs: false,
                        label,
                        color: PALETTE[out.len() % PALETTE.len()],
                        scenes,
                    });
                }
            }
            out
        } else {
            Vec::new()
        };
        let series = if self.by_n {
            &regrouped[..]
        } else {
            self.series
        };
        let x_of = |p: &ScenePlot| {
            if self.by_n {
                p.summary.particles as f64
            } else {
                p.summary.alpha
            }
        };
        let mut data: SeriesPoints = points_of(series, |p| {
            let m = p.summary.structure.as_ref()?.max_ratio;
            let e = if m.error.is_finite() { m.error } else { 0.0 };
            Some(Pt::symmetric(x_of(p), m.value, e))
        });
        data.retain(|(_, p)| !p.is_empty());
        let threshold = series
            .iter()
            .flat_map(|s| s.scenes.iter())
            .find_map(|p| p.summary.structure.as_ref().map(|s| s.threshold))
            .unwrap_or(3.0);
        let ys = data.iter().flat_map(|(_, p)| p.iter().map(|q| q.hi));
        let y1 = ys.fold(threshold, f64::max) * 2.0;
        let y0 = data
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.y))
            .fold(1.0, f64::min)
            * 0.5;
        let xs = data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x));
        let (lo, hi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(x), h.max(x))
        });
        if !lo.is_finite() {
            return no_data(root, "No Fourier modes in these results.");
        }
        let caption = "Inhomogeneity: the largest low Fourier mode over its homogeneous value";
        let y_desc = "largest mode ratio (1 = homogeneous)";
        let mut builder = ChartBuilder::on(root);
        let chart = builder
            .caption(caption, (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70);
        if self.by_n {
            let (x0, x1) = (lo / 1.5, hi * 1.5);
            let mut c = chart
                .build_cartesian_2d(
                    (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                    (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
                )
                .drawn()?;
            styled_mesh!(
                c,
                "particles N (at fixed n the box side grows as the d-th root of N)",
                y_desc
            );
            structure_lines(&mut c, (x0, x1), threshold)?;
            for (s, pts) in &data {
                draw_points(&mut c, s, pts, y0, true)?;
                c.draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.x, p.y)),
                    s.color.stroke_width(1),
                ))
                .drawn()?;
            }
            finish_legend(&mut c, SeriesLabelPosition::UpperLeft)
        } else {
            let (x0, x1) = alpha_range([lo, hi].into_iter()).expect("finite extent");
            let mut c = chart
                .build_cartesian_2d(
                    x0..x1,
                    (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
                )
                .drawn()?;
            styled_mesh!(c, "restitution coefficient α", y_desc);
            structure_lines(&mut c, (x0, x1), threshold)?;
            let n = data.len() as f64;
            let step = 0.008 * (x1 - x0);
            for (k, (s, pts)) in data.iter().enumerate() {
                let shift = step * (k as f64 - (n - 1.0) / 2.0);
                let pts: Vec<Pt> = pts.iter().map(|p| p.shifted(shift)).collect();
                draw_points(&mut c, s, &pts, y0, true)?;
            }
            finish_legend(&mut c, SeriesLabelPosition::UpperRight)
        }
    }
}

/// The homogeneous value 1 and the flag's threshold across a structure chart.
fn structure_lines<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    (x0, x1): (f64, f64),
    threshold: f64,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate<From = (f64, f64)>,
{
    chart
        .draw_series(LineSeries::new(
            [(x0, 1.0), (x1, 1.0)],
            BLACK.stroke_width(1),
        ))
        .drawn()?
        .label("homogeneous gas (1)")
        .legend(legend_line(BLACK.stroke_width(1)));
    let style = RGBColor(200, 0, 0).stroke_width(2);
    chart
        .draw_series(DashedLineSeries::new(
            [(x0, threshold), (x1, threshold)],
            10,
            6,
            style,
        ))
        .drawn()?
        .label(format!("flag threshold ({threshold})"))
        .legend(legend_dashed!(style, 8));
    Ok(())
}
