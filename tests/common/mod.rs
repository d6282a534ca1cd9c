//! What the end-to-end tests of the binary share.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Runs `usf ARGS…`: (exit code, stdout, stderr).
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn usf(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_usf"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8(out.stdout).unwrap(),
        String::from_utf8(out.stderr).unwrap(),
    )
}

/// A fresh scratch directory per test process and name, removed when the test process
/// exits, whether its tests passed or failed (`USF_KEEP_SCRATCH=1` keeps them to look at),
/// with the registry entries and shared memory of the runs that wrote into it.
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("usf-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut made = SCRATCH.lock().unwrap_or_else(|e| e.into_inner());
    if made.is_empty() {
        // SAFETY: registers a function without arguments that does not unwind.
        unsafe { libc::atexit(remove_scratch) };
    }
    made.push(dir.clone());
    dir
}

static SCRATCH: std::sync::Mutex<Vec<std::path::PathBuf>> = std::sync::Mutex::new(Vec::new());

extern "C" fn remove_scratch() {
    let _ = std::panic::catch_unwind(|| {
        if std::env::var_os("USF_KEEP_SCRATCH").is_some() {
            return;
        }
        let made = std::mem::take(&mut *SCRATCH.lock().unwrap_or_else(|e| e.into_inner()));
        // A run whose results went into a scratch folder and whose coordinator is gone (a
        // test may kill it) is this process's to clean up.
        if let Ok(registry) = usf::runner::registry::dir() {
            for e in std::fs::read_dir(&registry).into_iter().flatten().flatten() {
                let Some(entry) = std::fs::read(e.path())
                    .ok()
                    .and_then(|b| serde_json::from_slice::<usf::runner::registry::Entry>(&b).ok())
                else {
                    continue;
                };
                let ours = made
                    .iter()
                    .any(|d| entry.results.starts_with(&*d.to_string_lossy()));
                if ours && usf::runner::registry::start_time(entry.pid) != entry.started {
                    let _ = usf::ipc::remove_run(&entry.run);
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        for dir in made {
            let _ = std::fs::remove_dir_all(dir);
        }
    });
}

/// The worker processes (`usf worker`, already exec'd) whose parent is coordinator `pid`.
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn workers_of(pid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
        .filter(|p| {
            std::fs::read(format!("/proc/{p}/cmdline"))
                .is_ok_and(|c| c.split(|&b| b == 0).any(|a| a == b"worker"))
        })
        .filter(|p| {
            // The parent pid follows the state in /proc/PID/stat.
            usf::runner::registry::stat_fields(*p).and_then(|f| f.get(1)?.parse::<u32>().ok())
                == Some(pid)
        })
        .collect()
}

/// Decodes a PNG: (width, height, RGB pixels).
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn decode_png(path: &std::path::Path) -> (u32, u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{}: not an RGB image", path.display());
    let pixels = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    (info.width, info.height, pixels)
}

/// `usf run CONFIG --out OUT --workers W --quiet EXTRA…`, its output piped.
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn usf_run(config: &Path, out: &Path, workers: u32, extra: &[&str]) -> Command {
    run_of(
        Path::new(env!("CARGO_BIN_EXE_usf")),
        config,
        out,
        workers,
        extra,
    )
}

/// [`usf_run`] with the binary `bin` (a copy another user may run).
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn run_of(bin: &Path, config: &Path, out: &Path, workers: u32, extra: &[&str]) -> Command {
    let mut cmd = Command::new(bin);
    cmd.arg("run")
        .arg(config)
        .arg("--out")
        .arg(out)
        .args(["--workers", &workers.to_string(), "--quiet"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd
}

/// Waits for a run: (exit code, stderr).
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn finish(child: Child) -> (i32, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// [`finish`], or a failure saying `what` did not end within `limit` (the run is killed
/// with its process group, if it made one): a test that hangs fails instead.
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn finish_within(mut child: Child, limit: Duration, what: &str) -> (i32, String) {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            // SAFETY: signals to the child this test started and to its group, if any.
            unsafe {
                libc::kill(-(child.id() as i32), libc::SIGKILL);
                libc::kill(child.id() as i32, libc::SIGKILL);
            }
            let (_, err) = finish(child);
            panic!("{what}: not ended after {limit:?}; killed. Its stderr:\n{err}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    finish(child)
}

/// A scratch folder with `text` as its config c.toml: (folder, config).
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn setup(name: &str, text: &str) -> (PathBuf, PathBuf) {
    let dir = scratch(name);
    let config = dir.join("c.toml");
    std::fs::write(&config, text).unwrap();
    (dir, config)
}

/// The CPU seconds (user and system) the processes have used so far, from /proc/PID/stat;
/// those gone count nothing.
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn cpu_seconds_of(pids: &[u32]) -> f64 {
    pids.iter()
        .filter_map(|&p| usf::runner::registry::cpu_seconds(p))
        .sum()
}

/// What a checkpoint keeps: the work a resume would not do again.
#[derive(Clone, Copy, Debug, Default)]
#[allow(dead_code)] // not every test binary that shares this module uses every field
pub struct Saved {
    /// Trajectories finished.
    pub finished: usize,
    /// Trajectories in flight with a state to continue from.
    pub continuing: usize,
    /// Of those, the ones still in their warm-up.
    pub warming: usize,
    /// The CPU seconds of both.
    pub cpu: f64,
}

/// What the checkpoint `file` (with the in-flight states of its folder) keeps; nothing if
/// it does not read.
#[allow(dead_code)] // not every test binary that shares this module uses it
pub fn saved(file: &Path) -> Saved {
    let Ok(p) = usf::results::Partial::read(file) else {
        return Saved::default();
    };
    let mut out = Saved {
        finished: p.records.iter().map(|r| r.done.len()).sum(),
        cpu: p
            .records
            .iter()
            .flat_map(|r| r.done.values().map(|t| t.end.cpu_seconds))
            .sum(),
        ..Saved::default()
    };
    let dir = file.parent().unwrap();
    for s in usf::runner::inflight::load(dir, None, p.config_hash) {
        let done = p.records[s.scene as usize].done.contains_key(&s.trajectory);
        if let (false, Ok(state)) = (
            done,
            usf::state::restore::<usf::trajectory::InFlight>(&s.state),
        ) {
            out.cpu += state.cpu_seconds();
            out.continuing += 1;
            out.warming += usize::from(s.next == 0);
        }
    }
    out
}
