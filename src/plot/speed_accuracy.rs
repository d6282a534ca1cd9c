//! The speed-versus-accuracy chart: error bars against CPU seconds, with each model's bias.

use super::data::{Est, ScenePlot};
use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE, Series};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// The speed-versus-accuracy chart: each model's relative error bars after its first
/// 4, 8, 16, ... trajectories against the CPU seconds they took, its 1/√t line, and its
/// bias against the most precise MD result for the same scene.
pub struct SpeedAccuracy<'a> {
    series: &'a [Series<'a>],
    alphas: Vec<f64>,
}

/// The most precise MD result (by N⟨ε²⟩) for the same scene among all series.
fn reference<'a>(series: &[Series<'a>], p: &ScenePlot) -> Option<(&'a ScenePlot, String)> {
    series
        .iter()
        .filter(|s| s.model == "md")
        .flat_map(|s| {
            s.scenes
                .iter()
                .filter(|q| q.same_scene(p) && q.summary.n_eps2.is_some())
                .map(move |q| (*q, s.set.name.clone()))
        })
        .min_by(|a, b| {
            let e = |q: &ScenePlot| q.summary.n_eps2.map_or(f64::INFINITY, |e| e.error);
            e(a.0).total_cmp(&e(b.0))
        })
}

/// (|bias|, its error) of `e` against `r`, relative to `r`.
fn bias(e: Est, r: Est) -> (f64, f64) {
    (
        ((e.value - r.value) / r.value).abs(),
        (e.error.hypot(r.error) / r.value).abs(),
    )
}

impl<'a> SpeedAccuracy<'a> {
    pub fn new(series: &'a [Series<'a>]) -> SpeedAccuracy<'a> {
        // Per α: the models and the series that stand there.
        let mut at: Vec<(f64, Vec<&str>, usize)> = Vec::new();
        for s in series {
            for p in s.scenes.iter().filter(|p| p.convergence.len() >= 2) {
                let i = match at.iter().position(|(a, _, _)| *a == p.summary.alpha) {
                    Some(i) => i,
                    None => {
                        at.push((p.summary.alpha, Vec::new(), 0));
                        at.len() - 1
                    }
                };
                let (_, models, n) = &mut at[i];
                if !models.contains(&s.model.as_str()) {
                    models.push(&s.model);
                }
                *n += 1;
            }
        }
        at.sort_by(|a, b| a.0.total_cmp(&b.0));
        // First the α where the most models stand side by side (what the chart compares),
        // then, up to four panels, those with the most series; each kind spread over the
        // range.
        let most_models = at.iter().map(|a| a.1.len()).max().unwrap_or(0);
        let (compared, rest): (Vec<_>, Vec<_>) = at.iter().partition(|a| a.1.len() == most_models);
        let mut alphas = spread(compared.iter().map(|a| a.0).collect(), 4);
        let most_series = rest.iter().map(|a| a.2).max().unwrap_or(0);
        let others = rest
            .iter()
            .filter(|a| a.2 == most_series)
            .map(|a| a.0)
            .collect();
        alphas.extend(spread(others, 4 - alphas.len()));
        alphas.sort_by(f64::total_cmp);
        SpeedAccuracy { series, alphas }
    }

    /// What `s` draws in the panel of `alpha` for `q`, if anything.
    fn row<'s>(&self, s: &'s Series<'a>, q: Quantity, alpha: f64) -> Option<PanelSeries<'s, 'a>> {
        let p = s.scenes.iter().find(|p| p.summary.alpha == alpha)?;
        let points: Vec<(f64, f64)> = p
            .convergence
            .iter()
            .filter_map(|c| q.of_point(c).map(|e| (c.cpu_seconds, e.relative_error())))
            .filter(|&(t, e)| t > 0.0 && e.is_finite() && e > 0.0)
            .collect();
        if points.is_empty() {
            return None;
        }
        let reference = reference(self.series, p).filter(|(r, _)| !std::ptr::eq(*r, *p));
        let bias = reference
            .as_ref()
            .and_then(|(r, _)| Some(bias(q.of_scene(p)?, q.of_scene(r)?)));
        Some(PanelSeries {
            series: s,
            points,
            bias,
            reference: reference.map(|(_, name)| name),
        })
    }

    /// Every row of every panel drawn.
    fn drawn(&self) -> impl Iterator<Item = PanelSeries<'_, 'a>> {
        [Quantity::NEps2, Quantity::Rate]
            .into_iter()
            .flat_map(move |q| {
                self.alphas
                    .iter()
                    .flat_map(move |&a| self.series.iter().filter_map(move |s| self.row(s, q, a)))
            })
    }
}

