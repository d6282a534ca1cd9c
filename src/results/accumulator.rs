//! One trajectory's statistics as they are built sample by sample, and trajectories run in
//! this process (tests, estimator studies).

use super::{Histogram, SceneRecord, TrajectoryRecord};
use crate::scene::Scene;
use crate::trajectory::TrajectoryEnd;
use anyhow::Result;

/// Statistics of one trajectory as they are built sample by sample: the aggregator's view
/// of a trajectory in flight, and the whole of it for an in-process run.
pub struct TrajectoryAccumulator {
    stats: crate::stats::BlockedSeries,
    histogram: Histogram,
    reference: f64,
    /// Samples in the first half.
    half: u64,
    seen: u64,
    half_sums: [f64; 2],
}

impl TrajectoryAccumulator {
    pub fn new(scene: &Scene) -> TrajectoryAccumulator {
        let (blocks, len) = scene.batches();
        TrajectoryAccumulator {
            stats: crate::stats::BlockedSeries::new(
                scene.energy_reference(),
                scene.lags,
                blocks,
                len,
            ),
            histogram: Histogram::new(scene.energy_reference(), scene.particles),
            reference: scene.energy_reference(),
            half: scene.plan().samples / 2,
            seen: 0,
            half_sums: [0.0; 2],
        }
    }

    pub fn push(&mut self, energy: f64) {
        self.stats.push(energy);
        self.histogram.push(energy);
        self.half_sums[usize::from(self.seen >= self.half)] += energy - self.reference;
        self.seen += 1;
    }

    pub fn finish(self, end: TrajectoryEnd) -> TrajectoryRecord {
        let first = self.half.min(self.seen).max(1) as f64;
        let second = self.seen.saturating_sub(self.half).max(1) as f64;
        TrajectoryRecord {
            half_means: [
                self.reference + self.half_sums[0] / first,
                self.reference + self.half_sums[1] / second,
            ],
            units: self.stats.finish(),
            histogram: self.histogram,
            end,
        }
    }
}

impl crate::trajectory::SampleSink for TrajectoryAccumulator {
    fn push(&mut self, energy: f64, _collisions: u64) -> Result<()> {
        TrajectoryAccumulator::push(self, energy);
        Ok(())
    }
}

/// Trajectories `range` of `scene` run in this process, one after the other: the same
/// records the ensemble runner collects (tests, estimator studies).
pub fn run_in_process(
    scene: &Scene,
    master_seed: u64,
    range: std::ops::Range<u64>,
) -> Result<SceneRecord> {
    let mut rec = SceneRecord::default();
    for k in range {
        let mut acc = TrajectoryAccumulator::new(scene);
        let end = crate::trajectory::run(scene, master_seed, k, &mut acc)?;
        if end.error.is_some() {
            rec.failed.insert(k, end);
        } else {
            rec.done.insert(k, acc.finish(end));
        }
    }
    Ok(rec)
}

crate::state_struct!(TrajectoryAccumulator {
    stats,
    histogram,
    reference,
    half,
    seen,
    half_sums
});
