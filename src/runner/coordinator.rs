//! The coordinator: validates the config, spawns the workers, schedules jobs one at a time
//! per worker (so the fastest take more), feeds every record to the aggregator, answers
//! end records with acknowledgements, reruns the trajectory of a worker that died, shows
//! progress, publishes snapshots for `usf monitor`, and writes the results.

use super::aggregator::{Accepted, Aggregator, SceneProgress, Sender};
use super::board::{self, BOARD_FORMAT, Snapshot, WorkerState};
use super::progress::Progress;
use super::protocol::Block;
use super::registry::{self, Entry};
use super::schedule::Schedule;
use super::{Job, Order, SAMPLES, SNAPSHOTS, Setup, ack_service};
use crate::config::{RunConfig, config_hash};
use crate::ipc::{self, Bus, SignalNotifier};
use crate::results;
use crate::trajectory::CpuClock;
use anyhow::{Context, Result, bail};

use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::time::{Duration, Instant};

/// How often a dead worker's trajectory is retried before the run gives up.
const MAX_ATTEMPTS: u32 = 3;
/// Records the receiver buffers per connection before senders wait.
const BUFFER: usize = 64;
const SNAPSHOT_EVERY: Duration = Duration::from_secs(1);
/// The longest the coordinator receives before it looks at its workers and the clock.
const RECEIVE_SLICE: Duration = Duration::from_millis(100);
/// A worker stopped by a signal (SIGSTOP, SIGTSTP) this long is replaced: its trajectory
/// is rerun from its seed by another. (A worker under a debugger is traced, not stopped.)
const STOPPED_GRACE: Duration = Duration::from_secs(5);
/// A trajectory that has run this many times longer than the longest finished one of its
/// scene is hung (an endless loop): its worker is replaced. Never sooner than HUNG_FLOOR.
const HUNG_FACTOR: f64 = 10.0;
const HUNG_FLOOR: Duration = Duration::from_secs(60);

pub struct RunOptions {
    pub config: PathBuf,
    pub workers: Option<usize>,
    pub out: PathBuf,
    /// Progress on stderr (default: when stderr is a terminal).
    pub progress: bool,
    /// Complete an interrupted run from its checkpoint.
    pub resume: bool,
    /// Run only this shard's trajectories and write its partial (for `usf merge`).
    pub shard: Option<super::shard::Shard>,
    /// Minutes between periodic checkpoints (0: none), over the config's
    /// `checkpoint_every`; [`CHECKPOINT_EVERY`] when neither says.
    pub checkpoint_every: Option<f64>,
    /// Stop, with a checkpoint, before the run has lasted this many hours.
    pub max_hours: Option<f64>,
}

/// The periodic checkpoint's default interval, in minutes (GROMACS' mdrun: `-cpt 15`).
pub const CHECKPOINT_EVERY: f64 = 15.0;
/// The share of `--max-hours` after which the run stops itself (mdrun's `-maxh`: 0.99),
/// leaving the rest for the checkpoint and the workers' exit.
const MAX_HOURS_SHARE: f64 = 0.99;

/// How a run that did not fail ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// Every trajectory done and the results written.
    Complete,
    /// Stopped before `--max-hours` with a checkpoint: `--resume` continues it.
    OutOfTime,
}

/// The checkpoint interval and the deadline of a run, refused before anything starts when
/// they make no sense.
fn clocks(opts: &RunOptions, cfg: &RunConfig) -> Result<(Option<Duration>, Option<Duration>)> {
    let minutes = opts
        .checkpoint_every
        .or(cfg.checkpoint_every)
        .unwrap_or(CHECKPOINT_EVERY);
    if !minutes.is_finite() || minutes < 0.0 {
        bail!(
            "checkpoint_every must be a number of minutes ≥ 0 (0: no periodic checkpoints), got {minutes}"
        );
    }
    let every = (minutes > 0.0).then(|| Duration::from_secs_f64(minutes * 60.0));
    let deadline = match opts.max_hours {
        None => None,
        Some(h) if h.is_finite() && h > 0.0 && h < 1e6 => {
            Some(Duration::from_secs_f64(h * 3600.0 * MAX_HOURS_SHARE))
        }
        Some(h) => bail!("--max-hours must be a number of hours > 0, got {h}"),
    };
    Ok((every, deadline))
}

/// The run stopped itself before `--max-hours`.
#[derive(Debug)]
struct OutOfTime(f64);

impl std::fmt::Display for OutOfTime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "stopped before --max-hours {}", self.0)
    }
}

impl std::error::Error for OutOfTime {}

struct Slot {
    index: u32,
    child: Child,
    stdin: Option<ChildStdin>,
    job: Option<Job>,
    ack: Option<SignalNotifier>,
    alive: bool,
    /// Why the coordinator stopped this worker, if it did.
    trouble: Option<String>,
    /// When its current job was handed over.
    started: Instant,
    /// Since when it has been seen stopped by a signal.
    stopped_since: Option<Instant>,
}

/// Whether process `pid` is stopped by a signal (state T in /proc/PID/stat).
fn is_stopped(pid: u32) -> bool {
    registry::stat_fields(pid).is_some_and(|f| f.first().is_some_and(|s| s == "T"))
}

