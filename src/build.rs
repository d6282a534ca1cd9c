//! Names the code in the binary: `usf --version`, timing.json and partial files say which
//! commit built it and whether the tree had uncommitted changes. Outside a git checkout (a
//! source archive) the commit is "unknown".

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty =
        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    println!(
        "cargo:rustc-env=USF_COMMIT={commit}{}",
        if dirty { "-dirty" } else { "" }
    );
    // Rebuilt on a new commit, a staged change, or an edit of the sources.
    for path in [
        ".git/HEAD",
        ".git/index",
        ".git/refs",
        "src",
        "bin",
        "Cargo.toml",
    ] {
        println!("cargo:rerun-if-changed={path}");
    }
}
