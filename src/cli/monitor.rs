//! `usf monitor [RUN]`: attach to running runs and show their progress and estimates.
//! Monitors only read the aggregator's snapshot board: any number can come and go without
//! touching the workers' lossless stream. A run whose coordinator died is reported as killed
//! (and its leftovers cleaned up by the registry scan), never mistaken for a live one.

use crate::ipc::{Bus, SnapshotReader};
use crate::runner::SNAPSHOTS;
use crate::runner::coordinator::{Snapshot, scene_line};
use crate::runner::registry::{self, Ending, Entry};
use anyhow::{Result, bail};
use clap::Args;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
#[command(after_help = "Examples:\n  usf monitor\n  usf monitor quick --once --json")]
pub struct MonitorArgs {
    /// Run id, or run name (or its beginning); default: every running run.
    pub run: Option<String>,
    /// Print one snapshot per running run and exit.
    #[arg(long)]
    pub once: bool,
    /// Snapshots as JSON lines (one per run).
    #[arg(long)]
    pub json: bool,
}

/// How long `--once` waits for a live run's first snapshot (they come every second).
const FIRST_SNAPSHOT: Duration = Duration::from_secs(3);

/// The runs a monitor follows: their boards and their latest snapshots.
struct Followed {
    filter: Option<String>,
    boards: BTreeMap<String, (Bus, SnapshotReader)>,
    latest: BTreeMap<String, Snapshot>,
}

impl Followed {
    fn matches(&self, e: &Entry) -> bool {
        self.filter
            .as_ref()
            .is_none_or(|r| e.run == *r || e.name == *r || e.name.starts_with(r.as_str()))
    }

    /// The registry now, for the runs asked about; boards opened for new live runs.
    fn scan(&mut self) -> Vec<Entry> {
        let entries: Vec<Entry> = registry::scan()
            .into_iter()
            .filter(|e| self.matches(e))
            .collect();
        for e in entries.iter().filter(|e| e.ended.is_none()) {
            if !self.boards.contains_key(&e.run) {
                // A run that is starting may not have its board yet: next scan.
                if let Ok(bus) = Bus::join(&e.run)
                    && let Ok(reader) = bus.snapshot_reader(SNAPSHOTS)
                {
                    self.boards.insert(e.run.clone(), (bus, reader));
                }
            }
        }
        self.boards
            .retain(|run, _| entries.iter().any(|e| e.run == *run && e.ended.is_none()));
        entries
    }

    /// Reads whatever snapshots have arrived.
    fn poll(&mut self) {
        for (run, (_, reader)) in &self.boards {
            if let Ok(Some(bytes)) = reader.latest(Duration::ZERO)
                && let Ok(snap) = serde_json::from_slice::<Snapshot>(&bytes)
            {
                self.latest.insert(run.clone(), snap);
            }
        }
    }
}

fn ending_text(e: &Ending) -> String {
    match e {
        Ending::Finished => "finished".into(),
        Ending::Failed(why) => format!("failed: {why}"),
        Ending::Killed => "killed (its coordinator is gone; its leftovers were removed)".into(),
    }
}

fn show(out: &mut dyn Write, snap: &Snapshot, json: bool) -> Result<()> {
    if json {
        writeln!(out, "{}", serde_json::to_string(snap)?)?;
        return Ok(());
    }
    let eta = snap.eta_seconds.map_or("?".into(), |e| format!("{e:.0} s"));
    writeln!(
        out,
        "{} ({}): {} workers, {:.1}% of samples, {:.0} s elapsed, ETA {eta}",
        snap.name,
        snap.run,
        snap.workers,
        100.0 * snap.progress,
        snap.elapsed_seconds
    )?;
    for s in &snap.scenes {
        writeln!(out, "  {}", scene_line(s))?;
    }
    Ok(())
}

pub fn run(args: &MonitorArgs, out: &mut dyn Write) -> Result<()> {
    let mut f = Followed {
        filter: args.run.clone(),
        boards: BTreeMap::new(),
        latest: BTreeMap::new(),
    };
    let entries = f.scan();
    for e in entries.iter().filter(|e| e.ended == Some(Ending::Killed)) {
        eprintln!(
            "usf: run {} ({}) was killed: {}",
            e.name,
            e.run,
            ending_text(&Ending::Killed)
        );
    }
    let live: Vec<&Entry> = entries.iter().filter(|e| e.ended.is_none()).collect();
    if live.is_empty() {
        match &args.run {
            Some(r) => bail!("no running run matches {r:?}"),
            None => bail!("no run is running"),
        }
    }
    if args.once {
        let start = Instant::now();
        while f.latest.len() < live.len() && start.elapsed() < FIRST_SNAPSHOT {
            std::thread::sleep(Duration::from_millis(50));
            f.scan();
            f.poll();
        }
        if f.latest.is_empty() {
            bail!(
                "no snapshot arrived from {} running run(s) within {FIRST_SNAPSHOT:?}",
                live.len()
            );
        }
        for snap in f.latest.values() {
            show(out, snap, args.json)?;
        }
        return Ok(());
    }
    // A live table: runs appear as they start, and say how they ended. On a terminal it
    // follows runs until interrupted; into a pipe it stops when no run is left.
    let tty = std::io::stdout().is_terminal() && !args.json;
    let mut seen: BTreeMap<String, Entry> = BTreeMap::new();
    let mut told_end = std::collections::BTreeSet::new();
    loop {
        let entries = f.scan();
        f.poll();
        for e in &entries {
            seen.insert(e.run.clone(), e.clone());
        }
        if tty {
            write!(out, "\x1b[2J\x1b[H")?;
        }
        for (run, e) in &seen {
            match (&e.ended, f.latest.get(run)) {
                (None, Some(snap)) => show(out, snap, args.json)?,
                (None, None) if !args.json => writeln!(out, "{} ({run}): starting", e.name)?,
                (Some(ending), _) if !args.json && (tty || told_end.insert(run.clone())) => {
                    writeln!(out, "{} ({run}): {}", e.name, ending_text(ending))?
                }
                _ => {}
            }
        }
        out.flush()?;
        let live = entries.iter().any(|e| e.ended.is_none());
        if !live && (!tty || args.run.is_some()) {
            return Ok(());
        }
        std::thread::sleep(Duration::from_secs(1));
    }
}
