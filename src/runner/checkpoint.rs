//! The checkpoint of an interrupted run: every trajectory finished so far, as a partial,
//! written atomically beside where the results would go. `usf run --resume` reads it back,
//! refusing one made by a different configuration and naming what differs.

use crate::results::Partial;
use crate::scene::Scene;
use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::{Path, PathBuf};

pub const FILE: &str = "checkpoint.postcard";

pub fn path(dir: &Path) -> PathBuf {
    dir.join(FILE)
}

/// Writes `partial` to DIR/checkpoint.postcard: a temporary file, synced, then renamed, so a
/// crash leaves the old checkpoint or the new one, never half of one.
pub fn save(dir: &Path, partial: &Partial) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let target = path(dir);
    let tmp = dir.join(format!(".{FILE}.{}", std::process::id()));
    let bytes = postcard::to_stdvec(partial)?;
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
    f.write_all(&bytes)?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, &target)
        .with_context(|| format!("cannot move the checkpoint to {}", target.display()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(target)
}

/// The checkpoint in `dir`, checked against the run about to resume.
pub fn load(dir: &Path, seed: u64, scenes: &[Scene], hash: u64) -> Result<Partial> {
    let file = path(dir);
    if !file.exists() {
        bail!(
            "nothing to resume: no {FILE} in {} (an interrupted run leaves one there)",
            dir.display()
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
