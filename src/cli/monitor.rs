//! `usf monitor [RUN]`: attach to running runs and show their progress and estimates — on a
//! terminal as a full-screen view ([`crate::view`]), into a pipe, with `--once` or `--json`
//! as lines. Monitors only read the aggregator's snapshot board: any number can come and go
//! without touching the workers' lossless stream. A run whose coordinator died is reported as
//! killed (and its leftovers cleaned up by the registry scan), never mistaken for a live one.
//! `--shards DIR` watches a run split into shards through their checkpoints instead.

use crate::ipc::{Bus, SnapshotReader};
use crate::runner::SNAPSHOTS;
use crate::runner::board::{self, Snapshot};
use crate::runner::coordinator::scene_line;
use crate::runner::registry::{self, Ending, Entry};
use crate::runner::watch::{self, ShardWatch};
use crate::view::{self, App, RunState, RunView};
use anyhow::{Result, bail};
use clap::Args;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Debug, Args)]
#[command(
    after_help = "On a terminal: a full-screen view (←/→ run, ↑/↓ scene, x the x axis, q quit; NO_COLOR honoured). Into a pipe, or with --plain, --once or --json: lines.\n\nExamples:\n  usf monitor\n  usf monitor quick --once --json\n  usf monitor --shards results/quick --once"
)]
pub struct MonitorArgs {
    /// Run id, or run name (or its beginning); default: every running run.
    pub run: Option<String>,
    /// Print one snapshot per running run and exit.
    #[arg(long)]
    pub once: bool,
    /// Snapshots as JSON lines (one per run).
    #[arg(long)]
    pub json: bool,
    /// Watch the shards of a run in their shared results folder (on a cluster: the folder
    /// the array's shards write their checkpoints to), merged as `usf merge` would.
    #[arg(long, value_name = "DIR", conflicts_with = "run")]
    pub shards: Option<PathBuf>,
    /// Lines, not the full-screen view, even on a terminal.
    #[arg(long)]
    pub plain: bool,
    /// Draw a saved board (a line of `usf monitor --once --json`) as the view, into the PNG
    /// of --picture: how the README's picture is made.
    #[arg(long, value_name = "FILE", requires = "picture", hide = true)]
    pub board: Option<PathBuf>,
    #[arg(long, value_name = "PNG", requires = "board", hide = true)]
    pub picture: Option<PathBuf>,
}

/// How long `--once` waits for a live run's first snapshot (they come every second).
const FIRST_SNAPSHOT: Duration = Duration::from_secs(3);

/// The runs a monitor follows: their boards and their latest snapshots.
struct Followed {
    filter: Option<String>,
    boards: BTreeMap<String, (Bus, SnapshotReader)>,
    latest: BTreeMap<String, Snapshot>,
    /// Boards of another usf: the line that says so.
    incompatible: BTreeMap<String, String>,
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
            let Ok(Some(bytes)) = reader.latest(Duration::ZERO) else {
                continue;
            };
            if let Some(why) = board::incompatible(&bytes) {
                self.incompatible.insert(run.clone(), why);
            } else if let Ok(snap) = serde_json::from_slice::<Snapshot>(&bytes) {
                self.latest.insert(run.clone(), snap);
            }
        }
    }

    fn new(filter: Option<String>) -> Followed {
        Followed {
            filter,
            boards: BTreeMap::new(),
            latest: BTreeMap::new(),
            incompatible: BTreeMap::new(),
        }
    }
}

/// The runs for the full-screen view: live ones and those ended while (or shortly before)
/// it watched, each with its last snapshot.
fn run_views(f: &mut Followed, seen: &mut BTreeMap<String, Entry>) -> Vec<RunView> {
    let entries = f.scan();
    f.poll();
    for e in entries {
        seen.insert(e.run.clone(), e);
    }
    seen.values()
        .map(|e| {
            let state = match (&e.ended, f.incompatible.get(&e.run), f.latest.get(&e.run)) {
                (Some(how), _, _) => RunState::Ended(ending_text(how)),
                (None, Some(why), _) => RunState::Incompatible(why.clone()),
                (None, None, Some(_)) => RunState::Live,
                (None, None, None) => RunState::Starting,
            };
            RunView {
                id: e.run.clone(),
                name: e.name.clone(),
                state,
                snapshot: f.latest.get(&e.run).cloned(),
            }
        })
        .collect()
}

