//! Several runs and several users on one workstation: runs of the same config at once,
//! by one user or by two, finish side by side with the results a lone run gives, and each
//! user's runs (their shared memory, their registry, what `usf monitor` lists) stay their
//! own; no file or segment of a run can be written by another user. The second user is made
//! by the test and removed again, its folders with it, whether the test passes or fails;
//! where it cannot be made (not root, no useradd), the test says so and passes without
//! checking.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Named per test process, so that other runs on the machine are not counted.
// Long enough (about 5 s for two at once) that a monitor polling every 50 ms sees the runs
// while they run: at measure = 100000 a fast machine finished them in 2 s, before either
// monitor had listed one.
const CONFIG: &str = "name = \"NAME\"\nseed = 4\n\
    [[scene]]\nmodel = \"langevin\"\nalpha = [0.8, 0.9]\nparticles = 1000\n\
    trajectories = 12\nmeasure = 400000\n";

fn start(bin: &Path, config: &Path, out: &Path, uid: Option<(u32, u32)>) -> Child {
    let mut cmd = common::run_of(bin, config, out, 2, &[]);
    if let Some((u, g)) = uid {
        cmd.uid(u).gid(g).env("HOME", "/tmp");
    }
    cmd.spawn().unwrap()
}

fn finish(child: Child, who: &str) -> Vec<u8> {
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{who}: {err}");
    out.stdout
}

/// The second user, made for this test process (a name of its own, so that two test
/// processes never share or remove each other's); removed with what it left in the temp
/// folder when dropped.
struct SecondUser {
    name: String,
    ids: Option<(u32, u32)>,
}

impl SecondUser {
    /// Made here; `ids` None where that cannot be done.
    fn make() -> SecondUser {
        let name = format!("usf-test-{}", std::process::id());
        let mut user = SecondUser { name, ids: None };
        // SAFETY: getuid has no preconditions.
        if unsafe { libc::getuid() } != 0 {
            println!("SKIPPED the second-user half: not root, cannot create a user");
            return user;
        }
        let made = Command::new("useradd")
            .args([
                "--no-create-home",
                "--shell",
                "/usr/sbin/nologin",
                &user.name,
            ])
            .status();
        if !made.is_ok_and(|s| s.success()) {
            println!("SKIPPED the second-user half: useradd {} failed", user.name);
            return user;
        }
        let id = |flag: &str| -> Option<u32> {
            let o = Command::new("id").args([flag, &user.name]).output().ok()?;
            String::from_utf8(o.stdout).ok()?.trim().parse().ok()
        };
        user.ids = id("-u").zip(id("-g"));
        println!("created user {}: {:?}", user.name, user.ids);
        user
    }
}

impl Drop for SecondUser {
    fn drop(&mut self) {
        let Some((uid, _)) = self.ids else { return };
        // Its runs' bookkeeping (registry, iceoryx2 root paths) and any segment of theirs.
        let _ = std::fs::remove_dir_all(format!("/tmp/usf-{uid}"));
        for e in std::fs::read_dir("/dev/shm")
            .into_iter()
            .flatten()
            .flatten()
        {
            if e.metadata().is_ok_and(|m| m.uid() == uid) {
                let _ = std::fs::remove_file(e.path());
            }
        }
        let gone = Command::new("userdel").arg(&self.name).status();
        println!("removed user {}: {gone:?}", self.name);
    }
}

/// A folder, and a copy of the binary, that the second user can read and run.
fn shared_place(uid: Option<(u32, u32)>) -> (PathBuf, PathBuf) {
    let dir = common::scratch("users");
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    let bin = dir.join("usf");
    std::fs::copy(env!("CARGO_BIN_EXE_usf"), &bin).unwrap();
    std::fs::set_permissions(&bin, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::write(dir.join("c.toml"), CONFIG.replace("NAME", &name())).unwrap();
    if let Some((u, g)) = uid {
        let theirs = dir.join("theirs");
        std::fs::create_dir_all(&theirs).unwrap();
        std::os::unix::fs::chown(&theirs, Some(u), Some(g)).unwrap();
    }
    (dir, bin)
}

fn name() -> String {
    format!("shared-{}", std::process::id())
}

/// This test's runs that `usf monitor --once --json` shows to `uid` while they run.
fn monitored(bin: &Path, uid: Option<(u32, u32)>) -> Vec<String> {
    let mut cmd = Command::new(bin);
    cmd.args(["monitor", "--once", "--json"]);
    if let Some((u, g)) = uid {
        cmd.uid(u).gid(g);
    }
    let out = cmd.output().unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["name"].as_str() == Some(name().as_str()))
        .filter_map(|v| v["name"].as_str().map(|n| format!("{n} {}", v["run"])))
        .collect()
}

