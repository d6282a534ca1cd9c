//! The density study: N⟨ε²⟩, the decay rate, the reduced shear rate a_s and −P_xy/p of the
//! sheared gas against the packing fraction φ, one line per (model, α), with the dilute
//! fluctuating-moment line beside N⟨ε²⟩ and Grad's closure of the Enskog equation beside a_s
//! and −P_xy/p. Drawn where a folder holds one model and α of the
//! sheared gas at three densities or more.

use super::data::{Est, ScenePlot};
use super::frame::*;
use super::{Drawn, FONT, Figure, Series, model_color};
use crate::theory::enskog::EnskogRheology;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// φ of a scene (a scene of another dimension than 2 or 3 is never written).
fn packing(p: &ScenePlot) -> f64 {
    crate::theory::Dim::new(p.summary.dim).map_or(f64::NAN, |d| {
        crate::theory::packing_fraction(d, p.summary.density)
    })
}

/// Sheared scenes grouped by (model, d, α), each by increasing φ; only groups of three
/// densities or more.
fn groups<'a>(series: &'a [Series<'a>]) -> Vec<(String, u32, f64, Vec<&'a ScenePlot>)> {
    let mut out: Vec<(String, u32, f64, Vec<&ScenePlot>)> = Vec::new();
    for p in series.iter().flat_map(|s| &s.scenes) {
        let s = &p.summary;
        if s.shear_rate == 0.0 || s.model == "langevin" {
            continue;
        }
        match out
            .iter_mut()
            .find(|g| g.0 == s.model && g.1 == s.dim && g.2 == s.alpha)
        {
            Some(g) => g.3.push(p),
            None => out.push((s.model.clone(), s.dim, s.alpha, vec![p])),
        }
    }
    for g in &mut out {
        g.3.sort_by(|a, b| packing(a).total_cmp(&packing(b)));
        g.3.dedup_by(|a, b| a.summary.density == b.summary.density);
    }
    out.retain(|g| g.3.len() >= 3);
    out.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)));
    out
}

pub fn any(series: &[Series]) -> bool {
    !groups(series).is_empty()
}

pub struct Density<'a> {
    pub series: &'a [Series<'a>],
}

type Quantity = fn(&ScenePlot) -> Option<Est>;

/// The theory line a panel carries: the dilute fluctuating-moment N⟨ε²⟩ (flat in φ), or a
/// quantity of Grad's closure of the Enskog equation along φ.
#[derive(Clone, Copy)]
enum Line {
    None,
    Moments,
    Enskog(fn(&EnskogRheology) -> f64),
}

impl Figure for Density<'_> {
    fn stem(&self) -> String {
        "fig11-density".into()
    }

    fn size(&self) -> (u32, u32) {
        (1600, 2200)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        // A column per α: the rheology of two α differs more than the models do.
        let mut alphas: Vec<f64> = groups(self.series).iter().map(|g| g.2).collect();
        alphas.sort_by(|a, b| b.total_cmp(a));
        alphas.dedup();
        let panels = root.split_evenly((4, alphas.len().max(1)));
        let quantities: [(&str, &str, Quantity, Line); 4] = [
            ("N⟨ε²⟩", "N⟨ε²⟩", |p| p.summary.n_eps2, Line::Moments),
            (
                "decay rate γ",
                "γ (units of v₀/λ)",
                |p| {
                    p.summary.decay_rate.as_ref().map(|f| Est {
                        value: f.value,
                        error: f.error,
                    })
                },
                Line::None,
            ),
            (
                "reduced shear rate aₛ = aλ/v₀",
                "aₛ",
                |p| p.summary.steady.as_ref()?.a_s,
                Line::Enskog(|e| e.a_s),
            ),
            (
                "shear stress over pressure, −P(xy)/p",
                "−P(xy) / p",
                |p| {
                    p.summary.steady.as_ref()?.p_xy.map(|e| Est {
                        value: -e.value,
                        error: e.error,
                    })
                },
                Line::Enskog(|e| -e.p_xy),
            ),
        ];
        for (row, (title, y_desc, f, line)) in quantities.into_iter().enumerate() {
            for (col, &alpha) in alphas.iter().enumerate() {
                let area = &panels[row * alphas.len() + col];
                self.draw_panel(area, alpha, title, y_desc, f, line)?;
            }
        }
        Ok(())
    }
}

