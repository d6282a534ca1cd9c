//! The mergeable record of a run: every finished trajectory's sufficient statistics, its
//! histogram and its end record, keyed by (scene, trajectory), with the config hash.
//! Versioned postcard, checksummed; formats 3 to 6 still read (`v3` … `v6`).

use crate::scene::Scene;
use crate::stats::SeriesStats;
use crate::trajectory::TrajectoryEnd;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// 4: the trajectories' Fourier modes (`TrajectoryEnd::structure`); 5: their history over
/// the trajectory (`Structure::history`); 6: the transverse velocity mode's correlation
/// (`TrajectoryEnd::transverse`); 7: a scene's target may carry the total error the planner
/// split (`Target::total`), and the grid's collisions per particle sit beside each stretch
/// of the mode history (`ModeBin::grid`). Formats 3 to 6 still read.
pub const PARTIAL_VERSION: u32 = 7;
/// Histogram of z = √N (E/E_ref − 1): bins of 0.2 over ±12, wide enough for the few-percent
/// offset between the predicted and the measured steady energy.
pub(super) const BINS: usize = 120;
pub(super) const Z_MAX: f64 = 12.0;

/// Counts of the energy per particle, in bins of z = √N (E/E_ref − 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Histogram {
    pub reference: f64,
    pub particles: u64,
    pub counts: Vec<u64>,
    pub below: u64,
    pub above: u64,
}

impl Histogram {
    pub fn new(reference: f64, particles: u64) -> Histogram {
        Histogram {
            reference,
            particles,
            counts: vec![0; BINS],
            below: 0,
            above: 0,
        }
    }

    pub fn push(&mut self, energy: f64) {
        let z = (self.particles as f64).sqrt() * (energy / self.reference - 1.0);
        let k = ((z + Z_MAX) / (2.0 * Z_MAX) * BINS as f64).floor();
        if k < 0.0 {
            self.below += 1;
        } else if k >= BINS as f64 {
            self.above += 1;
        } else {
            self.counts[k as usize] += 1;
        }
    }

    pub(super) fn add(&mut self, o: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(&o.counts) {
            *a += b;
        }
        self.below += o.below;
        self.above += o.above;
    }

    pub(super) fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.below + self.above
    }
}

/// A finished trajectory.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryRecord {
    /// The trajectory's statistics: one unit, or its batches (see `Scene::batches`).
    pub units: Vec<SeriesStats>,
    /// Mean energy per particle over the first and the second half of the samples: a
    /// trajectory still relaxing when sampling began shows a difference.
    pub half_means: [f64; 2],
    pub histogram: Histogram,
    pub end: TrajectoryEnd,
}

/// A scene's finished and failed trajectories.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneRecord {
    pub done: BTreeMap<u64, TrajectoryRecord>,
    pub failed: BTreeMap<u64, TrajectoryEnd>,
}

/// The mergeable result of a run or of a shard of one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    pub version: u32,
    /// The code that made it (`crate::CODE`).
    pub code: String,
    pub name: String,
    pub seed: u64,
    pub config_hash: u64,
    pub scenes: Vec<Scene>,
    pub records: Vec<SceneRecord>,
}

impl SceneRecord {
    /// Every unit of statistics, in trajectory order.
    pub fn units(&self) -> impl Iterator<Item = &SeriesStats> {
        self.done.values().flat_map(|t| &t.units)
    }
}

impl Partial {
    pub fn new(
        name: &str,
        seed: u64,
        config_hash: u64,
        scenes: Vec<Scene>,
        records: Vec<SceneRecord>,
    ) -> Partial {
        Partial {
            version: PARTIAL_VERSION,
            code: crate::CODE.to_string(),
            name: name.to_string(),
            seed,
            config_hash,
            scenes,
            records,
        }
    }

    /// Exact union of two partials of the same configuration.
    pub fn merge(mut self, other: Partial) -> Result<Partial> {
        if other.version != self.version || other.config_hash != self.config_hash {
            bail!(
                "partials of different configurations (hash {:016x} vs {:016x}) cannot be merged",
                self.config_hash,
                other.config_hash
            );
        }
        for (j, rec) in other.records.into_iter().enumerate() {
            let mine = &mut self.records[j];
            for (k, t) in rec.done {
                if mine.done.contains_key(&k) || mine.failed.contains_key(&k) {
                    bail!(
                        "{} trajectory {k} is in both partials",
                        self.scenes[j].label()
                    );
                }
                mine.done.insert(k, t);
            }
            for (k, t) in rec.failed {
                if mine.done.contains_key(&k) || mine.failed.contains_key(&k) {
                    bail!(
                        "{} trajectory {k} is in both partials",
                        self.scenes[j].label()
                    );
                }
                mine.failed.insert(k, t);
            }
        }
        Ok(self)
    }

