//! Snapshots of the flow: the particles of one trajectory at one time, written as extended
//! XYZ (the format OVITO and ASE read) and read back for `usf plot`.
//!
//! The header line carries the cell as `Lattice="ax ay az bx by bz cx cy cz"`: a = (L, 0, 0),
//! b = (Δ, L, 0) with Δ the Lees–Edwards image offset (the image above the box sits Δ along
//! x: a sheared cell, which OVITO draws and wraps as such), c = (0, 0, L) in d = 3 and
//! (0, 0, 1) with `pbc="T T F"` in d = 2. `Properties=species:S:1:pos:R:3:velo:R:3`: every
//! particle is "Ar" (ASE wants an element symbol), its position in [0, L)^d and its
//! peculiar velocity. The rest of the header says where the snapshot comes from: scene,
//! trajectory, time, collisions per particle, strain Δ/L, shear rate, d.

use crate::model::Configuration;
use anyhow::{Context, Result, anyhow, bail};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One configuration and where it was taken.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub scene: u32,
    pub trajectory: u64,
    /// Collisions per particle the scene's time grid puts here (warm-up included).
    pub cpp: f64,
    /// Model time.
    pub time: f64,
    pub shear_rate: f64,
    pub config: Configuration,
}

impl Snapshot {
    /// The file name a snapshot is written under, in OUT/NAME/snapshots/.
    pub fn file_name(&self) -> String {
        file_name(self.scene, self.trajectory, self.cpp)
    }

    pub fn to_xyz(&self) -> String {
        let mut out = Vec::with_capacity(64 * self.config.particles.len() + 400);
        self.write_xyz(&mut out)
            .expect("writing to memory does not fail");
        String::from_utf8(out).expect("the XYZ text is ASCII")
    }

    /// The extended XYZ text, line by line to `out`.
    pub fn write_xyz(&self, out: &mut dyn std::io::Write) -> std::io::Result<()> {
        let c = &self.config;
        let (l, d) = (c.side, c.dim);
        let lz = if d == 3 { l } else { 1.0 };
        let pbc = if d == 3 { "T T T" } else { "T T F" };
        writeln!(out, "{}", c.particles.len())?;
        writeln!(
            out,
            "Lattice=\"{l:.17e} 0 0 {:.17e} {l:.17e} 0 0 0 {lz:.17e}\" \
             Properties=species:S:1:pos:R:3:velo:R:3 pbc=\"{pbc}\" dim={d} \
             scene={} trajectory={} cpp={:.17e} Time={:.17e} strain={:.17e} shear_rate={:.17e}",
            c.offset,
            self.scene,
            self.trajectory,
            self.cpp,
            self.time,
            c.offset / l,
            self.shear_rate
        )?;
        for (r, v) in &c.particles {
            writeln!(
                out,
                "Ar {:.8e} {:.8e} {:.8e} {:.6e} {:.6e} {:.6e}",
                r[0], r[1], r[2], v[0], v[1], v[2]
            )?;
        }
        Ok(())
    }