/// At most `n` of `values` (sorted), spread evenly from the first to the last.
fn spread(values: Vec<f64>, n: usize) -> Vec<f64> {
    if values.len() <= n {
        return values;
    }
    if n <= 1 {
        return values.into_iter().take(n).collect();
    }
    (0..n)
        .map(|k| values[k * (values.len() - 1) / (n - 1)])
        .collect()
}

/// One quantity of the chart: what is read from a convergence point and a summary.
#[derive(Clone, Copy)]
enum Quantity {
    NEps2,
    Rate,
}

impl Quantity {
    fn of_point(self, c: &super::data::ConvergencePoint) -> Option<Est> {
        match self {
            Quantity::NEps2 => c.n_eps2,
            Quantity::Rate => c.decay_rate,
        }
    }
    fn of_scene(self, p: &ScenePlot) -> Option<Est> {
        match self {
            Quantity::NEps2 => p.summary.n_eps2,
            Quantity::Rate => p.summary.decay_rate.as_ref().map(|f| Est {
                value: f.value,
                error: f.error,
            }),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Quantity::NEps2 => "rel. error of N⟨ε²⟩",
            Quantity::Rate => "rel. error of γ",
        }
    }
}

impl Figure for SpeedAccuracy<'_> {
    fn stem(&self) -> String {
        "fig5-speed-accuracy".into()
    }

    fn size(&self) -> (u32, u32) {
        (1400, 850)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        if self.alphas.is_empty() {
            return no_data(
                root,
                "No per-trajectory records (partial.postcard) with ≥ 8 trajectories in these results.",
            );
        }
        let root = root
            .titled(
                "Speed against accuracy: error bar after the first 4, 8, 16, … trajectories vs their CPU seconds; dashed: bias against the most precise MD",
                (FONT, LABEL + 1),
            )
            .drawn()?;
        let (_, h) = root.dim_in_pixel();
        // One legend for all panels, below them, where it hides no point, naming only what
        // the panels draw.
        let grey = PALETTE[6];
        let rows: Vec<PanelSeries> = self.drawn().collect();
        let mut entries: Vec<(String, Swatch)> = self
            .series
            .iter()
            .filter(|s| rows.iter().any(|r| std::ptr::eq(r.series, *s)))
            .map(|s| (s.label.clone(), Swatch::Marker(s.marker, s.color)))
            .collect();
        entries.push(("1/√t through the full run".into(), Swatch::Line(grey, 0)));
        let biases = || rows.iter().filter_map(|r| r.bias);
        if biases().any(|(b, e)| b > 2.0 * e) {
            entries.push(("|bias| (> 2σ)".into(), Swatch::Line(grey, 7)));
        }
        if biases().any(|(b, e)| b <= 2.0 * e) {
            entries.push((
                "2σ bound on an unresolved bias".into(),
                Swatch::Line(grey, 3),
            ));
        }
        let rows = legend_layout(&root, &entries)?
            .last()
            .map_or(1, |p| p.1 + 1);
        let (grid, strip) = root.split_vertically(h - 18 - LEGEND_ROW * rows as u32);
        let panels = grid.split_evenly((2, self.alphas.len()));
        for (row, q) in [Quantity::NEps2, Quantity::Rate].into_iter().enumerate() {
            for (col, &alpha) in self.alphas.iter().enumerate() {
                let panel = &panels[row * self.alphas.len() + col];
                self.panel(panel, q, alpha)?;
            }
        }
        legend_strip(&strip, &entries)
    }
}

