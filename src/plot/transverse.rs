//! The slowest transverse velocity mode of MD without shear: its time correlation in units
//! of the theory's correlation time (where fluctuating hydrodynamics is the line e^{−x}); its
//! decay rate against (kλ)², where the theory is the straight line νk² − b for each α (b the
//! anti-drag; νk² in the elastic gas), crossing zero at the critical side; and the viscosity
//! the rate implies, (γ⊥ + b)/k², over the Navier–Stokes one: what is left once the exact
//! k → 0 limit −b is taken out.

use super::data::ScenePlot;
use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE, Series};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Scenes with a transverse-mode entry below the critical side, grouped by (d, α), each
/// group by increasing box.
fn groups<'a>(series: &'a [Series<'a>]) -> Vec<(f64, u32, Vec<&'a ScenePlot>)> {
    let mut out: Vec<(f64, u32, Vec<&ScenePlot>)> = Vec::new();
    for p in series.iter().flat_map(|s| &s.scenes) {
        // Past the critical side the mode grows: no decay to set against the theory.
        let past_critical = p.critical_ratio().is_some_and(|x| x > 1.0);
        if p.summary.transverse.is_none() || p.transverse.is_empty() || past_critical {
            continue;
        }
        let (a, d) = (p.summary.alpha, p.summary.dim);
        match out.iter_mut().find(|g| g.0 == a && g.1 == d) {
            Some(g) => g.2.push(p),
            None => out.push((a, d, vec![p])),
        }
    }
    for g in &mut out {
        g.2.sort_by_key(|p| p.summary.particles);
    }
    out.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    out
}

/// Whether any scene of `series` kept the transverse mode.
pub fn any(series: &[Series]) -> bool {
    !groups(series).is_empty()
}

fn group_label(alpha: f64, d: u32) -> String {
    if alpha == 1.0 {
        format!("elastic gas, d = {d}")
    } else {
        format!("cooling state, α = {alpha}, d = {d}")
    }
}

pub struct Transverse<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for Transverse<'_> {
    fn stem(&self) -> String {
        "fig10-transverse".into()
    }

    fn size(&self) -> (u32, u32) {
        (2100, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let (left, rest) = root.split_horizontally(700);
        let (middle, right) = rest.split_horizontally(700);
        self.draw_correlation(&left)?;
        self.draw_rates(&middle)?;
        self.draw_viscosity(&right)
    }
}