    /// Written atomically (a temporary file in the same folder, then renamed) and
    /// streaming (16 MB for 2 × 10⁵ disks, never whole in memory): a reader never sees
    /// half a snapshot.
    pub fn write_atomic(&self, dir: &Path) -> Result<PathBuf> {
        crate::atomic::create_dir(dir)?;
        let path = dir.join(self.file_name());
        // A digest of an earlier run's snapshot of the same name would outlive its XYZ.
        match std::fs::remove_file(Digest::path(&path)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(e)
                    .with_context(|| format!("cannot remove {}", Digest::path(&path).display()));
            }
            _ => {}
        }
        crate::atomic::write_streaming(&path, |w| self.write_xyz(w))?;
        Ok(path)
    }

    pub fn read(path: &Path) -> Result<Snapshot> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        Snapshot::from_xyz(&text).with_context(|| format!("{}", path.display()))
    }

    pub fn from_xyz(text: &str) -> Result<Snapshot> {
        let mut lines = text.lines();
        let n: usize = lines
            .next()
            .ok_or_else(|| anyhow!("empty"))?
            .trim()
            .parse()
            .context("the first line is not a particle count")?;
        let header = lines.next().ok_or_else(|| anyhow!("no header line"))?;
        let lattice: Vec<f64> = quoted(header, "Lattice")?
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .context("Lattice is not 9 numbers")?;
        if lattice.len() != 9 {
            bail!("Lattice is not 9 numbers");
        }
        let num = |key: &str| -> Result<f64> {
            value(header, key)?
                .parse()
                .with_context(|| format!("{key} is not a number"))
        };
        let dim = num("dim")? as usize;
        if dim != 2 && dim != 3 {
            bail!("dim must be 2 or 3");
        }
        let mut particles = Vec::with_capacity(n);
        for (k, line) in lines.take(n).enumerate() {
            let x: Vec<f64> = line
                .split_whitespace()
                .skip(1)
                .map(str::parse)
                .collect::<std::result::Result<_, _>>()
                .with_context(|| format!("particle {k}: not numbers"))?;
            if x.len() != 6 {
                bail!("particle {k}: 6 numbers expected, got {}", x.len());
            }
            particles.push(([x[0], x[1], x[2]], [x[3], x[4], x[5]]));
        }
        if particles.len() != n {
            bail!("{n} particles announced, {} found", particles.len());
        }
        Ok(Snapshot {
            scene: num("scene")? as u32,
            trajectory: num("trajectory")? as u64,
            cpp: num("cpp")?,
            time: num("Time")?,
            shear_rate: num("shear_rate")?,
            config: Configuration {
                dim,
                side: lattice[0],
                offset: lattice[3],
                particles,
            },
        })
    }
}

/// `scene-SS-traj-TTT-cpp-CCCCCCC.xyz`: sorts by scene, trajectory and time.
pub fn file_name(scene: u32, trajectory: u64, cpp: f64) -> String {
    format!("scene-{scene:02}-traj-{trajectory:03}-cpp-{:07.0}.xyz", cpp)
}

/// The snapshots of a results folder (OUT/NAME/snapshots/*.xyz), sorted by name: those
/// whose XYZ is there and those of which only the digest is left (named by their XYZ).
pub fn list(results: &Path) -> Vec<PathBuf> {
    let dir = results.join("snapshots");
    let mut out: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|it| {
            it.flatten()
                .filter_map(|e| {
                    let name = e.file_name().to_str()?.to_string();
                    if !name.starts_with("scene-") {
                        return None;
                    }
                    let stem = name
                        .strip_suffix(".xyz")
                        .or_else(|| name.strip_suffix(DIGEST))?;
                    Some(dir.join(format!("{stem}.xyz")))
                })
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    out.dedup();
    out
}

/// The snapshots of a results folder by (scene, trajectory), each in time order (the file
/// names sort so); a file whose name is not one `file_name` makes is left out.
pub fn by_trajectory(results: &Path) -> Vec<((u32, u64), Vec<PathBuf>)> {
    let mut out: Vec<((u32, u64), Vec<PathBuf>)> = Vec::new();
    for path in list(results) {
        let Some(key) = path.file_name().and_then(|n| n.to_str()).and_then(|n| {
            let mut parts = n.strip_prefix("scene-")?.split('-');
            let scene = parts.next()?.parse().ok()?;
            let trajectory = parts.nth(1)?.parse().ok()?;
            Some((scene, trajectory))
        }) else {
            continue;
        };
        match out.last_mut() {
            Some((k, paths)) if *k == key => paths.push(path),
            _ => out.push((key, vec![path])),
        }
    }
    out
}

/// What a snapshot's digest file adds to its XYZ name.
const DIGEST: &str = ".fields.json";

/// What a snapshot says at scales between the particle and the box (`crate::fields`), kept
/// beside it as SNAPSHOT.fields.json (a few kB where the XYZ of 2 × 10⁵ disks is 16 MB, and
/// may be deleted): the structure factor of an unsheared box, the profile sample of a
/// sheared one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Digest {
    pub scene: u32,
    pub trajectory: u64,
    pub cpp: f64,
    pub time: f64,
    pub shear_rate: f64,
    pub dim: usize,
    pub side: f64,
    pub particles: usize,
    pub shells: Option<crate::fields::Shells>,
    pub profile: Option<crate::fields::ProfileSample>,
}