/// Why a worker with a job must be replaced although it lives: stopped for too long, or
/// running far longer than any trajectory of its scene took.
fn stalled(slot: &mut Slot, longest: Option<f64>, floor: Duration) -> Option<String> {
    slot.job?;
    if is_stopped(slot.child.id()) {
        let since = *slot.stopped_since.get_or_insert_with(Instant::now);
        if since.elapsed() >= STOPPED_GRACE {
            return Some(format!(
                "its worker was stopped by a signal for {STOPPED_GRACE:?}"
            ));
        }
    } else {
        slot.stopped_since = None;
    }
    let limit = floor.max(Duration::from_secs_f64(HUNG_FACTOR * longest?));
    (slot.started.elapsed() > limit).then(|| {
        format!(
            "it ran {:.1} s, over {HUNG_FACTOR}× the longest finished trajectory of its scene ({:.3} s): hung",
            slot.started.elapsed().as_secs_f64(),
            longest.unwrap_or(0.0)
        )
    })
}

fn spawn(exe: &Path, run: &str, index: u32, setup: &[u8]) -> Result<Slot> {
    let mut child = Command::new(exe)
        .args(["worker", "--run", run, "--index", &index.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start worker {}", exe.display()))?;
    let mut stdin = child.stdin.take().expect("piped");
    stdin
        .write_all(setup)
        .context("cannot hand the setup to a worker")?;
    Ok(Slot {
        index,
        child,
        stdin: Some(stdin),
        job: None,
        ack: None,
        alive: true,
        trouble: None,
        started: Instant::now(),
        stopped_since: None,
    })
}

/// Gives the slot its next job; when none is left and none can come, closes its stdin (it
/// exits); otherwise it waits idle for the next round. A job a checkpoint saved mid-way
/// continues from there (the aggregator's view of it restored first).
fn assign(slot: &mut Slot, schedule: &mut Schedule, saves: &mut Saves, agg: &mut Aggregator) {
    match schedule.next_job() {
        Some(job) => {
            let order = match saves.get(&job) {
                Some(saved) => match agg.resume(
                    job.scene,
                    job.trajectory,
                    slot.index,
                    saved.next,
                    &saved.accumulator,
                ) {
                    Ok(()) => Order::Resume(job, saved.state.clone()),
                    Err(e) => {
                        eprintln!(
                            "usf: scene {} trajectory {}: its saved state does not read ({e:#}); it starts again from its seed",
                            job.scene, job.trajectory
                        );
                        saves.remove(&job);
                        Order::Run(job)
                    }
                },
                None => Order::Run(job),
            };
            // A broken pipe means the worker is dead: its exit is noticed and the job
            // requeued from `slot.job`.
            if let Some(s) = slot.stdin.as_mut() {
                let _ = super::write_frame(s, &order);
            }
            slot.job = Some(job);
            slot.started = Instant::now();
            slot.stopped_since = None;
        }
        None if !schedule.may_grow() => slot.stdin = None,
        None => {}
    }
}

/// The latest saved state of each trajectory in flight (or of one whose worker died since:
/// its rerun continues from it).
type Saves = std::collections::HashMap<Job, super::inflight::Saved>;

/// The run was asked to stop by a signal.
#[derive(Debug)]
struct Interrupted(i32);

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "interrupted by {}", super::signals::name(self.0))
    }
}

impl std::error::Error for Interrupted {}