impl Density<'_> {
    fn draw_panel<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        alpha: f64,
        title: &str,
        y_desc: &str,
        f: Quantity,
        line: Line,
    ) -> Result<()> {
        let mut groups = groups(self.series);
        groups.retain(|g| g.2 == alpha);
        let pts: Vec<Vec<(f64, Est)>> = groups
            .iter()
            .map(|g| {
                g.3.iter()
                    .filter_map(|p| Some((packing(p), f(p)?)))
                    .collect()
            })
            .collect();
        let x_max = pts.iter().flatten().map(|p| p.0).fold(0.0, f64::max);
        let x1 = x_max * 1.1;
        // Grad–Enskog along φ, one curve per dimension among the groups.
        let mut curves: Vec<(u32, Vec<(f64, f64)>)> = Vec::new();
        if let Line::Enskog(of) = line {
            for (_, d, alpha, _) in &groups {
                if curves.iter().any(|c| c.0 == *d) {
                    continue;
                }
                let Ok(dim) = crate::theory::Dim::new(*d) else {
                    continue;
                };
                let per_phi = crate::theory::packing_fraction(dim, 1.0);
                let curve: Vec<(f64, f64)> = (1..=40)
                    .filter_map(|k| {
                        let phi = x1 * k as f64 / 40.0;
                        EnskogRheology::new(*alpha, dim, phi / per_phi)
                            .ok()
                            .map(|e| (phi, of(&e)))
                    })
                    .collect();
                curves.push((*d, curve));
            }
        }
        let ys: Vec<f64> = pts
            .iter()
            .flatten()
            .flat_map(|(_, e)| [e.value - e.error, e.value + e.error])
            .chain(curves.iter().flat_map(|c| c.1.iter().map(|p| p.1)))
            .collect();
        if ys.is_empty() {
            return no_data(root, &format!("No {title} in these results."));
        }
        let (lo, hi) = ys
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| {
                (a.min(y), b.max(y))
            });
        let pad = 0.08 * (hi - lo).max(1e-3 * hi.abs());
        let mut chart = ChartBuilder::on(root)
            .caption(format!("{title}, α = {alpha}"), (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..x1, (lo - pad)..(hi + 5.0 * pad))
            .drawn()?;
        styled_mesh!(chart, "packing fraction φ", y_desc);
        for (d, curve) in &curves {
            let label = if curves.len() > 1 {
                format!("Grad's closure of the Enskog equation, d = {d}")
            } else {
                "Grad's closure of the Enskog equation".to_string()
            };
            chart
                .draw_series(LineSeries::new(
                    curve.iter().copied(),
                    BLACK.mix(0.6).stroke_width(2),
                ))
                .drawn()?
                .label(label)
                .legend(|(x, y)| {
                    PathElement::new([(x - 12, y), (x + 12, y)], BLACK.mix(0.6).stroke_width(2))
                });
        }
        if matches!(line, Line::Moments) {
            let mut done: Vec<(u32, f64)> = Vec::new();
            for (_, d, alpha, _) in &groups {
                if done.contains(&(*d, *alpha)) {
                    continue;
                }
                done.push((*d, *alpha));
                let Some(th) = crate::theory::Dim::new(*d)
                    .ok()
                    .and_then(|dim| prediction(*alpha, dim))
                else {
                    continue;
                };
                let y = th.n_eps2_moments;
                chart
                    .draw_series(DashedLineSeries::new(
                        [(0.0, y), (x1, y)],
                        8,
                        5,
                        BLACK.mix(0.6).stroke_width(2),
                    ))
                    .drawn()?
                    .label("fluctuating moment equations (dilute)")
                    .legend(legend_dashed!(BLACK.mix(0.6).stroke_width(2), 8));
            }
        }
        for ((model, d, _, _), pts) in groups.iter().zip(&pts) {
            let color = model_color(model);
            let style = color.stroke_width(2);
            chart
                .draw_series(pts.iter().map(|&(x, e)| {
                    ErrorBar::new_vertical(
                        x,
                        e.value - e.error,
                        e.value,
                        e.value + e.error,
                        style,
                        6,
                    )
                }))
                .drawn()?;
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|&(x, e)| (x, e.value)),
                    style,
                ))
                .drawn()?;
            let filled = model == "md";
            chart
                .draw_series(pts.iter().map(|&(x, e)| {
                    Circle::new(
                        (x, e.value),
                        5,
                        if filled {
                            color.filled()
                        } else {
                            color.stroke_width(2)
                        },
                    )
                }))
                .drawn()?
                .label(format!("{model}, d = {d}"))
                .legend(move |(x, y)| {
                    Circle::new(
                        (x, y),
                        5,
                        if filled {
                            color.filled()
                        } else {
                            color.stroke_width(2)
                        },
                    )
                });
        }
        finish_legend(&mut chart, SeriesLabelPosition::UpperLeft)
    }
}
