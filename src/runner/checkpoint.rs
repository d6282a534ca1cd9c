//! The checkpoint of an interrupted run: every trajectory finished so far, as a partial,
//! written atomically beside where the results would go. `usf run --resume` reads it back,
//! refusing one made by a different configuration and naming what differs.

use super::shard::Shard;
use crate::results::Partial;
use crate::scene::Scene;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

pub const FILE: &str = "checkpoint.postcard";

/// DIR/checkpoint.postcard, or DIR/checkpoint-shard-I-of-K.postcard for a shard (shards may
/// share one folder on a cluster's file system).
pub fn path(dir: &Path, shard: Option<Shard>) -> PathBuf {
    match shard {
        None => dir.join(FILE),
        Some(s) => dir.join(format!("checkpoint-{}.postcard", s.tag())),
    }
}

/// Writes `partial` as the checkpoint (atomically: see [`Partial::write_atomic`]).
pub fn save(dir: &Path, shard: Option<Shard>, partial: &Partial) -> Result<PathBuf> {
    let target = path(dir, shard);
    partial.write_atomic(&target)?;
    Ok(target)
}

/// The checkpoint in `dir`, checked against the run about to resume.
pub fn load(
    dir: &Path,
    shard: Option<Shard>,
    seed: u64,
    scenes: &[Scene],
    hash: u64,
) -> Result<Partial> {
    let file = path(dir, shard);
    if !file.exists() {
        bail!(
            "nothing to resume: no {} (an interrupted run leaves one there)",
            file.display()
        );
    }
    let p = Partial::read(&file)?;
    if p.config_hash == hash {
        return Ok(p);
    }
    let what = if p.seed != seed {
        format!("seed changed from {} to {seed}", p.seed)
    } else if p.scenes.len() != scenes.len() {
        format!("{} scenes then, {} now", p.scenes.len(), scenes.len())
    } else {
        first_difference(&p.scenes, scenes)
            .unwrap_or_else(|| "the configuration changed".to_string())
    };
    bail!(
        "{} was made by a different configuration ({what}): resume with the config that made it, or start afresh without --resume",
        file.display()
    )
}

/// "scene 2 (α = 0.9): measure 150 then, 300 now".
fn first_difference(then: &[Scene], now: &[Scene]) -> Option<String> {
    for (a, b) in then.iter().zip(now) {
        let (va, vb) = (serde_json::to_value(a).ok()?, serde_json::to_value(b).ok()?);
        let (Some(ma), Some(mb)) = (va.as_object(), vb.as_object()) else {
            continue;
        };
        for (key, x) in ma {
            let y = &mb[key];
            if x != y {
                return Some(format!(
                    "scene {} (α = {}): {key} {x} then, {y} now",
                    b.index, b.alpha
                ));
            }
        }
    }
    None
}
