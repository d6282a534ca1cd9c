//! What a run leaves behind, and how it is computed from the per-trajectory records.
//!
//! - [`Partial`]: every finished trajectory's sufficient statistics, its histogram and its
//!   end record, keyed by (scene, trajectory), with the config hash. Versioned postcard.
//!   Partials of the same configuration merge exactly (disjoint trajectory sets), so a
//!   Slurm shard, a whole run and a merge of shards all give the same summary.
//! - [`summarize`]: the summary (summary.json) from a partial, reducing in trajectory order.
//! - CSV files of C*(s) and of the energy distribution per scene.

use crate::scene::{ModelKind, Scene};
use crate::stats::{Ensemble, Estimate, ExpectedRates, SeriesStats, WindowRule, fit_decay};
use crate::trajectory::TrajectoryEnd;
use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// 4: the trajectories' Fourier modes (`TrajectoryEnd::structure`); format 3 still reads.
pub const PARTIAL_VERSION: u32 = 4;
/// Histogram of z = √N (E/E_ref − 1): bins of 0.2 over ±12, wide enough for the few-percent
/// offset between the predicted and the measured steady energy.
const BINS: usize = 120;
const Z_MAX: f64 = 12.0;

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

    fn add(&mut self, o: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(&o.counts) {
            *a += b;
        }
        self.below += o.below;
        self.above += o.above;
    }

    fn total(&self) -> u64 {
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

    pub fn write(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.encode()?)
            .with_context(|| format!("cannot write {}", path.display()))
    }

    /// Writes the partial to `path` through a temporary file, synced, then renamed: a crash
    /// leaves the old file or the new one, never half of one.
    pub fn write_atomic(&self, path: &Path) -> Result<()> {
        use std::io::Write as _;
        let dir = path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let name = path
            .file_name()
            .map_or("partial".into(), |n| n.to_string_lossy());
        let tmp = dir.join(format!(".{name}.{}", std::process::id()));
        let mut f = std::fs::File::create(&tmp)
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        f.write_all(&self.encode()?)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))?;
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(())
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
            3 => v3::upgrade(postcard::from_bytes(body).map_err(not_ours)?),
            v => bail!("partial format {v}, this usf reads {PARTIAL_VERSION} and 3"),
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
const PARTIAL_MAGIC: &[u8] = b"usf-partial\n";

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

/// Value and jackknife error of f(column means) over rows (trajectories).
fn jackknife(rows: &[Vec<f64>], f: impl Fn(&[f64]) -> f64) -> Estimate {
    let m = rows.len();
    let cols = rows[0].len();
    let total: Vec<f64> = (0..cols).map(|c| rows.iter().map(|r| r[c]).sum()).collect();
    let value = f(&total.iter().map(|t| t / m as f64).collect::<Vec<_>>());
    let loo: Vec<f64> = rows
        .iter()
        .map(|r| {
            let means: Vec<f64> = (0..cols)
                .map(|c| (total[c] - r[c]) / (m - 1) as f64)
                .collect();
            f(&means)
        })
        .collect();
    let mean = loo.iter().sum::<f64>() / m as f64;
    let var = (m as f64 - 1.0) / m as f64 * loo.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    Estimate {
        value,
        error: var.sqrt(),
    }
}

/// The ensemble estimates of a scene's units with the lags in the paper's s (at the
/// measured steady temperature), that temperature and the sample interval in s.
pub fn ensemble(scene: &Scene, units: &[SeriesStats]) -> Result<(Ensemble, f64, f64), String> {
    let probe = Ensemble::new(units, scene.particles, 1.0).map_err(|e| e.to_string())?;
    let temperature = 2.0 * probe.mean_energy.value / scene.dim.f();
    let interval_s = match scene.model {
        ModelKind::Langevin => scene.sample_every,
        _ => scene.plan().interval * (2.0 * temperature).sqrt() / scene.mean_free_path(),
    };
    let e = Ensemble::new(units, scene.particles, interval_s).map_err(|e| e.to_string())?;
    Ok((e, temperature, interval_s))
}

/// One scene's computed results: the summary entry and its CSV files.
pub struct SceneResult {
    pub summary: Value,
    pub correlation_csv: Option<String>,
    pub histogram_csv: Option<String>,
}