pub fn run(opts: &RunOptions) -> Result<Ended> {
    let began = Instant::now();
    let cfg = RunConfig::from_file(&opts.config)?;
    let scenes = cfg.scenes()?;
    let (checkpoint_every, deadline) = clocks(opts, &cfg)?;
    let hash = config_hash(cfg.seed, &scenes);
    for s in &scenes {
        // A box past the cooling state's critical side runs (its instability is a study of
        // its own), but never unannounced.
        if let Some(note) = s.cooling_note().filter(|_| s.past_critical_side()) {
            eprintln!("usf: {}: {note}", s.label());
        }
    }
    let mut schedule = Schedule::new(&scenes);
    if let Some(shard) = opts.shard {
        if let Some(s) = scenes.iter().find(|s| s.target.is_some()) {
            bail!(
                "{} has a target accuracy: its rounds are decided from all its trajectories at once, which shards cannot do; give it a fixed number of trajectories to shard it",
                s.label()
            );
        }
        schedule.keep_shard(shard);
    }
    let out_dir = opts.out.join(&cfg.name);
    let token = super::run_token()?;
    let mut agg = Aggregator::new(&scenes, token);
    let mut saves = Saves::new();
    if opts.resume {
        super::checkpoint::remove_torn(&out_dir);
        let done = super::checkpoint::load(&out_dir, opts.shard, cfg.seed, &scenes, hash)?;
        let mut restored = 0usize;
        for (j, rec) in done.records.iter().enumerate() {
            let mut ks: Vec<u64> = rec.done.keys().chain(rec.failed.keys()).copied().collect();
            ks.sort_unstable();
            for k in ks {
                let job = Job {
                    scene: j as u32,
                    trajectory: k,
                };
                agg.restore(job.scene, k, rec);
                let sc = &scenes[j];
                if !schedule.restore(job, || agg.target_reached(sc)) {
                    bail!(
                        "the checkpoint holds {} trajectory {k}, which this run would not have started: it is damaged",
                        sc.label()
                    );
                }
                restored += 1;
            }
        }
        // Trajectories in flight at the checkpoint continue where they were; one that
        // finished since is done.
        for saved in super::inflight::load(&out_dir, opts.shard, hash) {
            let job = Job {
                scene: saved.scene,
                trajectory: saved.trajectory,
            };
            let ended = done.records.get(job.scene as usize).is_none_or(|r| {
                r.done.contains_key(&job.trajectory) || r.failed.contains_key(&job.trajectory)
            });
            if !ended {
                saves.insert(job, saved);
            }
        }
        eprintln!(
            "usf: resuming {}: {restored} trajectories finished before, {} of the {} to run continue mid-way",
            cfg.name,
            saves.len(),
            schedule.outstanding()
        );
    }
    super::signals::install();
    let first_round = schedule.most_parallel().max(1);
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let workers = match opts.workers {
        Some(0) => bail!("--workers must be at least 1"),
        Some(w) => w,
        None => cores,
    }
    .min(first_round);
    crate::scene::check_memory(&scenes, workers)
        .with_context(|| format!("in config {}", opts.config.display()))?;
    let clock = CpuClock::start();
    let wall = Instant::now();
    // Short: it ends up in socket paths, which the OS limits to ~100 bytes.
    let run_id = format!(
        "{:x}{:05x}",
        std::process::id(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_micros())
    );
    let bus = Bus::join(&run_id)?;
    let receiver = bus.stream_receiver::<Block>(SAMPLES, 4 * workers + 4, BUFFER)?;
    let board = bus.snapshot_writer(SNAPSHOTS, board::capacity(scenes.len(), workers))?;
    // Entries (and shared memory) of runs whose coordinator died go before this one starts.
    let _ = registry::scan();
    let mut registration = registry::register(&Entry {
        run: run_id.clone(),
        name: cfg.name.clone(),
        pid: std::process::id(),
        results: out_dir.display().to_string(),
        started: None,
        ended: None,
        ended_at: None,
        freed: None,
    })?;
    let state_dir = super::inflight::run_dir(&out_dir);
    let setup = super::encode_frame(&Setup {
        seed: cfg.seed,
        token,
        scenes: scenes.clone(),
        snapshots: cfg.snapshots()?,
        snapshot_dir: out_dir.join("snapshots"),
        state_dir: state_dir.clone(),
    })?;
    let exe = std::env::current_exe().context("cannot find the usf executable")?;
    let mut slots = Vec::new();
    let mut next_index = 0u32;
    for _ in 0..workers {
        let mut slot = spawn(&exe, &run_id, next_index, &setup)?;
        next_index += 1;
        assign(&mut slot, &mut schedule, &mut saves, &mut agg);
        slots.push(slot);
    }
    let mut attempts = std::collections::HashMap::<Job, u32>::new();
    let mut last_snapshot = Instant::now() - SNAPSHOT_EVERY;
    let mut periodic = Periodic::new(checkpoint_every);
    // From the command's start (a resume's reading of its checkpoint included).
    let mut first_sample: Option<f64> = None;
    let mut progress = Progress::new(opts.progress);
    let mut report = Troubles::default();
    let outcome = (|| -> Result<()> {
        loop {
            if let Some(sig) = super::signals::received() {
                bail!(Interrupted(sig));
            }
            // Receive for at most a slice of time, so that under full load (the Langevin
            // model fills the stream faster than one core drains it) snapshots, progress
            // and the dead-worker checks below keep their period.
            let slice = Instant::now();
            let mut drained = false;
            loop {
                if slice.elapsed() >= RECEIVE_SLICE {
                    break;
                }
                let Some(sample) = receiver.try_receive()? else {
                    drained = true;
                    break;
                };
                let b: &Block = sample.payload();
                let mut slot = slots.iter_mut().find(|s| s.index == b.worker);
                let sender = match &slot {
                    None => Sender::Unknown,
                    // Records still queued from a worker that died or was stopped: its
                    // trajectory was discarded and is being rerun.
                    Some(s) if !s.alive || s.trouble.is_some() => Sender::Stopped,
                    Some(s) => Sender::Running(s.job.map(|j| (j.scene, j.trajectory))),
                };
                match agg.accept(b, sender) {
                    Accepted::Samples => {
                        first_sample.get_or_insert_with(|| began.elapsed().as_secs_f64());
                    }
                    Accepted::Discarded => {}
                    Accepted::State {
                        scene,
                        trajectory,
                        next,
                        hash: made,
                        accumulator,
                    } => {
                        let job = Job { scene, trajectory };
                        let file = super::inflight::worker_file(&state_dir, scene, trajectory);
                        match std::fs::read(&file) {
                            Ok(state) if crate::config::fnv1a(&state) == made => {
                                saves.insert(
                                    job,
                                    super::inflight::Saved {
                                        scene,
                                        trajectory,
                                        next,
                                        accumulator,
                                        state,
                                    },
                                );
                            }
                            _ => report.record(&format!(
                                "the state of scene {scene} trajectory {trajectory} did not arrive whole in {}",
                                file.display()
                            )),
                        }
                        let _ = std::fs::remove_file(&file);
                        periodic.answered(job);
                    }
                    Accepted::End {
                        scene, trajectory, ..
                    } => {
                        let slot = slot.as_mut().expect("a running worker's record");
                        slot.job = None;
                        let job = Job { scene, trajectory };
                        saves.remove(&job);
                        periodic.answered(job);
                        if let Err(e) = acknowledge(&bus, slot) {
                            // Its trajectory is complete and counted; only the worker is
                            // in doubt, so it goes and a new one takes its place.
                            eprintln!("usf: {e:#}; stopping it (its trajectory is complete)");
                            let _ = slot.child.kill();
                            slot.stdin = None;
                            slot.trouble = Some(format!("{e:#}"));
                        }
                        let sc = &scenes[scene as usize];
                        schedule.ended(scene, || agg.target_reached(sc));
                        if slot.trouble.is_none() {
                            assign(slot, &mut schedule, &mut saves, &mut agg);
                        }
                    }
                    Accepted::Rejected { reason } => {
                        // Its stream can no longer be trusted: stop it; the exit below
                        // treats its trajectory like that of a worker that died.
                        report.record(&format!("rejected {reason}; stopping the worker"));
                        let slot = slot.as_mut().expect("a running worker's record");
                        let _ = slot.child.kill();
                        slot.stdin = None;
                        slot.trouble = Some(reason);
                    }
                    Accepted::Refused { reason } => report.record(&format!("refused {reason}")),
                }
            }
            // A Ctrl-C reaches the workers too: their deaths are the interruption's.
            if let Some(sig) = super::signals::received() {
                bail!(Interrupted(sig));
            }
            for slot in slots.iter_mut().filter(|s| s.alive && s.trouble.is_none()) {
                let longest = slot.job.and_then(|j| agg.longest_wall(j.scene));
                if let Some(why) = stalled(slot, longest, HUNG_FLOOR) {
                    eprintln!("usf: replacing worker {}: {why}", slot.index);
                    let _ = slot.child.kill();
                    slot.stdin = None;
                    slot.trouble = Some(why);
                }
            }
            for slot in slots.iter_mut().filter(|s| s.alive) {
                let Some(status) = slot.child.try_wait()? else {
                    continue;
                };
                slot.alive = false;
                let Some(job) = slot.job.take() else {
                    if !status.success() {
                        eprintln!("usf: worker {} exited with {status}", slot.index);
                    }
                    continue;
                };
                // Start its trajectory afresh from the seed (what it sent that is still
                // queued is skipped, as coming from a dead worker), or give up on that
                // trajectory alone.
                agg.discard(job.scene, job.trajectory);
                periodic.answered(job);
                let label = scenes[job.scene as usize].label();
                let why = slot
                    .trouble
                    .take()
                    .unwrap_or_else(|| format!("its worker died ({status})"));
                let n = attempts.entry(job).or_insert(1);
                *n += 1;
                if *n > MAX_ATTEMPTS {
                    eprintln!(
                        "usf: {label} trajectory {}: {why}, on attempt {MAX_ATTEMPTS} of {MAX_ATTEMPTS}: recorded as failed",
                        job.trajectory
                    );
                    agg.fail(
                        job.scene,
                        job.trajectory,
                        format!("not completed in {MAX_ATTEMPTS} attempts; the last: {why}"),
                    );
                    let sc = &scenes[job.scene as usize];
                    schedule.ended(job.scene, || agg.target_reached(sc));
                } else {
                    eprintln!(
                        "usf: {label} trajectory {}: {why}; rerunning it",
                        job.trajectory
                    );
                    schedule.retry(job);
                }
            }
            // Idle workers take a new round's jobs, or leave once no round can come.
            for slot in slots
                .iter_mut()
                .filter(|s| s.alive && s.job.is_none() && s.stdin.is_some() && s.trouble.is_none())
            {
                assign(slot, &mut schedule, &mut saves, &mut agg);
            }
            while schedule.has_queued() && slots.iter().filter(|s| s.alive).count() < workers {
                let mut slot = spawn(&exe, &run_id, next_index, &setup)?;
                next_index += 1;
                assign(&mut slot, &mut schedule, &mut saves, &mut agg);
                slots.push(slot);
            }
            if schedule.is_complete() {
                return Ok(());
            }
            if !slots.iter().any(|s| s.alive) && !schedule.has_queued() {
                bail!(
                    "all workers have exited with {} trajectories left",
                    schedule.outstanding()
                );
            }
            // Before --max-hours, every trajectory in flight is asked for its state, and the
            // run stops once they are in, or when the time left is only enough to write
            // them (`stop_by`): it loses nothing a sample's time can save.
            let out_of_time = deadline.is_some_and(|limit| wall.elapsed() >= limit);
            if out_of_time && periodic.stop.is_none() {
                let hours = opts.max_hours.unwrap_or_default();
                periodic.cap(stop_by(wall, hours, periodic.longest));
            }
            if (periodic.due() || (out_of_time && !periodic.asking())) && !periodic.asking() {
                let busy: Vec<Job> = slots
                    .iter_mut()
                    .filter(|s| s.alive && s.trouble.is_none())
                    .filter_map(|s| {
                        let job = s.job?;
                        let sent = s
                            .stdin
                            .as_mut()
                            .is_some_and(|w| super::write_frame(w, &Order::Checkpoint).is_ok());
                        sent.then_some(job)
                    })
                    .collect();
                periodic.ask(busy);
            }
            if periodic.answered_all() {
                let copying = Instant::now();
                let inflight: Vec<super::inflight::Saved> = saves.values().cloned().collect();
                let finished = agg.partial(&cfg.name, cfg.seed, hash);
                periodic.stall += copying.elapsed().as_secs_f64();
                if out_of_time {
                    periodic.finish();
                    bail!(OutOfTime(opts.max_hours.unwrap_or_default()));
                }
                periodic.write(&out_dir, opts.shard, hash, finished, inflight);
            }
            if last_snapshot.elapsed() >= SNAPSHOT_EVERY {
                last_snapshot = Instant::now();
                let states = worker_states(&slots, &attempts, &agg);
                let restarts = u64::from(next_index).saturating_sub(workers as u64);
                let snap = snapshot(
                    &run_id, &cfg.name, wall, workers, &mut agg, states, restarts,
                );
                // Monitoring never stops a run: a board it cannot write is reported.
                if let Err(e) = board.write(serde_json::to_string(&snap)?.as_bytes()) {
                    report.record(&format!("the snapshot board: {e:#}"));
                }
                progress.show(&snap);
            }
            if drained {
                // A signal interrupts the wait: it is the signal that ends the run.
                if let Err(e) = receiver.wait(Duration::from_millis(200)) {
                    if let Some(sig) = super::signals::received() {
                        bail!(Interrupted(sig));
                    }
                    return Err(e);
                }
            }
        }
    })();
    for slot in slots.iter_mut() {
        slot.stdin = None;
        if outcome.is_err() {
            let _ = slot.child.kill();
        }
        let _ = slot.child.wait();
    }
    let restarts = u64::from(next_index).saturating_sub(workers as u64);
    let final_snapshot = snapshot(
        &run_id,
        &cfg.name,
        wall,
        workers,
        &mut agg,
        Vec::new(),
        restarts,
    );
    progress.show(&final_snapshot);
    progress.finish();
    // The last board is the run's end, for a monitor that keeps showing the ended run.
    let _ = serde_json::to_string(&final_snapshot)
        .map_err(anyhow::Error::from)
        .and_then(|b| board.write(b.as_bytes()));
    drop(board);
    drop(receiver);
    drop(bus);
    let _ = ipc::remove_run(&run_id);
    periodic.finish();
    let how = format!(
        "`usf run {} --out {}{} --resume`",
        opts.config.display(),
        opts.out.display(),
        opts.shard.map_or(String::new(), |s| format!(
            " --shard {}/{}",
            s.index, s.count
        ))
    );
    if let Err(e) = outcome {
        let out_of_time = e.downcast_ref::<OutOfTime>().is_some();
        registration.ending = registry::Ending::Failed(format!("{e:#}"));
        // What finished is kept, whatever stopped the run.
        let finished: usize = agg.finished();
        let partial = agg.into_partial(&cfg.name, cfg.seed, hash);
        let inflight: Vec<super::inflight::Saved> = saves.values().cloned().collect();
        let continuing = inflight.len();
        let saved = super::checkpoint::save(&out_dir, opts.shard, &partial)
            .and_then(|p| {
                super::inflight::save(&out_dir, opts.shard, hash, &inflight)?;
                Ok(p)
            })
            .map(|p| {
                format!(
                    "{finished} finished trajectories saved in {}, {continuing} in flight in {}",
                    p.display(),
                    super::inflight::path(&out_dir, opts.shard).display()
                )
            })
            .unwrap_or_else(|err| {
                let kept = if super::checkpoint::path(&out_dir, opts.shard).exists() {
                    "; the last periodic checkpoint is kept"
                } else {
                    ""
                };
                format!("the checkpoint could not be written: {err:#}{kept}")
            });
        if out_of_time {
            eprintln!("usf: {e}: {saved}; {how} continues it");
            return Ok(Ended::OutOfTime);
        }
        return Err(match e.downcast_ref::<Interrupted>() {
            Some(i) => anyhow::anyhow!(
                "interrupted by {}: {saved}; {how} completes the run",
                super::signals::name(i.0)
            ),
            None => e.context(format!("the run stopped; {saved}; {how} completes the run")),
        });
    }
    let traffic = agg.traffic.clone();
    let partial = agg.into_partial(&cfg.name, cfg.seed, hash);
    if let Some(shard) = opts.shard {
        let file = out_dir.join(format!("{}.postcard", shard.tag()));
        if let Err(e) = partial.write_atomic(&file) {
            return Err(unwritten(e, &out_dir, opts.shard, &partial, &how));
        }
        // Complete: the checkpoints have served.
        super::checkpoint::remove(&out_dir, opts.shard);
        super::inflight::remove(&out_dir, opts.shard);
        super::inflight::remove_run_dir(&out_dir, &state_dir);
        let done: usize = partial
            .records
            .iter()
            .map(|r| r.done.len() + r.failed.len())
            .sum();
        println!(
            "shard {} of {}: {done} trajectories in {}; `usf merge` of all {} shards gives the results",
            shard.index,
            shard.count,
            file.display(),
            shard.count
        );
        registration.ending = registry::Ending::Finished;
        return Ok(Ended::Complete);
    }
    let scene_results = match results::write(&out_dir, &partial) {
        Ok(r) => r,
        Err(e) => return Err(unwritten(e, &out_dir, None, &partial, &how)),
    };
    super::checkpoint::remove(&out_dir, None);
    super::inflight::remove(&out_dir, None);
    super::inflight::remove_run_dir(&out_dir, &state_dir);
    let wall_s = wall.elapsed().as_secs_f64();
    let agg_cpu = clock.seconds();
    let worker_wall: f64 = partial
        .records
        .iter()
        .flat_map(|r| r.done.values().map(|t| t.end.wall_seconds))
        .sum();
    let collisions: u64 = partial
        .records
        .iter()
        .flat_map(|r| r.done.values().map(|t| t.end.collisions))
        .sum();
    let timing = json!({
        "code": crate::CODE,
        "host": crate::host::describe(),
        "workers": workers,
        "wall_seconds": wall_s,
        "collisions_per_second": collisions as f64 / wall_s,
        "aggregator_cpu_seconds": agg_cpu,
        "aggregator_core_fraction": agg_cpu / wall_s,
        // The periodic checkpoints (their writes run beside the aggregator, in a thread).
        "checkpoints": periodic.timing(),
        "first_sample_seconds": first_sample,
        "transport": {
            "blocks": traffic.blocks,
            "bytes": traffic.bytes,
            "samples": traffic.samples,
            "blocks_per_second": traffic.blocks as f64 / wall_s,
            "bytes_per_second": traffic.bytes as f64 / wall_s,
            "publish_seconds": traffic.publish_seconds,
            "resends": traffic.resends,
            // Records that did not reach the averages: not from this run's workers, from a
            // worker whose stream broke (its trajectory rerun), or left by a stopped one.
            "refused": traffic.refused,
            "rejected": traffic.rejected,
            "discarded": traffic.discarded,
            "reasons": traffic.reasons,
            // Wall time in loan + send (waiting on a full buffer included) over the
            // trajectories' wall time.
            "publish_fraction_of_worker_time": traffic.publish_seconds / worker_wall.max(1e-12),
        },
        "scenes": partial.scenes.iter().zip(&partial.records).map(|(s, r)| {
            let cpu: f64 = r.done.values().map(|t| t.end.cpu_seconds).sum();
            let coll: u64 = r.done.values().map(|t| t.end.collisions).sum();
            json!({"index": s.index, "cpu_seconds": cpu, "collisions": coll,
                   "collisions_per_cpu_second": coll as f64 / cpu.max(1e-12)})
        }).collect::<Vec<_>>(),
    });
    crate::atomic::write(
        &out_dir.join("timing.json"),
        (serde_json::to_string_pretty(&timing)? + "\n").as_bytes(),
    )?;
    print_table(&out_dir, &scene_results);
    if traffic.refused + traffic.rejected > 0 {
        eprintln!(
            "usf: {} records refused (not from this run's workers) and {} rejected (their trajectories rerun); none reached the averages (timing.json lists the reasons)",
            traffic.refused, traffic.rejected
        );
    }
    let failed: Vec<String> = partial
        .scenes
        .iter()
        .zip(&scene_results)
        .filter(|(_, r)| r.summary["failed"] == true)
        .map(|(s, _)| s.label())
        .collect();
    if !failed.is_empty() {
        registration.ending = registry::Ending::Failed(format!(
            "{} of {} scenes failed",
            failed.len(),
            scene_results.len()
        ));
        bail!(
            "{} of {} scenes failed ({}): see `failures` and `flags` in {}; the other scenes' results are complete",
            failed.len(),
            scene_results.len(),
            failed.join(", "),
            out_dir.join("summary.json").display()
        );
    }
    registration.ending = registry::Ending::Finished;
    Ok(Ended::Complete)
}