    /// The file's bytes: a magic line, the postcard encoding, and an FNV-1a checksum of it
    /// (so that a truncated or damaged file is told apart from a valid one of another
    /// content).
    pub fn encode(&self) -> Result<Vec<u8>> {
        Ok(Partial::seal(&postcard::to_stdvec(self)?))
    }

    /// A file's bytes around a postcard body: the magic line, the body, its checksum.
    pub fn seal(body: &[u8]) -> Vec<u8> {
        let mut out = PARTIAL_MAGIC.to_vec();
        out.extend_from_slice(body);
        out.extend_from_slice(&crate::config::fnv1a(body).to_le_bytes());
        out
    }

    /// Writes the partial to `path` atomically ([`crate::atomic::write`]): a crash or a
    /// full disk leaves the old file or the new one, never half of one.
    pub fn write_atomic(&self, path: &Path) -> Result<()> {
        crate::atomic::write(path, &self.encode()?)
    }

    /// The trajectories a whole run of the configuration has and this partial lacks, one
    /// line per scene with gaps: "#1 langevin d=2 N=2000 α=0.9: trajectories 5–9". A scene
    /// with a target must hold trajectories 0..n for some n.
    pub fn missing(&self) -> Vec<String> {
        let mut out = Vec::new();
        for (s, r) in self.scenes.iter().zip(&self.records) {
            let have = |k: u64| r.done.contains_key(&k) || r.failed.contains_key(&k);
            let upto = match s.target {
                None => s.trajectories,
                Some(_) => r
                    .done
                    .keys()
                    .chain(r.failed.keys())
                    .max()
                    .map_or(0, |m| m + 1),
            };
            let mut gaps: Vec<String> = Vec::new();
            let mut k = 0;
            while k < upto {
                if have(k) {
                    k += 1;
                    continue;
                }
                let start = k;
                while k < upto && !have(k) {
                    k += 1;
                }
                gaps.push(if k - start == 1 {
                    format!("{start}")
                } else {
                    format!("{start}–{}", k - 1)
                });
            }
            if !gaps.is_empty() {
                let noun = if gaps.len() == 1 && !gaps[0].contains('–') {
                    "trajectory"
                } else {
                    "trajectories"
                };
                out.push(format!("{}: {noun} {}", s.label(), gaps.join(", ")));
            }
        }
        out
    }

