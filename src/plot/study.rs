//! What a study varies, read from its scenes, and so which figures read along it.
//!
//! A figure against α drawn for a study of the box side or the density puts scenes that
//! differ in something else side by side at one abscissa: the numbers are right, the
//! figure is not one to read. So `usf plot` draws a figure only when the scenes vary along
//! its axis (docs/results.md, "Which figures a folder gets").

use super::Series;
use super::data::ScenePlot;

/// The axes along which the scenes of the folders drawn together vary.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Study {
    /// One gas (model, d, flow, N, n) at two restitution coefficients or more.
    pub alpha: bool,
    /// One (model, d, flow, α, n) in two boxes or more.
    pub box_side: bool,
    /// One (model, d, flow, α) at two densities or more.
    pub density: bool,
    /// Two models or more.
    pub models: bool,
}

impl Study {
    pub fn of(series: &[Series]) -> Study {
        let scenes: Vec<&ScenePlot> = series
            .iter()
            .flat_map(|s| s.scenes.iter().copied())
            .collect();
        // Whether two scenes agree on `same` and differ in `differ`.
        let pairs = |same: &dyn Fn(&ScenePlot, &ScenePlot) -> bool,
                     differ: &dyn Fn(&ScenePlot, &ScenePlot) -> bool| {
            scenes
                .iter()
                .any(|p| scenes.iter().any(|q| same(p, q) && differ(p, q)))
        };
        let gas = |p: &ScenePlot, q: &ScenePlot| {
            let (a, b) = (&p.summary, &q.summary);
            a.model == b.model && a.dim == b.dim && p.is_hcs() == q.is_hcs()
        };
        Study {
            alpha: pairs(
                &|p, q| {
                    gas(p, q)
                        && p.summary.particles == q.summary.particles
                        && p.summary.density == q.summary.density
                },
                &|p, q| p.summary.alpha != q.summary.alpha,
            ),
            box_side: pairs(
                &|p, q| {
                    gas(p, q)
                        && p.summary.alpha == q.summary.alpha
                        && p.summary.density == q.summary.density
                },
                &|p, q| p.summary.particles != q.summary.particles,
            ),
            density: pairs(
                &|p, q| gas(p, q) && p.summary.alpha == q.summary.alpha,
                &|p, q| p.summary.density != q.summary.density,
            ),
            models: pairs(&|_, _| true, &|p, q| p.summary.model != q.summary.model),
        }
    }

    /// The figures against α (paper Fig. 1–3, the distribution, the moment ratio, the
    /// modes against α): the study varies α and neither the box nor the density.
    pub fn along_alpha(&self) -> bool {
        self.alpha && !self.box_side && !self.density
    }

    /// The speed-against-accuracy chart compares models: drawn where there are two.
    pub fn compares_models(&self) -> bool {
        self.models
    }

    /// What the study varies, in words (for `usf plot`'s report).
    pub fn describe(&self) -> String {
        let mut axes = Vec::new();
        if self.density {
            axes.push("the density");
        }
        if self.box_side {
            axes.push("the box side");
        }
        if self.alpha {
            axes.push("α");
        }
        if self.models {
            axes.push("the model");
        }
        if axes.is_empty() {
            "nothing (one scene per gas)".into()
        } else {
            axes.join(", ")
        }
    }
}
