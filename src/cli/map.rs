//! `usf map`: the model map of [`crate::planner::map`] — `fit` refits it from the committed
//! studies and writes results/model-map/map.json with its table and its figure (model-map.png); `show` prints the table
//! of a map file, with each fit's leave-one-out check.

use crate::planner::map::{self, ModelMap};
use crate::plot::model_map::MapFigure;
use anyhow::Result;
use clap::{Args, Subcommand};
use std::io::Write;
use std::path::PathBuf;

/// The particles of the figure's scenes (the sweep's N): the box in mean free paths
/// follows from φ.
const FIGURE_PARTICLES: u64 = 2000;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf map fit\n  usf map fit --results results --out /tmp/map.json\n  usf map show"
)]
pub struct MapArgs {
    #[command(subcommand)]
    pub action: Action,
}

#[derive(Debug, Subcommand)]
pub enum Action {
    /// Refit the map from the studies under RESULTS and write it (and its table beside it).
    Fit {
        /// The folder holding the committed studies.
        #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/results"))]
        results: PathBuf,
        /// The map file to write (its table goes beside it as table.md).
        #[arg(long, default_value = map::DEFAULT_PATH)]
        out: PathBuf,
        /// Leave the figure (model-map.png beside the map) undrawn.
        #[arg(long)]
        no_figure: bool,
    },
    /// Print the fits of a map file and their leave-one-out check.
    Show {
        /// The map file (default: USF_MODEL_MAP, else the committed one).
        #[arg(long)]
        map: Option<PathBuf>,
    },
}

pub fn run(args: &MapArgs, out: &mut dyn Write) -> Result<()> {
    match &args.action {
        Action::Fit {
            results,
            out: path,
            no_figure,
        } => {
            let m = ModelMap::fit(results)?;
            m.write(path)?;
            let table = m.table();
            crate::atomic::write(&path.with_file_name("table.md"), table.as_bytes())?;
            write!(out, "{table}")?;
            writeln!(out, "wrote {}", path.display())?;
            if *no_figure {
                return Ok(());
            }
            let dir = path.parent().unwrap_or(std::path::Path::new("."));
            let figure = MapFigure {
                map: &m,
                particles: FIGURE_PARTICLES,
            };
            crate::plot::register_fonts()?;
            // PNG only: its SVG would draw every cell of the grid (0.9 MB).
            let png = crate::plot::render_png(&figure, dir)?;
            writeln!(out, "wrote {}", png.display())?;
        }
        Action::Show { map: path } => {
            let path = path.clone().unwrap_or_else(map::path);
            write!(out, "{}", ModelMap::load(&path)?.table())?;
        }
    }
    Ok(())
}
