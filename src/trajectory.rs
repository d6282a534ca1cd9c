//! One trajectory from seed to samples: build the scene's model, advance it through the
//! warm-up, then hand the energy per particle at each sampling time to a sink. The sink is
//! whatever carries samples away (a test's vector, a worker's shared-memory block); this
//! module knows nothing of processes.

use crate::model::{Model, ModelError, Modes, Sym3};
use crate::scene::Scene;
use crate::snapshot::Snapshot;
use serde::{Deserialize, Serialize};

/// Where samples go. An error from the sink aborts the trajectory (a transport failure is
/// not a property of the trajectory).
pub trait SampleSink {
    /// The next sample; `collisions` is the model's running count, for progress.
    fn push(&mut self, energy_per_particle: f64, collisions: u64) -> anyhow::Result<()>;
    /// Whether the trajectory should hand its state to [`SampleSink::save`] before its next
    /// sample (a checkpoint was asked for). Asked between samples.
    fn wants_state(&mut self) -> bool {
        false
    }
    /// The trajectory's state before the sample [`InFlight::next`]: what
    /// [`resume`] continues from.
    fn save(&mut self, _state: InFlight) -> anyhow::Result<()> {
        Ok(())
    }
}

impl SampleSink for Vec<f64> {
    fn push(&mut self, e: f64, _: u64) -> anyhow::Result<()> {
        Vec::push(self, e);
        Ok(())
    }
}

/// Where snapshots of the flow go, and when: collisions per particle on the scene's time
/// grid (as `warmup` and `measure` count them), increasing.
pub trait SnapshotSink {
    fn times(&self) -> &[f64];
    fn take(&mut self, shot: Snapshot) -> anyhow::Result<()>;
}

/// No snapshots.
pub struct NoSnapshots;

impl SnapshotSink for NoSnapshots {
    fn times(&self) -> &[f64] {
        &[]
    }
    fn take(&mut self, _: Snapshot) -> anyhow::Result<()> {
        Ok(())
    }
}

/// Snapshots kept in memory (tests).
#[derive(Default)]
pub struct SnapshotsInMemory {
    pub times: Vec<f64>,
    pub taken: Vec<Snapshot>,
}

impl SnapshotSink for SnapshotsInMemory {
    fn times(&self) -> &[f64] {
        &self.times
    }
    fn take(&mut self, shot: Snapshot) -> anyhow::Result<()> {
        self.taken.push(shot);
        Ok(())
    }
}

/// What a finished (or failed) trajectory reports besides its samples.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryEnd {
    pub scene: u32,
    pub trajectory: u64,
    pub samples: u64,
    /// Collisions (Langevin: steps) in the whole trajectory, warm-up included.
    pub collisions: u64,
    /// Collisions during the sampled part.
    pub measured_collisions: u64,
    pub events: u64,
    /// P_ij/n over the sampled part: the kinetic part averaged over the sampling times
    /// plus the collisional transfer per unit time.
    pub pressure_over_density: Sym3,
    pub guards: Vec<(String, u64)>,
    /// The lowest Fourier modes over the sampled part (models with positions).
    pub structure: Option<Structure>,
    /// The slowest transverse velocity mode's time correlation (MD without shear).
    pub transverse: Option<TransverseCorrelation>,
    /// CPU and wall time the trajectory took (not part of any physics result).
    pub cpu_seconds: f64,
    pub wall_seconds: f64,
    /// Why the trajectory stopped early, if it did. Such a trajectory is never averaged in.
    pub error: Option<String>,
}

/// The lowest Fourier modes ([`Modes`]) averaged over the sampling times at which they were
/// taken, and their course over the trajectory: what shows an instability growing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Structure {
    pub samples: u64,
    pub mean: Modes,
    /// Consecutive stretches of the measurement, in order, at most [`HISTORY_BINS`]: each
    /// the mean of the looks it holds.
    pub history: Vec<ModeBin>,
}

