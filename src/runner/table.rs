//! What a run prints of its scenes: the table of results at its end (and `usf merge`'s),
//! and the one-line progress of a scene (`usf monitor --once`).

use super::board::SceneProgress;
use crate::results;
use std::io::Write;
use std::path::Path;

/// "α=0.9 md: 3/8 done, 2 running, 0 failed, 1.2e6 collisions, N⟨ε²⟩ = 1.23 ± 0.05".
pub fn scene_line(sc: &SceneProgress) -> String {
    let est = sc.n_eps2.map_or("—".to_string(), |e| {
        format!("{:.4} ± {:.4}", e.value, e.error)
    });
    let detectors = if sc.detectors.is_empty() {
        String::new()
    } else {
        format!(" [{}]", sc.detectors.join(", "))
    };
    format!(
        "{}: {}/{} done, {} running, {} failed, {:.3e} collisions, N<eps^2> = {est}{detectors}",
        sc.label, sc.done, sc.trajectories, sc.running, sc.failed, sc.collisions as f64
    )
}

pub fn print_table(dir: &Path, results: &[results::SceneResult]) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "results in {}", dir.display());
    let _ = writeln!(
        out,
        "{:>5} {:>8} {:>3} {:>6} {:>6} {:>18} {:>8} {:>8} {:>18} {:>8} {:>8}",
        "scene",
        "model",
        "d",
        "N",
        "alpha",
        "N_eps2",
        "Eq4.6",
        "moments",
        "decay_rate",
        "zeta0",
        "moments"
    );
    let mut any_hcs = false;
    for r in results {
        let s = &r.summary;
        let hcs = s.is_cooling();
        any_hcs |= hcs;
        let pm = |v: Option<crate::stats::Estimate>| match v {
            Some(e) if e.value.is_finite() && e.error.is_finite() => {
                format!("{:.4} ± {:.4}", e.value, e.error)
            }
            _ => "—".into(),
        };
        // Each state its own fluctuating-moment line: the sheared one would mislead here.
        let th = s.theory.lines();
        let moments = |v: f64| {
            if v.is_finite() {
                format!("{v:.4}")
            } else {
                "—".to_string()
            }
        };
        let _ = writeln!(
            out,
            "{:>5} {:>8} {:>3} {:>6} {:>6} {:>18} {:>8.4} {:>8} {:>18} {:>8.4} {:>8}",
            s.index,
            s.model.name(),
            s.dim,
            s.particles,
            s.alpha,
            pm(s.n_eps2),
            th.n_eps2,
            moments(th.n_eps2_moments),
            pm(s.decay_rate.as_ref().map(|d| d.estimate())),
            th.rate,
            moments(th.moments_rate),
        );
        for f in &s.flags {
            let _ = writeln!(out, "      flag: {f}");
        }
        let _ = writeln!(out, "      plan: {}", s.plan.reason);
    }
    let _ = writeln!(
        out,
        "theory: Eq. (4.6) with the Navier–Stokes viscosity and ζ̄0 (the paper's); moments: N⟨ε²⟩ and the slowest rate of the fluctuating moment equations{}",
        if any_hcs {
            "; without shear (homogeneous cooling state): 4 a33 and ζ̄0/2, and the moment equations at a = 0 with the anti-drag"
        } else {
            ""
        }
    );
}
