//! What the end-to-end tests of the binary share.

use std::process::Command;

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