fn est(e: Estimate) -> Value {
    json!({"value": e.value, "error": e.error})
}

/// Fewer units than this and the jackknife error bar is itself uncertain by > 25%.
const FEW_UNITS: usize = 8;

/// χ − 1 beyond which a dilute model's scene is flagged: 5% (the paper's n = 0.02 in d = 2
/// gives 2.5%, where DSMC and MD agree to 2% on N⟨ε²⟩ at α ≥ 0.9).
const DENSE_FOR_DILUTE: f64 = 0.05;
/// How far Eq. (4.5) may be from the fluctuating-moment line before a Langevin scene is
/// flagged as outside its range.
const THEORY_OFF: f64 = 0.05;
/// Relaxation times of the measured decay rate a warm-up must last.
const WARMUP_RELAXATIONS: f64 = 5.0;

pub fn scene_result(scene: &Scene, rec: &SceneRecord) -> SceneResult {
    let th = scene.prediction();
    let mut flags: Vec<String> = Vec::new();
    let units: Vec<SeriesStats> = rec.units().cloned().collect();
    let collisions: u64 = rec.done.values().map(|t| t.end.collisions).sum::<u64>()
        + rec.failed.values().map(|t| t.collisions).sum::<u64>();
    // DSMC is the Boltzmann gas: it accepts any density, but at a density where hard
    // particles would collide χ times more often it describes another gas than MD does.
    let chi = crate::theory::contact_value(scene.dim, scene.density);
    if scene.model == crate::scene::ModelKind::Dsmc && chi - 1.0 > DENSE_FOR_DILUTE {
        flags.push(format!(
            "dense_for_a_dilute_model: at n = {} the Enskog factor χ = {chi:.3} would raise the collision rate by {:.0}%, which DSMC (the dilute Boltzmann gas) leaves out",
            scene.density,
            100.0 * (chi - 1.0)
        ));
    }
    // The Langevin model is Eq. (4.5) itself: where that is more than 5% from the
    // fluctuating-moment line (which is within about 1% of DSMC) it models another gas.
    let off = th.n_eps2_untruncated / th.n_eps2_moments - 1.0;
    if scene.model == crate::scene::ModelKind::Langevin && off.abs() > THEORY_OFF {
        flags.push(format!(
            "model_outside_its_range: the Langevin model's N⟨ε²⟩ is Eq. (4.5), {:+.0}% from the fluctuating moment equations at α = {} (they agree with DSMC to about 1%): this scene measures the theory, not the gas",
            100.0 * off,
            scene.alpha
        ));
    }
    if !rec.failed.is_empty() {
        flags.push(format!(
            "failed_trajectories: {} of {} stopped early and are not averaged in",
            rec.failed.len(),
            rec.failed.len() + rec.done.len()
        ));
    }
    // A scene with a target runs a variable number of trajectories: its failures are
    // flagged above, and whether it reached the target below.
    if scene.target.is_none() && (rec.done.len() as u64) < scene.trajectories {
        flags.push(format!(
            "incomplete: {} of {} trajectories finished",
            rec.done.len(),
            scene.trajectories
        ));
    }
    if units.len() > rec.done.len() {
        flags.push(format!(
            "batch_means: error bars from {} blocks of {} trajectories (blocks of ≥ 5 × max_lag); P_ij/p errors from the trajectories alone",
            units.len(),
            rec.done.len()
        ));
    }
    if units.len() < FEW_UNITS && units.len() >= 2 {
        flags.push(format!(
            "few_trajectories: error bars from the spread of only {} units",
            units.len()
        ));
    }
    let mut guards: BTreeMap<String, u64> = BTreeMap::new();
    for t in rec.done.values() {
        for (name, count) in &t.end.guards {
            *guards.entry(name.clone()).or_default() += count;
        }
    }
    for (name, count) in &guards {
        if *count > 0 {
            flags.push(format!("guard {name}: fired {count} times"));
        }
    }
    let collapsed = collapsed(rec);
    if collapsed > 0 {
        flags.push(format!(
            "inelastic_collapse: {collapsed} of {} trajectories collapsed (not averaged in); the TC guard (tc_guard) or a higher α avoids it",
            rec.failed.len() + rec.done.len()
        ));
    }
    let structure = structure(rec, scene.dim.get());
    if let Some(s) = &structure
        && s.max.value > INHOMOGENEOUS
    {
        flags.push(format!(
            "inhomogeneous: the {} Fourier mode is {:.1} ± {:.1} times its value in a homogeneous gas (the flow layers, clusters or bands; the theory and the dilute models assume it does not)",
            s.max_name, s.max.value, s.max.error
        ));
    }
    let theory = json!({
        "N_eps2_NS": th.n_eps2_ns,
        "N_eps2_etaG": th.n_eps2_eta_g,
        "N_eps2_untruncated": th.n_eps2_untruncated,
        "N_eps2_etaG_untruncated": th.n_eps2_eta_g_untruncated,
        "zeta0_bar": th.zeta0_bar,
        "moment_rate": th.moment_rate,
        "N_eps2_moments": th.n_eps2_moments,
        "moments_slow_rate": th.moments_slow_rate,
        "moments_slow_amplitude": th.moments_slow_amplitude,
        "a_s_Grad": th.a_s_grad,
        "P_xx": th.p_xx,
        "P_yy": th.p_yy,
        "P_xy": th.p_xy,
        "hcs_N_eps2": th.hcs_n_eps2,
        "hcs_decay_rate": th.hcs_decay_rate,
    });
    let failures: Vec<Value> = rec
        .failed
        .iter()
        .map(|(k, e)| json!({"trajectory": k, "error": e.error}))
        .collect();
    let mut summary = json!({
        "index": scene.index,
        "model": scene.model.name(),
        "dim": scene.dim.get(),
        "particles": scene.particles,
        "density": scene.density,
        "alpha": scene.alpha,
        "shear_rate": scene.shear_rate,
        "trajectories": rec.done.len(),
        "units": units.len(),
        "samples": units.iter().map(|u| u.count).sum::<u64>(),
        "collisions": collisions,
        "theory": theory,
        "structure": structure.as_ref().map(Structure::json),
        "tc_guard": {"t_c": scene.tc_guard,
                     "fired": guards.get("tc_elastic").copied().unwrap_or(0),
                     "per_collision": guards.get("tc_elastic").copied().unwrap_or(0) as f64
                         / collisions.max(1) as f64},
    });
    let computed = (|| -> Result<(Value, String, String), String> {
        if units.len() < 2 {
            return Err("fewer than 2 finished trajectories: no estimates".into());
        }
        let (e, temperature, interval_s) = ensemble(scene, &units)?;
        let d = scene.dim.f();
        let decay = decay_rate(&e, scene.expected_decay_rates(), &mut flags);
        // The warm-up against the relaxation time actually measured: fewer than 5 of them
        // leave more than e^-5 of the initial offset in the first samples. (The Langevin
        // model starts in its stationary state.)
        if let (Some(rate), false) = (decay["value"].as_f64(), scene.model == ModelKind::Langevin) {
            let warmup_s = scene.warmup / crate::scene::collisions_per_unit_s(scene.dim);
            if rate > 0.0 && rate * warmup_s < WARMUP_RELAXATIONS {
                flags.push(format!(
                    "warmup_short: the warm-up of {:.1} collisions per particle (about {warmup_s:.1} s) is {:.1} relaxation times of the measured γ = {rate:.4}; fewer than {WARMUP_RELAXATIONS} leave e^-{:.1} = {:.2} of the initial offset",
                    scene.warmup,
                    rate * warmup_s,
                    rate * warmup_s,
                    (-rate * warmup_s).exp()
                ));
            }
        }
        // Energy by unit (trajectory or batch; units have equal length but for the last
        // batch's few extra samples), stresses by trajectory.
        let energies: Vec<Vec<f64>> = units
            .iter()
            .map(|u| vec![u.reference + u.power_sums[0] / u.count as f64])
            .collect();
        let rows: Vec<Vec<f64>> = rec
            .done
            .values()
            .map(|t| {
                let p = t.end.pressure_over_density;
                vec![p[0], p[1], p[2], p[3]]
            })
            .collect();
        let t_est = jackknife(&energies, |m| 2.0 * m[0] / d);
        let steady = if scene.model == ModelKind::Langevin {
            json!({"temperature": est(t_est)})
        } else {
            let lambda = scene.mean_free_path();
            let a = scene.shear_rate;
            let p_of = |m: &[f64]| (m[0] + m[1] + if d == 3.0 { m[2] } else { 0.0 }) / d;
            json!({
                "temperature": est(t_est),
                "a_s": est(jackknife(&energies, |m| a * lambda / (2.0 * (2.0 * m[0] / d)).sqrt())),
                "P_xx": est(jackknife(&rows, |m| m[0] / p_of(m))),
                "P_yy": est(jackknife(&rows, |m| m[1] / p_of(m))),
                "P_xy": est(jackknife(&rows, |m| m[3] / p_of(m))),
            })
        };
        let off = temperature / scene.reference_temperature - 1.0;
        if off.abs() > 0.1 {
            flags.push(format!(
                "temperature_off_prediction: steady T = {temperature:.4} is {:+.1}% from the T_ref = {:.4} that set the sampling grid",
                100.0 * off,
                scene.reference_temperature
            ));
        }
        let mut corr = String::from("lag,s,C,error\n");
        for (k, c) in e.correlation.iter().enumerate() {
            let _ = writeln!(
                corr,
                "{k},{},{},{}",
                k as f64 * interval_s,
                c.value,
                c.error
            );
        }
        let mut hist = Histogram::new(scene.energy_reference(), scene.particles);
        for t in rec.done.values() {
            hist.add(&t.histogram);
        }
        let mut hcsv = String::from("x_low,x_high,count,pdf\n");
        let (sqrt_n, total) = ((scene.particles as f64).sqrt(), hist.total() as f64);
        // x = √N ε with ε relative to the ensemble mean: a linear map of z.
        let scale = hist.reference / e.mean_energy.value;
        let x_of = |z: f64| sqrt_n * ((1.0 + z / sqrt_n) * scale - 1.0);
        for (k, &count) in hist.counts.iter().enumerate() {
            let z0 = -Z_MAX + 2.0 * Z_MAX * k as f64 / BINS as f64;
            let z1 = z0 + 2.0 * Z_MAX / BINS as f64;
            let (x0, x1) = (x_of(z0), x_of(z1));
            let _ = writeln!(
                hcsv,
                "{x0},{x1},{count},{}",
                count as f64 / (total * (x1 - x0))
            );
        }
        if hist.below + hist.above > 0 {
            flags.push(format!(
                "histogram_overflow: {} samples outside the histogram's range",
                hist.below + hist.above
            ));
        }
        let stationarity = half_difference(rec);
        // With fewer than 8 trajectories the spread is too uncertain for a 4σ test.
        if let Some(d) = stationarity
            && rec.done.len() >= 8
            && d.sigmas_from(0.0) > STATIONARITY_SIGMAS
        {
            flags.push(format!(
                "not_stationary: the mean energy of the second half of the measurement differs from the first by {:+.3}% ± {:.3}% ({:.1}σ): the warm-up was too short or the state drifts",
                100.0 * d.value,
                100.0 * d.error,
                d.value / d.error
            ));
        }
        let values = json!({
            "stationarity": stationarity.map(|d| json!({
                "half_difference": est(d),
                "sigmas": d.value / d.error,
            })),
            "sample_interval_s": interval_s,
            "N_eps2": est(e.n_eps2),
            "decay_rate": decay,
            "skewness": est(e.skewness),
            "excess_kurtosis": est(e.excess_kurtosis),
            "steady": steady,
        });
        Ok((values, corr, hcsv))
    })();
    let obj = summary.as_object_mut().expect("object");
    let (corr, hist) = match computed {
        Ok((values, corr, hist)) => {
            for (k, v) in values.as_object().expect("object") {
                obj.insert(k.clone(), v.clone());
            }
            (Some(corr), Some(hist))
        }
        Err(why) => {
            let cause = rec
                .failed
                .values()
                .find_map(|e| e.error.as_deref())
                .map_or(String::new(), |e| format!(" (first failure: {e})"));
            flags.push(format!("scene_failed: no_estimates: {why}{cause}"));
            for k in [
                "N_eps2",
                "decay_rate",
                "skewness",
                "excess_kurtosis",
                "steady",
            ] {
                obj.insert(k.into(), Value::Null);
            }
            (None, None)
        }
    };
    if let Some(t) = scene.target {
        let reached = reached(&t, obj);
        let ran = (rec.done.len() + rec.failed.len()) as u64;
        if !reached {
            flags.push(format!(
                "target_not_reached: the accuracy asked for was not reached within max_trajectories = {}",
                t.max_trajectories
            ));
        }
        obj.insert(
            "target".into(),
            json!({"N_eps2_relative_error": t.n_eps2, "rate_relative_error": t.rate,
                   "max_trajectories": t.max_trajectories, "round": scene.trajectories,
                   "rounds": ran.div_ceil(scene.trajectories), "reached": reached}),
        );
    }
    obj.insert("failed".into(), json!(corr.is_none()));
    obj.insert("flags".into(), json!(flags));
    obj.insert("failures".into(), json!(failures));
    SceneResult {
        summary,
        correlation_csv: corr,
        histogram_csv: hist,
    }
}

