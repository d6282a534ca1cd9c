//! `usf bench MODEL`: fixed scenes run for a fixed wall time, one JSON line per scene.
//!
//! Figures are throughput on one core (collisions or steps per second); compare them as
//! ratios within one run, since these machines are noisy. Each line names its host
//! (`host`: [`crate::host::describe`]), since two hosts' figures do not compare.

use crate::dsmc::{Dsmc, DsmcParams};
use crate::langevin::{Langevin, LangevinParams};
use crate::md::{Md, MdParams};
use crate::model::Model;
use crate::rng::seeded;
use crate::scene::Scene;
use crate::spatial::{Discretization, Spatial, SpatialParams};
use crate::theory::{Dim, Prediction, steady_temperature};
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::time::Instant;

#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  usf bench md\n  usf bench md --scene dense-3d --runs 3 --seconds 3\n  usf bench md --scene paper-2d --collisions 200000\n  usf bench md --scene paper-2d --particles 200000 --seconds 10\n  usf bench md --state results/RUN/checkpoint.inflight.postcard --fixed-grid\n  usf bench dsmc"
)]
pub struct BenchArgs {
    /// Which model to benchmark.
    #[arg(value_enum)]
    pub model: BenchModel,
    /// Wall time per scene, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Run only the scene of this name (md: paper-2d, hcs-2d, dilute-3d, sheared-3d, dense-3d).
    #[arg(long)]
    pub scene: Option<String>,
    /// Runs per scene: the line reports the median one and lists every run's rate.
    #[arg(long, default_value_t = 1)]
    pub runs: usize,
    /// Stop after this many collisions (md, dsmc) instead of after `--seconds`: a fixed
    /// amount of work, for instruction counts (callgrind) that compare exactly.
    #[arg(long)]
    pub collisions: Option<u64>,
    /// md: this many particles in each scene instead of its own (the box grows at the
    /// scene's density): the cost per collision and the memory per particle against N.
    #[arg(long, value_name = "N")]
    pub particles: Option<usize>,
    /// md: time a trajectory of a run's checkpoint (DIR/checkpoint.inflight.postcard) from
    /// where it stands, instead of a fresh scene: the cost per collision of a state a long
    /// run reached (clusters, bands), and of any engine on the same state.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["scene", "particles"])]
    pub state: Option<std::path::PathBuf>,
    /// With --state: the trajectory to time (scene and trajectory number as the checkpoint
    /// holds them, "S:T"); the first one in the file by default.
    #[arg(long, value_name = "S:T", requires = "state")]
    pub trajectory: Option<String>,
    /// md: keep the homogeneous gas' cell grid, never refitted to clusters (the engine before
    /// the refit): what the refit saves, on the same scene or state.
    #[arg(long)]
    pub fixed_grid: bool,
}

/// The resident memory of this process, bytes (/proc/self/status), if it can be read.
fn resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

impl BenchArgs {
    /// Whether a timed run that has done `work` since `start` should go on.
    fn more(&self, start: Instant, work: u64) -> bool {
        match self.collisions {
            Some(n) => work < n,
            None => start.elapsed().as_secs_f64() < self.seconds,
        }
    }
}

/// What one timed run did: work (collisions or steps), events, seconds.
#[derive(Clone, Copy, Debug)]
struct Timed {
    work: u64,
    events: u64,
    seconds: f64,
}

impl Timed {
    fn rate(&self) -> f64 {
        self.work as f64 / self.seconds
    }
}

