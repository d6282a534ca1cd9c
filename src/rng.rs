//! Seeds that depend only on (master seed, scene, trajectory).
//!
//! A trajectory's generator never depends on which worker or shard runs it, so results are
//! identical whatever the number of workers. The three numbers are mixed by SplitMix64
//! into the 128-bit state of a PCG64 generator.
//!
//! The generator is PCG's 128-bit MCG variant (`Pcg64Mcg`): streams come from distinct
//! hashed states, so the LCG's stream parameter is not needed, and the plain multiply is
//! cheaper in the DSMC hot loop, which draws four numbers per candidate.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// The generator every trajectory draws from.
pub type TrajectoryRng = Pcg64Mcg;

/// Identity of a trajectory's random stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct StreamId {
    pub master: u64,
    pub scene: u32,
    pub trajectory: u64,
}

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

impl StreamId {
    pub fn new(master: u64, scene: u32, trajectory: u64) -> StreamId {
        StreamId {
            master,
            scene,
            trajectory,
        }
    }

    /// The generator of this trajectory.
    pub fn rng(&self) -> TrajectoryRng {
        let a = splitmix64(self.master);
        let b = splitmix64(a ^ (self.scene as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93));
        let c = splitmix64(b ^ self.trajectory);
        let d = splitmix64(c ^ 0x5851_F42D_4C95_7F2D);
        TrajectoryRng::new(((c as u128) << 64) | d as u128)
    }
}

/// A generator for tests and benchmarks that need no scene identity.
pub fn seeded(seed: u64) -> TrajectoryRng {
    TrajectoryRng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_are_distinct_and_reproducible() {
        let draw = |m, s, t| StreamId::new(m, s, t).rng().random::<u64>();
        assert_eq!(draw(1, 0, 0), draw(1, 0, 0));
        let all = [
            draw(1, 0, 0),
            draw(1, 0, 1),
            draw(1, 1, 0),
            draw(2, 0, 0),
            draw(0, 0, 0),
        ];
        for i in 0..all.len() {
            for j in 0..i {
                assert_ne!(all[i], all[j]);
            }
        }
    }
}