/// Whether a scene's finished trajectories reach its target accuracy: the relative error
/// bars of N⟨ε²⟩ and of the decay rate, of the estimates the summary would report.
pub fn target_reached(scene: &Scene, rec: &SceneRecord) -> bool {
    match scene.target {
        Some(t) => {
            let r = scene_result(scene, rec).summary;
            reached(&t, r.as_object().expect("object"))
        }
        None => true,
    }
}

fn reached(t: &crate::scene::Target, summary: &serde_json::Map<String, Value>) -> bool {
    let relative = |v: Option<&Value>| -> Option<f64> {
        let v = v?;
        Some(v["error"].as_f64()? / v["value"].as_f64()?.abs())
    };
    let ok = |want: Option<f64>, key: &str| {
        want.is_none_or(|w| relative(summary.get(key)).is_some_and(|e| e <= w))
    };
    ok(t.n_eps2, "N_eps2") && ok(t.rate, "decay_rate")
}

/// Beyond this many standard errors the curvature of ln C* over the window rejects one
/// exponential.
const FIT_REJECTED_SIGMAS: f64 = 4.0;
/// ... and beyond this κ/γ²: over the window's 2.5/γ the local rate −d ln C*/ds then
/// changes by more than 10% (5κ). Smaller curvatures, such as the −0.004 that the pooled
/// mean's bias leaves on the exact Langevin model at 0.1% precision, are no reason to doubt γ.
const FIT_REJECTED_CURVATURE: f64 = 0.02;

