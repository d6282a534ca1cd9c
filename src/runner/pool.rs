//! The worker processes of a run, each in one [`Phase`]: the phase says what the process
//! is doing and owns what only that phase has (its job, since when, why it is being
//! stopped), so that no combination of flags can say two things at once. The pool starts,
//! orders, stops and reaps processes; which job a worker gets, and what a lost job means,
//! are the [`Ledger`](super::ledger::Ledger)'s to decide.

use super::aggregator::Sender;
use super::board::Activity;
use super::{Job, Order};
use crate::ipc::SignalNotifier;
use anyhow::{Context, Result};
use std::ffi::OsString;
use std::io::Write;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A worker stopped by a signal (SIGSTOP, SIGTSTP) this long is replaced: its trajectory
/// is rerun from its seed by another. (A worker under a debugger is traced, not stopped.)
pub const STOPPED_GRACE: Duration = Duration::from_secs(5);
/// A trajectory whose worker has used this many times the CPU of the costliest finished one
/// of its scene is hung (an endless loop), and so is one whose worker has used no CPU at
/// all for this many times the longest finished one's wall time (a deadlock): its worker is
/// replaced. Never sooner than HUNG_FLOOR. Judged by CPU, not by wall time: a worker
/// starved on a loaded machine (`nice -n 19`) takes longer but still moves.
pub const HUNG_FACTOR: f64 = 10.0;
pub const HUNG_FLOOR: Duration = Duration::from_secs(60);

/// What a hung trajectory is judged against: the longest finished trajectory of its scene,
/// in wall seconds and in CPU seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Longest {
    pub wall: f64,
    pub cpu: f64,
}

/// A job's CPU as its worker's process shows it (/proc/PID/stat): the process' CPU seconds
/// when the job was handed over, when last seen, and since when they have not moved.
#[derive(Clone, Copy, Debug)]
pub struct Cpu {
    at_start: f64,
    seen: f64,
    moved: Instant,
}

impl Cpu {
    fn of(pid: u32) -> Cpu {
        let now = super::registry::cpu_seconds(pid).unwrap_or(0.0);
        Cpu {
            at_start: now,
            seen: now,
            moved: Instant::now(),
        }
    }
}

/// What a worker process is doing, as the coordinator last saw it.
#[derive(Debug)]
pub enum Phase {
    /// Without a job, its stdin open: a round may still bring one.
    Idle { since: Instant },
    /// Told that no job will come (its stdin closed): it exits by itself.
    Leaving { since: Instant },
    /// Running `job`, handed over at `since`.
    Running { job: Job, since: Instant, cpu: Cpu },
    /// Running `job` but stopped by a signal, seen so first at `at`: replaced after
    /// [`STOPPED_GRACE`] unless it continues.
    Stopped {
        job: Job,
        since: Instant,
        at: Instant,
        cpu: Cpu,
    },
    /// Killed by the coordinator for `why`; once it has exited, its job (if it had one) is
    /// lost for that reason.
    Stopping {
        job: Option<Job>,
        since: Instant,
        why: String,
    },
    /// Reaped: nothing of it is left but its index.
    Exited,
}

impl Phase {
    /// The job it holds: running, stopped, or being stopped with it.
    pub fn job(&self) -> Option<Job> {
        match self {
            Phase::Running { job, .. } | Phase::Stopped { job, .. } => Some(*job),
            Phase::Stopping { job, .. } => *job,
            Phase::Idle { .. } | Phase::Leaving { .. } | Phase::Exited => None,
        }
    }

    fn since(&self) -> Option<Instant> {
        match self {
            Phase::Idle { since }
            | Phase::Leaving { since }
            | Phase::Running { since, .. }
            | Phase::Stopped { since, .. }
            | Phase::Stopping { since, .. } => Some(*since),
            Phase::Exited => None,
        }
    }

    /// The phase as the board shows it (a worker leaving is idle until it has gone).
    pub fn activity(&self) -> Activity {
        match self {
            Phase::Idle { .. } | Phase::Leaving { .. } => Activity::Idle,
            Phase::Running { .. } => Activity::Running,
            Phase::Stopped { .. } => Activity::Stopped,
            Phase::Stopping { .. } => Activity::Stopping,
            Phase::Exited => Activity::Exited,
        }
    }
}

pub struct Worker {
    pub index: u32,
    child: Child,
    /// Open while the worker may be given orders (idle, running or stopped).
    stdin: Option<ChildStdin>,
    pub phase: Phase,
    /// Its acknowledgement signal, made when its first trajectory ends.
    pub ack: Option<SignalNotifier>,
}

