//! How a run ends, as a value the loop returns, and what each ending leaves: the results of
//! a finished run (or its shard's partial), the checkpoint of one stopped by a signal, by
//! `--max-hours` or by a failure, with the command that continues it.

use super::ledger::Ledger;
use super::plan::RunPlan;
use super::registry::{self, Registration};
use super::timing::Timing;
use crate::results::{self, Partial};
use anyhow::Result;
use std::path::Path;

/// Why the coordinator's loop stopped.
#[derive(Debug)]
pub enum Ending {
    /// Every trajectory ended.
    Finished,
    /// Asked to stop by this signal.
    Interrupted(i32),
    /// Stopped itself before `--max-hours` (these hours), the states in flight in.
    OutOfTime(f64),
    /// Something the run cannot go on from.
    Failed(anyhow::Error),
}

impl std::fmt::Display for Ending {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Ending::Finished => write!(f, "finished"),
            Ending::Interrupted(sig) => write!(f, "interrupted by {}", super::signals::name(*sig)),
            Ending::OutOfTime(hours) => write!(f, "stopped before --max-hours {hours}"),
            Ending::Failed(e) => write!(f, "{e:#}"),
        }
    }
}

/// How a run that did not fail ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// Every trajectory done and the results written.
    Complete,
    /// Stopped before `--max-hours` with a checkpoint: `--resume` continues it.
    OutOfTime,
}

/// What `ending` leaves behind, said in the registry and returned: the results, or the
/// checkpoint and how to go on.
pub fn conclude(
    ending: Ending,
    plan: &RunPlan,
    ledger: Ledger,
    registration: &mut Registration,
    timing: &Timing,
) -> Result<Ended> {
    let how = plan.resume_command();
    if let Ending::Finished = ending {
        return match write_results(plan, ledger, timing, &how)? {
            None => {
                registration.ending = registry::Ending::Finished;
                Ok(Ended::Complete)
            }
            Some(failed) => {
                registration.ending = registry::Ending::Failed(failed.line);
                Err(failed.error)
            }
        };
    }
    registration.ending = registry::Ending::Failed(ending.to_string());
    let saved = save_stopped(plan, ledger);
    match ending {
        Ending::OutOfTime(_) => {
            eprintln!("usf: {ending}: {saved}; {how} continues it");
            Ok(Ended::OutOfTime)
        }
        Ending::Interrupted(_) => Err(anyhow::anyhow!(
            "{ending}: {saved}; {how} completes the run"
        )),
        Ending::Failed(e) => {
            Err(e.context(format!("the run stopped; {saved}; {how} completes the run")))
        }
        Ending::Finished => unreachable!("handled above"),
    }
}

/// Scenes of a complete run that failed: the registry's line and the error.
struct FailedScenes {
    line: String,
    error: anyhow::Error,
}

/// What finished is kept, whatever stopped the run: the checkpoint of the finished
/// trajectories and the states of those in flight. Returns what was saved where.
fn save_stopped(plan: &RunPlan, ledger: Ledger) -> String {
    let (out_dir, shard) = (&plan.out_dir, plan.shard());
    let finished: usize = ledger.agg.finished();
    let inflight = ledger.inflight();
    let partial = ledger
        .agg
        .into_partial(&plan.cfg.name, plan.cfg.seed, plan.hash);
    let continuing = inflight.len();
    super::checkpoint::save(out_dir, shard, &partial)
        .and_then(|p| {
            super::inflight::save(out_dir, shard, plan.hash, &inflight)?;
            Ok(p)
        })
        .map(|p| {
            format!(
                "{finished} finished trajectories saved in {}, {continuing} in flight in {}",
                p.display(),
                super::inflight::path(out_dir, shard).display()
            )
        })
        .unwrap_or_else(|err| {
            let kept = if super::checkpoint::path(out_dir, shard).exists() {
                "; the last periodic checkpoint is kept"
            } else {
                ""
            };
            format!("the checkpoint could not be written: {err:#}{kept}")
        })
}

/// A complete run's outputs: a shard's partial, or the results, timing.json and the table;
/// the checkpoints removed once they have served. The scenes that failed, if any did.
fn write_results(
    plan: &RunPlan,
    ledger: Ledger,
    timing: &Timing,
    how: &str,
) -> Result<Option<FailedScenes>> {
    let (out_dir, shard) = (&plan.out_dir, plan.shard());
    let state_dir = plan.state_dir();
    let traffic = ledger.agg.traffic.clone();
    let partial = ledger
        .agg
        .into_partial(&plan.cfg.name, plan.cfg.seed, plan.hash);
    if let Some(shard) = shard {
        let file = out_dir.join(format!("{}.postcard", shard.tag()));
        if let Err(e) = partial.write_atomic(&file) {
            return Err(unwritten(e, out_dir, Some(shard), &partial, how));
        }
        super::checkpoint::remove(out_dir, Some(shard));
        super::inflight::remove(out_dir, Some(shard));
        super::inflight::remove_run_dir(out_dir, &state_dir);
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
        return Ok(None);
    }
    let scene_results = match results::write(out_dir, &partial) {
        Ok(r) => r,
        Err(e) => return Err(unwritten(e, out_dir, None, &partial, how)),
    };
    super::checkpoint::remove(out_dir, None);
    super::inflight::remove(out_dir, None);
    super::inflight::remove_run_dir(out_dir, &state_dir);
    let timing = timing.json(&partial, &traffic);
    crate::atomic::write(
        &out_dir.join("timing.json"),
        (serde_json::to_string_pretty(&timing)? + "\n").as_bytes(),
    )?;
    super::table::print_table(out_dir, &scene_results);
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
        .filter(|(_, r)| r.summary.failed)
        .map(|(s, _)| s.label())
        .collect();
    if !failed.is_empty() {
        let error = anyhow::anyhow!(
            "{} of {} scenes failed ({}): see `failures` and `flags` in {}; the other scenes' results are complete",
            failed.len(),
            scene_results.len(),
            failed.join(", "),
            out_dir.join("summary.json").display()
        );
        return Ok(Some(FailedScenes {
            line: format!("{} of {} scenes failed", failed.len(), scene_results.len()),
            error,
        }));
    }
    Ok(None)
}

/// The error of a complete run whose results could not be written (a full disk): it names
/// the file, says where the run's record is, and how to go on once space is freed.
fn unwritten(
    err: anyhow::Error,
    out_dir: &Path,
    shard: Option<super::shard::Shard>,
    partial: &Partial,
    how: &str,
) -> anyhow::Error {
    let full = if crate::atomic::disk_full(&err) {
        " (the disk is full)"
    } else {
        ""
    };
    let record = out_dir.join("partial.postcard");
    let record_written = shard.is_none() && Partial::read(&record).is_ok_and(|p| p == *partial);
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
