//! timing.json: what a complete run cost — wall and CPU time, the transport, the periodic
//! checkpoints — kept apart from summary.json, which depends on the physics alone.

use super::aggregator::Traffic;
use crate::results::Partial;
use crate::trajectory::CpuClock;
use serde_json::{Value, json};
use std::time::Instant;

pub struct Timing {
    pub workers: usize,
    /// When the workers' clock started (after the plan and the resume).
    pub wall: Instant,
    /// The coordinator's own CPU, from the same moment.
    pub clock: CpuClock,
    /// Seconds from the command's start to the first sample.
    pub first_sample: Option<f64>,
    /// The periodic checkpoints' figures.
    pub checkpoints: Value,
}

impl Timing {
    /// timing.json of a run with everything finished in `partial`, now.
    pub fn json(&self, partial: &Partial, traffic: &Traffic) -> Value {
        let wall_s = self.wall.elapsed().as_secs_f64();
        let agg_cpu = self.clock.seconds();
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
        json!({
            "code": crate::CODE,
            "host": crate::host::describe(),
            "workers": self.workers,
            "wall_seconds": wall_s,
            "collisions_per_second": collisions as f64 / wall_s,
            "aggregator_cpu_seconds": agg_cpu,
            "aggregator_core_fraction": agg_cpu / wall_s,
            // The periodic checkpoints (their writes run beside the aggregator, in a thread).
            "checkpoints": self.checkpoints,
            "first_sample_seconds": self.first_sample,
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
        })
    }
}
