//! What the end-to-end tests of the binary share.

use std::process::Command;

/// Runs `usf ARGS…`: (exit code, stdout, stderr).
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
