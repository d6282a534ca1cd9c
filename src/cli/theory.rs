//! `usf theory`: the predictions of [`crate::theory`] for a list of α, as a table, TSV or JSON.

use crate::cli::range::parse_values;
use crate::theory::{Dim, Prediction, steady_temperature};
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf theory --dim 2 --alpha 0.70:0.99:0.01\n  usf theory --dim 3 --alpha 0.9 --format json\n  usf theory --alpha 0.7,0.8,0.9 --format tsv > theory.tsv\n  usf theory --alpha 0.9 --temperature-for-shear 6.32e-3 --density 0.02"
)]
pub struct TheoryArgs {
    /// Dimension: 2 (disks) or 3 (spheres).
    #[arg(long, default_value_t = 2)]
    pub dim: u32,
    /// Restitution coefficients: a number, a comma list, or start:stop:step (inclusive).
    #[arg(long, default_value = "0.70:0.99:0.01", allow_hyphen_values = true)]
    pub alpha: String,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
    /// Shear rate a of a scene in the paper's units ((T(0)/m)^{1/2}/σ): adds the predicted
    /// steady temperatures T_NS and T_Grad (units of T(0)). Needs --density.
    #[arg(
        long,
        value_name = "RATE",
        requires = "density",
        allow_hyphen_values = true
    )]
    pub temperature_for_shear: Option<f64>,
    /// Number density n of that scene (σ^{-d}).
    #[arg(
        long,
        value_name = "N",
        requires = "temperature_for_shear",
        allow_hyphen_values = true
    )]
    pub density: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// Aligned columns for reading.
    Table,
    /// Tab-separated with a header row, for plotting.
    Tsv,
    /// An array of objects, one per α.
    Json,
}

/// A validated `usf theory` request.
#[derive(Debug, Clone)]
pub struct TheoryPlan {
    pub dim: Dim,
    pub alphas: Vec<f64>,
    pub format: Format,
    /// (shear rate, density) of a scene whose steady temperature is wanted.
    pub scene: Option<(f64, f64)>,
}

impl TheoryArgs {
    pub fn plan(&self) -> Result<TheoryPlan> {
        let dim = Dim::new(self.dim).context("--dim")?;
        let alphas = parse_values(&self.alpha).context("--alpha")?;
        for &a in &alphas {
            crate::theory::check_restitution(a).context("--alpha")?;
        }
        let scene = match (self.temperature_for_shear, self.density) {
            (Some(a), Some(n)) => {
                // Validate once here, before any output is written.
                steady_temperature(a, n, 1.0).context("--temperature-for-shear/--density")?;
                Some((a, n))
            }
            _ => None,
        };
        Ok(TheoryPlan {
            dim,
            alphas,
            format: self.format,
            scene,
        })
    }
}

/// One output row: the prediction's columns, then the scene's temperatures if asked for.
fn row(plan: &TheoryPlan, alpha: f64) -> Result<Vec<(String, f64)>> {
    let p = Prediction::new(alpha, plan.dim)?;
    let mut cols = p.columns();
    if let Some((shear, density)) = plan.scene {
        for (name, a_s) in [("T_NS", p.a_s_ns), ("T_Grad", p.a_s_grad)] {
            let t = steady_temperature(shear, density, a_s)
                .with_context(|| format!("steady temperature at α = {alpha}"))?;
            cols.push((name.to_string(), t));
        }
    }
    if let Some((name, v)) = cols.iter().find(|(_, v)| !v.is_finite()) {
        anyhow::bail!(
            "{name} is not finite ({v}) at α = {alpha}, d = {}",
            plan.dim
        );
    }
    Ok(cols)
}

pub fn run(plan: &TheoryPlan, out: &mut impl Write) -> Result<()> {
    let rows = plan
        .alphas
        .iter()
        .map(|&a| row(plan, a))
        .collect::<Result<Vec<_>>>()?;
    match plan.format {
        Format::Tsv => {
            let header: Vec<&str> = rows[0].iter().map(|(k, _)| k.as_str()).collect();
            writeln!(out, "{}", header.join("\t"))?;
            for r in &rows {
                let vals: Vec<String> = r.iter().map(|(_, v)| format!("{v}")).collect();
                writeln!(out, "{}", vals.join("\t"))?;
            }
        }
        Format::Json => {
            let array: Vec<serde_json::Map<String, serde_json::Value>> = rows
                .iter()
                .map(|r| r.iter().map(|(k, v)| (k.clone(), number(k, *v))).collect())
                .collect();
            serde_json::to_writer_pretty(&mut *out, &array)?;
            writeln!(out)?;
        }
        Format::Table => {
            let cells: Vec<Vec<String>> =
                std::iter::once(rows[0].iter().map(|(k, _)| k.clone()).collect())
                    .chain(
                        rows.iter()
                            .map(|r| r.iter().map(|(k, v)| cell(k, *v)).collect()),
                    )
                    .collect();
            let widths: Vec<usize> = (0..cells[0].len())
                .map(|c| cells.iter().map(|r| r[c].len()).max().unwrap_or(0))
                .collect();
            for r in &cells {
                let line: Vec<String> = r
                    .iter()
                    .zip(&widths)
                    .map(|(s, w)| format!("{s:>w$}"))
                    .collect();
                writeln!(out, "{}", line.join("  ").trim_end())?;
            }
        }
    }
    Ok(())
}

/// The dimension is an integer; everything else a float.
fn number(key: &str, v: f64) -> serde_json::Value {
    if key == "d" {
        serde_json::Value::from(v as u32)
    } else {
        serde_json::Value::from(v)
    }
}

fn cell(key: &str, v: f64) -> String {
    match key {
        "d" => format!("{}", v as u32),
        "alpha" => format!("{v}"),
        _ => format!("{v:.6}"),
    }
}
