//! Paper Fig. 2: C*(s) on a log scale for several α, with the fitted exponentials.

use super::data::ScenePlot;
use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE, Series};
use crate::theory::Dim;
use crate::theory::fluctuations::FluctuatingMoments;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Paper Fig. 2: C*(s) on a log scale for several α, with the fitted exponentials.
pub struct Correlation<'a>(Shown<'a>);

impl<'a> Correlation<'a> {
    pub fn new(series: &'a [Series<'a>]) -> Correlation<'a> {
        Correlation(Shown::new(
            series,
            |p| p.summary.decay_rate.is_some() && !p.correlation.is_empty(),
            &[0.7, 0.8, 0.9, 0.95],
        ))
    }
}

/// The fluctuating-moment theory of a sheared scene (it has none for the cooling state).
fn moments_correlation(series: &Series, p: &ScenePlot) -> Option<FluctuatingMoments> {
    if series.hcs {
        return None;
    }
    FluctuatingMoments::new(p.summary.alpha, Dim::new(p.summary.dim).ok()?).ok()
}

/// ln A of A e^{−γ s} over the fit window, from the measured C* there.
fn amplitude(p: &ScenePlot, rate: f64, window: [f64; 2]) -> Option<f64> {
    let logs: Vec<f64> = p
        .correlation
        .iter()
        .filter(|c| c[0] >= window[0] && c[0] <= window[1] && c[1] > 0.0)
        .map(|c| c[1].ln() + rate * c[0])
        .collect();
    (!logs.is_empty()).then(|| logs.iter().sum::<f64>() / logs.len() as f64)
}

impl Figure for Correlation<'_> {
    fn stem(&self) -> String {
        "fig2-correlation".into()
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let Some(series) = self.0.series.filter(|_| !self.0.scenes.is_empty()) else {
            return no_data(root, "No fitted C*(s) in these results.");
        };
        let x1 = self
            .0
            .scenes
            .iter()
            .filter_map(|p| p.summary.decay_rate.as_ref().map(|f| f.window[1] * 1.3))
            .chain(std::iter::once(0.0))
            .fold(0.0, f64::max);
        let y0 = self
            .0
            .scenes
            .iter()
            .filter_map(|p| {
                let f = p.summary.decay_rate.as_ref()?;
                let ln_a = amplitude(p, f.value, f.window)?;
                Some((ln_a - f.value * f.window[1]).exp() * 0.3)
            })
            .fold(1.0, f64::min)
            .max(1e-4);
        let mut chart = ChartBuilder::on(root)
            .caption(
                if series.hcs {
                    format!("Energy time correlation C*(s), {}", series.label)
                } else {
                    format!(
                        "Energy time correlation C*(s), {} (paper Fig. 2)",
                        series.label
                    )
                },
                (FONT, CAPTION),
            )
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(
                0.0..x1,
                (y0..1.1).log_scale().with_key_points(log_ticks(y0, 1.1)),
            )
            .drawn()?;
        styled_mesh!(chart, "s = v₀ t / λ", "C*(s) = ⟨ε(s) ε(0)⟩ / ⟨ε²⟩");
        let mut drew_theory = false;
        for (k, p) in self.0.scenes.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let pts: Vec<(f64, f64, f64)> = p
                .correlation
                .iter()
                .filter(|c| c[0] <= x1 && c[1] > y0)
                .map(|c| (c[0], c[1], c[2]))
                .collect();
            chart
                .draw_series(pts.iter().map(|&(s, c, e)| {
                    ErrorBar::new_vertical(
                        s,
                        (c - e).max(y0),
                        c,
                        c + e,
                        color.mix(0.6).stroke_width(1),
                        4,
                    )
                }))
                .drawn()?;
            let f = p.summary.decay_rate.as_ref().expect("picked with a fit");
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(s, c, _)| Circle::new((s, c), 3, color.filled())),
                )
                .drawn()?
                .label(format!("α = {}: γ = {}", p.summary.alpha, f.quoted()))
                .legend(move |(x, y)| Circle::new((x, y), 4, color.filled()));
            if let Some(theory) = moments_correlation(series, p) {
                drew_theory = true;
                let line: Vec<(f64, f64)> = (0..=80)
                    .map(|i| x1 * i as f64 / 80.0)
                    .map(|s| (s, theory.correlation(s)))
                    .filter(|&(_, c)| c > y0)
                    .collect();
                chart
                    .draw_series(DashedLineSeries::new(line, 8, 5, color.stroke_width(2)))
                    .drawn()?;
            }
            if let Some(ln_a) = amplitude(p, f.value, f.window) {
                let line = (0..=40).map(|i| {
                    let s = f.window[0] + (f.window[1] - f.window[0]) * i as f64 / 40.0;
                    (s, (ln_a - f.value * s).exp())
                });
                chart
                    .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
                    .drawn()?;
            }
        }
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
            .drawn()?
            .label("fitted A exp(−γ s) over its fit window")
            .legend(legend_line(BLACK.stroke_width(2)));
        if drew_theory {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .drawn()?
                .label("fluctuating moment equations (no fit)")
                .legend(legend_dashed!(BLACK.stroke_width(2), 7));
        }
        finish_legend(&mut chart, SeriesLabelPosition::UpperRight)
    }
}