/// The error of a complete run whose results could not be written (a full disk): it names
/// the file, says where the run's record is, and how to go on once space is freed.
fn unwritten(
    err: anyhow::Error,
    out_dir: &Path,
    shard: Option<super::shard::Shard>,
    partial: &crate::results::Partial,
    how: &str,
) -> anyhow::Error {
    let full = if crate::atomic::disk_full(&err) {
        " (the disk is full)"
    } else {
        ""
    };
    let record = out_dir.join("partial.postcard");
    let record_written =
        shard.is_none() && crate::results::Partial::read(&record).is_ok_and(|p| p == *partial);
    let next = if record_written {
        format!(
            "the run's record is complete in {}: once space is freed, `usf merge {} -o {}` writes the rest",
            record.display(),
            record.display(),
            out_dir.display()
        )
    } else {
        match super::checkpoint::save(out_dir, shard, partial) {
            Ok(p) => format!(
                "every trajectory is saved in {}: once space is freed, {how} writes the results",
                p.display()
            ),
            Err(_) if super::checkpoint::path(out_dir, shard).exists() => format!(
                "no new checkpoint fits; the last periodic one, {}, is kept: once space is freed, {how} reruns what it lacks",
                super::checkpoint::path(out_dir, shard).display()
            ),
            Err(_) => "nothing could be saved: the trajectories are lost".into(),
        }
    };
    anyhow::anyhow!("{err:#}{full}; {next}")
}