/// The time correlation of the slowest transverse velocity modes (`Model::transverse_mode`)
/// over one trajectory, as sums that merge exactly across trajectories: the mean, over the
/// looks t and the 2d real series (re and im on each axis, equivalent by symmetry), of
/// x_t x_{t+k}. No mean is subtracted: the mode's mean is zero by translation invariance.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransverseCorrelation {
    /// Samples between looks: the lag step.
    pub stride: u64,
    pub looks: u64,
    /// Per lag k = 0..lags, in units of T(0) (single precision: the end record travels in
    /// one transport block). A lag longer than the looks holds 0.
    pub products: Vec<f32>,
}

impl TransverseCorrelation {
    /// Pairs (per series) that the product at lag k averages over.
    pub fn pairs(&self, k: usize) -> u64 {
        self.looks.saturating_sub(k as u64)
    }
}

/// The running lag products of [`TransverseCorrelation`].
#[derive(Clone, Debug, PartialEq)]
struct TransverseSums {
    stride: u64,
    series: usize,
    /// The last `lags` looks, newest first.
    recent: std::collections::VecDeque<[f64; 6]>,
    sums: Vec<f64>,
    looks: u64,
}

impl TransverseSums {
    fn new(plan: crate::scene::TransversePlan, dim: usize) -> TransverseSums {
        TransverseSums {
            stride: plan.stride,
            series: 2 * dim,
            recent: std::collections::VecDeque::with_capacity(plan.lags + 1),
            sums: vec![0.0; plan.lags + 1],
            looks: 0,
        }
    }

    fn add(&mut self, amplitude: [[f64; 2]; 3]) {
        let mut x = [0.0; 6];
        for (k, v) in amplitude.iter().flatten().take(self.series).enumerate() {
            x[k] = *v;
        }
        self.recent.push_front(x);
        self.recent.truncate(self.sums.len());
        for (lag, earlier) in self.recent.iter().enumerate() {
            self.sums[lag] += x.iter().zip(earlier).map(|(a, b)| a * b).sum::<f64>();
        }
        self.looks += 1;
    }

    fn finish(&self) -> TransverseCorrelation {
        let mut out = TransverseCorrelation {
            stride: self.stride,
            looks: self.looks,
            products: Vec::with_capacity(self.sums.len()),
        };
        for (k, s) in self.sums.iter().enumerate() {
            let pairs = out.pairs(k) as f64 * self.series as f64;
            out.products
                .push(if pairs > 0.0 { (s / pairs) as f32 } else { 0.0 });
        }
        out
    }
}

/// The modes averaged over consecutive looks, in single precision: a picture of the
/// course, small enough that the end record of a trajectory fits one transport block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ModeBin {
    /// Collisions per particle (each collision counting for both) since the trajectory
    /// began, warm-up included, at the first and the last look of the stretch.
    pub from: f32,
    pub to: f32,
    pub looks: u32,
    /// Means of [`Modes::density`] and [`Modes::velocity`] over the looks.
    pub density: [f32; 3],
    pub velocity: [f32; 3],
    /// The sampling grid's collisions per particle (the homogeneous gas' at T_ref, warm-up
    /// included) at the same two looks: against `from` and `to`, how the gas' own collision
    /// rate moves within the run, the course a collapse announces itself by. `None` in
    /// records of partial format 6 and before and in a trajectory resumed from a state
    /// saved before they were kept.
    pub grid: Option<[f32; 2]>,
}

/// At most this many stretches in a trajectory's mode history: the first
/// [`HISTORY_EARLY`] looks each on their own (an instability grows early), then stretches
/// that, when one more would be needed, are joined in pairs (they double), so that a
/// history costs the same in a trajectory of any length.
pub const HISTORY_BINS: usize = 32;
pub const HISTORY_EARLY: usize = 16;