/// What one series contributes to one panel.
struct PanelSeries<'s, 'a> {
    series: &'s Series<'a>,
    points: Vec<(f64, f64)>,
    /// (|bias|, error) against the reference, when there is one other than itself.
    bias: Option<(f64, f64)>,
    /// The reference's folder.
    reference: Option<String>,
}

impl SpeedAccuracy<'_> {
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        q: Quantity,
        alpha: f64,
    ) -> Result<()> {
        let rows: Vec<PanelSeries> = self
            .series
            .iter()
            .filter_map(|s| self.row(s, q, alpha))
            .collect();
        let reference_name = rows.iter().find_map(|r| r.reference.clone());
        let xs = rows.iter().flat_map(|r| r.points.iter().map(|p| p.0));
        let (t0, t1) = xs.fold((f64::INFINITY, 0.0f64), |(l, h), t| (l.min(t), h.max(t)));
        let floors = rows
            .iter()
            .filter_map(|r| r.bias)
            .map(|(b, e)| if b > 2.0 * e { b } else { 2.0 * e });
        let ys = rows
            .iter()
            .flat_map(|r| r.points.iter().map(|p| p.1))
            .chain(floors);
        let (e0, e1) = ys.fold((f64::INFINITY, 0.0f64), |(l, h), e| (l.min(e), h.max(e)));
        if !t0.is_finite() || !e0.is_finite() {
            return no_data(area, &format!("α = {alpha}: no estimates"));
        }
        let (x0, x1) = (t0 / 2.0, t1 * 4.0);
        let (y0, y1) = ((e0 / 2.0).max(1e-6), e1 * 2.0);
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "α = {alpha}{}",
                    reference_name.map_or(String::new(), |n| format!("  (bias vs md, {n})"))
                ),
                (FONT, LABEL),
            )
            .margin(8)
            .x_label_area_size(42)
            .y_label_area_size(62)
            .build_cartesian_2d(
                (x0..x1).log_scale().with_key_points(log_ticks(x0, x1)),
                (y0..y1).log_scale().with_key_points(log_ticks(y0, y1)),
            )
            .drawn()?;
        chart
            .configure_mesh()
            .x_labels(5)
            .x_desc("CPU seconds")
            .y_desc(q.name())
            .label_style((FONT, LABEL - 3))
            .axis_desc_style((FONT, LABEL - 1))
            .light_line_style(BLACK.mix(0.03))
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .draw()
            .drawn()?;
        for r in &rows {
            let s = r.series;
            let style = s.color.filled();
            let marker = s.marker;
            let outline = marker.outline(5);
            chart
                .draw_series(
                    r.points
                        .iter()
                        .map(|&c| EmptyElement::at(c) + Polygon::new(outline.clone(), style)),
                )
                .drawn()?;
            // The 1/√t line through the run's last point: where more CPU buys accuracy.
            // Clipped to the panel by hand: plotters clamps points outside the range to its
            // edge, which would bend the line.
            let (tl, el) = *r.points.last().expect("non-empty");
            let ta = x0.max(tl * (el / y1).powi(2));
            let tb = x1.min(tl * (el / y0).powi(2));
            if ta < tb {
                let line = [ta, tb].map(|t| (t, el * (tl / t).sqrt()));
                chart
                    .draw_series(LineSeries::new(line, s.color.stroke_width(1)))
                    .drawn()?;
            }
            if let Some((b, e)) = r.bias {
                let (level, dash) = if b > 2.0 * e { (b, 12) } else { (2.0 * e, 4) };
                chart
                    .draw_series(DashedLineSeries::new(
                        [(x0, level), (x1, level)],
                        dash,
                        5,
                        s.color.stroke_width(2),
                    ))
                    .drawn()?;
            }
        }
        Ok(())
    }
}