/// The least a checkpoint waits for the states of the trajectories in flight. It waits as
/// long as a sample takes (a state is saved before the next sample, or the next step of a
/// warm-up), up to one checkpoint interval: a state slower than that is taken at the next
/// checkpoint; one whose worker dies or is found hung is answered by its death.
const ASK_FLOOR: Duration = Duration::from_secs(2);

/// When a `--max-hours` stop stops waiting for states: at the hours' end less the time to
/// write the checkpoint (twice the longest periodic write, at least a second), but never
/// sooner than [`ASK_FLOOR`] after the ask.
fn stop_by(wall: Instant, hours: f64, longest_write: f64) -> Instant {
    let end = wall + Duration::from_secs_f64(hours * 3600.0);
    let margin = Duration::from_secs_f64((2.0 * longest_write).max(1.0));
    end.checked_sub(margin)
        .unwrap_or(end)
        .max(Instant::now() + ASK_FLOOR)
}

/// The periodic checkpoint: every `every` of the run on the monotonic clock, each worker is
/// asked for its trajectory's state (it saves it before its next sample), and once they
/// are in, the finished trajectories and those states are written by a thread of its own,
/// so that the coordinator goes on draining the workers' streams while the files are
/// synced (a write still going when the next is due delays that one; one ending with an
/// error is reported and the run goes on).
struct Periodic {
    every: Option<Duration>,
    last: Instant,
    writing: Option<std::thread::JoinHandle<Result<(u64, f64)>>>,
    /// The jobs asked for their states, still to answer, and until when they are waited for.
    asked: Option<(Instant, std::collections::HashSet<Job>)>,
    /// Failed writes since the last that succeeded: the first is reported, then the
    /// recovery.
    failing: u32,
    /// Written checkpoints: how many, their seconds (encoding and write), the longest,
    /// the last one's bytes (timing.json's `checkpoints`).
    written: u32,
    seconds: f64,
    longest: f64,
    bytes: u64,
    /// Seconds the coordinator itself spent copying the records (what it stalls for).
    stall: f64,
    /// A `--max-hours` stop's last moment to wait for states.
    stop: Option<Instant>,
}