/// Binary collisions per particle (20 collisions per particle, each collision counting for
/// both) between two looks at the Fourier modes: an O(N) sweep per look costs MD about 2%
/// in d = 2 and under 1% in d = 3 (BENCHMARKS.md), and the modes that matter (clusters,
/// bands) change over many collision times.
const MODES_EVERY: f64 = 10.0;

/// A trajectory between two samples, whole: the model's saved state and everything the
/// remaining samples and the end record depend on. [`resume`] continues it exactly.
#[derive(Clone, Debug, PartialEq)]
pub struct InFlight {
    /// The sample it takes next (0-based); the samples before it were pushed.
    pub next: u64,
    /// [`Model::save`] of the model, at the time of sample `next − 1`.
    pub model: Vec<u8>,
    pressure: Sym3,
    first: Option<First>,
    modes: ModeSums,
    transverse: Option<TransverseSums>,
    /// Snapshots taken so far.
    taken: usize,
    /// CPU and wall seconds spent on it so far (in the runs before).
    cpu_seconds: f64,
    wall_seconds: f64,
}

impl InFlight {
    /// CPU seconds the trajectory has taken up to this state, over every run of it.
    pub fn cpu_seconds(&self) -> f64 {
        self.cpu_seconds
    }
}

// By hand rather than by `state_struct!`: the grid's collisions of the mode history
// (`ModeSums::grid`) go last, and a state saved before they were kept (the map runs'
// checkpoints) still reads, without them.
impl crate::state::State for InFlight {
    fn put(&self, out: &mut Vec<u8>) {
        crate::state::State::put(&self.next, out);
        crate::state::State::put(&self.model, out);
        crate::state::State::put(&self.pressure, out);
        crate::state::State::put(&self.first, out);
        crate::state::State::put(&self.modes, out);
        crate::state::State::put(&self.transverse, out);
        crate::state::State::put(&self.taken, out);
        crate::state::State::put(&self.cpu_seconds, out);
        crate::state::State::put(&self.wall_seconds, out);
        crate::state::State::put(&self.modes.grid, out);
    }
    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        use crate::state::State;
        let mut f = InFlight {
            next: State::take(input)?,
            model: State::take(input)?,
            pressure: State::take(input)?,
            first: State::take(input)?,
            modes: State::take(input)?,
            transverse: State::take(input)?,
            taken: State::take(input)?,
            cpu_seconds: State::take(input)?,
            wall_seconds: State::take(input)?,
        };
        if !input.is_empty() {
            f.modes.grid = State::take(input)?;
        }
        Ok(f)
    }
}
crate::state_struct!(First {
    collisions,
    transfer,
    time
});
// `grid` is saved after the rest of the trajectory's state (`InFlight`).
impl crate::state::State for ModeSums {
    fn put(&self, out: &mut Vec<u8>) {
        crate::state::State::put(&self.last, out);
        crate::state::State::put(&self.samples, out);
        crate::state::State::put(&self.sum, out);
        crate::state::State::put(&self.history, out);
        crate::state::State::put(&self.per_bin, out);
    }
    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        use crate::state::State;
        Ok(ModeSums {
            last: State::take(input)?,
            samples: State::take(input)?,
            sum: State::take(input)?,
            history: State::take(input)?,
            per_bin: State::take(input)?,
            grid: None,
        })
    }
}
crate::state_struct!(TransverseSums {
    stride,
    series,
    recent,
    sums,
    looks
});
crate::state_by_serde!(Modes);

/// The longest failure message an end record carries, in characters.
pub const ERROR_CHARS: usize = 300;

/// Runs trajectory `trajectory` of `scene`.
pub fn run(
    scene: &Scene,
    master_seed: u64,
    trajectory: u64,
    sink: &mut dyn SampleSink,
) -> anyhow::Result<TrajectoryEnd> {
    run_with_snapshots(scene, master_seed, trajectory, sink, &mut NoSnapshots)
}