impl Worker {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Seconds in its current job (or idle since its last).
    pub fn job_seconds(&self) -> f64 {
        self.phase
            .since()
            .map_or(0.0, |s| s.elapsed().as_secs_f64())
    }

    /// Writes one order; false if its pipe is closed or broken (a broken pipe means the
    /// worker is dead: its exit is noticed when it is reaped).
    fn order(&mut self, order: &Order) -> bool {
        self.stdin
            .as_mut()
            .is_some_and(|s| super::write_frame(s, order).is_ok())
    }

    /// Why a worker with a job must be replaced although it lives: stopped for too long,
    /// having used far more CPU than `longest` (the longest finished trajectory of its
    /// scene) took, or none at all for far longer than it took. Marks it stopped, or
    /// running again, as it finds it.
    pub fn stalled(&mut self, longest: Option<Longest>, floor: Duration) -> Option<String> {
        let pid = self.child.id();
        let cpu = match &mut self.phase {
            Phase::Running { job, since, cpu } => {
                let (job, since, cpu) = (*job, *since, *cpu);
                if is_stopped(pid) {
                    let at = Instant::now();
                    self.phase = Phase::Stopped {
                        job,
                        since,
                        at,
                        cpu,
                    };
                }
                cpu
            }
            Phase::Stopped {
                job,
                since,
                at,
                cpu,
            } => {
                let (job, since, at, cpu) = (*job, *since, *at, *cpu);
                if !is_stopped(pid) {
                    self.phase = Phase::Running { job, since, cpu };
                } else if at.elapsed() >= STOPPED_GRACE {
                    return Some(format!(
                        "its worker was stopped by a signal for {STOPPED_GRACE:?}"
                    ));
                }
                cpu
            }
            _ => return None,
        };
        // A stopped worker uses no CPU by its own doing: judged only by its grace.
        if matches!(self.phase, Phase::Stopped { .. }) {
            return None;
        }
        let now = super::registry::cpu_seconds(pid)?;
        let cpu = if now == cpu.seen {
            cpu
        } else {
            let moved = Cpu {
                seen: now,
                moved: Instant::now(),
                ..cpu
            };
            if let Phase::Running { cpu, .. } = &mut self.phase {
                *cpu = moved;
            }
            moved
        };
        let longest = longest?;
        let used = now - cpu.at_start;
        let cpu_limit = floor.as_secs_f64().max(HUNG_FACTOR * longest.cpu);
        if used > cpu_limit {
            return Some(format!(
                "its worker used {used:.1} CPU s on it, over {HUNG_FACTOR}× the costliest finished trajectory of its scene ({:.3} CPU s): hung",
                longest.cpu
            ));
        }
        let idle = cpu.moved.elapsed();
        let idle_limit = floor.max(Duration::from_secs_f64(HUNG_FACTOR * longest.wall));
        (idle > idle_limit).then(|| {
            format!(
                "its worker used no CPU for {:.1} s, over {HUNG_FACTOR}× the longest finished trajectory of its scene ({:.3} s): hung",
                idle.as_secs_f64(),
                longest.wall
            )
        })
    }
}

/// Whether process `pid` is stopped by a signal (state T in /proc/PID/stat).
fn is_stopped(pid: u32) -> bool {
    super::registry::stat_fields(pid).is_some_and(|f| f.first().is_some_and(|s| s == "T"))
}

/// What a worker is to do next, as the ledger decides.
pub enum Next {
    /// This order, for this job.
    Run(Job, Order),
    /// Nothing yet: a round may still come.
    Wait,
    /// Nothing will come: it may go.
    Leave,
}

/// A worker reaped: its index, how it exited, and the job it leaves, with why it was lost.
pub struct Exit {
    pub index: u32,
    pub status: ExitStatus,
    pub lost: Option<(Job, String)>,
}

/// The command that starts a worker, and the bytes it reads first.
pub struct Launch {
    pub program: OsString,
    /// Its arguments; the worker's index is appended.
    pub args: Vec<OsString>,
    pub setup: Vec<u8>,
}

pub struct Pool {
    launch: Launch,
    /// How many workers run at once.
    size: usize,
    workers: Vec<Worker>,
    next_index: u32,
}

impl Pool {
    pub fn new(launch: Launch, size: usize) -> Pool {
        Pool {
            launch,
            size,
            workers: Vec::new(),
            next_index: 0,
        }
    }

