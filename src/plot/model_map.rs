//! The model map's picture (results/model-map/model-map.png): for d = 2 and 3 over (α, φ),
//! the cheapest model the planner certifies at 1%, 2% and 5% on N⟨ε²⟩ in the sheared gas
//! of N particles (regions), the Boltzmann DSMC's systematic as contours, and the evidence
//! points the fits rest on.

use super::{Drawn, FONT, Figure, PALETTE};
use crate::planner::evidence::Observable;
use crate::planner::map::{Answer, Gas, ModelMap};
use crate::planner::{PlanInput, Systematic, plan_by};
use crate::scene::ModelKind;
use crate::theory::{Dim, Prediction};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

pub struct MapFigure<'a> {
    pub map: &'a ModelMap,
    /// The particles of every scene drawn (its box in mean free paths follows from φ).
    pub particles: u64,
}

const TARGETS: [f64; 3] = [0.01, 0.02, 0.05];
const ALPHA: (f64, f64) = (0.6, 1.0);
const PHI: (f64, f64) = (0.0, 0.2);
const CELLS: (usize, usize) = (40, 40);
/// The durations the cells' costs assume (collisions per particle, the sample interval in
/// s): those of the paper's scene, of which only the Langevin equation's cost depends.
const DURATION: (f64, f64) = (4000.0, 0.05);
/// The contours of DSMC's systematic, in %.
const LEVELS: [f64; 4] = [-5.0, -2.0, 2.0, 5.0];

/// What a cell of the map runs at one target.
#[derive(Clone, Copy, PartialEq)]
enum Region {
    Model(ModelKind),
    /// MD, as no cheaper model is certified though the map knows some.
    Md,
    /// MD, as every cheaper model lies outside the map.
    Outside,
}

fn colour(r: Region) -> RGBColor {
    match r {
        Region::Model(ModelKind::Langevin) => PALETTE[4],
        Region::Model(ModelKind::Dsmc) => PALETTE[5],
        Region::Model(ModelKind::Enskog) => PALETTE[2],
        Region::Model(ModelKind::Spatial) => PALETTE[3],
        Region::Model(ModelKind::Md) | Region::Md => RGBColor(205, 205, 205),
        Region::Outside => WHITE,
    }
}

fn density_of(dim: Dim, phi: f64) -> f64 {
    match dim {
        Dim::Two => 4.0 * phi / std::f64::consts::PI,
        Dim::Three => 6.0 * phi / std::f64::consts::PI,
    }
}

/// Per cell: what runs at each of the targets, and DSMC's bias.
struct Cell {
    regions: [Region; TARGETS.len()],
    dsmc: Option<f64>,
}

impl MapFigure<'_> {
    fn cells(&self, dim: Dim) -> Vec<Vec<Cell>> {
        let (na, np) = CELLS;
        let alpha_of = |i: usize| ALPHA.0 + (i as f64 + 0.5) * (ALPHA.1 - ALPHA.0) / na as f64;
        let theory: Vec<Prediction> = (0..na)
            .map(|i| Prediction::new(alpha_of(i), dim).expect("α in (0, 1)"))
            .collect();
        (0..np)
            .map(|j| {
                let phi = PHI.0 + (j as f64 + 0.5) * (PHI.1 - PHI.0) / np as f64;
                (0..na)
                    .map(|i| {
                        let alpha = alpha_of(i);
                        let input = PlanInput {
                            dim,
                            particles: self.particles,
                            density: density_of(dim, phi),
                            alpha,
                            sheared: true,
                            target: 1.0,
                            target_given: true,
                            rate_target: None,
                            md_only: None,
                            collisions_per_particle: DURATION.0,
                            sample_every: DURATION.1,
                            cap: None,
                        };
                        // The planner's own rule at each target: a model's systematic and the
                        // statistics left to it, against MD's cost.
                        let regions = TARGETS.map(|target| {
                            let p = plan_by(
                                &PlanInput {
                                    target,
                                    ..input.clone()
                                },
                                self.map,
                                &theory[i],
                            );
                            let known = p
                                .candidates
                                .iter()
                                .any(|c| matches!(c.systematic, Systematic::Known { .. }));
                            match p.choice {
                                ModelKind::Md if known => Region::Md,
                                ModelKind::Md => Region::Outside,
                                m => Region::Model(m),
                            }
                        });
                        let gas = Gas {
                            dim: dim.get() as u32,
                            sheared: true,
                            alpha,
                            phi,
                            side: crate::planner::evidence::box_axis(
                                dim,
                                self.particles,
                                input.density,
                                alpha,
                                true,
                            ),
                        };
                        let dsmc = match self.map.predict(ModelKind::Dsmc, Observable::NEps2, &gas)
                        {
                            Answer::Known { bias, .. } => Some(100.0 * bias),
                            Answer::Unknown(_) => None,
                        };
                        Cell { regions, dsmc }
                    })
                    .collect()
            })
            .collect()
    }
}

/// The segments where the field crosses `level` (marching squares on the cell centres).
fn contour(cells: &[Vec<Cell>], level: f64) -> Vec<[(f64, f64); 2]> {
    let (na, np) = CELLS;
    let x = |i: f64| ALPHA.0 + (i + 0.5) * (ALPHA.1 - ALPHA.0) / na as f64;
    let y = |j: f64| PHI.0 + (j + 0.5) * (PHI.1 - PHI.0) / np as f64;
    let mut out = Vec::new();
    for j in 0..np - 1 {
        for i in 0..na - 1 {
            let corner = |di: usize, dj: usize| cells[j + dj][i + di].dsmc;
            let (Some(a), Some(b), Some(c), Some(d)) =
                (corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1))
            else {
                continue;
            };
            // Corners in order round the square, each edge from one to the next.
            let pts = [(0.0, 0.0, a), (1.0, 0.0, b), (1.0, 1.0, c), (0.0, 1.0, d)];
            let mut cross = Vec::new();
            for k in 0..4 {
                let (p, q) = (pts[k], pts[(k + 1) % 4]);
                if (p.2 - level) * (q.2 - level) < 0.0 {
                    let t = (level - p.2) / (q.2 - p.2);
                    cross.push((
                        x(i as f64 + p.0 + t * (q.0 - p.0)),
                        y(j as f64 + p.1 + t * (q.1 - p.1)),
                    ));
                }
            }
            if cross.len() >= 2 {
                out.push([cross[0], cross[1]]);
            }
            if cross.len() == 4 {
                out.push([cross[2], cross[3]]);
            }
        }
    }
    out
}

