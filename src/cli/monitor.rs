//! `usf monitor [RUN]`: attach to running runs and show their progress and estimates.
//! Monitors only read the aggregator's snapshot board: any number can come and go without
//! touching the workers' lossless stream.

use crate::ipc::Bus;
use crate::runner::coordinator::{Snapshot, scene_line};
use crate::runner::{SNAPSHOTS, registry};
use anyhow::{Result, bail};
use clap::Args;
use std::io::{IsTerminal, Write};
use std::time::Duration;

#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// Run id, or run name (or its beginning); default: every running run.
    pub run: Option<String>,
    /// Print one snapshot and exit.
    #[arg(long)]
    pub once: bool,
    /// Snapshots as JSON lines (one per run).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: &MonitorArgs, out: &mut dyn Write) -> Result<()> {
    let runs: Vec<_> = registry::running()
        .into_iter()
        .filter(|e| {
            args.run
                .as_ref()
                .is_none_or(|r| e.run == *r || e.name == *r || e.name.starts_with(r.as_str()))
        })
        .collect();
    if runs.is_empty() {
        match &args.run {
            Some(r) => bail!("no running run matches {r:?}"),
            None => bail!("no run is running"),
        }
    }
    let mut boards = Vec::new();
    for e in &runs {
        let bus = Bus::join(&e.run)?;
        let reader = bus.snapshot_reader(SNAPSHOTS)?;
        boards.push((bus, reader));
    }
    let tty = std::io::stdout().is_terminal() && !args.json;
    loop {
        let mut any = false;
        if tty {
            write!(out, "\x1b[2J\x1b[H")?;
        }
        for (k, (_, reader)) in boards.iter().enumerate() {
            let Some(bytes) = reader.latest(Duration::from_millis(2500))? else {
                continue;
            };
            any = true;
            let snap: Snapshot = serde_json::from_slice(&bytes)?;
            if args.json {
                writeln!(out, "{}", String::from_utf8_lossy(&bytes))?;
            } else {
                let eta = snap.eta_seconds.map_or("?".into(), |e| format!("{e:.0} s"));
                writeln!(
                    out,
                    "{} ({}): {} workers, {:.1}% of samples, {:.0} s elapsed, ETA {eta}",
                    snap.name,
                    runs[k].run,
                    snap.workers,
                    100.0 * snap.progress,
                    snap.elapsed_seconds
                )?;
                for s in &snap.scenes {
                    writeln!(out, "  {}", scene_line(s))?;
                }
            }
        }
        out.flush()?;
        if args.once {
            if !any {
                bail!("no snapshot arrived (the run may be ending)");
            }
            return Ok(());
        }
        if !any
            || registry::running()
                .iter()
                .all(|e| runs.iter().all(|r| r.run != e.run))
        {
            writeln!(out, "the run has ended")?;
            return Ok(());
        }
        std::thread::sleep(Duration::from_secs(1));
    }
}