/// Runs trajectory `trajectory` of `scene`, handing `shots` the configuration at each of
/// its times. A snapshot stops the model at one more time, which changes nothing of the
/// trajectory: its samples are the same with and without.
pub fn run_with_snapshots(
    scene: &Scene,
    master_seed: u64,
    trajectory: u64,
    sink: &mut dyn SampleSink,
    shots: &mut dyn SnapshotSink,
) -> anyhow::Result<TrajectoryEnd> {
    resume(scene, master_seed, trajectory, None, sink, shots)
}

/// Runs trajectory `trajectory` of `scene` from `from` (a state [`SampleSink::save`] was
/// given), or from its start: the samples it pushes and the end record it returns are those
/// of the trajectory never stopped.
pub fn resume(
    scene: &Scene,
    master_seed: u64,
    trajectory: u64,
    from: Option<InFlight>,
    sink: &mut dyn SampleSink,
    shots: &mut dyn SnapshotSink,
) -> anyhow::Result<TrajectoryEnd> {
    let clock = CpuClock::start();
    let wall = std::time::Instant::now();
    let mut end = TrajectoryEnd {
        scene: scene.index,
        trajectory,
        ..TrajectoryEnd::default()
    };
    let before = from
        .as_ref()
        .map_or((0.0, 0.0), |f| (f.cpu_seconds, f.wall_seconds));
    let mut times = Times {
        clock,
        wall,
        before,
    };
    let result = sample(
        scene,
        master_seed,
        trajectory,
        from,
        sink,
        shots,
        &mut end,
        &mut times,
    );
    end.cpu_seconds = times.before.0 + times.clock.seconds();
    end.wall_seconds = times.before.1 + times.wall.elapsed().as_secs_f64();
    match result {
        Ok(Ok(())) => Ok(end),
        Ok(Err(model_error)) => {
            let mut why = format!("{}: trajectory {trajectory}: {model_error}", scene.label());
            // The end record travels in one transport block (runner::protocol's test of the
            // largest): no message the models write comes near this.
            if let Some((cut, _)) = why.char_indices().nth(ERROR_CHARS) {
                why.truncate(cut);
                why.push('…');
            }
            end.error = Some(why);
            Ok(end)
        }
        Err(sink_error) => Err(sink_error),
    }
}

/// Takes every snapshot due no later than `until` (model time); `next` counts those taken.
fn snapshots_until(
    scene: &Scene,
    trajectory: u64,
    model: &mut dyn Model,
    shots: &mut dyn SnapshotSink,
    next: &mut usize,
    until: f64,
) -> anyhow::Result<Result<(), ModelError>> {
    while let Some(&cpp) = shots.times().get(*next) {
        let t = scene.time_of_cpp(cpp);
        if t > until {
            break;
        }
        if let Err(e) = model.advance_to(t.max(model.time())) {
            return Ok(Err(e));
        }
        *next += 1;
        let Some(config) = model.configuration() else {
            continue;
        };
        shots.take(Snapshot {
            scene: scene.index,
            trajectory,
            cpp,
            time: model.time(),
            shear_rate: scene.shear_rate,
            config,
        })?;
    }
    Ok(Ok(()))
}

/// Whether the warm-up goes in steps of one sample interval, each a moment its state can be
/// saved at ([`sample`]).
fn warmup_in_steps(scene: &Scene) -> bool {
    matches!(scene.model, crate::scene::ModelKind::Md)
}

/// A trajectory's clocks: this run's, and the seconds of the runs before a resume.
struct Times {
    clock: CpuClock,
    wall: std::time::Instant,
    before: (f64, f64),
}