/// The detectors a running scene can already show (`usf monitor`), from its finished
/// trajectories: the largest Fourier-mode ratio, collapsed trajectories, the share of
/// collisions the TC guard made elastic, and the halves' difference in σ. Each item is
/// marked with "!" where the summary would flag it.
pub fn live_detectors(scene: &Scene, rec: &SceneRecord) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(s) = structure(rec, scene.dim.get()) {
        let mark = if s.max.value > INHOMOGENEOUS { "!" } else { "" };
        out.push(format!("{mark}modes {:.1}×", s.max.value));
    }
    let collapsed = collapsed(rec);
    if collapsed > 0 {
        out.push(format!("!collapsed {collapsed}"));
    }
    let (fired, collisions) = rec.done.values().fold((0u64, 0u64), |(f, c), t| {
        let tc = t
            .end
            .guards
            .iter()
            .find(|g| g.0 == "tc_elastic")
            .map_or(0, |g| g.1);
        (f + tc, c + t.end.collisions)
    });
    if fired > 0 {
        out.push(format!(
            "!TC {:.2}%",
            100.0 * fired as f64 / collisions.max(1) as f64
        ));
    }
    if let Some(d) = half_difference(rec)
        && d.error > 0.0
    {
        let sigmas = d.value / d.error;
        let mark = if rec.done.len() >= 8 && sigmas.abs() > STATIONARITY_SIGMAS {
            "!"
        } else {
            ""
        };
        out.push(format!("{mark}halves {sigmas:+.1}σ"));
    }
    out
}