impl Periodic {
    fn new(every: Option<Duration>) -> Periodic {
        Periodic {
            every,
            last: Instant::now(),
            writing: None,
            asked: None,
            failing: 0,
            written: 0,
            seconds: 0.0,
            longest: 0.0,
            bytes: 0,
            stall: 0.0,
            stop: None,
        }
    }

    /// A checkpoint is due: its interval is over and the one before is written.
    fn due(&self) -> bool {
        self.every.is_some_and(|every| self.last.elapsed() >= every)
            && self.writing.as_ref().is_none_or(|w| w.is_finished())
            && self.asked.is_none()
    }

    fn asking(&self) -> bool {
        self.asked.is_some()
    }

    /// The coordinator asked these jobs for their states: they are waited for up to one
    /// checkpoint interval ([`ASK_FLOOR`] at least), or until a stop's [`Periodic::cap`].
    fn ask(&mut self, jobs: Vec<Job>) {
        let wait = self.every.map_or(ASK_FLOOR, |e| e.max(ASK_FLOOR));
        self.asked = Some((Instant::now() + wait, jobs.into_iter().collect()));
        if let Some(until) = self.stop {
            self.cap(until);
        }
    }

    /// A stop: states are waited for no later than `until`.
    fn cap(&mut self, until: Instant) {
        self.stop = Some(until);
        if let Some((at, _)) = self.asked.as_mut() {
            *at = (*at).min(until);
        }
    }

