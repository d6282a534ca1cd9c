//! Shards of a run (a Slurm job array, or sittings on one workstation): a fixed rule says
//! which trajectories each shard runs, so that the shards' partials merge into exactly the
//! records of a whole run.

use anyhow::{Result, bail};

/// Shard `index` (1-based) of `count`: trajectory k of a scene of M trajectories belongs to
/// shard ⌊k·count/M⌋ + 1, a contiguous range of about M/count trajectories.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// "I/K", 1 ≤ I ≤ K.
    pub fn parse(text: &str) -> Result<Shard> {
        let Some((i, k)) = text.split_once('/') else {
            bail!("--shard wants I/K (shard I of K, 1 ≤ I ≤ K), got {text:?}");
        };
        let (Ok(index), Ok(count)) = (i.trim().parse::<u32>(), k.trim().parse::<u32>()) else {
            bail!("--shard wants I/K with whole numbers, got {text:?}");
        };
        if count == 0 || index == 0 || index > count {
            bail!("--shard {text}: I must be between 1 and K (K ≥ 1)");
        }
        Ok(Shard { index, count })
    }

    pub fn owns(&self, trajectory: u64, trajectories: u64) -> bool {
        let k = u128::from(trajectory) * u128::from(self.count) / u128::from(trajectories.max(1));
        k + 1 == u128::from(self.index)
    }

    /// "shard-2-of-4": file names.
    pub fn tag(&self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_trajectory_belongs_to_exactly_one_shard() {
        for m in 1..40u64 {
            for k in 1..9u32 {
                for t in 0..m {
                    let owners = (1..=k)
                        .filter(|&i| Shard { index: i, count: k }.owns(t, m))
                        .count();
                    assert_eq!(owners, 1, "trajectory {t} of {m}, {k} shards");
                }
            }
        }
        assert!(Shard::parse("0/4").is_err() && Shard::parse("5/4").is_err());
        assert!(Shard::parse("x").is_err() && Shard::parse("1/0").is_err());
        assert_eq!(Shard::parse("2/4").unwrap(), Shard { index: 2, count: 4 });
    }
}
