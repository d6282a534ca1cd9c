//! Several runs and several users on one workstation: runs of the same config at once,
//! by one user or by two, finish side by side with the results a lone run gives, and each
//! user's runs (their shared memory, their registry, what `usf monitor` lists) stay their
//! own. The second user is made by the test; where it cannot be (not root, no useradd),
//! the test says so and passes without checking.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const USER: &str = "usf-second-user";

/// Named per test process, so that other runs on the machine are not counted.
// Long enough (about 5 s for two at once) that a monitor polling every 50 ms sees the runs
// while they run: at measure = 100000 a fast machine finished them in 2 s, before either
// monitor had listed one.
const CONFIG: &str = "name = \"NAME\"\nseed = 4\n\
    [[scene]]\nmodel = \"langevin\"\nalpha = [0.8, 0.9]\nparticles = 1000\n\
    trajectories = 12\nmeasure = 400000\n";

fn start(bin: &Path, config: &Path, out: &Path, uid: Option<(u32, u32)>) -> Child {
    let mut cmd = Command::new(bin);
    cmd.args([
        "run",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .args(["--workers", "2", "--quiet"])
    .stdout(Stdio::piped())
    .stderr(Stdio::piped());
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

/// The second user's (uid, gid), made if missing; None where that cannot be done.
fn second_user() -> Option<(u32, u32)> {
    // SAFETY: getuid has no preconditions.
    if unsafe { libc::getuid() } != 0 {
        println!("SKIPPED the second-user half: not root, cannot create a user");
        return None;
    }
    let id = |flag: &str| -> Option<u32> {
        let o = Command::new("id").args([flag, USER]).output().ok()?;
        String::from_utf8(o.stdout).ok()?.trim().parse().ok()
    };
    if id("-u").is_none() {
        let made = Command::new("useradd")
            .args(["--no-create-home", "--shell", "/usr/sbin/nologin", USER])
            .status();
        if !made.is_ok_and(|s| s.success()) {
            println!("SKIPPED the second-user half: useradd {USER} failed");
            return None;
        }
        println!("created user {USER}");
    }
    Some((id("-u")?, id("-g")?))
}

/// A folder, and a copy of the binary, that the second user can read and run.
fn shared_place(uid: Option<(u32, u32)>) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("usf-users-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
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
    let other = second_user();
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
    let _ = std::fs::remove_dir_all(&dir);
}