impl Transverse<'_> {
    fn draw_correlation<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let groups = groups(self.series);
        if groups.is_empty() {
            return no_data(root, "No transverse-mode correlations in these results.");
        }
        let (x1, y0, y1) = (4.0, 0.01, 1.5);
        let mut chart = ChartBuilder::on(root)
            .caption(
                "Transverse velocity mode: C⊥ against the theory's time",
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
            "γₜₕ s  (γₜₕ = νk² − b, Navier–Stokes, dilute)",
            "C⊥(s), one line per box"
        );
        let theory: Vec<(f64, f64)> = (0..=80)
            .map(|i| x1 * i as f64 / 80.0)
            .map(|x| (x, (-x).exp()))
            .collect();
        chart
            .draw_series(LineSeries::new(theory, BLACK.stroke_width(3)))
            .drawn()?
            .label("fluctuating hydrodynamics: exp(−γₜₕ s)")
            .legend(legend_line(BLACK.stroke_width(3)));
        for (k, (alpha, d, scenes)) in groups.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            for (j, p) in scenes.iter().enumerate() {
                let Some(t) = &p.summary.transverse else {
                    continue;
                };
                if t.theory_rate <= 0.0 {
                    continue;
                }
                let pts: Vec<(f64, f64)> = p
                    .transverse
                    .iter()
                    .map(|r| (r[0] * t.theory_rate, r[1]))
                    .take_while(|&(x, c)| x <= x1 && c > y0)
                    .collect();
                // Larger boxes lighter: the order of each group's lines.
                let shade = 1.0 - 0.55 * j as f64 / scenes.len().max(2) as f64;
                let drawn = chart
                    .draw_series(LineSeries::new(pts, color.mix(shade).stroke_width(2)))
                    .drawn()?;
                if j == 0 {
                    drawn
                        .label(format!(
                            "{}: {} boxes, lighter = larger",
                            group_label(*alpha, *d),
                            scenes.len()
                        ))
                        .legend(legend_line(color.stroke_width(2)));
                }
            }
        }
        finish_legend(&mut chart, SeriesLabelPosition::UpperRight)
    }

    fn draw_rates<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let groups = groups(self.series);
        if groups.is_empty() {
            return no_data(root, "No transverse-mode rates in these results.");
        }
        let k2 = |p: &ScenePlot| p.summary.transverse.as_ref().map(|t| t.k_lambda.powi(2));
        let x1 = groups
            .iter()
            .flat_map(|g| g.2.iter())
            .filter(|p| {
                p.summary
                    .transverse
                    .as_ref()
                    .is_some_and(|t| t.rate.is_some())
            })
            .filter_map(|p| k2(p))
            .fold(1.0, f64::max)
            * 1.1;
        let rates: Vec<f64> = groups
            .iter()
            .flat_map(|g| g.2.iter())
            .filter_map(|p| p.summary.transverse.as_ref()?.rate.map(|r| r.value))
            .collect();
        let y1 = rates.iter().copied().fold(0.5, f64::max) * 1.25;
        let y0 = -0.35;
        let mut chart = ChartBuilder::on(root)
            .caption("Its decay rate against (kλ)², k = 2π/L", (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..x1, y0..y1)
            .drawn()?;
        styled_mesh!(chart, "(kλ)²", "decay rate γ⊥ (units of v₀/λ)");
        chart
            .draw_series(LineSeries::new(
                [(0.0, 0.0), (x1, 0.0)],
                BLACK.mix(0.4).stroke_width(1),
            ))
            .drawn()?;
        for (k, (alpha, d, scenes)) in groups.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let (n, dim) = (
                scenes[0].summary.density,
                crate::theory::Dim::new(*d).map_err(anyhow::Error::msg)?,
            );
            // νk² − b at each k of the axis: the box of side 2π/(kλ) mean free paths, b the
            // group's anti-drag (the same in every box of one α).
            let b = scenes[0]
                .summary
                .transverse
                .as_ref()
                .map_or(0.0, |t| t.anti_drag_rate);
            let line: Vec<(f64, f64)> = (1..=100)
                .map(|i| x1 * i as f64 / 100.0)
                .map(|x| {
                    let side = std::f64::consts::TAU / (x.sqrt() * n);
                    let rate = crate::theory::stability::shear_viscous_rate(*alpha, dim, n, side);
                    (x, rate - b)
                })
                .filter(|&(_, y)| y >= y0 && y <= y1)
                .collect();
            chart
                .draw_series(DashedLineSeries::new(line, 8, 5, color.stroke_width(2)))
                .drawn()?
                .label(format!("{}: νk² − b", group_label(*alpha, *d)))
                .legend(legend_dashed!(color.stroke_width(2), 8));
            let pts: Vec<(f64, f64, f64)> = scenes
                .iter()
                .filter_map(|p| {
                    let r = p.summary.transverse.as_ref()?.rate?;
                    Some((k2(p)?, r.value, r.error))
                })
                .collect();
            points(
                &mut chart,
                &pts,
                color,
                format!("{}: MD", group_label(*alpha, *d)),
            )?;
        }
        finish_legend(&mut chart, SeriesLabelPosition::UpperLeft)
    }

    /// (γ⊥ + b)/(νk²): the viscosity the measured rate implies over the Navier–Stokes one.
    fn draw_viscosity<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let groups = groups(self.series);
        let ratio = |p: &ScenePlot| -> Option<(f64, f64, f64)> {
            let t = p.summary.transverse.as_ref()?;
            let r = t.rate?;
            Some((
                t.k_lambda.powi(2),
                (r.value + t.anti_drag_rate) / t.viscous_rate,
                r.error / t.viscous_rate,
            ))
        };
        let pts: Vec<Vec<(f64, f64, f64)>> = groups
            .iter()
            .map(|g| g.2.iter().filter_map(|p| ratio(p)).collect())
            .collect();
        if pts.iter().all(Vec::is_empty) {
            return no_data(root, "No transverse-mode rates in these results.");
        }
        let x1 = pts.iter().flatten().map(|p| p.0).fold(1.0, f64::max) * 1.1;
        let (y0, y1) = (0.7, 1.15);
        let mut chart = ChartBuilder::on(root)
            .caption("The viscosity it implies: (γ⊥ + b)/(νk²)", (FONT, CAPTION))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..x1, y0..y1)
            .drawn()?;
        styled_mesh!(chart, "(kλ)²", "ν(k) / ν (Navier–Stokes, dilute)");
        chart
            .draw_series(LineSeries::new(
                [(0.0, 1.0), (x1, 1.0)],
                BLACK.stroke_width(2),
            ))
            .drawn()?
            .label("Navier–Stokes")
            .legend(legend_line(BLACK.stroke_width(2)));
        for (k, ((alpha, d, _), pts)) in groups.iter().zip(&pts).enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|&(x, y, _)| (x, y)),
                    color.mix(0.5).stroke_width(1),
                ))
                .drawn()?;
            points(&mut chart, pts, color, group_label(*alpha, *d))?;
        }
        finish_legend(&mut chart, SeriesLabelPosition::LowerLeft)
    }
}

/// Points (x, y, error) with their error bars, in one colour, under one legend entry.
fn points<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    pts: &[(f64, f64, f64)],
    color: RGBColor,
    label: String,
) -> Result<()> {
    chart
        .draw_series(
            pts.iter().map(|&(x, y, e)| {
                ErrorBar::new_vertical(x, y - e, y, y + e, color.stroke_width(1), 6)
            }),
        )
        .drawn()?;
    chart
        .draw_series(
            pts.iter()
                .map(|&(x, y, _)| Circle::new((x, y), 5, color.filled())),
        )
        .drawn()?
        .label(label)
        .legend(move |(x, y)| Circle::new((x, y), 5, color.filled()));
    Ok(())
}