#[allow(clippy::too_many_arguments)]
fn sample(
    scene: &Scene,
    master_seed: u64,
    trajectory: u64,
    from: Option<InFlight>,
    sink: &mut dyn SampleSink,
    shots: &mut dyn SnapshotSink,
    end: &mut TrajectoryEnd,
    times: &mut Times,
) -> anyhow::Result<Result<(), ModelError>> {
    let plan = scene.plan();
    let modes_every = (MODES_EVERY * scene.particles as f64) as u64;
    let (mut model, start, mut pressure, mut first, mut modes, mut transverse, mut taken) =
        match from {
            None => match scene.build(master_seed, trajectory) {
                Ok(m) => (
                    m,
                    0,
                    [0.0; 6],
                    None,
                    ModeSums {
                        grid: Some(Vec::new()),
                        ..ModeSums::default()
                    },
                    scene
                        .transverse_plan()
                        .map(|plan| TransverseSums::new(plan, scene.dim.get())),
                    0,
                ),
                Err(e) => return Ok(Err(e)),
            },
            Some(f) => (
                scene.restore(&f.model)?,
                f.next,
                f.pressure,
                f.first,
                f.modes,
                f.transverse,
                f.taken,
            ),
        };
    end.samples = start;
    let state = |next: u64,
                 model: &dyn Model,
                 pressure: Sym3,
                 first: &Option<First>,
                 modes: &ModeSums,
                 transverse: &Option<TransverseSums>,
                 taken: usize,
                 times: &Times| InFlight {
        next,
        model: model.save(),
        pressure,
        first: first.clone(),
        modes: modes.clone(),
        transverse: transverse.clone(),
        taken,
        cpu_seconds: times.before.0 + times.clock.seconds(),
        wall_seconds: times.before.1 + times.wall.elapsed().as_secs_f64(),
    };
    // The set-up and the warm-up, saveable as the measure is: the warm-up goes in steps of
    // one sample interval on the grid that ends at the first sample, and a state asked for
    // is saved before each (the first right after the set-up), so that a kill loses at most
    // one interval there too. Only for models whose trajectory an extra stop leaves as it
    // is (MD: the events are the same whatever the stops; tests/snapshots.rs): Langevin's
    // exact step would draw other numbers over two shorter steps, and its warm-up and
    // DSMC's take milliseconds (BENCHMARKS.md).
    if start == 0 && warmup_in_steps(scene) && plan.interval > 0.0 {
        let steps = ((plan.start - model.time()) / plan.interval).ceil();
        let mut m = if steps.is_finite() && steps > 1.0 {
            steps as u64 - 1
        } else {
            0
        };
        loop {
            if sink.wants_state() {
                sink.save(state(
                    0,
                    model.as_ref(),
                    pressure,
                    &first,
                    &modes,
                    &transverse,
                    taken,
                    times,
                ))?;
            }
            if m == 0 {
                break;
            }
            let t = plan.start - m as f64 * plan.interval;
            m -= 1;
            if t <= model.time() {
                continue;
            }
            let shot = snapshots_until(scene, trajectory, model.as_mut(), shots, &mut taken, t)?;
            if let Err(e) = shot.and_then(|()| model.advance_to(t)) {
                record(end, model.as_ref(), first.as_ref(), &pressure);
                return Ok(Err(e));
            }
        }
    }
    for k in start..plan.samples {
        if k > start && sink.wants_state() {
            sink.save(state(
                k,
                model.as_ref(),
                pressure,
                &first,
                &modes,
                &transverse,
                taken,
                times,
            ))?;
        }
        // Times from the index, never accumulated: no drift of the sampling grid.
        let t = plan.start + k as f64 * plan.interval;
        let shot = snapshots_until(scene, trajectory, model.as_mut(), shots, &mut taken, t)?;
        if let Err(e) = shot.and_then(|()| model.advance_to(t)) {
            record(end, model.as_ref(), first.as_ref(), &pressure);
            return Ok(Err(e));
        }
        let d = model.diagnostics();
        first.get_or_insert(First {
            collisions: d.collisions,
            transfer: d.collisional_transfer,
            time: t,
        });
        for (p, q) in pressure.iter_mut().zip(d.pressure_over_density) {
            *p += q;
        }
        if modes.last.is_none_or(|c| d.collisions >= c + modes_every) {
            // The grid's collisions per particle at this sample, from its index as `t` is.
            let grid = scene.warmup
                + k as f64 * scene.sample_every * crate::scene::collisions_per_unit_s(scene.dim);
            modes.add(model.as_ref(), d.collisions, scene.particles, grid);
        }
        if let Some(tr) = transverse.as_mut().filter(|tr| k % tr.stride == 0)
            && let Some(a) = model.transverse_mode()
        {
            tr.add(a);
        }
        let e = model.energy_per_particle();
        if !e.is_finite() {
            record(end, model.as_ref(), first.as_ref(), &pressure);
            return Ok(Err(ModelError::NonFinite {
                time: t,
                what: "energy".into(),
            }));
        }
        sink.push(e, d.collisions)?;
        end.samples += 1;
    }
    record(end, model.as_ref(), first.as_ref(), &pressure);
    end.structure = modes.finish();
    end.transverse = transverse
        .as_ref()
        .filter(|tr| tr.looks > 0)
        .map(TransverseSums::finish);
    // Snapshots after the last sample, up to the end of the measurement: after the end
    // record, which they must not change.
    snapshots_until(
        scene,
        trajectory,
        model.as_mut(),
        shots,
        &mut taken,
        f64::INFINITY,
    )
}

