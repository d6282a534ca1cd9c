//! N⟨ε²⟩ against the fluctuating-moment line: where each theory holds.

use super::frame::*;
use super::{Figure, PALETTE, Series};
use crate::theory::{Dim, Prediction};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// N⟨ε²⟩ of every sheared scene and of the paper's lines relative to the fluctuating
/// moment equations: where each theory holds, in percent, with the ±5% band.
pub struct TheoryRatio<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for TheoryRatio<'_> {
    fn stem(&self) -> String {
        "fig6-theory-ratio".into()
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let sheared: Vec<&Series> = self.series.iter().filter(|s| !s.hcs).collect();
        let data: SeriesPoints = points_of(sheared.iter().copied(), |p| {
            let e = p.summary.n_eps2?;
            let th = prediction(p.summary.alpha, Dim::new(p.summary.dim).ok()?)?.n_eps2_moments;
            Some(Pt::symmetric(
                p.summary.alpha,
                100.0 * (e.value / th - 1.0),
                100.0 * e.error / th,
            ))
        });
        let Some(range) = alpha_range(data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x))) else {
            return no_data(
                root,
                "No N⟨ε²⟩ estimates of sheared scenes in these results.",
            );
        };
        let dims = dims(self.series);
        let mut lines: Vec<Line> = Vec::new();
        let flat = |y: f64| vec![(range.0, y), (range.1, y)];
        lines.push((
            flat(0.0),
            MOMENTS.stroke_width(3),
            None,
            "fluctuating moment equations".into(),
        ));
        lines.push((flat(5.0), PALETTE[6].stroke_width(1), Some(4), "±5%".into()));
        lines.push((
            flat(-5.0),
            PALETTE[6].stroke_width(1),
            Some(4),
            String::new(),
        ));
        for (k, &d) in dims.iter().enumerate() {
            if !has(self.series, d, false) {
                continue;
            }
            let sfx = dim_suffix(&dims, d);
            let rel = |f: fn(&Prediction) -> f64| {
                curve(d, range, move |p| 100.0 * (f(p) / p.n_eps2_moments - 1.0))
            };
            let (ink, _) = inks(k);
            lines.push((
                rel(|p| p.n_eps2_ns),
                ink.stroke_width(2),
                None,
                format!("Eq. (4.6), Navier–Stokes η{sfx}"),
            ));
            lines.push((
                rel(|p| p.n_eps2_eta_g),
                ink.stroke_width(2),
                Some(10),
                format!("Eq. (4.6), Grad's η (rheological){sfx}"),
            ));
        }
        let (y0, y1) = extent(&data, &lines);
        // The data sit near 0 and the paper's lines fall towards small α: the legend goes
        // to the lower right, below where the lines rise towards α = 1.
        // (Room below only for a legend inside the chart.)
        let pad = (y1 - y0) * 0.06;
        let below = if strip_legend(lines.len(), data.len()) {
            1.0
        } else {
            2.5 + 4.0 * (dims.len() - 1) as f64
        };
        let frame = AlphaFrame {
            caption: "N⟨ε²⟩ against the fluctuating moment equations",
            y_desc: "N⟨ε²⟩ / fluctuating-moment value − 1  (%)",
            alpha: range,
            y: y0 - below * pad..y1 + pad,
            floor: f64::NEG_INFINITY,
            legend: Some(SeriesLabelPosition::LowerRight),
        };
        frame.draw(root, lines, &data)
    }
}