    pub fn size(&self) -> usize {
        self.size
    }

    /// Starts one more worker (idle), returning its index.
    pub fn spawn(&mut self) -> Result<u32> {
        let index = self.next_index;
        let mut child = Command::new(&self.launch.program)
            .args(&self.launch.args)
            .arg(index.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| {
                format!(
                    "cannot start worker {}",
                    std::path::Path::new(&self.launch.program).display()
                )
            })?;
        let mut stdin = child.stdin.take().expect("piped");
        stdin
            .write_all(&self.launch.setup)
            .context("cannot hand the setup to a worker")?;
        self.next_index += 1;
        self.workers.push(Worker {
            index,
            child,
            stdin: Some(stdin),
            phase: Phase::Idle {
                since: Instant::now(),
            },
            ack: None,
        });
        Ok(index)
    }

    /// Workers started beyond the first `size` (replacements).
    pub fn restarts(&self) -> u64 {
        u64::from(self.next_index).saturating_sub(self.size as u64)
    }

    /// Workers not yet reaped (stopping and leaving ones included).
    pub fn alive(&self) -> usize {
        self.workers
            .iter()
            .filter(|w| !matches!(w.phase, Phase::Exited))
            .count()
    }

    /// Whether a worker short of the pool's size may be started.
    pub fn has_room(&self) -> bool {
        self.alive() < self.size
    }

    /// Every worker not yet reaped, in the order they were started.
    pub fn live(&self) -> impl Iterator<Item = &Worker> {
        self.workers
            .iter()
            .filter(|w| !matches!(w.phase, Phase::Exited))
    }

    pub fn get_mut(&mut self, index: u32) -> Option<&mut Worker> {
        self.workers.iter_mut().find(|w| w.index == index)
    }

    /// What the aggregator is to make of a record from worker `index`.
    pub fn sender(&self, index: u32) -> Sender {
        match self.workers.iter().find(|w| w.index == index) {
            None => Sender::Unknown,
            // Records still queued from a worker that died or was stopped: its trajectory
            // was discarded and is being rerun.
            Some(w) if matches!(w.phase, Phase::Stopping { .. } | Phase::Exited) => Sender::Stopped,
            Some(w) => Sender::Running(w.phase.job().map(|j| (j.scene, j.trajectory))),
        }
    }

    /// Idle workers, which may take a job.
    pub fn idle(&self) -> Vec<u32> {
        self.workers
            .iter()
            .filter(|w| matches!(w.phase, Phase::Idle { .. }))
            .map(|w| w.index)
            .collect()
    }

    /// Hands worker `index` what the ledger decided. Only an idle worker is given a job.
    pub fn give(&mut self, index: u32, next: Next) {
        let Some(w) = self.get_mut(index) else {
            return;
        };
        if !matches!(w.phase, Phase::Idle { .. }) {
            return;
        }
        match next {
            Next::Run(job, order) => {
                w.order(&order);
                w.phase = Phase::Running {
                    job,
                    since: Instant::now(),
                    cpu: Cpu::of(w.child.id()),
                };
            }
            Next::Wait => {}
            Next::Leave => {
                w.stdin = None;
                w.phase = Phase::Leaving {
                    since: Instant::now(),
                };
            }
        }
    }

    /// Worker `index` ended its job: idle again.
    pub fn job_ended(&mut self, index: u32) {
        if let Some(w) = self.get_mut(index)
            && matches!(w.phase, Phase::Running { .. } | Phase::Stopped { .. })
        {
            w.phase = Phase::Idle {
                since: Instant::now(),
            };
        }
    }

    /// Kills worker `index` for `why`; its job is lost once it has been reaped.
    pub fn stop(&mut self, index: u32, why: String) {
        let Some(w) = self.get_mut(index) else {
            return;
        };
        if matches!(w.phase, Phase::Stopping { .. } | Phase::Exited) {
            return;
        }
        let _ = w.child.kill();
        w.stdin = None;
        let since = w.phase.since().unwrap_or_else(Instant::now);
        w.phase = Phase::Stopping {
            job: w.phase.job(),
            since,
            why,
        };
    }

    /// Stops every worker with a job that is stopped past its grace or hung, given each
    /// scene's longest finished trajectory; returns them with why.
    pub fn stop_stalled(
        &mut self,
        longest: impl Fn(u32) -> Option<Longest>,
        floor: Duration,
    ) -> Vec<(u32, String)> {
        let mut stalled = Vec::new();
        for w in &mut self.workers {
            let scene_longest = w.phase.job().and_then(|j| longest(j.scene));
            if let Some(why) = w.stalled(scene_longest, floor) {
                stalled.push((w.index, why));
            }
        }
        for (index, why) in &stalled {
            self.stop(*index, why.clone());
        }
        stalled
    }

