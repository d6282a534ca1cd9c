//! A run announces itself with a small file so that `usf monitor` can find it without being
//! told its id; the file goes when the run ends (or is ignored once its process is dead).

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Entry {
    pub run: String,
    pub name: String,
    pub pid: u32,
    pub results: String,
}

fn dir() -> PathBuf {
    PathBuf::from("/tmp/usf-iox2/registry")
}

/// Removes the entry when dropped.
pub struct Registration(PathBuf);

impl Drop for Registration {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

pub fn register(entry: &Entry) -> Result<Registration> {
    let dir = dir();
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let path = dir.join(format!("{}.json", entry.run));
    std::fs::write(&path, serde_json::to_string(entry)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(Registration(path))
}

fn alive(pid: u32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
}

/// Runs whose coordinator is alive, oldest id first.
pub fn running() -> Vec<Entry> {
    let Ok(read) = std::fs::read_dir(dir()) else {
        return Vec::new();
    };
    let mut out: Vec<Entry> = read
        .filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_to_string(e.path()).ok())
        .filter_map(|t| serde_json::from_str::<Entry>(&t).ok())
        .filter(|e| alive(e.pid))
        .collect();
    out.sort_by(|a, b| a.run.cmp(&b.run));
    out
}