/// The full-screen view of the live runs.
fn full_screen_live(filter: Option<String>) -> Result<()> {
    let mut f = Followed::new(filter.clone());
    let mut seen = BTreeMap::new();
    let watching = match &filter {
        Some(r) => format!("runs matching {r:?}"),
        None => "every run of this user".into(),
    };
    let mut app = App::new(watching);
    view::terminal::run(&mut app, || run_views(&mut f, &mut seen))
}

/// The shards of `dir` as one run.
fn shard_view(watch: &mut ShardWatch, dir: &std::path::Path) -> RunView {
    match watch.snapshot() {
        Ok(snap) => RunView {
            id: dir.display().to_string(),
            name: snap.name.clone(),
            state: RunState::Live,
            snapshot: Some(snap),
        },
        Err(e) => RunView {
            id: dir.display().to_string(),
            name: dir.display().to_string(),
            state: RunState::Incompatible(format!("{e:#}")),
            snapshot: None,
        },
    }
}

fn shards(args: &MonitorArgs, dir: &std::path::Path, out: &mut dyn Write) -> Result<()> {
    let mut watch = ShardWatch::new(dir);
    if args.once || args.json || args.plain || !std::io::stdout().is_terminal() {
        // Lines: once, or every CHECK until every shard has finished.
        loop {
            let snap = watch.snapshot()?;
            show(out, &snap, args.json)?;
            out.flush()?;
            let (_, files) = watch::shard_files(dir)?;
            let all_done = files
                .iter()
                .all(|f| matches!(f, watch::ShardFile::Finished(_)));
            if args.once || all_done {
                return Ok(());
            }
            std::thread::sleep(SHARD_CHECK);
        }
    }
    let mut app = App::new(format!("shards in {}", dir.display()));
    let mut last: Option<(Instant, RunView)> = None;
    view::terminal::run(&mut app, || {
        // Checkpoints land every few minutes: read the folder every SHARD_CHECK, not every
        // refresh of the screen.
        if last
            .as_ref()
            .is_none_or(|(t, _)| t.elapsed() >= SHARD_CHECK)
        {
            last = Some((Instant::now(), shard_view(&mut watch, dir)));
        }
        vec![last.as_ref().expect("just set").1.clone()]
    })
}

/// How often a shards' folder is read again.
const SHARD_CHECK: Duration = Duration::from_secs(5);

/// A saved board drawn as the view (100 × 34 cells) into a PNG.
fn picture(board: &std::path::Path, png: &std::path::Path) -> Result<()> {
    let text = std::fs::read_to_string(board)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", board.display()))?;
    let line = text.lines().next().unwrap_or("");
    if let Some(why) = board::incompatible(line.as_bytes()) {
        bail!("{}: {why}", board.display());
    }
    let snap: Snapshot = serde_json::from_str(line)?;
    let buffer = view::render(&snap, 0, 100, 34, true);
    view::picture::write_png(&buffer, png)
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
    if let (Some(board), Some(png)) = (&args.board, &args.picture) {
        return picture(board, png);
    }
    if let Some(dir) = &args.shards {
        return shards(args, dir, out);
    }
    let full_screen = !(args.once || args.json || args.plain) && std::io::stdout().is_terminal();
    if full_screen {
        // A view started before any run waits for one; it follows runs as they come and go.
        return full_screen_live(args.run.clone());
    }
    let mut f = Followed::new(args.run.clone());
    let entries = f.scan();
    for e in entries.iter().filter(|e| e.ended == Some(Ending::Killed)) {
        eprintln!(
            "usf: run {} ({}): {}{}",
            e.name,
            e.run,
            ending_text(&Ending::Killed),
            e.freed
                .as_ref()
                .map_or(String::new(), |f| format!("; freed {f}"))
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
        if f.latest.is_empty()
            && let Some(why) = f.incompatible.values().next()
        {
            bail!("{why}");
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
            if let (None, Some(why)) = (&e.ended, f.incompatible.get(run)) {
                writeln!(out, "{} ({run}): {why}", e.name)?;
                continue;
            }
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