    /// Sends `order` to every worker with a job it can still be told of (running or
    /// stopped), returning those jobs.
    pub fn order_busy(&mut self, order: &Order) -> Vec<Job> {
        self.workers
            .iter_mut()
            .filter(|w| matches!(w.phase, Phase::Running { .. } | Phase::Stopped { .. }))
            .filter_map(|w| {
                let job = w.phase.job()?;
                w.order(order).then_some(job)
            })
            .collect()
    }

    /// The workers that have exited since the last call, in the order they were started.
    pub fn reap(&mut self) -> Result<Vec<Exit>> {
        let mut exits = Vec::new();
        for w in &mut self.workers {
            if matches!(w.phase, Phase::Exited) {
                continue;
            }
            let Some(status) = w.child.try_wait()? else {
                continue;
            };
            let lost = match std::mem::replace(&mut w.phase, Phase::Exited) {
                Phase::Running { job, .. } | Phase::Stopped { job, .. } => {
                    Some((job, format!("its worker died ({status})")))
                }
                Phase::Stopping { job, why, .. } => job.map(|j| (j, why)),
                Phase::Idle { .. } | Phase::Leaving { .. } | Phase::Exited => None,
            };
            w.stdin = None;
            exits.push(Exit {
                index: w.index,
                status,
                lost,
            });
        }
        Ok(exits)
    }

