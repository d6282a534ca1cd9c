//! `usf man`: man pages generated from the clap definitions — usf.1 and one page per
//! subcommand (usf-run.1, ...), the layout `man usf-run` finds.

use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf man --out ~/.local/share/man/man1\n  usf man --out man && man -l man/usf-run.1"
)]
pub struct ManArgs {
    /// Folder to write the pages into (created if missing).
    #[arg(long, default_value = "man")]
    pub out: PathBuf,
}

/// Writes the pages and lists them on `out`.
pub fn run(args: &ManArgs, out: &mut impl Write) -> Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let cmd = super::visible_command();
    let mut written = Vec::new();
    page(&cmd, "usf", &args.out, &mut written)?;
    for sub in cmd.get_subcommands() {
        let name = format!("usf-{}", sub.get_name());
        // The page's title and synopsis name the command as typed: `usf run`.
        let sub = sub
            .clone()
            .name(name.clone())
            .bin_name(format!("usf {}", sub.get_name()));
        page(&sub, &name, &args.out, &mut written)?;
    }
    for path in written {
        writeln!(out, "{}", path.display())?;
    }
    Ok(())
}

fn page(cmd: &clap::Command, name: &str, dir: &Path, written: &mut Vec<PathBuf>) -> Result<()> {
    let path = dir.join(format!("{name}.1"));
    let mut bytes = Vec::new();
    clap_mangen::Man::new(cmd.clone())
        .render(&mut bytes)
        .with_context(|| format!("cannot render the page of {name}"))?;
    std::fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))?;
    written.push(path);
    Ok(())
}