    /// A job answered, or ended, or lost its worker: nothing more to wait for from it.
    fn answered(&mut self, job: Job) {
        if let Some((_, waiting)) = self.asked.as_mut() {
            waiting.remove(&job);
        }
    }

    /// Every job asked has answered (or the wait is over): time to write.
    fn answered_all(&self) -> bool {
        self.asked
            .as_ref()
            .is_some_and(|(until, waiting)| waiting.is_empty() || Instant::now() >= *until)
    }

    fn write(
        &mut self,
        dir: &Path,
        shard: Option<super::shard::Shard>,
        hash: u64,
        finished: crate::results::Partial,
        inflight: Vec<super::inflight::Saved>,
    ) {
        self.asked = None;
        if self.writing.as_ref().is_some_and(|w| !w.is_finished()) {
            return;
        }
        self.report();
        self.last = Instant::now();
        let started = Instant::now();
        let dir = dir.to_path_buf();
        self.writing = Some(std::thread::spawn(move || {
            let path = super::checkpoint::save(&dir, shard, &finished)?;
            super::inflight::save(&dir, shard, hash, &inflight)?;
            let bytes = std::fs::metadata(&path).map_or(0, |m| m.len())
                + std::fs::metadata(super::inflight::path(&dir, shard)).map_or(0, |m| m.len());
            Ok((bytes, started.elapsed().as_secs_f64()))
        }));
    }

    fn report(&mut self) {
        if let Some(w) = self.writing.take() {
            let error = match w.join() {
                Ok(Ok((bytes, seconds))) => {
                    self.written += 1;
                    self.seconds += seconds;
                    self.longest = self.longest.max(seconds);
                    self.bytes = bytes;
                    None
                }
                Ok(Err(e)) => Some(format!("{e:#}")),
                Err(_) => Some("its writer panicked".into()),
            };
            match error {
                None if self.failing > 0 => {
                    eprintln!(
                        "usf: a periodic checkpoint is written again (after {} that failed)",
                        self.failing
                    );
                    self.failing = 0;
                }
                None => {}
                Some(e) => {
                    if self.failing == 0 {
                        eprintln!(
                            "usf: a periodic checkpoint failed: {e}; the run goes on (the previous checkpoint, if any, is kept)"
                        );
                    }
                    self.failing += 1;
                }
            }
        }
    }

    /// Waits for a write in progress: the checkpoint the run ends with must not race it.
    fn finish(&mut self) {
        self.report();
    }

    fn timing(&self) -> serde_json::Value {
        json!({
            "interval_seconds": self.every.map(|d| d.as_secs_f64()),
            "written": self.written,
            "write_seconds": self.seconds,
            "longest_write_seconds": self.longest,
            "last_bytes": self.bytes,
            "coordinator_stall_seconds": self.stall,
        })
    }
}