/// Trajectories that stopped in an inelastic collapse.
fn collapsed(rec: &SceneRecord) -> usize {
    rec.failed
        .values()
        .filter(|e| e.error.as_deref().is_some_and(|m| m.contains(COLLAPSE)))
        .count()
}

/// How a collapsed trajectory's error reads (`ModelError::Collapse`).
const COLLAPSE: &str = "inelastic collapse";

/// A mode ratio beyond which a scene is flagged inhomogeneous. A homogeneous gas gives
/// about 1 (S(k) of the hard-disk fluid at n = 0.02 is 0.94; the sheared gas' long-range
/// correlations raise the lowest modes somewhat); a cluster or band of the box's size
/// gives tens to hundreds.
const INHOMOGENEOUS: f64 = 3.0;

/// The ensemble's Fourier modes: per axis and kind, the mean over trajectories with its
/// standard error, and the largest.
struct Structure {
    density: Vec<Estimate>,
    velocity: Vec<Estimate>,
    looks: u64,
    max: Estimate,
    max_name: String,
}

impl Structure {
    fn json(&self) -> Value {
        json!({
            "density": self.density.iter().map(|e| est(*e)).collect::<Vec<_>>(),
            "velocity": self.velocity.iter().map(|e| est(*e)).collect::<Vec<_>>(),
            "looks": self.looks,
            "max_ratio": est(self.max),
            "max_mode": self.max_name,
            "threshold": INHOMOGENEOUS,
        })
    }
}

