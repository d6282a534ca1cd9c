//! The coordinator: a run's set-up, its loop and its end. The loop receives the workers'
//! records ([`super::dispatch`]), sees to its workers (the stalled replaced, the dead
//! reaped and their trajectories rerun: [`super::pool`], [`super::ledger`]), and lets its
//! duties observe each turn (the periodic checkpoint, the board, the progress bars:
//! [`super::duties`]) until an [`Ending`] — which [`super::ending`] turns into the results
//! or a checkpoint.

use super::checkpointer::Checkpointer;
use super::dispatch::Dispatch;
use super::duties::{Board, Duty, Snapshots};
use super::ledger::Ledger;
use super::live::Live;
use super::pool::{HUNG_FLOOR, Launch, Longest, Pool};
use super::progress::Progress;
use super::protocol::Block;
use super::registry::{self, Entry};
use super::timing::Timing;
use super::{SAMPLES, SNAPSHOTS, Setup, board};
use crate::ipc::{self, Bus};
use crate::trajectory::CpuClock;
use anyhow::{Context, Result, bail};
use std::time::Instant;

pub use super::ending::{Ended, Ending};
pub use super::plan::{CHECKPOINT_EVERY, RunOptions};
pub use super::table::{print_table, scene_line};

/// Records the receiver buffers per connection before senders wait.
const BUFFER: usize = 64;

pub fn run(opts: &RunOptions) -> Result<Ended> {
    let began = Instant::now();
    let plan = super::plan::RunPlan::new(opts)?;
    let token = super::run_token()?;
    let mut ledger = Ledger::new(&plan.scenes, plan.shard(), token);
    if opts.resume {
        super::resume::restore(&plan, &mut ledger)?;
    }
    super::signals::install();
    let workers = plan.workers(ledger.schedule.most_parallel())?;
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
    let board = bus.snapshot_writer(SNAPSHOTS, board::capacity(plan.scenes.len(), workers))?;
    // Entries (and shared memory) of runs whose coordinator died go before this one starts.
    let _ = registry::scan();
    let mut registration = registry::register(&Entry {
        run: run_id.clone(),
        name: plan.cfg.name.clone(),
        pid: std::process::id(),
        results: plan.out_dir.display().to_string(),
        started: None,
        ended: None,
        ended_at: None,
        freed: None,
    })?;
    let setup = super::encode_frame(&Setup {
        seed: plan.cfg.seed,
        token,
        scenes: plan.scenes.clone(),
        snapshots: plan.cfg.snapshots()?,
        snapshot_dir: plan.out_dir.join("snapshots"),
        state_dir: plan.state_dir(),
    })?;
    let exe = std::env::current_exe().context("cannot find the usf executable")?;
    let launch = Launch {
        program: exe.into(),
        args: ["worker", "--run", &run_id, "--index"]
            .map(Into::into)
            .to_vec(),
        setup,
    };
    let mut live = Live::new(Pool::new(launch, workers), ledger);
    let mut dispatch = Dispatch::new(&bus, receiver, plan.state_dir(), began);
    let mut snapshots = Snapshots::new(&run_id, &plan.cfg.name, wall);
    let mut checkpointer = Checkpointer::new(&plan, wall);
    let mut board = Board::new(board);
    let mut progress = Progress::new(opts.progress);

    let ending = match live.start() {
        Ok(()) => {
            let mut duties: [&mut dyn Duty; 3] = [&mut checkpointer, &mut board, &mut progress];
            until_the_end(&mut live, &mut dispatch, &mut snapshots, &mut duties)
        }
        Err(e) => Ending::Failed(e),
    };

    live.pool.close(!matches!(ending, Ending::Finished));
    snapshots.last(&mut live);
    for duty in [&mut board as &mut dyn Duty, &mut progress] {
        duty.finish(&mut live);
    }
    let first_sample = dispatch.first_sample;
    drop(dispatch);
    drop(bus);
    let _ = ipc::remove_run(&run_id);
    checkpointer.finish(&mut live);
    let timing = Timing {
        workers,
        wall,
        clock,
        first_sample,
        checkpoints: checkpointer.timing(),
    };
    super::ending::conclude(ending, &plan, live.ledger, &mut registration, &timing)
}

fn until_the_end(
    live: &mut Live,
    dispatch: &mut Dispatch,
    snapshots: &mut Snapshots,
    duties: &mut [&mut dyn Duty],
) -> Ending {
    loop {
        match turn(live, dispatch, snapshots, duties) {
            Ok(None) => {}
            Ok(Some(ending)) => return ending,
            Err(e) => return Ending::Failed(e),
        }
    }
}

/// One turn of the loop: a slice of records, the workers seen to, the duties' turn, and a
/// wait for more records if the stream was drained.
fn turn(
    live: &mut Live,
    dispatch: &mut Dispatch,
    snapshots: &mut Snapshots,
    duties: &mut [&mut dyn Duty],
) -> Result<Option<Ending>> {
    if let Some(sig) = super::signals::received() {
        return Ok(Some(Ending::Interrupted(sig)));
    }
    live.settled.clear();
    let drained = dispatch.slice(live)?;
    // A Ctrl-C reaches the workers too: their deaths are the interruption's.
    if let Some(sig) = super::signals::received() {
        return Ok(Some(Ending::Interrupted(sig)));
    }
    let agg = &live.ledger.agg;
    let longest = |scene| {
        Some(Longest {
            wall: agg.longest_wall(scene)?,
            cpu: agg.longest_cpu(scene)?,
        })
    };
    for (index, why) in live.pool.stop_stalled(longest, HUNG_FLOOR) {
        eprintln!("usf: replacing worker {index}: {why}");
    }
    for exit in live.pool.reap()? {
        match exit.lost {
            Some((job, why)) => {
                live.settled.push(job);
                live.ledger.lost(job, &why);
            }
            None if !exit.status.success() => {
                eprintln!("usf: worker {} exited with {}", exit.index, exit.status);
            }
            None => {}
        }
    }
    // Idle workers take a new round's jobs, or leave once no round can come.
    live.assign_idle();
    live.fill()?;
    let schedule = &live.ledger.schedule;
    if schedule.is_complete() {
        return Ok(Some(Ending::Finished));
    }
    if live.pool.alive() == 0 && !schedule.has_queued() {
        bail!(
            "all workers have exited with {} trajectories left",
            schedule.outstanding()
        );
    }
    snapshots.turn(live);
    for duty in duties.iter_mut() {
        if let Some(ending) = duty.turn(live)? {
            return Ok(Some(ending));
        }
    }
    if drained {
        dispatch.wait()?;
    }
    Ok(None)
}