    /// The end of the run: every stdin closed (a worker's signal to exit), every process
    /// killed too unless the run finished, and all of them waited for.
    pub fn close(&mut self, kill: bool) {
        for w in &mut self.workers {
            w.stdin = None;
            if kill {
                let _ = w.child.kill();
            }
            let _ = w.child.wait();
            w.phase = Phase::Exited;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(trajectory: u64) -> Job {
        Job {
            scene: 0,
            trajectory,
        }
    }

    /// Workers that read their orders and exit at the end of their input, as `usf worker`
    /// does, or never read (a process that neither sends nor ends).
    fn pool(program: &str, args: &[&str], size: usize) -> Pool {
        Pool::new(
            Launch {
                program: program.into(),
                args: args.iter().map(Into::into).collect(),
                setup: b"setup".to_vec(),
            },
            size,
        )
    }

    fn cat_pool(size: usize) -> Pool {
        // `sh -c` takes the appended index as $0.
        pool("sh", &["-c", "cat > /dev/null"], size)
    }

    fn reap_all(pool: &mut Pool, within: Duration) -> Vec<Exit> {
        let start = Instant::now();
        let mut exits = Vec::new();
        while pool.alive() > 0 && start.elapsed() < within {
            exits.extend(pool.reap().unwrap());
            std::thread::sleep(Duration::from_millis(10));
        }
        exits
    }

    #[test]
    fn a_worker_goes_from_idle_to_running_to_idle_and_leaves_when_told() {
        let mut p = cat_pool(2);
        let a = p.spawn().unwrap();
        let b = p.spawn().unwrap();
        assert_eq!((a, b, p.alive(), p.restarts()), (0, 1, 2, 0));
        assert!(!p.has_room());
        assert_eq!(p.idle(), vec![0, 1]);
        assert_eq!(p.sender(0), Sender::Running(None));
        assert_eq!(p.sender(7), Sender::Unknown);
        p.give(0, Next::Run(job(3), Order::Run(job(3))));
        assert!(matches!(p.get_mut(0).unwrap().phase, Phase::Running { .. }));
        assert_eq!(p.sender(0), Sender::Running(Some((0, 3))));
        // A job is given only to an idle worker.
        p.give(0, Next::Run(job(4), Order::Run(job(4))));
        assert_eq!(p.get_mut(0).unwrap().phase.job(), Some(job(3)));
        assert_eq!(p.idle(), vec![1]);
        assert_eq!(p.order_busy(&Order::Checkpoint), vec![job(3)]);
        p.job_ended(0);
        assert_eq!(p.idle(), vec![0, 1]);
        p.give(1, Next::Wait);
        assert_eq!(p.idle(), vec![0, 1]);
        p.give(0, Next::Leave);
        p.give(1, Next::Leave);
        assert_eq!(p.live().next().unwrap().phase.activity(), Activity::Idle);
        let exits = reap_all(&mut p, Duration::from_secs(10));
        assert_eq!(exits.len(), 2, "told to leave, both exit");
        assert!(exits.iter().all(|e| e.status.success() && e.lost.is_none()));
        assert_eq!(p.alive(), 0);
        assert!(p.has_room());
        assert_eq!(p.sender(0), Sender::Stopped);
        assert_eq!(p.live().count(), 0);
    }

    #[test]
    fn a_worker_that_dies_or_is_stopped_loses_its_job_with_the_reason() {
        let mut p = cat_pool(3);
        for k in 0..3 {
            p.spawn().unwrap();
            p.give(k, Next::Run(job(k.into()), Order::Run(job(k.into()))));
        }
        // Killed from outside: it died. Stopped by the coordinator: its reason.
        let pid = p.get_mut(0).unwrap().pid();
        // SAFETY: a signal to a child of this test.
        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
        p.stop(1, "rejected a record".into());
        assert_eq!(p.sender(1), Sender::Stopped);
        assert_eq!(p.get_mut(1).unwrap().phase.activity(), Activity::Stopping);
        // A worker being stopped takes no job and is asked for no state.
        p.give(1, Next::Run(job(9), Order::Run(job(9))));
        assert_eq!(p.get_mut(1).unwrap().phase.job(), Some(job(1)));
        let start = Instant::now();
        let mut exits = Vec::new();
        while exits.len() < 2 && start.elapsed() < Duration::from_secs(10) {
            exits.extend(p.reap().unwrap());
            std::thread::sleep(Duration::from_millis(10));
        }
        let mut lost: Vec<(u32, Job, String)> = exits
            .into_iter()
            .map(|e| {
                let (j, why) = e.lost.unwrap();
                (e.index, j, why)
            })
            .collect();
        lost.sort_by_key(|l| l.0);
        assert_eq!(lost[0].1, job(0));
        assert!(lost[0].2.starts_with("its worker died"), "{}", lost[0].2);
        assert_eq!(
            (lost[1].1, lost[1].2.as_str()),
            (job(1), "rejected a record")
        );
        assert_eq!(p.alive(), 1);
        assert!(p.has_room());
        assert_eq!(p.order_busy(&Order::Checkpoint), vec![job(2)]);
        // A replacement takes the next index.
        assert_eq!(p.spawn().unwrap(), 3);
        assert_eq!(p.restarts(), 1);
        p.close(true);
        assert_eq!(p.alive(), 0);
    }

    fn running(program: &str, args: &[&str]) -> (Pool, u32) {
        let mut p = pool(program, args, 1);
        let k = p.spawn().unwrap();
        // Past its exec, whose CPU is not the job's.
        std::thread::sleep(Duration::from_millis(100));
        p.give(k, Next::Run(job(0), Order::Run(job(0))));
        (p, k)
    }

    fn sleeper() -> (Pool, u32) {
        running("sleep", &["30"])
    }

    /// A process that computes without end, as a worker in an endless loop does.
    fn spinner() -> (Pool, u32) {
        running("sh", &["-c", "while :; do :; done"])
    }

    fn longest(wall: f64, cpu: f64) -> Option<Longest> {
        Some(Longest { wall, cpu })
    }

    /// The CPU seconds worker `k` has used on its job.
    fn used(p: &mut Pool, k: u32) -> f64 {
        let w = p.get_mut(k).unwrap();
        let Phase::Running { cpu, .. } = w.phase else {
            panic!("not running: {:?}", w.phase)
        };
        super::super::registry::cpu_seconds(w.pid()).unwrap() - cpu.at_start
    }

    /// Waits until worker `k` has used `cpu` CPU seconds on its job (a loaded machine
    /// gives it less than a core).
    fn until_used(p: &mut Pool, k: u32, cpu: f64) {
        let start = Instant::now();
        while used(p, k) < cpu {
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "the spinner got {cpu} CPU s in no minute"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// A process that neither computes nor ends (as a deadlocked worker looks from
    /// outside): replaced once it has used no CPU for HUNG_FACTOR times the longest
    /// finished trajectory's wall time, and not before, and never with no finished
    /// trajectory to compare with.
    #[test]
    fn a_deadlocked_worker_is_found_by_its_scene_s_longest_trajectory() {
        let (mut p, k) = sleeper();
        let floor = Duration::from_millis(100);
        let w = p.get_mut(k).unwrap();
        assert_eq!(w.stalled(longest(0.05, 0.05), floor), None, "too early");
        std::thread::sleep(Duration::from_millis(600));
        assert_eq!(w.stalled(None, floor), None, "no scale to judge by");
        assert_eq!(
            w.stalled(longest(0.1, 0.1), floor),
            None,
            "within 10× of 0.1 s"
        );
        let why = w
            .stalled(longest(0.05, 0.05), floor)
            .expect("hung after 12× of 0.05 s");
        println!("{why}");
        assert!(why.contains("no CPU") && why.contains("hung"), "{why}");
        p.job_ended(k);
        let w = p.get_mut(k).unwrap();
        assert_eq!(
            w.stalled(longest(0.05, 0.05), floor),
            None,
            "idle workers wait"
        );
        assert!(p.stop_stalled(|_| longest(0.05, 0.05), floor).is_empty());
        p.give(k, Next::Run(job(1), Order::Run(job(1))));
        std::thread::sleep(Duration::from_millis(600));
        let stalled = p.stop_stalled(|_| longest(0.05, 0.05), floor);
        assert_eq!(stalled.len(), 1);
        assert_eq!(p.get_mut(k).unwrap().phase.activity(), Activity::Stopping);
        let exits = reap_all(&mut p, Duration::from_secs(10));
        assert_eq!(exits[0].lost.as_ref().unwrap().0, job(1));
        assert!(exits[0].lost.as_ref().unwrap().1.contains("hung"));
    }

    /// A process in an endless loop: replaced once it has used HUNG_FACTOR times the CPU
    /// of the costliest finished trajectory, however long that took in wall time.
    #[test]
    fn an_endless_loop_is_found_by_its_cpu() {
        let (mut p, k) = spinner();
        let floor = Duration::from_millis(100);
        until_used(&mut p, k, 0.3);
        let w = p.get_mut(k).unwrap();
        assert_eq!(
            w.stalled(longest(0.01, 0.05), floor),
            None,
            "within 10× of 0.05 CPU s"
        );
        until_used(&mut p, k, 0.6);
        let w = p.get_mut(k).unwrap();
        let why = w
            .stalled(longest(1e3, 0.05), floor)
            .expect("hung after 12× of 0.05 CPU s");
        println!("{why}");
        assert!(why.contains("CPU s") && why.contains("hung"), "{why}");
        p.close(true);
    }

    /// A worker that still moves, however slowly (starved of CPU under `nice -n 19` on a
    /// loaded machine): it runs far past HUNG_FACTOR times the longest trajectory's wall
    /// time — what the detector went by before, and replaced it for — but within its CPU,
    /// and it is left to finish.
    #[test]
    fn a_worker_that_still_moves_is_left_alone_past_ten_times_the_wall_time() {
        let (mut p, k) = spinner();
        // Long enough that even a share of a percent of a core shows in its CPU seconds.
        let floor = Duration::from_secs(2);
        let start = Instant::now();
        // 0.02 s the longest trajectory's wall time, 10 CPU s its cost: the wall rule
        // replaced it after the floor, 2 s.
        while start.elapsed() < Duration::from_secs(3) {
            let w = p.get_mut(k).unwrap();
            assert_eq!(
                w.stalled(longest(0.02, 10.0), floor),
                None,
                "replaced after {:.2} s of wall time",
                start.elapsed().as_secs_f64()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        p.close(true);
    }

    #[test]
    fn a_stopped_worker_is_found_after_its_grace() {
        let (mut p, k) = sleeper();
        let w = p.get_mut(k).unwrap();
        let pid = w.pid();
        // SAFETY: a valid signal to the child just spawned.
        unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_millis(100));
        assert!(is_stopped(pid));
        assert_eq!(w.stalled(None, HUNG_FLOOR), None, "within the grace");
        assert_eq!(w.phase.activity(), Activity::Stopped);
        let Phase::Stopped { at, .. } = &mut w.phase else {
            unreachable!()
        };
        *at = Instant::now() - STOPPED_GRACE;
        let why = w.stalled(None, HUNG_FLOOR).expect("stopped past the grace");
        println!("{why}");
        // SAFETY: as above.
        unsafe { libc::kill(pid as i32, libc::SIGCONT) };
        std::thread::sleep(Duration::from_millis(100));
        assert!(!is_stopped(pid));
        assert_eq!(w.stalled(None, HUNG_FLOOR), None, "continued: fine again");
        assert_eq!(w.phase.activity(), Activity::Running);
        p.close(true);
    }
}
