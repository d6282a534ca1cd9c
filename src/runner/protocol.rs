//! The records workers send to the aggregator. One stream carries both kinds in order:
//! sample blocks, then the trajectory's end record, so nothing can overtake.

use crate::trajectory::TrajectoryEnd;
use anyhow::{Result, bail};
use iceoryx2::prelude::ZeroCopySend;

/// Bumped whenever the layout or meaning of [`Block`] changes (2: the run's token; 3: the
/// Fourier modes in the end record; 4: their history; 5: the transverse mode's correlation;
/// 6: the state records of a checkpoint; 7: the grid's collisions in the mode history).
pub const FORMAT_VERSION: u32 = 7;
/// Samples per block: 2 KiB of payload, well inside what the transport moves fastest.
pub const BLOCK_SAMPLES: usize = 256;
/// Room for the largest end record (a full mode history, the transverse mode's lags and a
/// long failure message: about 3 KiB); samples fill the first half.
const DATA_BYTES: usize = 2 * BLOCK_SAMPLES * 8;

pub const KIND_SAMPLES: u32 = 1;
pub const KIND_END: u32 = 2;
/// The worker saved the trajectory's state before sample `first_sample` (a checkpoint asked
/// for it) in its state file; `data` starts with the FNV-1a hash of that file's bytes.
pub const KIND_STATE: u32 = 3;

/// A block of samples or an end record, laid out for shared memory.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
pub struct Block {
    pub version: u32,
    pub kind: u32,
    pub worker: u32,
    pub scene: u32,
    /// The run's secret, handed to its workers on their stdin: a record without it comes
    /// from a process the run did not start.
    pub token: u64,
    pub trajectory: u64,
    /// 0, 1, 2, ... per trajectory; the end record takes the next number.
    pub sequence: u64,
    /// Index of the first sample in the trajectory.
    pub first_sample: u64,
    /// The model's collision count at the last sample (progress).
    pub collisions: u64,
    /// Sample interval in model time.
    pub interval: f64,
    /// End records: nanoseconds the worker spent loaning and sending this trajectory's
    /// records (the transport's share of its time).
    pub publish_ns: u64,
    /// Samples in `data`, or bytes of the encoded end record.
    pub len: u32,
    /// End records: records of this trajectory sent again after an undelivered send.
    pub resends: u32,
    /// Samples as little-endian f64, or a postcard-encoded [`TrajectoryEnd`].
    pub data: [u8; DATA_BYTES],
}

impl Block {
    pub const EMPTY: Block = Block {
        version: FORMAT_VERSION,
        kind: 0,
        worker: 0,
        scene: 0,
        token: 0,
        trajectory: 0,
        sequence: 0,
        first_sample: 0,
        collisions: 0,
        interval: 0.0,
        publish_ns: 0,
        len: 0,
        resends: 0,
        data: [0; DATA_BYTES],
    };

    /// Appends a sample; false if the block is full.
    pub fn push(&mut self, value: f64) -> bool {
        let k = self.len as usize;
        if k == BLOCK_SAMPLES {
            return false;
        }
        self.data[8 * k..8 * k + 8].copy_from_slice(&value.to_le_bytes());
        self.len += 1;
        true
    }

    pub fn is_full(&self) -> bool {
        self.len as usize == BLOCK_SAMPLES
    }

    pub fn samples(&self) -> impl Iterator<Item = f64> + '_ {
        let n = (self.len as usize).min(BLOCK_SAMPLES);
        self.data[..8 * n]
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
    }

    pub fn set_end(&mut self, end: &TrajectoryEnd) -> Result<()> {
        let used = postcard::to_slice(end, &mut self.data)
            .map_err(|e| anyhow::anyhow!("end record does not fit a block: {e}"))?
            .len();
        self.kind = KIND_END;
        self.len = used as u32;
        Ok(())
    }

    pub fn end(&self) -> Result<TrajectoryEnd> {
        if self.kind != KIND_END || self.len as usize > DATA_BYTES {
            bail!("not an end record");
        }
        Ok(postcard::from_bytes(&self.data[..self.len as usize])?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_and_end_records_round_trip() {
        let mut b = Block::EMPTY;
        for k in 0..BLOCK_SAMPLES {
            assert!(b.push(k as f64 * 0.5));
        }
        assert!(!b.push(1.0));
        assert_eq!(b.samples().nth(3), Some(1.5));
        let end = TrajectoryEnd {
            scene: 3,
            trajectory: 7,
            guards: vec![("overlaps".into(), 0)],
            error: Some("collapse".into()),
            ..TrajectoryEnd::default()
        };
        let mut e = Block::EMPTY;
        e.set_end(&end).unwrap();
        assert_eq!(e.end().unwrap(), end);
    }

    /// The largest end record a trajectory makes: a full mode history, both guards, and a
    /// failure message longer than any the models write.
    #[test]
    fn the_largest_end_record_fits_a_block() {
        use crate::trajectory::{HISTORY_BINS, ModeBin, Structure};
        let bin = ModeBin {
            from: 1.0e6,
            to: 2.0e6,
            looks: u32::MAX,
            density: [1.5; 3],
            velocity: [2.5; 3],
            grid: Some([1.0e6, 2.0e6]),
        };
        let end = TrajectoryEnd {
            scene: u32::MAX,
            trajectory: u64::MAX,
            samples: u64::MAX,
            collisions: u64::MAX,
            measured_collisions: u64::MAX,
            events: u64::MAX,
            guards: vec![
                ("overlaps".into(), u64::MAX),
                ("tc_elastic".into(), u64::MAX),
            ],
            structure: Some(Structure {
                samples: u64::MAX,
                history: vec![bin; HISTORY_BINS],
                ..Structure::default()
            }),
            transverse: Some(crate::trajectory::TransverseCorrelation {
                stride: u64::MAX,
                looks: u64::MAX,
                products: vec![1.5; crate::scene::TRANSVERSE_LAGS + 1],
            }),
            error: Some("é".repeat(crate::trajectory::ERROR_CHARS) + "…"),
            ..TrajectoryEnd::default()
        };
        let mut e = Block::EMPTY;
        e.set_end(&end).unwrap();
        println!("largest end record: {} of {DATA_BYTES} bytes", e.len);
        assert_eq!(e.end().unwrap(), end);
    }
}