#[test]
fn runs_of_one_config_at_once_by_one_user_and_by_two_stay_apart() {
    let user = SecondUser::make();
    let other = user.ids;
    let (dir, bin) = shared_place(other);
    let config = dir.join("c.toml");
    let alone = dir.join("alone");
    finish(start(&bin, &config, &alone, None), "a lone run");
    let reference = std::fs::read(alone.join(name()).join("summary.json")).unwrap();

    // Two of this user's runs and, if there is one, the second user's, all at once.
    let mut runs = vec![
        (
            "first",
            dir.join("first"),
            start(&bin, &config, &dir.join("first"), None),
        ),
        (
            "second",
            dir.join("second"),
            start(&bin, &config, &dir.join("second"), None),
        ),
    ];
    if let Some(uid) = other {
        let theirs = dir.join("theirs");
        runs.push((
            "other user's",
            theirs.clone(),
            start(&bin, &config, &theirs, Some(uid)),
        ));
    }
    // While they run: each user's monitor lists their own runs only.
    let t = Instant::now();
    let (mut mine, mut theirs) = (Vec::new(), Vec::new());
    while t.elapsed() < Duration::from_secs(10) {
        mine = monitored(&bin, None);
        theirs = other.map_or_else(Vec::new, |u| monitored(&bin, Some(u)));
        if mine.len() >= 2 && (other.is_none() || !theirs.is_empty()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    println!("this user's monitor: {mine:?}");
    println!("the second user's monitor: {theirs:?}");
    assert_eq!(mine.len(), 2, "this user's two runs, and only those");
    if other.is_some() {
        assert_eq!(theirs.len(), 1, "the second user's one run, and only that");
        assert!(!mine.contains(&theirs[0]), "a run listed to both users");
    }
    for (who, out, child) in runs {
        finish(child, who);
        let summary = std::fs::read(out.join(name()).join("summary.json")).unwrap();
        assert!(summary == reference, "{who} run differs from a lone run");
        println!("{who} run: summary byte-identical to a lone run");
    }
    if let Some((u, _)) = other {
        let private = PathBuf::from(format!("/tmp/usf-{u}"));
        let meta = std::fs::metadata(&private).unwrap();
        println!(
            "{}: owner {}, mode {:o}",
            private.display(),
            meta.uid(),
            meta.permissions().mode() & 0o777
        );
        assert_eq!(meta.uid(), u);
        assert_eq!(meta.permissions().mode() & 0o077, 0, "others may enter it");
    }
}

/// Every /dev/shm entry of run `run` and every file under its iceoryx2 root path, with its
/// mode, added to `seen` (the latest mode of each).
fn run_files(run: &str, seen: &mut std::collections::BTreeMap<String, u32>) {
    let prefix = format!("usf{run}_");
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(&prefix)
            && let Ok(m) = e.metadata()
        {
            seen.insert(format!("/dev/shm/{name}"), m.permissions().mode() & 0o7777);
        }
    }
    let root = usf::ipc::root_path(run).unwrap();
    let mut stack = vec![PathBuf::from(root.trim_end_matches('/'))];
    while let Some(p) = stack.pop() {
        let Ok(m) = std::fs::symlink_metadata(&p) else {
            continue;
        };
        seen.insert(p.display().to_string(), m.permissions().mode() & 0o7777);
        if m.is_dir() {
            stack.extend(
                std::fs::read_dir(&p)
                    .into_iter()
                    .flatten()
                    .flatten()
                    .map(|e| e.path()),
            );
        }
    }
}

#[test]
fn no_file_or_segment_of_a_run_is_writable_by_others() {
    let dir = common::scratch("shm-modes");
    let config = dir.join("c.toml");
    std::fs::write(&config, CONFIG.replace("NAME", "shm-modes")).unwrap();
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_usf"));
    let child = start(&bin, &config, &dir.join("out"), None);
    let pid = child.id();
    // The run's id from its registry entry, then its files, listed until it ends.
    let mut run = None;
    let mut seen = std::collections::BTreeMap::new();
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(30) {
        if run.is_none() {
            run = usf::runner::registry::running()
                .into_iter()
                .find(|e| e.pid == pid)
                .map(|e| e.run);
        }
        if let Some(run) = &run {
            run_files(run, &mut seen);
        }
        if std::fs::read_to_string(format!("/proc/{pid}/stat")).is_err()
            || usf::runner::registry::stat_fields(pid).is_some_and(|f| f[0] == "Z")
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    finish(child, "the run");
    let run = run.expect("the run was never listed in the registry");
    for (path, mode) in &seen {
        println!("{mode:04o} {path}");
    }
    let shm = seen.keys().filter(|p| p.starts_with("/dev/shm/")).count();
    assert!(
        seen.keys().any(|p| p.ends_with(".global_mgmt")) && shm >= 5,
        "the run's segments were not seen ({shm} in /dev/shm): is the listing broken?"
    );
    let open: Vec<_> = seen.iter().filter(|(_, m)| *m & 0o022 != 0).collect();
    assert!(open.is_empty(), "writable by group or others: {open:?}");
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&format!("usf{run}_")))
        .collect();
    assert!(left.is_empty(), "segments left after the run: {left:?}");
}
