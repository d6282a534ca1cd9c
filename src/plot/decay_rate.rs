//! Paper Fig. 3: the decay rate of C*(s) against α.

use super::frame::*;
use super::{Figure, Series};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Paper Fig. 3: the decay rate of C*(s) against α, with ζ̄0 and the moment-equation rate.
pub struct DecayRate<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for DecayRate<'_> {
    fn stem(&self) -> String {
        "fig3-decay-rate".into()
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let data = points(self.series, |p| {
            p.summary.decay_rate.as_ref().map(|f| (f.value, f.bar()))
        });
        let Some(range) = alpha_range(data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x))) else {
            return no_data(root, "No decay-rate fits in these results.");
        };
        let dims = dims(self.series);
        let mut lines = Vec::new();
        for (k, &d) in dims.iter().enumerate() {
            let (ink, _) = inks(k);
            let sfx = dim_suffix(&dims, d);
            if has(self.series, d, true) {
                lines.push(hcs_line(d, range, |p| p.hcs_decay_rate, "ζ̄₀/2", &sfx));
            }
            if !has(self.series, d, false) {
                continue;
            }
            lines.push((
                curve(d, range, |p| p.zeta0_bar),
                ink.stroke_width(2),
                None,
                format!("ζ̄₀ (the paper's rate){sfx}"),
            ));
            lines.push((
                curve(d, range, |p| p.moment_rate),
                ink.stroke_width(2),
                Some(10),
                format!("slowest rate of the moment equations{sfx}"),
            ));
        }
        let y1 = data
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.hi))
            .chain(lines.iter().flat_map(|l| l.0.iter().map(|p| p.1)))
            .fold(0.0, f64::max);
        let frame = AlphaFrame {
            caption: if self.series.iter().all(|s| s.hcs) {
                "Decay rate of the energy correlation C*(s), homogeneous cooling state"
            } else {
                "Decay rate of the energy correlation C*(s) (paper Fig. 3)"
            },
            y_desc: "decay rate γ  (per unit s = v₀ t/λ)",
            alpha: range,
            y: 0.0..y1 * 1.08,
            floor: 0.0,
            legend: None,
        };
        frame.draw(root, lines, &data)
    }
}