/// Running sums of the Fourier modes, and the collision count at the last look.
#[derive(Clone, Debug, Default, PartialEq)]
struct ModeSums {
    last: Option<u64>,
    samples: u64,
    sum: Modes,
    /// Per stretch: (first look, last look, looks, sums), and the looks a stretch takes
    /// before the next opens.
    history: Vec<(f64, f64, u64, Modes)>,
    per_bin: u64,
    /// Per stretch, the grid's collisions per particle at its first and last look
    /// (`ModeBin::grid`); `None` once resumed from a state that did not keep them.
    grid: Option<Vec<(f64, f64)>>,
}

fn add_modes(into: &mut Modes, m: &Modes) {
    for ax in 0..3 {
        into.density[ax] += m.density[ax];
        into.velocity[ax] += m.velocity[ax];
    }
}

impl ModeSums {
    fn add(&mut self, model: &dyn Model, collisions: u64, particles: u64, grid: f64) {
        self.last = Some(collisions);
        let Some(m) = model.modes() else { return };
        add_modes(&mut self.sum, &m);
        self.samples += 1;
        let cpp = 2.0 * collisions as f64 / particles as f64;
        self.per_bin = self.per_bin.max(1);
        if self.history.len() < HISTORY_EARLY {
            self.history.push((cpp, cpp, 1, m));
            if let Some(g) = &mut self.grid {
                g.push((grid, grid));
            }
            return;
        }
        let full = self.history.last().is_none_or(|b| b.2 >= self.per_bin)
            || self.history.len() == HISTORY_EARLY;
        if full && self.history.len() == HISTORY_BINS {
            let late = self.history.split_off(HISTORY_EARLY);
            let joined: Vec<_> = late
                .chunks(2)
                .map(|pair| {
                    let mut b = pair[0];
                    if let Some(c) = pair.get(1) {
                        add_modes(&mut b.3, &c.3);
                        b.1 = c.1;
                        b.2 += c.2;
                    }
                    b
                })
                .collect();
            self.history.extend(joined);
            if let Some(g) = &mut self.grid {
                let late = g.split_off(HISTORY_EARLY);
                g.extend(late.chunks(2).map(|p| (p[0].0, p[p.len() - 1].1)));
            }
            self.per_bin *= 2;
        }
        let late = self.history.len() > HISTORY_EARLY;
        match self.history.last_mut() {
            Some(b) if late && b.2 < self.per_bin => {
                add_modes(&mut b.3, &m);
                b.1 = cpp;
                b.2 += 1;
                if let Some(g) = self.grid.as_mut().and_then(|g| g.last_mut()) {
                    g.1 = grid;
                }
            }
            _ => {
                self.history.push((cpp, cpp, 1, m));
                if let Some(g) = &mut self.grid {
                    g.push((grid, grid));
                }
            }
        }
    }