impl Digest {
    pub fn of(shot: &Snapshot) -> Digest {
        let c = &shot.config;
        let sheared = shot.shear_rate != 0.0;
        Digest {
            scene: shot.scene,
            trajectory: shot.trajectory,
            cpp: shot.cpp,
            time: shot.time,
            shear_rate: shot.shear_rate,
            dim: c.dim,
            side: c.side,
            particles: c.particles.len(),
            shells: (!sheared)
                .then(|| crate::fields::structure_factor(c, crate::fields::shells(c.dim))),
            profile: sheared.then(|| crate::fields::sample(c, crate::fields::BINS)),
        }
    }

    /// Where the digest of the snapshot `xyz` is kept.
    pub fn path(xyz: &Path) -> PathBuf {
        let name = xyz.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let stem = name.strip_suffix(".xyz").unwrap_or(name);
        xyz.with_file_name(format!("{stem}{DIGEST}"))
    }

    /// The digest of the snapshot `xyz`: read if kept, else made from the XYZ and kept
    /// (atomically) for the next time.
    pub fn of_file(xyz: &Path) -> Result<Digest> {
        let path = Digest::path(xyz);
        if path.exists() {
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            return serde_json::from_str(&text)
                .with_context(|| format!("{}: not a snapshot digest", path.display()));
        }
        let digest = Digest::of(&Snapshot::read(xyz)?);
        let text = serde_json::to_string(&digest)?;
        // Kept to spare the next reading, and for when the XYZ is deleted; a folder that
        // cannot be written (read-only, full) loses nothing, as the XYZ is still there.
        let _ = crate::atomic::write(&path, text.as_bytes());
        Ok(digest)
    }
}

fn value<'a>(header: &'a str, key: &str) -> Result<&'a str> {
    header
        .split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .ok_or_else(|| anyhow!("no {key}= in the header"))
}

fn quoted<'a>(header: &'a str, key: &str) -> Result<&'a str> {
    let start = header
        .find(&format!("{key}=\""))
        .ok_or_else(|| anyhow!("no {key}=\"…\" in the header"))?
        + key.len()
        + 2;
    let len = header[start..]
        .find('"')
        .ok_or_else(|| anyhow!("{key} is not closed"))?;
    Ok(&header[start..start + len])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_snapshot_reads_back_as_written() {
        let s = Snapshot {
            scene: 3,
            trajectory: 12,
            cpp: 250.0,
            time: 1234.5678,
            shear_rate: 6.32e-3,
            config: Configuration {
                dim: 2,
                side: 316.227766,
                offset: 17.25,
                particles: vec![
                    ([1.0, 2.0, 0.0], [0.1, -0.2, 0.0]),
                    ([300.5, 0.25, 0.0], [1e-3, 2.0, 0.0]),
                ],
            },
        };
        let text = s.to_xyz();
        let header = text.lines().nth(1).unwrap();
        assert!(
            header.contains("pbc=\"T T F\"")
                && header.contains("Properties=species:S:1:pos:R:3:velo:R:3")
        );
        let back = Snapshot::from_xyz(&text).unwrap();
        assert_eq!(back.config.particles.len(), 2);
        assert_eq!((back.scene, back.trajectory, back.cpp), (3, 12, 250.0));
        assert!((back.config.offset - 17.25).abs() < 1e-12);
        assert!((back.config.particles[1].0[0] - 300.5).abs() < 1e-9);
        assert_eq!(s.file_name(), "scene-03-traj-012-cpp-0000250.xyz");
        assert!(Snapshot::from_xyz("2\nLattice=\"1 0 0\" dim=2\n").is_err());
    }
}
