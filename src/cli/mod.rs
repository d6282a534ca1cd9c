//! The `usf` command line: clap's argument structs as close to the flags as possible,
//! then a validated plan per subcommand that the rest of the program consumes.
//!
//! - [`compare`]: `usf compare`, every theory line against measured results.
//! - [`completions`]: `usf completions`, shell completion scripts.
//! - [`bench`]: `usf bench`, throughput of each model on fixed scenes.
//! - [`dry_run`]: `usf run --dry-run`, the plan and its CPU estimate, starting nothing.
//! - [`run`]: `usf run`, the ensemble runner, and the hidden `usf worker`.
//! - [`man`]: `usf man`, the man pages.
//! - [`map`]: `usf map`, the model map the planner reads: refit and shown.
//! - [`merge`]: `usf merge`, shards (or sittings) of a run combined exactly.
//! - [`monitor`]: `usf monitor`, live view of running runs.
//! - [`parts`]: `usf parts`, N⟨ε²⟩ split into one particle's part and the correlations.
//! - [`plan`]: `usf plan`, each model's cost and systematic at every scene, and the choice.
//! - [`plot`]: `usf plot`, the study's figures from results folders.
//! - [`refit`]: `usf refit`, decay rates refitted on other windows.
//! - [`range`]: value lists such as `0.70:0.99:0.01`.
//! - [`sweep`]: `usf sweep`, an α sweep from the command line (through `usf run`'s runner).
//! - [`theory`]: `usf theory`, the paper's predictions as a table, TSV or JSON.

pub mod bench;
pub mod compare;
pub mod completions;
pub mod dry_run;
pub mod man;
pub mod map;
pub mod merge;
pub mod monitor;
pub mod parts;
pub mod plan;
pub mod plot;
pub mod range;
pub mod refit;
pub mod run;
pub mod sweep;
pub mod theory;

use clap::{Parser, Subcommand};
use std::ffi::OsString;
use std::process::ExitCode;

/// Internal energy fluctuations of a granular gas in steady uniform shear flow.
#[derive(Debug, Parser)]
#[command(name = "usf", version = crate::CODE, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// The paper's predictions (and Grad's rheology) for a list of restitution coefficients.
    Theory(theory::TheoryArgs),
    /// Throughput of a model on fixed scenes, one JSON line per scene.
    Bench(bench::BenchArgs),
    /// Run an ensemble: workers, live aggregation, results in OUT/NAME/.
    Run(run::RunArgs),
    /// An α sweep from the command line: writes OUT/NAME/config.toml and runs it.
    Sweep(sweep::SweepArgs),
    /// Each model's CPU and expected systematic at every scene, and the one `model = "auto"` runs.
    Plan(plan::PlanArgs),
    /// The model map the planner reads: each cheaper model's systematic fitted over the map.
    Map(map::MapArgs),
    /// Watch running ensembles: a full-screen live view, or lines for scripts.
    Monitor(monitor::MonitorArgs),
    /// Combine the partials of a run's shards into its results (byte-identical to one run).
    Merge(merge::MergeArgs),
    /// The figures (PNG and SVG) of one or more results folders.
    Plot(plot::PlotArgs),
    /// Every theory line against the measured N⟨ε²⟩ and decay rates of results folders.
    Compare(compare::CompareArgs),
    /// The decay rate of each scene refitted on other windows (from partial.postcard).
    Refit(refit::RefitArgs),
    /// N⟨ε²⟩ of each scene split into one particle's part and the correlations (a TSV).
    Parts(parts::PartsArgs),
    /// A shell completion script (bash, zsh, fish, elvish, powershell) on standard output.
    Completions(completions::CompletionsArgs),
    /// The man pages (usf.1 and one per subcommand) into a folder.
    Man(man::ManArgs),
    /// A worker process of `usf run` (started by the coordinator).
    #[command(hide = true)]
    Worker(run::WorkerArgs),
}

/// The command line as a user sees it, for completions and man pages: without the hidden
/// subcommands (`usf worker`), which clap's generators would otherwise list.
pub fn visible_command() -> clap::Command {
    use clap::CommandFactory;
    let full = Cli::command();
    let mut cmd = clap::Command::new("usf")
        .version(crate::CODE)
        .about(full.get_about().cloned().unwrap_or_default())
        .subcommand_required(true);
    for sub in full.get_subcommands().filter(|s| !s.is_hide_set()) {
        cmd = cmd.subcommand(sub.clone());
    }
    cmd
}

/// Parses the arguments and runs the subcommand. Help and version requests succeed.
pub fn run<I, T>(args: I) -> anyhow::Result<ExitCode>
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(err) => {
            let code = if err.use_stderr() { 2 } else { 0 };
            err.print()?;
            return Ok(ExitCode::from(code));
        }
    };
    let mut out = std::io::stdout().lock();
    // Any command frees what a run killed before left (its registry entry, its shared
    // memory); a monitor does so itself, to report it, and a worker belongs to a live run.
    if !matches!(cli.command, Command::Monitor(_) | Command::Worker(_)) {
        let _ = crate::runner::registry::scan();
    }
    match cli.command {
        Command::Theory(args) => theory::run(&args.plan()?, &mut out)?,
        Command::Bench(args) => bench::run(&args, &mut out)?,
        Command::Run(args) if args.dry_run => {
            dry_run::run(&args.config, &args.out, args.workers, &mut out)?
        }
        Command::Run(args) => {
            if run::run(&args)? == crate::runner::coordinator::Ended::OutOfTime {
                return Ok(ExitCode::from(run::OUT_OF_TIME));
            }
        }
        Command::Sweep(args) => sweep::run(&args)?,
        Command::Plan(args) => plan::run(&args, &mut out)?,
        Command::Map(args) => map::run(&args, &mut out)?,
        Command::Monitor(args) => monitor::run(&args, &mut out)?,
        Command::Merge(args) => merge::run(&args, &mut out)?,
        Command::Plot(args) => plot::run(&args, &mut out)?,
        Command::Compare(args) => compare::run(&args, &mut out)?,
        Command::Refit(args) => refit::run(&args, &mut out)?,
        Command::Parts(args) => parts::run(&args, &mut out)?,
        Command::Completions(args) => completions::run(&args, &mut out)?,
        Command::Man(args) => man::run(&args, &mut out)?,
        Command::Worker(args) => run::worker(&args)?,
    }
    Ok(ExitCode::SUCCESS)
}