/// The Fourier modes over the finished trajectories that measured them; `None` for models
/// without positions.
fn structure(rec: &SceneRecord, dims: usize) -> Option<Structure> {
    let rows: Vec<&crate::trajectory::Structure> = rec
        .done
        .values()
        .filter_map(|t| t.end.structure.as_ref())
        .collect();
    if rows.is_empty() {
        return None;
    }
    let m = rows.len() as f64;
    let of = |x: &dyn Fn(&crate::trajectory::Structure) -> f64| {
        let mean = rows.iter().map(|r| x(r)).sum::<f64>() / m;
        let var = if rows.len() > 1 {
            rows.iter().map(|r| (x(r) - mean).powi(2)).sum::<f64>() / (m - 1.0)
        } else {
            f64::NAN
        };
        Estimate {
            value: mean,
            error: (var / m).sqrt(),
        }
    };
    let density: Vec<Estimate> = (0..dims).map(|a| of(&|r| r.mean.density[a])).collect();
    let velocity: Vec<Estimate> = (0..dims).map(|a| of(&|r| r.mean.velocity[a])).collect();
    const AXES: [&str; 3] = ["x (sheared)", "y", "z"];
    let (max_name, max) = density
        .iter()
        .enumerate()
        .map(|(a, e)| (format!("density along {}", AXES[a]), *e))
        .chain(
            velocity
                .iter()
                .enumerate()
                .map(|(a, e)| (format!("velocity along {}", AXES[a]), *e)),
        )
        .max_by(|a, b| a.1.value.total_cmp(&b.1.value))
        .expect("at least two modes");
    Some(Structure {
        density,
        velocity,
        looks: rows.iter().map(|r| r.samples).sum(),
        max,
        max_name,
    })
}

/// Beyond this many standard errors the two halves of the measurement disagree (a false
/// alarm in 16 000 healthy scenes).
const STATIONARITY_SIGMAS: f64 = 4.0;

/// (second-half mean energy − first-half mean)/mean over the finished trajectories, with its
/// standard error from their spread; `None` with fewer than 2.
fn half_difference(rec: &SceneRecord) -> Option<Estimate> {
    let d: Vec<f64> = rec
        .done
        .values()
        .map(|t| (t.half_means[1] - t.half_means[0]) / (0.5 * (t.half_means[0] + t.half_means[1])))
        .collect();
    let m = d.len() as f64;
    if d.len() < 2 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / m;
    let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0);
    Some(Estimate {
        value: mean,
        error: (var / m).sqrt(),
    })
}