fn acknowledge(bus: &Bus, slot: &mut Slot) -> Result<()> {
    if slot.ack.is_none() {
        slot.ack = Some(bus.signal_notifier(&ack_service(slot.index))?);
    }
    let ack = slot.ack.as_ref().expect("just set");
    // The worker listens before it sends, but its listener may take a moment to be
    // visible to a notifier created just now.
    for _ in 0..500 {
        if ack.ring_counted()? > 0 {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    bail!(
        "worker {} is not listening for acknowledgements",
        slot.index
    )
}

/// Each worker's state for the board.
fn worker_states(
    slots: &[Slot],
    attempts: &std::collections::HashMap<Job, u32>,
    agg: &Aggregator,
) -> Vec<WorkerState> {
    slots
        .iter()
        .filter(|s| s.alive)
        .map(|s| {
            let job_seconds = s.started.elapsed().as_secs_f64();
            let state = if s.trouble.is_some() {
                "stopping"
            } else if s.stopped_since.is_some() {
                "stopped"
            } else if s.job.is_some() {
                "running"
            } else {
                "idle"
            };
            WorkerState {
                index: s.index,
                pid: s.child.id(),
                state: state.into(),
                job: s.job.map(|j| (j.scene, j.trajectory)),
                attempt: s.job.map_or(0, |j| attempts.get(&j).copied().unwrap_or(1)),
                job_seconds,
                collisions_per_second: s
                    .job
                    .and_then(|j| agg.open_collisions(j.scene, j.trajectory))
                    .filter(|_| job_seconds > 0.0)
                    .map(|c| c as f64 / job_seconds),
            }
        })
        .collect()
}

fn snapshot(
    run: &str,
    name: &str,
    wall: Instant,
    workers: usize,
    agg: &mut Aggregator,
    worker_states: Vec<WorkerState>,
    restarts: u64,
) -> Snapshot {
    let scenes = agg.snapshot(wall.elapsed().as_secs_f64());
    let (done, total) = scenes.iter().fold((0u64, 0u64), |(d, t), s| {
        (d + s.samples, t + s.samples_total)
    });
    let elapsed = wall.elapsed().as_secs_f64();
    let progress = if total > 0 {
        done as f64 / total as f64
    } else {
        1.0
    };
    Snapshot {
        format: BOARD_FORMAT,
        usf: env!("CARGO_PKG_VERSION").into(),
        run: run.to_string(),
        name: name.to_string(),
        elapsed_seconds: elapsed,
        workers,
        progress,
        eta_seconds: (progress > 0.0).then(|| elapsed * (1.0 - progress) / progress),
        scenes,
        worker_states,
        restarts,
        source: None,
    }
}

/// Refused and rejected records on stderr: every one up to a limit, then a count.
#[derive(Default)]
struct Troubles {
    shown: usize,
}

impl Troubles {
    const SHOWN: usize = 20;

    fn record(&mut self, what: &str) {
        self.shown += 1;
        if self.shown <= Self::SHOWN {
            eprintln!("usf: {what}");
        } else if self.shown == Self::SHOWN + 1 {
            eprintln!("usf: more records refused or rejected; timing.json counts them all");
        }
    }
}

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
        let hcs = s["shear_rate"].as_f64() == Some(0.0) && s["model"] != "langevin";
        any_hcs |= hcs;
        let pm = |v: &serde_json::Value| match (v["value"].as_f64(), v["error"].as_f64()) {
            (Some(x), Some(e)) => format!("{x:.4} ± {e:.4}"),
            _ => "—".into(),
        };
        // Each state its own fluctuating-moment line: the sheared one would mislead here.
        let moments = |key: &str| {
            let key = if hcs {
                match key {
                    "N_eps2_moments" => "hcs_N_eps2_moments",
                    _ => "hcs_moments_rate",
                }
            } else {
                key
            };
            s["theory"][key]
                .as_f64()
                .map_or("—".to_string(), |v| format!("{v:.4}"))
        };
        let _ = writeln!(
            out,
            "{:>5} {:>8} {:>3} {:>6} {:>6} {:>18} {:>8.4} {:>8} {:>18} {:>8.4} {:>8}",
            s["index"].as_u64().unwrap_or(0),
            s["model"].as_str().unwrap_or("?"),
            s["dim"].as_u64().unwrap_or(0),
            s["particles"].as_u64().unwrap_or(0),
            s["alpha"].as_f64().unwrap_or(f64::NAN),
            pm(&s["N_eps2"]),
            s["theory"][if hcs { "hcs_N_eps2" } else { "N_eps2_NS" }]
                .as_f64()
                .unwrap_or(f64::NAN),
            moments("N_eps2_moments"),
            pm(&s["decay_rate"]),
            s["theory"][if hcs { "hcs_decay_rate" } else { "zeta0_bar" }]
                .as_f64()
                .unwrap_or(f64::NAN),
            moments("moments_slow_rate"),
        );
        for f in s["flags"].as_array().into_iter().flatten() {
            let _ = writeln!(out, "      flag: {}", f.as_str().unwrap_or(""));
        }
        if let Some(reason) = s["plan"]["reason"].as_str() {
            let _ = writeln!(out, "      plan: {reason}");
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn sleeper() -> Slot {
        let child = Command::new("sleep").arg("30").spawn().unwrap();
        Slot {
            index: 0,
            child,
            stdin: None,
            job: Some(Job {
                scene: 0,
                trajectory: 0,
            }),
            ack: None,
            alive: true,
            trouble: None,
            started: Instant::now(),
            stopped_since: None,
        }
    }

    /// A process that neither sends nor ends (as a worker in an endless loop looks from
    /// outside): replaced once it has run HUNG_FACTOR times the longest finished
    /// trajectory, and not before, and never with no finished trajectory to compare with.
    #[test]
    fn a_hung_worker_is_found_by_its_scene_s_longest_trajectory() {
        let mut slot = sleeper();
        let floor = Duration::from_millis(100);
        assert_eq!(stalled(&mut slot, Some(0.05), floor), None, "too early");
        std::thread::sleep(Duration::from_millis(600));
        assert_eq!(
            stalled(&mut slot, None, floor),
            None,
            "no scale to judge by"
        );
        assert_eq!(
            stalled(&mut slot, Some(0.1), floor),
            None,
            "within 10× of 0.1 s"
        );
        let why = stalled(&mut slot, Some(0.05), floor).expect("hung after 12× of 0.05 s");
        println!("{why}");
        assert!(why.contains("hung"));
        slot.job = None;
        assert_eq!(
            stalled(&mut slot, Some(0.05), floor),
            None,
            "idle workers wait"
        );
        let _ = slot.child.kill();
        let _ = slot.child.wait();
    }

    #[test]
    fn a_stopped_worker_is_found_after_its_grace() {
        let mut slot = sleeper();
        // SAFETY: a valid signal to the child just spawned.
        unsafe { libc::kill(slot.child.id() as i32, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(100));
        assert!(is_stopped(slot.child.id()));
        assert_eq!(
            stalled(&mut slot, None, HUNG_FLOOR),
            None,
            "within the grace"
        );
        slot.stopped_since = Some(Instant::now() - STOPPED_GRACE);
        let why = stalled(&mut slot, None, HUNG_FLOOR).expect("stopped past the grace");
        println!("{why}");
        // SAFETY: as above.
        unsafe { libc::kill(slot.child.id() as i32, libc::SIGCONT) };
        std::thread::sleep(Duration::from_millis(100));
        assert!(!is_stopped(slot.child.id()));
        assert_eq!(
            stalled(&mut slot, None, HUNG_FLOOR),
            None,
            "continued: fine again"
        );
        let _ = slot.child.kill();
        let _ = slot.child.wait();
    }
}