/// `runs` runs of `once`: the median run by rate, and every run's rate in run order.
fn median_run(runs: usize, mut once: impl FnMut() -> Result<Timed>) -> Result<(Timed, Vec<f64>)> {
    let mut all = (0..runs).map(|_| once()).collect::<Result<Vec<_>>>()?;
    let rates: Vec<f64> = all.iter().map(Timed::rate).collect();
    all.sort_by(|a, b| a.rate().total_cmp(&b.rate()));
    Ok((all[(all.len() - 1) / 2], rates))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchModel {
    Langevin,
    Dsmc,
    /// The DSMC of the Enskog equation, on DSMC's scenes.
    Enskog,
    /// The DSMC of the Enskog equation with positions, on DSMC's scenes.
    Spatial,
    Md,
}

pub fn run(args: &BenchArgs, out: &mut impl Write) -> Result<()> {
    anyhow::ensure!(
        args.seconds.is_finite() && args.seconds > 0.0,
        "--seconds must be a positive number, got {}",
        args.seconds
    );
    anyhow::ensure!(args.runs >= 1, "--runs must be at least 1");
    anyhow::ensure!(
        args.collisions != Some(0),
        "--collisions must be at least 1"
    );
    match args.model {
        BenchModel::Langevin => {
            anyhow::ensure!(
                args.collisions.is_none(),
                "--collisions applies to md and dsmc; the Langevin model has steps"
            );
            check_scene(args.scene.as_deref(), ["paper-2d"].into_iter())?;
            bench_langevin(args, out)
        }
        BenchModel::Dsmc | BenchModel::Enskog | BenchModel::Spatial => {
            bench_dsmc(args, out, args.model)
        }
        BenchModel::Md => bench_md(args, out),
    }
}

fn bench_langevin(args: &BenchArgs, out: &mut impl Write) -> Result<()> {
    let params = LangevinParams::new(0.9, Dim::Two, 2000)?;
    let mut checksum = 0.0;
    let (run, rates) = median_run(args.runs, || {
        let mut m = Langevin::new(params, seeded(1));
        let start = Instant::now();
        let mut steps = 0u64;
        while start.elapsed().as_secs_f64() < args.seconds {
            for _ in 0..100_000 {
                m.step(0.05);
                checksum += m.epsilon();
            }
            steps += 100_000;
        }
        Ok(Timed {
            work: steps,
            events: steps,
            seconds: start.elapsed().as_secs_f64(),
        })
    })?;
    let line = serde_json::json!({
        "scene": "paper-2d", "model": "langevin", "dim": 2, "particles": 2000, "alpha": 0.9,
        "steps": run.work, "seconds": run.seconds, "steps_per_second": run.rate(),
        "runs_steps_per_second": rates, "checksum": checksum,
        "host": crate::host::describe(),
    });
    writeln!(out, "{line}")?;
    Ok(())
}

/// DSMC's scenes, by the Boltzmann or the Enskog collision rule, homogeneous or (`spatial`)
/// with positions (its default discretization); the Enskog gases start at their own steady
/// temperature (the dilute one at density χn).
fn bench_dsmc(args: &BenchArgs, out: &mut impl Write, model: BenchModel) -> Result<()> {
    let only = args.scene.as_deref();
    let enskog = model != BenchModel::Dsmc;
    let th = Prediction::new(0.9, Dim::Two)?;
    let a = 6.32e-3;
    let chi = if enskog {
        crate::theory::contact_value(Dim::Two, 0.02)
    } else {
        1.0
    };
    let scenes = [
        (
            "paper-2d",
            Dim::Two,
            DsmcParams {
                particles: 2000,
                density: 0.02,
                restitution: 0.9,
                shear_rate: a,
                anti_drag: 0.0,
                temperature: steady_temperature(a, 0.02 * chi, th.a_s_grad)?,
                enskog,
            },
        ),
        (
            "dilute-3d",
            Dim::Three,
            DsmcParams {
                particles: 4000,
                density: 0.01 * 6.0 / std::f64::consts::PI,
                restitution: 1.0,
                shear_rate: 0.0,
                anti_drag: 0.0,
                temperature: 1.0,
                enskog,
            },
        ),
    ];
    check_scene(only, scenes.iter().map(|s| s.0))?;
    for (name, dim, p) in scenes {
        if only.is_some_and(|o| o != name) {
            continue;
        }
        let (run, rates) = median_run(args.runs, || {
            let mut m: Box<dyn Model> = if model == BenchModel::Spatial {
                let (time_step, cell_side) =
                    Discretization::default().of(dim, p.density, p.temperature);
                let q = SpatialParams {
                    particles: p.particles,
                    density: p.density,
                    restitution: p.restitution,
                    shear_rate: p.shear_rate,
                    anti_drag: p.anti_drag,
                    temperature: p.temperature,
                    time_step,
                    cell_side,
                };
                Box::new(Spatial::new(dim, q, seeded(2))?)
            } else {
                Box::new(Dsmc::new(dim, p, seeded(2))?)
            };
            // Warm start outside the timing: one collision per particle.
            let mean_free_time = 1.0 / (p.density * 2.0 * 1.77 * p.temperature.sqrt());
            m.advance_to(mean_free_time)?;
            let (c0, e0) = (m.diagnostics().collisions, m.diagnostics().events);
            let start = Instant::now();
            let mut t = m.time();
            while args.more(start, m.diagnostics().collisions - c0) {
                t += 10.0 * mean_free_time;
                m.advance_to(t)?;
            }
            Ok(Timed {
                work: m.diagnostics().collisions - c0,
                events: m.diagnostics().events - e0,
                seconds: start.elapsed().as_secs_f64(),
            })
        })?;
        let line = serde_json::json!({
            "scene": name, "model": model.to_possible_value().map(|v| v.get_name().to_string()), "dim": dim.get(), "particles": p.particles,
            "collisions": run.work, "events": run.events, "seconds": run.seconds,
            "collisions_per_second": run.rate(),
            "events_per_collision": run.events as f64 / run.work as f64,
            "runs_collisions_per_second": rates,
            "host": crate::host::describe(),
        });
        writeln!(out, "{line}")?;
    }
    Ok(())
}

/// The MD scenes of the issue: the paper's, its cooling state, a dilute and a dense elastic
/// gas, a sheared one.
fn bench_md(args: &BenchArgs, out: &mut impl Write) -> Result<()> {
    if let Some(file) = &args.state {
        return bench_md_state(args, file, out);
    }
    let only = args.scene.as_deref();
    let th = Prediction::new(0.9, Dim::Two)?;
    let a = 6.32e-3;
    let phi_to_n = |phi: f64| phi * 6.0 / std::f64::consts::PI;
    let scenes = [
        (
            "paper-2d",
            Dim::Two,
            MdParams {
                particles: 2000,
                density: 0.02,
                restitution: 0.9,
                shear_rate: a,
                temperature: steady_temperature(a, 0.02, th.a_s_grad)?,
                tc: 0.0,
                anti_drag: 0.0,
            },
        ),
        (
            // The paper's gas without shear: the cooling state held at T = 1 by the
            // anti-drag, run in scaled time (`md::scaled`).
            "hcs-2d",
            Dim::Two,
            MdParams {
                particles: 2000,
                density: 0.02,
                restitution: 0.9,
                shear_rate: 0.0,
                temperature: 1.0,
                tc: 0.0,
                anti_drag: crate::scene::cooling_anti_drag(
                    crate::scene::ModelKind::Md,
                    Dim::Two,
                    0.9,
                    0.02,
                    1.0,
                ),
            },
        ),
        (
            "dilute-3d",
            Dim::Three,
            MdParams {
                particles: 4000,
                density: phi_to_n(0.01),
                restitution: 1.0,
                shear_rate: 0.0,
                temperature: 1.0,
                tc: 0.0,
                anti_drag: 0.0,
            },
        ),
        (
            "sheared-3d",
            Dim::Three,
            MdParams {
                particles: 4000,
                density: phi_to_n(0.01),
                restitution: 0.9,
                // Grad's steady temperature is then 1.
                shear_rate: Scene::shear_for_temperature(Dim::Three, 0.9, phi_to_n(0.01), 1.0),
                temperature: 1.0,
                tc: 0.0,
                anti_drag: 0.0,
            },
        ),
        (
            "dense-3d",
            Dim::Three,
            MdParams {
                particles: 4000,
                density: phi_to_n(0.30),
                restitution: 1.0,
                shear_rate: 0.0,
                temperature: 1.0,
                tc: 0.0,
                anti_drag: 0.0,
            },
        ),
    ];
    check_scene(only, scenes.iter().map(|s| s.0))?;
    if args.particles.is_some_and(|n| n < 2) {
        anyhow::bail!("--particles must be at least 2");
    }
    for (name, dim, mut p) in scenes {
        if only.is_some_and(|o| o != name) {
            continue;
        }
        if let Some(n) = args.particles {
            p.particles = n;
        }
        let mut engine = "";
        // Set-up (placement and the two collisions per particle below) and the model's
        // resident memory, of the median run's build.
        let mut setup = Vec::new();
        let mut grid = ([0; 3], 0);
        let (run, rates) = median_run(args.runs, || {
            let built = Instant::now();
            let rss0 = resident_bytes();
            let mut m = Md::new(dim, p, seeded(3))?;
            if args.fixed_grid {
                m.fix_grid();
            }
            let model_bytes = rss0.zip(resident_bytes()).map(|(a, b)| b.saturating_sub(a));
            engine = m.engine();
            // Out of the timing: two collisions per particle, to leave the initial state.
            let per_particle =
                |m: &Md| 2.0 * m.diagnostics().collisions as f64 / p.particles as f64;
            let mut t = 0.0;
            let free_time = 0.1 / (p.density.powf(1.0 / dim.f()) * p.temperature.sqrt());
            while per_particle(&m) < 2.0 {
                t += free_time;
                m.advance_to(t)?;
            }
            setup.push((built.elapsed().as_secs_f64(), model_bytes));
            let timed = time_md(args, &mut m, |_| {
                t += free_time;
                t
            })?;
            grid = m.grid();
            Ok(timed)
        })?;
        let line = serde_json::json!({
            "scene": name, "model": "md", "engine": engine, "dim": dim.get(),
            "fixed_grid": args.fixed_grid, "grid": grid.0, "refits": grid.1,
            "particles": p.particles, "density": p.density, "alpha": p.restitution,
            "shear_rate": p.shear_rate, "collisions": run.work, "events": run.events,
            "seconds": run.seconds, "collisions_per_second": run.rate(),
            "events_per_collision": run.events as f64 / run.work as f64,
            "ns_per_collision": 1e9 / run.rate(),
            "runs_collisions_per_second": rates,
            "setup_seconds": setup.iter().map(|s| s.0).collect::<Vec<_>>(),
            "model_bytes_per_particle": setup
                .iter()
                .filter_map(|s| s.1)
                .map(|b| b as f64 / p.particles as f64)
                .collect::<Vec<_>>(),
            "host": crate::host::describe(),
        });
        writeln!(out, "{line}")?;
        out.flush()?;
    }
    Ok(())
}

/// Advances `m` to the times `next` gives, leg by leg, until the bench's budget (seconds or
/// collisions) is spent: the collisions and events of the timed legs.
fn time_md(args: &BenchArgs, m: &mut Md, mut next: impl FnMut(&Md) -> f64) -> Result<Timed> {
    let d0 = m.diagnostics();
    let start = Instant::now();
    while args.more(start, m.diagnostics().collisions - d0.collisions) {
        let t = next(m);
        m.advance_to(t)?;
    }
    let seconds = start.elapsed().as_secs_f64();
    let d = m.diagnostics();
    Ok(Timed {
        work: d.collisions - d0.collisions,
        events: d.events - d0.events,
        seconds,
    })
}

/// `usf bench md --state FILE`: one trajectory of a checkpoint, restored and timed from its
/// saved state, every run from the same state (the state's own seed path: the same events).
fn bench_md_state(args: &BenchArgs, file: &std::path::Path, out: &mut impl Write) -> Result<()> {
    use crate::runner::inflight;
    let saved = inflight::read(file).with_context(|| format!("reading {}", file.display()))?;
    let chosen = match &args.trajectory {
        None => saved.first(),
        Some(st) => {
            let parse = || -> Option<(u32, u64)> {
                let (s, t) = st.split_once(':')?;
                Some((s.parse().ok()?, t.parse().ok()?))
            };
            let (s, t) = parse().with_context(|| {
                format!("--trajectory {st:?}: expected SCENE:TRAJECTORY, as 0:1")
            })?;
            saved.iter().find(|x| x.scene == s && x.trajectory == t)
        }
    };
    let Some(entry) = chosen else {
        let held: Vec<String> = saved
            .iter()
            .map(|x| format!("{}:{}", x.scene, x.trajectory))
            .collect();
        anyhow::bail!(
            "{} holds no such trajectory in flight (it holds {})",
            file.display(),
            if held.is_empty() {
                "none".into()
            } else {
                held.join(", ")
            }
        );
    };
    let flight: crate::trajectory::InFlight = crate::state::restore(&entry.state)
        .with_context(|| format!("{}: the trajectory's saved state", file.display()))?;
    let mut md: Md = crate::state::restore(&flight.model).with_context(|| {
        format!(
            "{}: scene {} trajectory {} is not an MD state",
            file.display(),
            entry.scene,
            entry.trajectory
        )
    })?;
    let n = md.particles();
    if args.fixed_grid {
        md.fix_grid();
    }
    let mut grid = md.grid();
    let (run, rates) = median_run(args.runs, || {
        let mut m = md.clone();
        // Legs of model time grown until each holds about N/20 collisions, so that the
        // loop's own cost stays out of the figure whatever the state's collision rate.
        let (mut t, mut dt) = (m.time(), 1e-6);
        let mut last: Option<u64> = None;
        let timed = time_md(args, &mut m, |m| {
            let c = m.diagnostics().collisions;
            if last.is_some_and(|l| c - l < n as u64 / 20) {
                dt *= 2.0;
            }
            last = Some(c);
            t += dt;
            t
        })?;
        // The grid at the end of the timing (the refit may change it on the way).
        grid = m.grid();
        Ok(timed)
    })?;
    let d = md.diagnostics();
    let line = serde_json::json!({
        "state": file.display().to_string(), "scene_index": entry.scene,
        "trajectory": entry.trajectory, "model": "md", "engine": md.engine(),
        "particles": n, "time": md.time(),
        "collisions_per_particle": 2.0 * d.collisions as f64 / n as f64,
        "fixed_grid": args.fixed_grid, "grid": grid.0, "refits": grid.1,
        "collisions": run.work, "events": run.events,
        "seconds": run.seconds, "collisions_per_second": run.rate(),
        "events_per_collision": run.events as f64 / run.work as f64,
        "ns_per_collision": 1e9 / run.rate(),
        "runs_collisions_per_second": rates,
        "host": crate::host::describe(),
    });
    writeln!(out, "{line}")?;
    out.flush()?;
    Ok(())
}

/// A `--scene` that names none of the scenes is an error listing them, not an empty run.
fn check_scene<'a>(only: Option<&str>, names: impl Iterator<Item = &'a str> + Clone) -> Result<()> {
    match only {
        Some(o) if !names.clone().any(|n| n == o) => {
            let known: Vec<&str> = names.collect();
            anyhow::bail!("no bench scene {o:?}; the scenes are {}", known.join(", "))
        }
        _ => Ok(()),
    }
}
