//! Paper Fig. 1: N⟨ε²⟩ against α with the theory's lines.

use super::frame::*;
use super::{Figure, PALETTE, Series};
use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Paper Fig. 1: N⟨ε²⟩ against α with the theory's lines.
pub struct NEps2<'a> {
    pub series: &'a [Series<'a>],
}

impl Figure for NEps2<'_> {
    fn stem(&self) -> String {
        "fig1-n-eps2".into()
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<()> {
        let data = points(self.series, |p| {
            p.summary
                .n_eps2
                .map(|e| (e.value, [e.value - e.error, e.value + e.error]))
        });
        let Some(range) = alpha_range(data.iter().flat_map(|(_, p)| p.iter().map(|q| q.x))) else {
            return no_data(root, "No N⟨ε²⟩ estimates in these results.");
        };
        let dims = dims(self.series);
        let mut lines: Vec<Line> = Vec::new();
        for (k, &d) in dims.iter().enumerate() {
            let (ink, moments) = inks(k);
            let sfx = dim_suffix(&dims, d);
            if has(self.series, d, true) {
                lines.push(hcs_line(d, range, |p| p.hcs_n_eps2, "4 a₃₃", &sfx));
                lines.push((
                    curve(d, range, |p| p.hcs_n_eps2_moments),
                    PALETTE[6].stroke_width(2),
                    Some(10),
                    format!("homogeneous cooling state, moment equations, 4(1 − α²)/d{sfx}"),
                ));
            }
            if !has(self.series, d, false) {
                continue;
            }
            let ns = curve(d, range, |p| p.n_eps2_ns);
            let ns_u = curve(d, range, |p| p.n_eps2_untruncated);
            let g = curve(d, range, |p| p.n_eps2_eta_g);
            let g_u = curve(d, range, |p| p.n_eps2_eta_g_untruncated);
            let differ = |a: &[(f64, f64)], b: &[(f64, f64)]| {
                a.iter()
                    .zip(b)
                    .map(|(x, y)| (x.1 / y.1 - 1.0).abs())
                    .fold(0.0, f64::max)
            };
            let (dns, dg) = (differ(&ns, &ns_u), differ(&g, &g_u));
            lines.push((
                curve(d, range, |p| p.n_eps2_moments),
                moments.stroke_width(3),
                None,
                format!("fluctuating moment equations{sfx}"),
            ));
            lines.push((
                ns,
                ink.stroke_width(2),
                None,
                format!("Eq. (4.6), Navier–Stokes η{sfx}"),
            ));
            lines.push((
                g,
                ink.stroke_width(2),
                Some(10),
                format!("Eq. (4.6), Grad's η (rheological){sfx}"),
            ));
            // The O(a₂²) truncation of Eq. (4.6) matters only where the lines separate.
            if dns > 2e-3 {
                lines.push((
                    ns_u,
                    PALETTE[6].stroke_width(1),
                    None,
                    format!("Eq. (4.5) untruncated, Navier–Stokes η{sfx}"),
                ));
            }
            if dg > 2e-3 {
                lines.push((
                    g_u,
                    PALETTE[6].stroke_width(1),
                    Some(6),
                    format!("Eq. (4.5) untruncated, Grad's η{sfx}"),
                ));
            }
        }
        let (y0, y1) = extent(&data, &lines);
        let pad = (y1 - y0) * 0.06;
        let frame = AlphaFrame {
            // The paper's Fig. 1 is the sheared gas; a cooling state alone is not it.
            caption: if self.series.iter().all(|s| s.hcs) {
                "Total energy fluctuations of the homogeneous cooling state"
            } else {
                "Total energy fluctuations (paper Fig. 1)"
            },
            y_desc: "N⟨ε²⟩  (units of ⟨e⟩²)",
            alpha: range,
            y: (y0 - pad).min(1.0)..y1 + pad,
            floor: f64::NEG_INFINITY,
            legend: None,
        };
        frame.draw(root, lines, &data)
    }
}