/// The decay rate of C*(s): the single-exponential fit of the tail on the window the theory's
/// rates place (`stats::fit_decay` says why), always by the log-linear least squares — the
/// Gauss–Newton fit of C* on the same window is reported beside it, never chosen by its
/// error bar (a choice by the smaller error would select on the noise again). Every reason
/// to doubt the result becomes a flag.
fn decay_rate(e: &Ensemble, expected: ExpectedRates, flags: &mut Vec<String>) -> Value {
    let f = match fit_decay(e, WindowRule::default(), expected) {
        Ok(f) => f,
        Err(err) => {
            flags.push(format!("decay_fit_failed: {err}"));
            return Value::Null;
        }
    };
    if f.points < 5 {
        flags.push(format!("short_fit_window: only {} points", f.points));
    }
    if f.recentred {
        flags.push(format!(
            "fit_window_recentred: the fitted rate is more than 30% and 3σ from the theory's; the window was placed by the fitted rate {:.4}",
            f.scale_rate
        ));
    }
    // A short window is no reason to distrust γ (its jackknife error says how well it is
    // known); one shorter than half a correlation time rests on the curvature of a few lags.
    let span = (f.window[1] - f.window[0]) * f.scale_rate;
    if f.noise_limited && span < 0.5 {
        flags.push(format!(
            "noisy_fit_window: C* reaches its noise floor at s = {:.3}, {span:.2} correlation times into the window: the rate rests on a short stretch",
            f.window[1]
        ));
    }
    // The data reject one exponential over the window: its logarithm is curved beyond its
    // jackknife error (which carries the correlations between lags), and by enough to matter.
    if let Some(k) = f.curvature
        && k.sigmas_from(0.0) > FIT_REJECTED_SIGMAS
        && k.value.abs() > FIT_REJECTED_CURVATURE
    {
        flags.push(format!(
            "fit_rejected: ln C*(s) is curved over the fit window, κ/γ² = {:.3} ± {:.3} ({:.1}σ): {}",
            k.value,
            k.error,
            k.value / k.error,
            "more than one exponential in the window (a fast mode left at its start, or a tail that drifts from the slow one)"
        ));
    }
    // JSON has no ∞: an open upper end is null.
    let interval = f
        .rate_interval()
        .map(|[lo, hi]| json!([lo, hi.is_finite().then_some(hi)]));
    json!({"value": f.rate.value, "error": f.rate.error, "method": "log_linear",
           "interval": interval, "correlation_time": f.time.map(est),
           "window": f.window, "points": f.points,
           "window_scale_rate": f.scale_rate, "recentred": f.recentred,
           "noise_limited": f.noise_limited,
           "chi2_per_dof": f.chi2_per_dof,
           "curvature": f.curvature.map(est),
           "log_linear": est(f.rate),
           "gauss_newton": f.nonlinear.map(est)})
}

/// Writes summary.json, the CSVs and the partial into `dir`.
pub fn write(dir: &Path, partial: &Partial) -> Result<Vec<SceneResult>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let results: Vec<SceneResult> = partial
        .scenes
        .iter()
        .zip(&partial.records)
        .map(|(s, r)| scene_result(s, r))
        .collect();
    let summary = json!({
        "name": partial.name,
        "seed": partial.seed,
        "config_hash": format!("{:016x}", partial.config_hash),
        "format": PARTIAL_VERSION,
        "scenes": results.iter().map(|r| r.summary.clone()).collect::<Vec<_>>(),
    });
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    // The CSVs of an earlier run with more scenes (or one whose scene now failed) must not
    // stand beside the new ones.
    for entry in std::fs::read_dir(dir)?.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with("scene-") && name.ends_with(".csv") {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("cannot remove the stale {}", entry.path().display()))?;
        }
    }
    std::fs::write(dir.join("summary.json"), text)?;
    for (s, r) in partial.scenes.iter().zip(&results) {
        if let Some(c) = &r.correlation_csv {
            std::fs::write(dir.join(format!("scene-{:02}-correlation.csv", s.index)), c)?;
        }
        if let Some(h) = &r.histogram_csv {
            std::fs::write(dir.join(format!("scene-{:02}-histogram.csv", s.index)), h)?;
        }
    }
    partial.write(&dir.join("partial.postcard"))?;
    Ok(results)
}

/// Format 3, read and upgraded: the same records without the Fourier modes, which were not
/// measured then.
mod v3 {
    use super::{Histogram, Partial, SceneRecord, TrajectoryRecord};
    use crate::model::Sym3;
    use crate::scene::Scene;
    use crate::stats::SeriesStats;
    use crate::trajectory::TrajectoryEnd;
    use serde::Deserialize;
    use std::collections::BTreeMap;

    #[derive(Deserialize)]
    pub struct PartialV3 {
        version: u32,
        code: String,
        name: String,
        seed: u64,
        config_hash: u64,
        scenes: Vec<Scene>,
        records: Vec<SceneRecordV3>,
    }

    #[derive(Deserialize)]
    struct SceneRecordV3 {
        done: BTreeMap<u64, TrajectoryRecordV3>,
        failed: BTreeMap<u64, EndV3>,
    }