impl Figure for MapFigure<'_> {
    fn stem(&self) -> String {
        "model-map".into()
    }

    fn size(&self) -> (u32, u32) {
        (1500, 1000)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let (body, legend) = root.split_vertically(900);
        let rows = body.split_evenly((2, 3));
        for (r, dim) in [Dim::Two, Dim::Three].into_iter().enumerate() {
            let cells = self.cells(dim);
            let (na, np) = CELLS;
            let da = (ALPHA.1 - ALPHA.0) / na as f64;
            let dp = (PHI.1 - PHI.0) / np as f64;
            for (c, &target) in TARGETS.iter().enumerate() {
                let area = &rows[3 * r + c];
                let mut chart = ChartBuilder::on(area)
                    .caption(
                        format!(
                            "d = {}, {:.0}% on N⟨ε²⟩ (N = {})",
                            dim.get(),
                            100.0 * target,
                            self.particles
                        ),
                        (FONT, 19),
                    )
                    .margin(8)
                    .x_label_area_size(38)
                    .y_label_area_size(52)
                    .build_cartesian_2d(ALPHA.0..ALPHA.1, PHI.0..PHI.1)
                    .drawn()?;
                chart
                    .configure_mesh()
                    .disable_mesh()
                    .x_desc("α")
                    .y_desc("φ")
                    .label_style((FONT, 14))
                    .axis_desc_style((FONT, 16))
                    .draw()
                    .drawn()?;
                for (j, row) in cells.iter().enumerate() {
                    for (i, cell) in row.iter().enumerate() {
                        let (x0, y0) = (ALPHA.0 + i as f64 * da, PHI.0 + j as f64 * dp);
                        chart
                            .draw_series(std::iter::once(Rectangle::new(
                                [(x0, y0), (x0 + da, y0 + dp)],
                                colour(cell.regions[c]).filled(),
                            )))
                            .drawn()?;
                    }
                }
                for (k, &level) in LEVELS.iter().enumerate() {
                    let style = if level < 0.0 {
                        PALETTE[1].stroke_width(if k == 0 { 3 } else { 2 })
                    } else {
                        PALETTE[3].stroke_width(if k == LEVELS.len() - 1 { 3 } else { 2 })
                    };
                    chart
                        .draw_series(
                            contour(&cells, level)
                                .into_iter()
                                .map(|s| PathElement::new(s.to_vec(), style)),
                        )
                        .drawn()?;
                }
                let pts: Vec<(f64, f64)> = self
                    .map
                    .points
                    .iter()
                    .filter(|p| {
                        p.dim == dim.get() as u32
                            && p.sheared
                            && p.observable == Observable::NEps2
                            && p.model == ModelKind::Dsmc
                    })
                    .map(|p| (p.alpha, p.phi))
                    .collect();
                chart
                    .draw_series(
                        pts.iter()
                            .map(|&(a, f)| Circle::new((a, f), 4, BLACK.stroke_width(2))),
                    )
                    .drawn()?;
            }
        }
        // The legend: the regions, the contours and the points.
        let items: [(&str, Option<RGBColor>); 5] = [
            ("Langevin", Some(colour(Region::Model(ModelKind::Langevin)))),
            ("DSMC", Some(colour(Region::Model(ModelKind::Dsmc)))),
            (
                "Enskog DSMC",
                Some(colour(Region::Model(ModelKind::Enskog))),
            ),
            ("MD (no cheaper model certified)", Some(colour(Region::Md))),
            ("MD (outside the map)", None),
        ];
        let text = (FONT, 16).into_font();
        let mut x = 20;
        for (label, fill) in items {
            let rect = Rectangle::new([(x, 20), (x + 22, 42)], BLACK.stroke_width(1));
            if let Some(f) = fill {
                legend
                    .draw(&Rectangle::new([(x, 20), (x + 22, 42)], f.filled()))
                    .drawn()?;
            }
            legend.draw(&rect).drawn()?;
            legend
                .draw(&Text::new(label.to_string(), (x + 30, 22), text.clone()))
                .drawn()?;
            x += 40 + 9 * label.chars().count() as i32;
        }
        let y = 68;
        let mut x = 20;
        for (label, style) in [
            ("DSMC −5%, −2%", PALETTE[1].stroke_width(3)),
            ("DSMC +2%, +5%", PALETTE[3].stroke_width(3)),
        ] {
            legend
                .draw(&PathElement::new(vec![(x, y), (x + 30, y)], style))
                .drawn()?;
            legend
                .draw(&Text::new(label.to_string(), (x + 38, y - 9), text.clone()))
                .drawn()?;
            x += 60 + 9 * label.chars().count() as i32;
        }
        legend
            .draw(&Circle::new((x + 8, y), 4, BLACK.stroke_width(2)))
            .drawn()?;
        legend
            .draw(&Text::new(
                "evidence: DSMC beside MD (any box)".to_string(),
                (x + 20, y - 9),
                text,
            ))
            .drawn()?;
        Ok(())
    }
}