    pub fn read(path: &Path) -> Result<Partial> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        Partial::decode(&bytes).with_context(|| format!("{}", path.display()))
    }

    /// A partial from a file's bytes: checksum, format version, then the consistency of
    /// what it holds, each failure said plainly.
    pub fn decode(bytes: &[u8]) -> Result<Partial> {
        let body = match bytes.strip_prefix(PARTIAL_MAGIC) {
            Some(rest) => {
                if rest.len() < 8 {
                    bail!("truncated: {} bytes, too short for a partial", bytes.len());
                }
                let (body, sum) = rest.split_at(rest.len() - 8);
                let sum = u64::from_le_bytes(sum.try_into().expect("8 bytes"));
                if crate::config::fnv1a(body) != sum {
                    bail!(
                        "truncated or corrupt: its checksum does not match its {} bytes",
                        bytes.len()
                    );
                }
                body
            }
            // Written before checksums (format 3 without the magic line): no check.
            None if bytes.first() == Some(&3) => bytes,
            None => bail!("not a usf partial (no usf-partial header)"),
        };
        let not_ours = |e: postcard::Error| anyhow::anyhow!("not a usf partial ({e})");
        let (version, _) = postcard::take_from_bytes::<u32>(body).map_err(not_ours)?;
        let p: Partial = match version {
            PARTIAL_VERSION => postcard::from_bytes(body).map_err(not_ours)?,
            6 => v6::upgrade(postcard::from_bytes(body).map_err(not_ours)?),
            5 => v5::upgrade(postcard::from_bytes(body).map_err(not_ours)?),
            4 => v4::upgrade(postcard::from_bytes(body).map_err(not_ours)?),
            3 => v3::upgrade(postcard::from_bytes(body).map_err(not_ours)?),
            v => bail!("partial format {v}, this usf reads {PARTIAL_VERSION}, 6, 5, 4 and 3"),
        };
        p.validate()
            .map_err(|e| anyhow::anyhow!("inconsistent: {e}"))?;
        Ok(p)
    }

    /// What every reader of a partial relies on: one record per scene, trajectories the
    /// scene has, statistics shaped by the scene, finite numbers.
    fn validate(&self) -> std::result::Result<(), String> {
        if self.records.len() != self.scenes.len() {
            return Err(format!(
                "{} scenes but {} scene records",
                self.scenes.len(),
                self.records.len()
            ));
        }
        for (j, (s, r)) in self.scenes.iter().zip(&self.records).enumerate() {
            if s.index as usize != j || s.lags > 100_000 || s.particles < 2 {
                return Err(format!("scene {j} is not a scene a config can give"));
            }
            let label = s.label();
            let ends = r
                .done
                .iter()
                .map(|(k, t)| (k, &t.end))
                .chain(r.failed.iter());
            for (k, end) in ends {
                if *k >= s.max_trajectories() {
                    return Err(format!("{label} has no trajectory {k}"));
                }
                if end.scene as usize != j || end.trajectory != *k {
                    return Err(format!(
                        "{label} trajectory {k} holds the record of another"
                    ));
                }
                if !(end.cpu_seconds.is_finite() && end.wall_seconds.is_finite()) {
                    return Err(format!("{label} trajectory {k}: non-finite timings"));
                }
            }
            for (k, t) in &r.done {
                let bad = t.units.is_empty()
                    || t.histogram.counts.len() != BINS
                    || !t.half_means.iter().all(|x| x.is_finite())
                    || t.units.iter().any(|u| {
                        u.lag_products.len() != s.lags + 1
                            || u.head.len() > s.lags
                            || u.tail.len() > s.lags
                            || !u.reference.is_finite()
                            || !u.power_sums.iter().all(|x| x.is_finite())
                            || !u.lag_products.iter().all(|x| x.is_finite())
                            || !u.head.iter().chain(&u.tail).all(|x| x.is_finite())
                    });
                if bad {
                    return Err(format!(
                        "{label} trajectory {k}: statistics not of this scene's shape, or not finite"
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The first bytes of a partial file.
pub(super) const PARTIAL_MAGIC: &[u8] = b"usf-partial\n";

/// The scenes of formats 3 to 6: their targets without a total (the planner's split of a
/// total error came with format 7).
pub(crate) mod scene_v6 {
    use crate::scene::{ModelKind, Scene, Target};
    use crate::theory::Dim;
    use serde::{Deserialize, Serialize};

    #[derive(Serialize, Deserialize)]
    pub struct SceneV6 {
        index: u32,
        model: ModelKind,
        dim: Dim,
        particles: u64,
        density: f64,
        alpha: f64,
        shear_rate: f64,
        initial_temperature: f64,
        reference_temperature: f64,
        trajectories: u64,
        warmup: f64,
        measure: f64,
        sample_every: f64,
        lags: usize,
        tc_guard: f64,
        target: Option<TargetV6>,
    }

    #[derive(Serialize, Deserialize)]
    struct TargetV6 {
        n_eps2: Option<f64>,
        rate: Option<f64>,
        max_trajectories: u64,
    }

    impl From<SceneV6> for Scene {
        fn from(s: SceneV6) -> Scene {
            Scene {
                index: s.index,
                model: s.model,
                dim: s.dim,
                particles: s.particles,
                density: s.density,
                alpha: s.alpha,
                shear_rate: s.shear_rate,
                initial_temperature: s.initial_temperature,
                reference_temperature: s.reference_temperature,
                trajectories: s.trajectories,
                warmup: s.warmup,
                measure: s.measure,
                sample_every: s.sample_every,
                lags: s.lags,
                tc_guard: s.tc_guard,
                target: s.target.map(|t| Target {
                    n_eps2: t.n_eps2,
                    rate: t.rate,
                    max_trajectories: t.max_trajectories,
                    total: None,
                }),
            }
        }
    }

    /// A scene in format 6's layout, its target's total left out: the bytes the config
    /// hash is taken over (so that a run begun before format 7 resumes).
    impl From<&Scene> for SceneV6 {
        fn from(s: &Scene) -> SceneV6 {
            SceneV6 {
                index: s.index,
                model: s.model,
                dim: s.dim,
                particles: s.particles,
                density: s.density,
                alpha: s.alpha,
                shear_rate: s.shear_rate,
                initial_temperature: s.initial_temperature,
                reference_temperature: s.reference_temperature,
                trajectories: s.trajectories,
                warmup: s.warmup,
                measure: s.measure,
                sample_every: s.sample_every,
                lags: s.lags,
                tc_guard: s.tc_guard,
                target: s.target.map(|t| TargetV6 {
                    n_eps2: t.n_eps2,
                    rate: t.rate,
                    max_trajectories: t.max_trajectories,
                }),
            }
        }
    }
}

/// The layout formats 3 to 6 share: the records of today with an older end record `E`,
/// the scenes of format 6.
mod old {
    use super::scene_v6::SceneV6;
    use super::{Histogram, Partial, SceneRecord, TrajectoryRecord};
    use crate::scene::Scene;
    use crate::stats::SeriesStats;
    use crate::trajectory::TrajectoryEnd;
    use serde::Deserialize;
    use std::collections::BTreeMap;

    #[derive(Deserialize)]
    pub struct OldPartial<E> {
        pub version: u32,
        code: String,
        name: String,
        seed: u64,
        config_hash: u64,
        scenes: Vec<SceneV6>,
        records: Vec<OldSceneRecord<E>>,
    }

    #[derive(Deserialize)]
    struct OldSceneRecord<E> {
        done: BTreeMap<u64, OldTrajectoryRecord<E>>,
        failed: BTreeMap<u64, E>,
    }

    #[derive(Deserialize)]
    struct OldTrajectoryRecord<E> {
        units: Vec<SeriesStats>,
        half_means: [f64; 2],
        histogram: Histogram,
        end: E,
    }

    /// Today's partial, each end record converted.
    pub fn upgrade<E: Into<TrajectoryEnd>>(p: OldPartial<E>) -> Partial {
        let records = p
            .records
            .into_iter()
            .map(|r| SceneRecord {
                done: r
                    .done
                    .into_iter()
                    .map(|(k, t)| {
                        let record = TrajectoryRecord {
                            units: t.units,
                            half_means: t.half_means,
                            histogram: t.histogram,
                            end: t.end.into(),
                        };
                        (k, record)
                    })
                    .collect(),
                failed: r.failed.into_iter().map(|(k, e)| (k, e.into())).collect(),
            })
            .collect();
        let scenes = p.scenes.into_iter().map(Scene::from).collect();
        let mut out = Partial::new(&p.name, p.seed, p.config_hash, scenes, records);
        out.code = p.code;
        out
    }
}

/// Format 3, read and upgraded: the same records without the Fourier modes, which were not
/// measured then.
mod v3 {
    use super::old::OldPartial;
    use crate::model::Sym3;
    use crate::trajectory::TrajectoryEnd;
    use serde::Deserialize;

    #[derive(Deserialize)]
    pub struct EndV3 {
        scene: u32,
        trajectory: u64,
        samples: u64,
        collisions: u64,
        measured_collisions: u64,
        events: u64,
        pressure_over_density: Sym3,
        guards: Vec<(String, u64)>,
        cpu_seconds: f64,
        wall_seconds: f64,
        error: Option<String>,
    }

    impl From<EndV3> for TrajectoryEnd {
        fn from(e: EndV3) -> TrajectoryEnd {
            TrajectoryEnd {
                scene: e.scene,
                trajectory: e.trajectory,
                samples: e.samples,
                collisions: e.collisions,
                measured_collisions: e.measured_collisions,
                events: e.events,
                pressure_over_density: e.pressure_over_density,
                guards: e.guards,
                structure: None,
                transverse: None,
                cpu_seconds: e.cpu_seconds,
                wall_seconds: e.wall_seconds,
                error: e.error,
            }
        }
    }

    pub fn upgrade(p: OldPartial<EndV3>) -> super::Partial {
        debug_assert_eq!(p.version, 3);
        super::old::upgrade(p)
    }
}

/// Format 4, read and upgraded: the Fourier modes' means without their history, which was
/// not kept then.
mod v4 {
    use super::old::OldPartial;
    use crate::model::{Modes, Sym3};
    use crate::trajectory::{Structure, TrajectoryEnd};
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct StructureV4 {
        samples: u64,
        mean: Modes,
    }

    #[derive(Deserialize)]
    pub struct EndV4 {
        scene: u32,
        trajectory: u64,
        samples: u64,
        collisions: u64,
        measured_collisions: u64,
        events: u64,
        pressure_over_density: Sym3,
        guards: Vec<(String, u64)>,
        structure: Option<StructureV4>,
        cpu_seconds: f64,
        wall_seconds: f64,
        error: Option<String>,
    }

    impl From<EndV4> for TrajectoryEnd {
        fn from(e: EndV4) -> TrajectoryEnd {
            TrajectoryEnd {
                scene: e.scene,
                trajectory: e.trajectory,
                samples: e.samples,
                collisions: e.collisions,
                measured_collisions: e.measured_collisions,
                events: e.events,
                pressure_over_density: e.pressure_over_density,
                guards: e.guards,
                structure: e.structure.map(|s| Structure {
                    samples: s.samples,
                    mean: s.mean,
                    history: Vec::new(),
                }),
                transverse: None,
                cpu_seconds: e.cpu_seconds,
                wall_seconds: e.wall_seconds,
                error: e.error,
            }
        }
    }

    pub fn upgrade(p: OldPartial<EndV4>) -> super::Partial {
        debug_assert_eq!(p.version, 4);
        super::old::upgrade(p)
    }
}

/// Format 5, read and upgraded: the same records without the transverse mode's
/// correlation, which was not kept then.
mod v5 {
    use super::old::OldPartial;
    use super::v6::StructureV6;
    use crate::model::Sym3;
    use crate::trajectory::TrajectoryEnd;
    use serde::Deserialize;

    #[derive(Deserialize)]
    pub struct EndV5 {
        scene: u32,
        trajectory: u64,
        samples: u64,
        collisions: u64,
        measured_collisions: u64,
        events: u64,
        pressure_over_density: Sym3,
        guards: Vec<(String, u64)>,
        structure: Option<StructureV6>,
        cpu_seconds: f64,
        wall_seconds: f64,
        error: Option<String>,
    }

    impl From<EndV5> for TrajectoryEnd {
        fn from(e: EndV5) -> TrajectoryEnd {
            TrajectoryEnd {
                scene: e.scene,
                trajectory: e.trajectory,
                samples: e.samples,
                collisions: e.collisions,
                measured_collisions: e.measured_collisions,
                events: e.events,
                pressure_over_density: e.pressure_over_density,
                guards: e.guards,
                structure: e.structure.map(Into::into),
                transverse: None,
                cpu_seconds: e.cpu_seconds,
                wall_seconds: e.wall_seconds,
                error: e.error,
            }
        }
    }

    pub fn upgrade(p: OldPartial<EndV5>) -> super::Partial {
        debug_assert_eq!(p.version, 5);
        super::old::upgrade(p)
    }
}

/// Format 6, read and upgraded: the mode history without the grid's collisions beside it,
/// which were not kept then (format 5's history is the same).
mod v6 {
    use super::old::OldPartial;
    use crate::model::{Modes, Sym3};
    use crate::trajectory::{ModeBin, Structure, TrajectoryEnd, TransverseCorrelation};
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct ModeBinV6 {
        from: f32,
        to: f32,
        looks: u32,
        density: [f32; 3],
        velocity: [f32; 3],
    }

    #[derive(Deserialize)]
    pub(super) struct StructureV6 {
        samples: u64,
        mean: Modes,
        history: Vec<ModeBinV6>,
    }

    impl From<StructureV6> for Structure {
        fn from(s: StructureV6) -> Structure {
            Structure {
                samples: s.samples,
                mean: s.mean,
                history: s
                    .history
                    .into_iter()
                    .map(|b| ModeBin {
                        from: b.from,
                        to: b.to,
                        looks: b.looks,
                        density: b.density,
                        velocity: b.velocity,
                        grid: None,
                    })
                    .collect(),
            }
        }
    }

    #[derive(Deserialize)]
    pub struct EndV6 {
        scene: u32,
        trajectory: u64,
        samples: u64,
        collisions: u64,
        measured_collisions: u64,
        events: u64,
        pressure_over_density: Sym3,
        guards: Vec<(String, u64)>,
        structure: Option<StructureV6>,
        transverse: Option<TransverseCorrelation>,
        cpu_seconds: f64,
        wall_seconds: f64,
        error: Option<String>,
    }

    impl From<EndV6> for TrajectoryEnd {
        fn from(e: EndV6) -> TrajectoryEnd {
            TrajectoryEnd {
                scene: e.scene,
                trajectory: e.trajectory,
                samples: e.samples,
                collisions: e.collisions,
                measured_collisions: e.measured_collisions,
                events: e.events,
                pressure_over_density: e.pressure_over_density,
                guards: e.guards,
                structure: e.structure.map(Into::into),
                transverse: e.transverse,
                cpu_seconds: e.cpu_seconds,
                wall_seconds: e.wall_seconds,
                error: e.error,
            }
        }
    }

    pub fn upgrade(p: OldPartial<EndV6>) -> super::Partial {
        debug_assert_eq!(p.version, 6);
        super::old::upgrade(p)
    }
}

crate::state_struct!(Histogram {
    reference,
    particles,
    counts,
    below,
    above
});
