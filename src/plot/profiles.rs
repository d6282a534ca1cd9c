//! fig13: the sheared gas' profiles along the velocity gradient, time-averaged over the
//! snapshots of one trajectory of each scene (`crate::fields::average`): density,
//! temperature and u_x − a y, each snapshot moved so that the crest of its strongest lowest
//! mode lies at the box's middle. What the Fourier-mode detector measures, as a shape,
//! beside what the same alignment makes of pure noise (an aligned crest is never zero) and
//! the pressure nT (whether the layers balance at a uniform pressure).
//!
//! As for fig12, the snapshots' digests (`crate::snapshot::Digest`) keep what the figure
//! shows once the XYZ files are gone.

use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE};
use crate::fields::{Crest, Profiles};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

#[derive(Clone, Debug, PartialEq)]
pub struct SceneProfiles {
    pub scene: u32,
    pub trajectory: u64,
    pub profiles: Profiles,
}

pub struct ProfilesFigure<'a> {
    /// (what the scene is, its profiles, the uₓ crest an ideal gas of its N and T_x/T would
    /// show after the same alignment).
    pub scenes: Vec<(String, &'a SceneProfiles, Option<f64>)>,
}

impl Figure for ProfilesFigure<'_> {
    fn stem(&self) -> String {
        "fig13-profiles".into()
    }

    fn size(&self) -> (u32, u32) {
        (1500, 620)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        if self.scenes.is_empty() {
            return no_data(root, "No snapshot series of sheared scenes.");
        }
        let root = root
            .titled(
                "Sheared gas: profiles along the gradient y, time-averaged with each snapshot's crest moved to the middle",
                (FONT, CAPTION),
            )
            .drawn()?;
        let panels = root.split_evenly((1, 3));
        // Every scene aligned on the same mode names it on the axis; else each its own.
        let crests: Vec<Crest> = self
            .scenes
            .iter()
            .map(|(_, s, _)| s.profiles.crest)
            .collect();
        let x_desc = if crests.iter().all(|c| *c == crests[0]) {
            format!("y / L ({} crest at ½)", crests[0].name())
        } else {
            "y / L (crest at ½)".to_string()
        };
        let descs = [
            "density / mean density",
            "temperature (solid), pressure nT (dashed) / mean",
            "(uₓ − a y) / √(mean temperature)",
        ];
        for (f, panel) in panels.iter().enumerate() {
            let values = self.scenes.iter().flat_map(|(_, s, _)| {
                s.profiles.fields[f]
                    .iter()
                    .filter(|v| v.0.is_finite())
                    .flat_map(|v| [v.0 - v.1, v.0 + v.1])
            });
            // The temperature panel carries the pressure nT too: its range holds both.
            let pressures = self.scenes.iter().flat_map(|(_, s, _)| {
                let p = &s.profiles;
                p.fields[0]
                    .iter()
                    .zip(&p.fields[1])
                    .filter(|_| f == 1)
                    .map(|(n, t)| n.0 * t.0)
                    .filter(|v| v.is_finite())
            });
            let values = values.chain(pressures);
            let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
            let reference = if f == 2 { 0.0 } else { 1.0 };
            let (lo, hi) = (lo.min(reference), hi.max(reference));
            let pad = 0.08 * (hi - lo).max(1e-3);
            // The velocity panel's legend goes below its curves, in room of its own: the
            // waves' ends reach the panel's foot on both sides.
            let room = if f == 2 { 0.45 * (hi - lo) } else { 0.0 };
            let mut chart = ChartBuilder::on(panel)
                .margin(14)
                .x_label_area_size(45)
                .y_label_area_size(65)
                .build_cartesian_2d(0.0..1.0, (lo - pad - room)..(hi + pad))
                .drawn()?;
            styled_mesh!(chart, &x_desc, descs[f]);
            chart
                .draw_series(LineSeries::new(
                    [(0.0, reference), (1.0, reference)],
                    BLACK.mix(0.5).stroke_width(1),
                ))
                .drawn()?
                .label("homogeneous")
                .legend(legend_line(BLACK.mix(0.5).stroke_width(1)));
            for (k, (label, s, noise)) in self.scenes.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                let p = &s.profiles;
                let pts: Vec<(f64, (f64, f64))> =
                    p.y.iter()
                        .zip(&p.fields[f])
                        .filter(|(_, v)| v.0.is_finite())
                        .map(|(&y, &v)| (y, v))
                        .collect();
                chart
                    .draw_series(pts.iter().map(|&(y, (m, e))| {
                        PathElement::new(
                            vec![(y, m - e), (y, m + e)],
                            color.mix(0.6).stroke_width(1),
                        )
                    }))
                    .drawn()?;
                let series = chart
                    .draw_series(LineSeries::new(
                        pts.iter().map(|&(y, (m, _))| (y, m)),
                        color.stroke_width(2),
                    ))
                    .drawn()?;
                if f == 2 {
                    series
                        .label(format!("{label} ({} snapshots)", p.snapshots))
                        .legend(legend_line(color.stroke_width(2)));
                }
                if f == 1 {
                    let pressure = p.y.iter().zip(p.fields[0].iter().zip(&p.fields[1]));
                    chart
                        .draw_series(DashedLineSeries::new(
                            pressure
                                .filter(|(_, (n, t))| n.0.is_finite() && t.0.is_finite())
                                .map(|(&y, (n, t))| (y, n.0 * t.0)),
                            6,
                            4,
                            color.stroke_width(2),
                        ))
                        .drawn()?;
                }
                if f == 2
                    && let Some(a) = noise
                    && p.crest == Crest::Velocity
                {
                    chart
                        .draw_series(DashedLineSeries::new(
                            (0..=100).map(|j| {
                                let y = j as f64 / 100.0;
                                (y, a * (std::f64::consts::TAU * (y - 0.5)).cos())
                            }),
                            6,
                            4,
                            color.mix(0.7).stroke_width(1),
                        ))
                        .drawn()?
                        .label(format!("noise so aligned, √(πTₓ/(NT)) = {a:.4}"))
                        .legend(legend_line(color.mix(0.7).stroke_width(1)));
                }
            }
            if f == 2 {
                finish_legend(&mut chart, SeriesLabelPosition::LowerMiddle)?;
            }
        }
        Ok(())
    }
}
