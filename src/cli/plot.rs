//! `usf plot`: the five figures of one or more results folders, as PNG and SVG.

use crate::plot;
use anyhow::{Result, bail};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf plot results/quick\n  usf plot results/paper-fig1 results/models --out figures"
)]
pub struct PlotArgs {
    /// Results folders written by `usf run` (several are overlaid: models side by side).
    #[arg(required = true)]
    pub results: Vec<PathBuf>,
    /// Where the figures go [default: RESULTS/figures of the first folder].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: &PlotArgs, out: &mut impl Write) -> Result<()> {
    for (k, dir) in args.results.iter().enumerate() {
        if args.results[..k].contains(dir) {
            bail!("{} is given twice", dir.display());
        }
    }
    let dest = args
        .out
        .clone()
        .unwrap_or_else(|| args.results[0].join("figures"));
    let drawn = plot::plot(&args.results, &dest)?;
    if drawn.runs == 0 {
        writeln!(
            out,
            "the tables of usf parts: figures in {}:",
            dest.display()
        )?;
    } else {
        writeln!(
            out,
            "the scenes vary {}: figures in {}:",
            drawn.study.describe(),
            dest.display()
        )?;
    }
    for f in drawn.files {
        writeln!(out, "  {}", f.display())?;
    }
    Ok(())
}
