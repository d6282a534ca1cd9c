//! `usf monitor` in a real pseudo-terminal beside a live run: the screen read back through a
//! terminal emulator (vt100), keys sent, the numbers shown checked against the run's own
//! board, and the terminal restored (alternate screen left, raw mode off) after `q` and
//! after SIGTERM. And three monitors attached to a run change nothing in its results.

mod common;

use common::scratch;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const ROWS: u16 = 34;
const COLS: u16 = 100;

fn nz(n: u16) -> std::num::NonZero<u16> {
    std::num::NonZero::new(n).unwrap()
}

/// A monitor on the slave side of a pty; the master side parsed into a screen.
struct PtyMonitor {
    child: Child,
    master: std::fs::File,
    slave: OwnedFd,
    screen: Arc<Mutex<vt100::Parser>>,
    raw: Arc<Mutex<Vec<u8>>>,
}

impl PtyMonitor {
    fn start(args: &[&str]) -> PtyMonitor {
        let (mut master, mut slave) = (0, 0);
        let size = libc::winsize {
            ws_row: ROWS,
            ws_col: COLS,
            ws_xpixel: 0,
            ws_ypixel: 0,
        };
        // SAFETY: openpty writes two descriptors; the name and termios pointers may be null.
        let rc = unsafe {
            libc::openpty(
                &mut master,
                &mut slave,
                std::ptr::null_mut(),
                std::ptr::null(),
                &size,
            )
        };
        assert_eq!(rc, 0, "openpty");
        // SAFETY: both descriptors were just opened and are owned here alone.
        let (master, slave) = unsafe {
            (
                std::fs::File::from_raw_fd(master),
                OwnedFd::from_raw_fd(slave),
            )
        };
        let io = || Stdio::from(slave.try_clone().unwrap());
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_usf"));
        cmd.args(["monitor"])
            .args(args)
            .env("TERM", "xterm-256color")
            .env_remove("NO_COLOR")
            .stdin(io())
            .stdout(io())
            .stderr(io());
        use std::os::unix::process::CommandExt;
        // SAFETY: setsid and ioctl are async-signal-safe; the pty becomes the child's
        // controlling terminal, as a shell's would be.
        unsafe {
            cmd.pre_exec(|| {
                libc::setsid();
                libc::ioctl(0, libc::TIOCSCTTY, 0);
                Ok(())
            });
        }
        let child = cmd.spawn().unwrap();
        let screen = Arc::new(Mutex::new(vt100::Parser::new(nz(ROWS), nz(COLS), 0)));
        let raw = Arc::new(Mutex::new(Vec::new()));
        let (s, r) = (screen.clone(), raw.clone());
        let mut reader = master.try_clone().unwrap();
        std::thread::spawn(move || {
            let mut buf = [0u8; 8192];
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0 {
                    break;
                }
                s.lock().unwrap().process(&buf[..n]);
                r.lock().unwrap().extend_from_slice(&buf[..n]);
            }
        });
        PtyMonitor {
            child,
            master,
            slave,
            screen,
            raw,
        }
    }

    fn contents(&self) -> String {
        self.screen.lock().unwrap().screen().contents()
    }

    /// Waits until the screen shows `what`; the screen then.
    fn wait_for(&self, what: &str, within: Duration) -> String {
        let start = Instant::now();
        loop {
            let c = self.contents();
            if c.contains(what) {
                return c;
            }
            assert!(
                start.elapsed() < within,
                "{what:?} not on the screen after {within:?}:\n{c}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn send(&mut self, keys: &[u8]) {
        self.master.write_all(keys).unwrap();
    }

    /// Waits for the monitor to exit; its status.
    fn exit(&mut self, within: Duration) -> std::process::ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            assert!(start.elapsed() < within, "the monitor did not exit");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The terminal as the monitor left it: raw mode off (canonical input and echo back on)
    /// and the alternate screen left.
    fn assert_restored(&self) {
        // SAFETY: tcgetattr fills the termios of an open descriptor.
        let mut t: libc::termios = unsafe { std::mem::zeroed() };
        assert_eq!(
            unsafe { libc::tcgetattr(self.slave.as_raw_fd(), &mut t) },
            0
        );
        assert!(t.c_lflag & libc::ICANON != 0, "canonical mode left off");
        assert!(t.c_lflag & libc::ECHO != 0, "echo left off");
        std::thread::sleep(Duration::from_millis(200));
        let raw = self.raw.lock().unwrap();
        let text = String::from_utf8_lossy(&raw);
        let entered = text
            .rfind("\x1b[?1049h")
            .expect("entered the alternate screen");
        let left = text
            .rfind("\x1b[?1049l")
            .expect("left the alternate screen");
        assert!(left > entered);
        assert!(
            !self.screen.lock().unwrap().screen().alternate_screen(),
            "still on the alternate screen"
        );
    }
}

fn board(name: &str) -> Option<serde_json::Value> {
    let o = Command::new(env!("CARGO_BIN_EXE_usf"))
        .args(["monitor", "--once", "--json", name])
        .output()
        .unwrap();
    let text = String::from_utf8(o.stdout).ok()?;
    serde_json::from_str(text.lines().next()?).ok()
}

fn start_run(dir: &Path, name: &str, trajectories: u32) -> Child {
    let config = dir.join("c.toml");
    // DSMC, one worker: a trajectory about every half second, for several seconds.
    std::fs::write(
        &config,
        format!(
            "name = \"{name}\"\nseed = 5\n[[scene]]\nmodel = \"dsmc\"\nparticles = 2000\n\
             alpha = [0.8, 0.9]\ntrajectories = {trajectories}\nwarmup = 10\nmeasure = 10000\n"
        ),
    )
    .unwrap();
    Command::new(env!("CARGO_BIN_EXE_usf"))
        .arg("run")
        .arg(&config)
        .args(["--out", dir.to_str().unwrap(), "--workers", "1", "--quiet"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// The N⟨ε²⟩ the view shows for the selected scene: "N⟨ε²⟩ 1.5127 ± 0.0344   Eq. …".
fn shown_n_eps2(screen: &str) -> Option<String> {
    let line = screen
        .lines()
        .find(|l| l.starts_with("N⟨ε²⟩ ") && l.contains('±'))?;
    let rest = line.strip_prefix("N⟨ε²⟩ ")?;
    let mut parts = rest.split_whitespace();
    let (v, pm, e) = (parts.next()?, parts.next()?, parts.next()?);
    (pm == "±").then(|| format!("{v} ± {e}"))
}

#[test]
fn the_view_in_a_real_terminal_follows_a_run_and_restores_the_terminal() {
    let dir = scratch("pty-view");
    let name = format!("ptyview{}", std::process::id());
    let mut run = start_run(&dir, &name, 14);
    let mut mon = PtyMonitor::start(&[&name]);
    let screen = mon.wait_for(&format!("{name} ("), Duration::from_secs(20));
    println!("{screen}");
    // A number on the screen is the run's own: every N⟨ε²⟩ the run has estimated is in its
    // board's history (14 trajectories: no point thinned away), read after the screen was.
    let mut checked = false;
    let start = Instant::now();
    while !checked && start.elapsed() < Duration::from_secs(30) {
        let screen = mon.contents();
        let after = board(&name);
        if let (Some(shown), Some(b)) = (shown_n_eps2(&screen), after) {
            let history: Vec<String> = b["scenes"][0]["history"]["points"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| {
                    let e = &p["n_eps2"];
                    format!(
                        "{:.4} ± {:.4}",
                        e["value"].as_f64().unwrap(),
                        e["error"].as_f64().unwrap()
                    )
                })
                .collect();
            println!("shown {shown}; the board's history {history:?}");
            assert!(
                history.contains(&shown),
                "the view shows {shown}, which the run never estimated: {history:?}"
            );
            checked = true;
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(checked, "no N⟨ε²⟩ on the screen:\n{}", mon.contents());
    mon.send(b"x");
    mon.wait_for("axis (CPU s)", Duration::from_secs(5));
    mon.send(b"\x1b[B"); // down: the second scene
    let s = mon.wait_for("scene 2/2", Duration::from_secs(5));
    assert!(s.contains("α=0.9"), "{s}");
    // A second monitor, ended by SIGTERM, leaves its terminal as it found it too.
    let mut other = PtyMonitor::start(&[&name]);
    other.wait_for(&format!("{name} ("), Duration::from_secs(20));
    // SAFETY: kill sends a signal to a child of this process.
    unsafe { libc::kill(other.child.id() as i32, libc::SIGTERM) };
    assert!(other.exit(Duration::from_secs(5)).success());
    other.assert_restored();
    // The run ends under the first: it says so and keeps the run's last numbers.
    assert!(run.wait().unwrap().success());
    let s = mon.wait_for("finished", Duration::from_secs(10));
    println!("{s}");
    mon.send(b"q");
    assert!(mon.exit(Duration::from_secs(5)).success());
    mon.assert_restored();
}

#[test]
fn a_view_too_small_says_the_size_it_needs() {
    let mut mon = PtyMonitor::start(&[]);
    mon.wait_for("usf monitor", Duration::from_secs(10));
    let ws = libc::winsize {
        ws_row: 20,
        ws_col: 60,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    // SAFETY: TIOCSWINSZ on the pty's master; the kernel sends SIGWINCH to the monitor.
    unsafe { libc::ioctl(mon.master.as_raw_fd(), libc::TIOCSWINSZ, &ws) };
    mon.screen
        .lock()
        .unwrap()
        .screen_mut()
        .set_size(nz(20), nz(60));
    let s = mon.wait_for("60×20", Duration::from_secs(5));
    assert!(s.contains("needs a terminal of at least 80×24"), "{s}");
    mon.send(b"\x03"); // Ctrl-C, a key in raw mode
    assert!(mon.exit(Duration::from_secs(5)).success());
    mon.assert_restored();
}

/// Three monitors (two following the board as JSON lines, one full-screen) change nothing in
/// what the run writes: its summary and CSVs are byte for byte those of the run watched by
/// nobody.
#[test]
fn three_monitors_change_nothing_in_the_results() {
    let files = |dir: &Path| -> Vec<(String, Vec<u8>)> {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .filter(|p| {
                let n = p.file_name().unwrap().to_string_lossy().into_owned();
                n == "summary.json" || n.ends_with(".csv")
            })
            .map(|p| {
                (
                    p.file_name().unwrap().to_string_lossy().into_owned(),
                    std::fs::read(&p).unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    };
    let name = format!("watched{}", std::process::id());
    let alone = scratch("unwatched");
    assert!(start_run(&alone, &name, 6).wait().unwrap().success());
    let watched = scratch("watched");
    let mut run = start_run(&watched, &name, 6);
    let start = Instant::now();
    while board(&name).is_none() {
        assert!(start.elapsed() < Duration::from_secs(20), "no board");
        std::thread::sleep(Duration::from_millis(50));
    }
    let lines: Vec<Child> = (0..2)
        .map(|_| {
            Command::new(env!("CARGO_BIN_EXE_usf"))
                .args(["monitor", "--json", &name])
                .stdout(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut screen = PtyMonitor::start(&[&name]);
    assert!(run.wait().unwrap().success());
    for l in lines {
        let out = l.wait_with_output().unwrap();
        assert!(out.status.success());
        assert!(!out.stdout.is_empty(), "a JSON monitor saw nothing");
    }
    screen.send(b"q");
    assert!(screen.exit(Duration::from_secs(5)).success());
    let (a, w) = (files(&alone.join(&name)), files(&watched.join(&name)));
    assert!(
        a.len() >= 3,
        "{:?}",
        a.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        w.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((n, x), (_, y)) in a.iter().zip(&w) {
        assert!(
            x == y,
            "{n} differs between the watched and the unwatched run"
        );
    }
}
