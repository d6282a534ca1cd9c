//! A picture of one snapshot of the flow (`crate::snapshot`): on the left the particles
//! coloured by one component of their peculiar velocity (the one whose coarse-grained field
//! varies most: along x in a shear band, along y in the HCS's shear wave along x), with the
//! coarse-grained velocity field as arrows; on the right the coarse-grained density. Spheres (d = 3) are shown as the slab
//! around the box's middle plane z = L/2.

use super::{Drawn, FONT, Figure};
use crate::snapshot::Snapshot;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Coarse-graining cells per side: arrows, and the density map.
const ARROW_CELLS: usize = 12;
/// Density cells hold this many particles on average (between 8² and 128² cells: a box of
/// 2 × 10⁵ disks shows its clusters in cells of 25σ, the paper's 2000 disks in 16²).
const PER_DENSITY_CELL: f64 = 8.0;
/// Peculiar velocities beyond this many thermal speeds take the end colours.
const COLOUR_RANGE: f64 = 2.0;
/// The slab of spheres shown: |z − L/2| below this fraction of L (at least one σ).
const SLAB: f64 = 0.1;

pub struct SnapshotFigure<'a> {
    pub shot: &'a Snapshot,
    /// What the scene is ("md d=2 N=2000 α=0.7, HCS"), for the title.
    pub label: String,
    /// The results folder's name.
    pub run: String,
}

/// Blue (negative) through white to red (positive), for v in [−1, 1].
fn diverging(v: f64) -> RGBColor {
    let v = v.clamp(-1.0, 1.0);
    let mix =
        |a: u8, b: u8, t: f64| (f64::from(a) + (f64::from(b) - f64::from(a)) * t).round() as u8;
    let (white, blue, red) = ((247, 247, 247), (33, 102, 172), (178, 24, 43));
    let (end, t) = if v < 0.0 { (blue, -v) } else { (red, v) };
    RGBColor(
        mix(white.0, end.0, t),
        mix(white.1, end.1, t),
        mix(white.2, end.2, t),
    )
}

/// White (empty) through grey to black (at `max` times the mean density).
fn grey(v: f64, max: f64) -> RGBColor {
    let t = (v / max).clamp(0.0, 1.0);
    let c = (255.0 * (1.0 - t)).round() as u8;
    RGBColor(c, c, c)
}

impl SnapshotFigure<'_> {
    /// The particles shown: every disk, or the spheres of the middle slab.
    fn shown(&self) -> Vec<&([f64; 3], [f64; 3])> {
        let c = &self.shot.config;
        let half = (SLAB * c.side).max(1.0);
        c.particles
            .iter()
            .filter(|(r, _)| c.dim == 2 || (r[2] - 0.5 * c.side).abs() < half)
            .collect()
    }
}

