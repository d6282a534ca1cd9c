//! `usf run --resume`: the ledger of a run restored from its checkpoints, so that the
//! resumed run issues and decides exactly what the uninterrupted one would have.

use super::Job;
use super::ledger::Ledger;
use super::plan::RunPlan;
use anyhow::{Result, bail};

/// Restores the finished trajectories (in trajectory order per scene, so that rounds and
/// target decisions come out as in an uninterrupted run) and the states of those that
/// were in flight, which continue where they were.
pub fn restore(plan: &RunPlan, ledger: &mut Ledger) -> Result<()> {
    let (dir, shard) = (&plan.out_dir, plan.shard());
    super::checkpoint::remove_torn(dir);
    let done = super::checkpoint::load(dir, shard, plan.cfg.seed, &plan.scenes, plan.hash)?;
    let mut restored = 0usize;
    for (j, rec) in done.records.iter().enumerate() {
        let mut ks: Vec<u64> = rec.done.keys().chain(rec.failed.keys()).copied().collect();
        ks.sort_unstable();
        for k in ks {
            let job = Job {
                scene: j as u32,
                trajectory: k,
            };
            ledger.agg.restore(job.scene, k, rec);
            let sc = &plan.scenes[j];
            let agg = &ledger.agg;
            if !ledger.schedule.restore(job, || agg.target_reached(sc)) {
                bail!(
                    "the checkpoint holds {} trajectory {k}, which this run would not have started: it is damaged",
                    sc.label()
                );
            }
            restored += 1;
        }
    }
    // A trajectory in flight at the checkpoint that finished since is done.
    for saved in super::inflight::load(dir, shard, plan.hash) {
        let job = Job {
            scene: saved.scene,
            trajectory: saved.trajectory,
        };
        let ended = done.records.get(job.scene as usize).is_none_or(|r| {
            r.done.contains_key(&job.trajectory) || r.failed.contains_key(&job.trajectory)
        });
        if !ended {
            ledger.saves.insert(job, saved);
        }
    }
    eprintln!(
        "usf: resuming {}: {restored} trajectories finished before, {} of the {} to run continue mid-way",
        plan.cfg.name,
        ledger.saves.len(),
        ledger.schedule.outstanding()
    );
    Ok(())
}
