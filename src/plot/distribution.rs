//! The distribution of √N ε for a few α against the Gaussian of the same variance.

use super::data::Est;
use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE, Series};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The distribution of √N ε for a few α against the Gaussian of the same variance.
pub struct Distribution<'a>(Shown<'a>);

impl<'a> Distribution<'a> {
    pub fn new(series: &'a [Series<'a>]) -> Distribution<'a> {
        Distribution(Shown::new(
            series,
            |p| p.summary.n_eps2.is_some() && !p.histogram.is_empty(),
            &[0.7, 0.8, 0.9, 0.97],
        ))
    }
}

fn est_text(name: &str, e: Option<Est>) -> String {
    e.map_or_else(
        || format!("{name}: —"),
        |e| format!("{name} = {:+.3} ± {:.3}", e.value, e.error),
    )
}

impl Figure for Distribution<'_> {
    fn stem(&self) -> String {
        "fig4-distribution".into()
    }

    fn size(&self) -> (u32, u32) {
        (1100, 800)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let Some(series) = self.0.series.filter(|_| !self.0.scenes.is_empty()) else {
            return no_data(root, "No energy histograms in these results.");
        };
        let root = root
            .titled(
                &format!(
                    "Distribution of √N ε, {}, against the Gaussian of the same variance",
                    series.label
                ),
                (FONT, CAPTION),
            )
            .drawn()?;
        let n = self.0.scenes.len();
        let panels = root.split_evenly(if n > 2 { (2, 2) } else { (1, n) });
        for (k, (p, panel)) in self.0.scenes.iter().zip(panels.iter()).enumerate() {
            let var = p.summary.n_eps2.expect("picked with an estimate").value;
            let sd = var.sqrt();
            let (x0, x1) = (-4.5 * sd, 4.5 * sd);
            let gauss =
                |x: f64| (-x * x / (2.0 * var)).exp() / (2.0 * std::f64::consts::PI * var).sqrt();
            let y1 = gauss(0.0) * 2.0;
            let y0 = gauss(4.5 * sd) * 0.5;
            let color = PALETTE[k % PALETTE.len()];
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("α = {}", p.summary.alpha), (FONT, DESC))
                .margin(10)
                .x_label_area_size(45)
                .y_label_area_size(65)
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .drawn()?;
            chart
                .configure_mesh()
                .x_desc("√N ε")
                .y_desc("probability density")
                .label_style((FONT, LABEL - 2))
                .axis_desc_style((FONT, LABEL))
                .light_line_style(BLACK.mix(0.03))
                .bold_line_style(BLACK.mix(0.12))
                .x_label_formatter(&tick)
                .y_label_formatter(&tick)
                .draw()
                .drawn()?;
            let pts: Vec<(f64, f64, f64)> = p
                .histogram
                .iter()
                .filter(|b| b.count > 0.0)
                .map(|b| (0.5 * (b.low + b.high), b.pdf, b.pdf / b.count.sqrt()))
                .filter(|&(x, y, _)| x > x0 && x < x1 && y > y0)
                .collect();
            chart
                .draw_series(pts.iter().map(|&(x, y, e)| {
                    ErrorBar::new_vertical(
                        x,
                        (y - e).max(y0),
                        y,
                        (y + e).min(y1),
                        color.stroke_width(1),
                        4,
                    )
                }))
                .drawn()?;
            chart
                .draw_series(
                    pts.iter()
                        .map(|&(x, y, _)| Circle::new((x, y), 3, color.filled())),
                )
                .drawn()?
                .label("measured")
                .legend(move |(x, y)| Circle::new((x, y), 4, color.filled()));
            let line = (0..=200).map(|i| {
                let x = x0 + (x1 - x0) * i as f64 / 200.0;
                (x, gauss(x))
            });
            chart
                .draw_series(LineSeries::new(line, BLACK.stroke_width(2)))
                .drawn()?
                .label(format!("Gaussian, variance N⟨ε²⟩ = {var:.3}"))
                .legend(legend_line(BLACK.stroke_width(2)));
            // Below the peak, between the tails: the one empty part of a log-scale bell.
            finish_legend(&mut chart, SeriesLabelPosition::LowerMiddle)?;
            let style = (FONT, LABEL - 1).into_font();
            let at = |row: f64| (x0 + 0.31 * (x1 - x0), y1 * (y0 / y1).powf(row));
            chart
                .draw_series([
                    Text::new(
                        est_text("skewness", p.summary.skewness),
                        at(0.56),
                        style.clone(),
                    ),
                    Text::new(
                        est_text("excess kurtosis", p.summary.excess_kurtosis),
                        at(0.63),
                        style.clone(),
                    ),
                ])
                .drawn()?;
        }
        Ok(())
    }
}