impl Figure for SnapshotFigure<'_> {
    fn stem(&self) -> String {
        format!(
            "snapshot-{}",
            self.shot.file_name().trim_end_matches(".xyz")
        )
    }

    fn size(&self) -> (u32, u32) {
        (1400, 760)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let c = &self.shot.config;
        let l = c.side;
        let shown = self.shown();
        let n = shown.len().max(1) as f64;
        // The snapshot's own temperature sets the colour scale.
        let t = shown
            .iter()
            .map(|(_, v)| v.iter().map(|x| x * x).sum::<f64>())
            .sum::<f64>()
            / (n * c.dim as f64);
        let thermal = t.sqrt().max(f64::MIN_POSITIVE);
        let slab = if c.dim == 3 {
            format!(
                "; the slab |z − L/2| < {:.1}σ ({} of {})",
                (SLAB * l).max(1.0),
                shown.len(),
                c.particles.len()
            )
        } else {
            String::new()
        };
        let title = format!(
            "{}: {}, trajectory {} at {:.0} collisions per particle{slab}",
            self.run, self.label, self.shot.trajectory, self.shot.cpp
        );
        let root = root.titled(&title, (FONT, 18)).drawn()?;
        let (left, right) = root.split_horizontally(700);

        // The coarse-grained velocity field, which also picks the colour's component.
        let g = ARROW_CELLS;
        let w = l / g as f64;
        let mut flow = vec![([0.0f64; 2], 0usize); g * g];
        for (r, v) in &shown {
            let (i, j) = (cell(r[0], w, g), cell(r[1], w, g));
            let f = &mut flow[j * g + i];
            f.0[0] += v[0];
            f.0[1] += v[1];
            f.1 += 1;
        }
        let means: Vec<(usize, [f64; 2])> = flow
            .iter()
            .enumerate()
            .filter(|(_, f)| f.1 > 0)
            .map(|(k, f)| (k, [f.0[0] / f.1 as f64, f.0[1] / f.1 as f64]))
            .collect();
        let spread = |a: usize| means.iter().map(|(_, u)| u[a] * u[a]).sum::<f64>();
        let axis = if spread(1) > spread(0) { 1 } else { 0 };
        let name = ["x", "y"][axis];
        let fastest = means
            .iter()
            .map(|(_, u)| u[0].hypot(u[1]))
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);

        // Particles and the velocity field.
        let mut chart = panel(
            &left,
            format!(
                "colour: peculiar {name} velocity / √T (blue −{COLOUR_RANGE}, red +{COLOUR_RANGE}); arrows: mean velocity in {ARROW_CELLS}² cells, the longest {:.2} √T",
                fastest / thermal
            ),
            l,
        )?;
        let (x_px, _) = chart.plotting_area().get_pixel_range();
        let px_per_sigma = (x_px.end - x_px.start) as f64 / l;
        // At least 2 pixels: a dilute gas of σ-sized disks would be dust.
        let radius = (0.5 * px_per_sigma).round().max(2.0) as i32;
        chart
            .draw_series(shown.iter().map(|(r, v)| {
                let colour = diverging(v[axis] / thermal / COLOUR_RANGE);
                Circle::new((r[0], r[1]), radius, colour.filled())
            }))
            .drawn()?;
        for (k, u) in &means {
            let (cx, cy) = (((k % g) as f64 + 0.5) * w, ((k / g) as f64 + 0.5) * w);
            let s = 0.9 * w / fastest;
            let (dx, dy) = (u[0] * s, u[1] * s);
            let tip = (cx + 0.5 * dx, cy + 0.5 * dy);
            let tail = (cx - 0.5 * dx, cy - 0.5 * dy);
            let head = 0.3 * dx.hypot(dy);
            let ang = dy.atan2(dx);
            let barb = |turn: f64| {
                (
                    tip.0 - head * (ang + turn).cos(),
                    tip.1 - head * (ang + turn).sin(),
                )
            };
            let style = BLACK.stroke_width(2);
            chart
                .draw_series([
                    PathElement::new(vec![tail, tip], style),
                    PathElement::new(vec![barb(0.5), tip, barb(-0.5)], style),
                ])
                .drawn()?;
        }
        axes(&mut chart)?;

        // Density.
        let g = ((n / PER_DENSITY_CELL).sqrt().floor() as usize).clamp(8, 128);
        let w = l / g as f64;
        let mut count = vec![0usize; g * g];
        for (r, _) in &shown {
            count[cell(r[1], w, g) * g + cell(r[0], w, g)] += 1;
        }
        let mean = n / (g * g) as f64;
        let densest = count.iter().copied().max().unwrap_or(0) as f64 / mean;
        let top = densest.max(2.0);
        let mut chart = panel(
            &right,
            format!(
                "density in {g}² cells over its mean: white 0, black {top:.1} (densest {densest:.2})"
            ),
            l,
        )?;
        chart
            .draw_series(count.iter().enumerate().map(|(k, &m)| {
                let (i, j) = ((k % g) as f64, (k / g) as f64);
                Rectangle::new(
                    [(i * w, j * w), ((i + 1.0) * w, (j + 1.0) * w)],
                    grey(m as f64 / mean, top).filled(),
                )
            }))
            .drawn()?;
        axes(&mut chart)
    }
}

type Panel<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A square panel of the box [0, L)²; its axes are drawn by [`axes`] once it is filled.
fn panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: String,
    l: f64,
) -> Result<Panel<'a, DB>> {
    let chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 15))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..l, 0.0..l)
        .drawn()?;
    Ok(chart)
}

/// The axes in σ, drawn over what fills the panel: a disk or a cell at the box's edge
/// drawn after them would cut the axis line, a gap that reads as a line across the box.
fn axes<DB: DrawingBackend>(chart: &mut Panel<'_, DB>) -> Result<()> {
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x / σ")
        .y_desc("y / σ")
        .label_style((FONT, 13))
        .draw()
        .drawn()
}

fn cell(x: f64, w: f64, g: usize) -> usize {
    ((x / w).floor().max(0.0) as usize).min(g - 1)
}