    fn finish(&self) -> Option<Structure> {
        let n = self.samples as f64;
        let mean = |x: [f64; 3], k: f64| x.map(|v| v / k);
        let grid = self.grid.as_ref().filter(|g| g.len() == self.history.len());
        (self.samples > 0).then(|| Structure {
            samples: self.samples,
            mean: Modes {
                density: mean(self.sum.density, n),
                velocity: mean(self.sum.velocity, n),
            },
            history: self
                .history
                .iter()
                .enumerate()
                .map(|(j, &(from, to, looks, sum))| {
                    let k = looks as f64;
                    ModeBin {
                        from: from as f32,
                        to: to as f32,
                        looks: looks as u32,
                        density: mean(sum.density, k).map(|v| v as f32),
                        velocity: mean(sum.velocity, k).map(|v| v as f32),
                        grid: grid.map(|g| [g[j].0 as f32, g[j].1 as f32]),
                    }
                })
                .collect(),
        })
    }
}

/// The model at the first sampling time.
#[derive(Clone, Debug, PartialEq)]
struct First {
    collisions: u64,
    transfer: Sym3,
    time: f64,
}

fn record(end: &mut TrajectoryEnd, model: &dyn Model, first: Option<&First>, pressure: &Sym3) {
    let d = model.diagnostics();
    end.collisions = d.collisions;
    end.measured_collisions = first.map_or(0, |f| d.collisions - f.collisions);
    end.events = d.events;
    let n = end.samples.max(1) as f64;
    let span = first.map_or(0.0, |f| model.time() - f.time);
    for (k, out) in end.pressure_over_density.iter_mut().enumerate() {
        let collisional = match first {
            Some(f) if span > 0.0 => (d.collisional_transfer[k] - f.transfer[k]) / span,
            _ => 0.0,
        };
        *out = pressure[k] / n + collisional;
    }
    end.guards = d.guards;
}

/// CPU time of the calling thread (CLOCK_THREAD_CPUTIME_ID): what a trajectory costs,
/// whatever else the machine is doing.
pub struct CpuClock {
    start: f64,
}

fn thread_cpu_seconds() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        f64::NAN
    }
}

impl CpuClock {
    pub fn start() -> CpuClock {
        CpuClock {
            start: thread_cpu_seconds(),
        }
    }

    pub fn seconds(&self) -> f64 {
        thread_cpu_seconds() - self.start
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A state keeps the mode history's grid collisions, and one saved before they were
    /// kept (without the trailing field: the map runs' checkpoints) still reads, without.
    #[test]
    fn a_state_without_the_grid_collisions_still_reads() {
        let f = InFlight {
            next: 7,
            model: vec![1, 2, 3],
            pressure: [0.5; 6],
            first: None,
            modes: ModeSums {
                last: Some(40),
                samples: 2,
                history: vec![(1.0, 2.0, 2, Modes::default())],
                per_bin: 1,
                grid: Some(vec![(0.5, 1.5)]),
                ..ModeSums::default()
            },
            transverse: None,
            taken: 1,
            cpu_seconds: 2.5,
            wall_seconds: 3.5,
        };
        let bytes = crate::state::save(&f);
        assert_eq!(crate::state::restore::<InFlight>(&bytes).unwrap(), f);
        let grid = crate::state::save(&f.modes.grid);
        let old = &bytes[..bytes.len() - grid.len()];
        let read = crate::state::restore::<InFlight>(old).unwrap();
        assert_eq!(read.modes.grid, None);
        let mut expected = f.clone();
        expected.modes.grid = None;
        assert_eq!(read, expected);
        // Resumed so, the trajectory's history records no grid: never a misaligned one.
        assert!(
            read.modes
                .finish()
                .unwrap()
                .history
                .iter()
                .all(|b| b.grid.is_none())
        );
    }
}