    #[derive(Deserialize)]
    struct TrajectoryRecordV3 {
        units: Vec<SeriesStats>,
        half_means: [f64; 2],
        histogram: Histogram,
        end: EndV3,
    }

    #[derive(Deserialize)]
    struct EndV3 {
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
                cpu_seconds: e.cpu_seconds,
                wall_seconds: e.wall_seconds,
                error: e.error,
            }
        }
    }

    pub fn upgrade(p: PartialV3) -> Partial {
        debug_assert_eq!(p.version, 3);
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
        let mut out = Partial::new(&p.name, p.seed, p.config_hash, p.scenes, records);
        out.code = p.code;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::decay_rate;
    use crate::rng::seeded;
    use crate::stats::{Ensemble, ExpectedRates, SeriesStats};
    use rand_distr::{Distribution, StandardNormal};

    /// `units` series of `len` samples: the sum of independent AR(1) processes, one per
    /// (weight, rate) mode, each with C(k) = e^{−rate k} (unit interval), around 1.
    fn units(seed: u64, units: usize, len: usize, modes: &[(f64, f64)]) -> Vec<SeriesStats> {
        let mut rng = seeded(seed);
        (0..units)
            .map(|_| {
                let mut s = SeriesStats::new(1.0, 60);
                let mut x: Vec<f64> = modes.iter().map(|_| 0.0).collect();
                for _ in 0..len {
                    let mut e = 1.0;
                    for (m, &(w, r)) in modes.iter().enumerate() {
                        let phi = (-r).exp();
                        let z: f64 = StandardNormal.sample(&mut rng);
                        x[m] = phi * x[m] + (1.0 - phi * phi).sqrt() * z;
                        e += 0.01 * w.sqrt() * x[m];
                    }
                    s.push(e);
                }
                s.finish();
                s
            })
            .collect()
    }

    fn fit_flags(units: &[SeriesStats], expected: ExpectedRates) -> Vec<String> {
        let e = Ensemble::new(units, 1000, 1.0).unwrap();
        let mut flags = Vec::new();
        decay_rate(&e, expected, &mut flags);
        flags
    }

    /// White noise where the theory expects a rate of 0.2: no seed may pass a clean rate.
    #[test]
    fn a_fit_on_pure_noise_is_flagged() {
        let expected = ExpectedRates {
            slow: 0.2,
            fast: None,
        };
        let mut kinds = std::collections::BTreeMap::<String, usize>::new();
        for seed in 0..20 {
            let flags = fit_flags(&units(seed, 40, 2000, &[(1.0, 50.0)]), expected);
            assert!(
                !flags.is_empty(),
                "seed {seed}: a rate from pure noise passed unflagged"
            );
            for f in flags {
                *kinds
                    .entry(f.split(':').next().unwrap().to_string())
                    .or_default() += 1;
            }
        }
        println!("pure noise, 20 seeds: {kinds:?}");
    }

    /// Two modes of equal weight at rates 0.2 and 0.6, fitted as if the slow one were alone
    /// (no fast rate known): the window starts at s = 2.5, where the fast mode still holds
    /// 1/3 of C*, and the curvature test rejects the fit. One mode alone passes.
    #[test]
    fn a_window_on_two_modes_is_rejected_and_one_mode_passes() {
        let expected = ExpectedRates {
            slow: 0.2,
            fast: None,
        };
        let (mut rejected, mut false_alarms) = (0, 0);
        for seed in 0..10 {
            let two = fit_flags(
                &units(seed, 40, 20_000, &[(1.0, 0.2), (1.0, 0.6)]),
                expected,
            );
            rejected += two.iter().any(|f| f.starts_with("fit_rejected")) as usize;
            let one = fit_flags(&units(100 + seed, 40, 20_000, &[(1.0, 0.2)]), expected);
            false_alarms += one.iter().any(|f| f.starts_with("fit_rejected")) as usize;
        }
        println!("two modes: {rejected}/10 rejected; one mode: {false_alarms}/10 rejected");
        assert!(rejected >= 9, "two modes rejected only {rejected}/10 times");
        assert!(
            false_alarms <= 1,
            "one mode rejected {false_alarms}/10 times"
        );
    }
}
