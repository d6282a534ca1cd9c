//! `usf compare`: every theory line against the measured N⟨ε²⟩ and decay rate of one or
//! more results folders, each deviation in percent and in error bars.

use crate::results::{SceneSummary, Summary};
use crate::scene::ModelKind;
use crate::theory::{Dim, Prediction};
use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf compare results/quick\n  usf compare results/paper-fig1 results/models --tsv"
)]
pub struct CompareArgs {
    /// Results folders written by `usf run`.
    #[arg(required = true)]
    pub results: Vec<PathBuf>,
    /// Tab-separated with a header row instead of aligned columns.
    #[arg(long)]
    pub tsv: bool,
}

/// A theory's value for one (α, d).
type Of = fn(&Prediction) -> f64;

/// The N⟨ε²⟩ lines compared: (column stem, what the table calls it, value).
const LINES: [(&str, &str, Of); 3] = [
    ("NS", "Eq. (4.6)", |p| p.n_eps2_ns),
    ("etaG", "Eq. (4.6), Grad's η", |p| p.n_eps2_eta_g),
    ("moments", "fluctuating moments", |p| p.n_eps2_moments),
];

/// The rate lines compared.
const RATES: [(&str, Of); 3] = [
    ("zeta0_bar", |p| p.zeta0_bar),
    ("moment_rate", |p| p.moment_rate),
    ("moments_slow_rate", |p| p.moments_slow_rate),
];

struct Row {
    set: String,
    scene: SceneSummary,
    theory: Prediction,
}

/// The model the planner names for the scene's accuracy.
fn plan_choice(s: &SceneSummary) -> String {
    s.plan.choice.name().into()
}

fn dev(theory: f64, value: f64, error: f64) -> (f64, f64) {
    (100.0 * (theory / value - 1.0), (theory - value) / error)
}

pub fn run(args: &CompareArgs, out: &mut impl Write) -> Result<()> {
    let mut rows = Vec::new();
    let mut skipped = 0;
    for dir in &args.results {
        let Summary { name, scenes, .. } = Summary::read(dir)?;
        for scene in scenes {
            // The cooling state has theories of its own, and the Langevin model is Eq. (4.5)
            // itself, not a measurement of the gas.
            if scene.is_cooling() || scene.model == ModelKind::Langevin || scene.n_eps2.is_none() {
                skipped += 1;
                continue;
            }
            let d = Dim::new(scene.dim).with_context(|| format!("{}", dir.display()))?;
            let theory = Prediction::new(scene.alpha, d)?;
            rows.push(Row {
                set: name.clone(),
                scene,
                theory,
            });
        }
    }
    if args.tsv {
        let mut head = vec![
            "results", "model", "d", "N", "tc_guard", "alpha", "N_eps2", "error",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        for (stem, _, _) in LINES {
            head.extend([
                format!("N_eps2_{stem}"),
                format!("{stem}_pct"),
                format!("{stem}_sigma"),
            ]);
        }
        head.extend(
            [
                "decay_rate",
                "decay_rate_error",
                "decay_rate_low",
                "decay_rate_high",
            ]
            .map(String::from),
        );
        for (stem, _) in RATES {
            head.extend([stem.to_string(), format!("{stem}_sigma")]);
        }
        head.push("plan_choice".into());
        writeln!(out, "{}", head.join("\t"))?;
        for r in &rows {
            let e = r.scene.n_eps2.expect("kept with an estimate");
            let mut v = vec![
                r.set.clone(),
                r.scene.model.name().to_string(),
                r.scene.dim.to_string(),
                r.scene.particles.to_string(),
                r.scene.guarded().to_string(),
                r.scene.alpha.to_string(),
                e.value.to_string(),
                e.error.to_string(),
            ];
            for (_, _, f) in LINES {
                let t = f(&r.theory);
                let (pct, sig) = dev(t, e.value, e.error);
                v.extend([t.to_string(), format!("{pct:.3}"), format!("{sig:.3}")]);
            }
            match &r.scene.decay_rate {
                Some(g) => {
                    let [lo, hi] = g.bar();
                    v.extend([g.value, g.error, lo, hi].map(|x| x.to_string()));
                    for (_, f) in RATES {
                        let t = f(&r.theory);
                        v.extend([t.to_string(), format!("{:.3}", g.sigmas_to(t))]);
                    }
                }
                None => v.extend(std::iter::repeat_n(String::new(), 4 + 2 * RATES.len())),
            }
            v.push(plan_choice(&r.scene));
            writeln!(out, "{}", v.join("\t"))?;
        }
        return Ok(());
    }
    writeln!(
        out,
        "N⟨ε²⟩ measured, and each theory's deviation from it: (theory/measured − 1) in %, (theory − measured)/σ"
    )?;
    write!(
        out,
        "{:<12} {:<8} {:>1} {:>6} {:>5} {:>16}",
        "results", "model", "d", "N", "α", "N⟨ε²⟩"
    )?;
    for (_, name, _) in LINES {
        write!(out, " {name:>20}")?;
    }
    writeln!(
        out,
        " {:>22} {:>14} {:>8}",
        "γ (1σ interval)", "moments γ", "plan"
    )?;
    for r in &rows {
        let e = r.scene.n_eps2.expect("kept with an estimate");
        write!(
            out,
            "{:<12} {:<8} {:>1} {:>6} {:>5} {:>16}",
            r.set,
            if r.scene.guarded() {
                format!("{}+TC", r.scene.model.name())
            } else {
                r.scene.model.name().to_string()
            },
            r.scene.dim,
            r.scene.particles,
            r.scene.alpha,
            format!("{:.4} ± {:.4}", e.value, e.error)
        )?;
        for (_, _, f) in LINES {
            let (pct, sig) = dev(f(&r.theory), e.value, e.error);
            write!(out, " {:>20}", format!("{pct:+.1}% {sig:+.1}σ"))?;
        }
        match &r.scene.decay_rate {
            Some(g) => {
                let t = r.theory.moments_slow_rate;
                writeln!(
                    out,
                    " {:>22} {:>14} {:>8}",
                    g.quoted(),
                    format!(
                        "{:+.1}% {:+.1}σ",
                        100.0 * (t / g.value - 1.0),
                        g.sigmas_to(t)
                    ),
                    plan_choice(&r.scene)
                )?;
            }
            None => writeln!(out, " {:>22} {:>14} {:>8}", "—", "—", plan_choice(&r.scene))?,
        }
    }
    writeln!(
        out,
        "plan: the model src/planner names for the scene's accuracy (its target_error, or the error its trajectories give): the summaries' `plan` says why"
    )?;
    if skipped > 0 {
        writeln!(
            out,
            "({skipped} scenes left out: Langevin (it is Eq. (4.5) itself), the cooling state (theories of its own) and scenes without an estimate)"
        )?;
    }
    Ok(())
}
