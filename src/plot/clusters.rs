//! fig12: the cooling state's clusters, from the snapshots of one trajectory of each scene:
//! the density's structure factor S(k) at each snapshot time (`crate::fields`), and the
//! wavelength 2π/k* of its peak over time, beside the critical side L_c of the shear mode.
//!
//! The snapshots are large (16 MB for 2 × 10⁵ disks) and need not be kept: what the figure
//! shows is in each one's digest (`crate::snapshot::Digest`), which stays.

use super::Marker;
use super::frame::*;
use super::{Drawn, FONT, Figure, PALETTE};
use crate::fields::Shells;
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// One trajectory's structure factor over time.
#[derive(Clone, Debug, PartialEq)]
pub struct Clustering {
    pub scene: u32,
    pub trajectory: u64,
    /// (collisions per particle, S(k)) in time order.
    pub times: Vec<(f64, Shells)>,
}

pub struct Clusters<'a> {
    /// (what the scene is, its shear mode's critical side L_c if known, its clustering).
    pub scenes: Vec<(String, Option<f64>, &'a Clustering)>,
}

/// Light to dark blue along the snapshots' times.
fn ramp(t: f64) -> RGBColor {
    let (a, b) = ((158.0, 202.0, 225.0), (8.0, 48.0, 107.0));
    let mix = |x: f64, y: f64| (x + (y - x) * t.clamp(0.0, 1.0)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Panels shown side by side.
const SHOWN: usize = 3;

impl Figure for Clusters<'_> {
    fn stem(&self) -> String {
        "fig12-clusters".into()
    }

    fn size(&self) -> (u32, u32) {
        (
            (560 * self.scenes.len().clamp(1, SHOWN) as u32 + 40).max(900),
            1040,
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        if self.scenes.is_empty() {
            return no_data(root, "No snapshot series of cooling-state scenes.");
        }
        let root = root
            .titled(
                "Cooling state: the density's structure factor S(k) over time, and where it peaks",
                (FONT, CAPTION),
            )
            .drawn()?;
        let columns = root.split_evenly((1, self.scenes.len().min(SHOWN)));
        for ((label, lc, c), column) in self.scenes.iter().zip(columns.iter()) {
            let (top, bottom) = column.split_vertically(620);
            let (k0, k1) = c
                .times
                .iter()
                .flat_map(|(_, s)| s.k.iter().copied())
                .fold((f64::INFINITY, 0.0f64), |(a, b), k| (a.min(k), b.max(k)));
            let s1 = c
                .times
                .iter()
                .flat_map(|(_, s)| s.s.iter().copied())
                .fold(10.0f64, f64::max)
                * 2.0;
            let s0 = c
                .times
                .iter()
                .flat_map(|(_, s)| s.s.iter().copied())
                .filter(|v| *v > 0.0)
                .fold(0.5f64, f64::min)
                * 0.2;
            let (k0, k1) = (k0 * 0.9, k1 * 1.1);
            // The legends go in strips below their charts: at every time some curve crosses
            // each corner of these crowded plots.
            let kc = lc
                .map(|lc| std::f64::consts::TAU / lc)
                .filter(|kc| *kc > k0 && *kc < k1);
            let grey = RGBColor(128, 128, 128);
            let last = c.times.len().saturating_sub(1).max(1) as f64;
            let mut entries = vec![("ideal gas (S = 1)".to_string(), Swatch::Line(grey, 0))];
            if kc.is_some() {
                entries.push((
                    "2π over the shear mode's critical side".into(),
                    Swatch::Line(PALETTE[1], 6),
                ));
            }
            for (i, (cpp, _)) in c.times.iter().enumerate() {
                // The first and the last times name the ramp.
                if i == 0 || i + 1 == c.times.len() {
                    let RGBAColor(r, g, b, _) = ramp(i as f64 / last).to_rgba();
                    entries.push((
                        format!("{cpp:.0} collisions per particle"),
                        Swatch::Line(RGBColor(r, g, b), 0),
                    ));
                }
            }
            let (top, strip) = with_strip(&top, &entries)?;
            let mut chart = ChartBuilder::on(&top)
                .caption(label, (FONT, 18))
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(
                    (k0..k1).log_scale().with_key_points(log_ticks(k0, k1)),
                    (s0..s1).log_scale().with_key_points(log_ticks(s0, s1)),
                )
                .drawn()?;
            styled_mesh!(chart, "k σ", "S(k)");
            chart
                .draw_series(LineSeries::new(
                    [(k0, 1.0), (k1, 1.0)],
                    BLACK.mix(0.5).stroke_width(1),
                ))
                .drawn()?;
            if let Some(kc) = kc {
                let style = PALETTE[1].stroke_width(2);
                chart
                    .draw_series(DashedLineSeries::new(vec![(kc, s0), (kc, s1)], 6, 4, style))
                    .drawn()?;
            }
            for (i, (_, sh)) in c.times.iter().enumerate() {
                chart
                    .draw_series(LineSeries::new(
                        sh.k.iter().zip(&sh.s).map(|(&k, &s)| (k, s.max(s0))),
                        ramp(i as f64 / last).stroke_width(2),
                    ))
                    .drawn()?;
            }
            legend_strip(&strip, &entries)?;

            // The peak's wavelength over time (on a log axis: from the first time after
            // 0), in units of L_c where it is known.
            let scale = lc.unwrap_or(1.0);
            let peaks: Vec<((f64, f64), bool)> = c
                .times
                .iter()
                .filter(|(cpp, _)| *cpp > 0.0)
                .filter_map(|(cpp, sh)| {
                    let (k, _) = sh.peak()?;
                    Some((
                        (*cpp, std::f64::consts::TAU / k / scale),
                        sh.peak_resolved(),
                    ))
                })
                .collect();
            let points: Vec<(f64, f64)> = peaks.iter().map(|p| p.0).collect();
            let t0 = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
            let t1 = points.iter().map(|p| p.0).fold(0.0, f64::max);
            let side = c.times.first().map_or(1.0, |t| t.1.side) / scale;
            let (t0, t1) = if peaks.is_empty() {
                (1.0, 10.0)
            } else if t1 > t0 {
                (t0 * 0.8, t1 * 1.2)
            } else {
                (t0 * 0.5, t0 * 2.0)
            };
            let y1 = side * 1.15;
            let ink = PALETTE[0];
            let entries = [
                ("box side".to_string(), Swatch::Line(grey, 0)),
                (
                    "peak of S(k), above its neighbours by more than their error".into(),
                    Swatch::Marker(Marker::Circle, ink),
                ),
                (
                    "highest shell, not resolved".into(),
                    Swatch::Hollow(Marker::Circle, ink),
                ),
            ];
            let (bottom, strip) = with_strip(&bottom, &entries)?;
            let mut lower = ChartBuilder::on(&bottom)
                .margin(12)
                .x_label_area_size(45)
                .y_label_area_size(60)
                .build_cartesian_2d(
                    (t0..t1).log_scale().with_key_points(log_ticks(t0, t1)),
                    0.0..y1,
                )
                .drawn()?;
            let y_desc = if lc.is_some() {
                "peak wavelength / critical side"
            } else {
                "peak wavelength 2π/k* (σ)"
            };
            styled_mesh!(lower, "collisions per particle", y_desc);
            lower
                .draw_series(LineSeries::new(
                    [(t0, side), (t1, side)],
                    BLACK.mix(0.5).stroke_width(1),
                ))
                .drawn()?;
            lower
                .draw_series(LineSeries::new(points.iter().copied(), ink.stroke_width(2)))
                .drawn()?;
            // A peak is claimed only where the data resolve it (`Shells::peak_resolved`):
            // filled; elsewhere the point is only the highest shell: hollow.
            lower
                .draw_series(peaks.iter().map(|&(p, resolved)| {
                    let (fill, edge) = if resolved {
                        (ink.filled(), ink.filled())
                    } else {
                        (WHITE.filled(), ink.stroke_width(2))
                    };
                    EmptyElement::at(p)
                        + Circle::new((0, 0), 4, fill)
                        + Circle::new((0, 0), 4, edge)
                }))
                .drawn()?;
            legend_strip(&strip, &entries)?;
        }
        Ok(())
    }
}
