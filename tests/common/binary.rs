//! Running the `feasible` binary from the integration tests: one command
//! builder, runner and set of outcome checks shared by `tests/cli.rs`,
//! `tests/reliability.rs` and `tests/montecarlo_cli.rs` (included with
//! `#[path]`). Bad input must exit non-zero, name the field or flag on
//! stderr, and never panic.
#![allow(dead_code)]

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// The binary of this checkout.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_feasible"))
}

/// Runs the binary in `dir` with `args` and optional standard input.
pub fn run_in(dir: &Path, args: &[&str], stdin: Option<&str>) -> Output {
    let mut cmd = bin();
    cmd.current_dir(dir)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd.stdin(if stdin.is_some() {
        Stdio::piped()
    } else {
        Stdio::null()
    });
    let mut child = cmd.spawn().expect("spawn feasible");
    if let Some(text) = stdin {
        // The binary may exit before reading everything (bad flags); ignore a broken pipe.
        let _ = child
            .stdin
            .take()
            .expect("stdin")
            .write_all(text.as_bytes());
    }
    child.wait_with_output().expect("wait for feasible")
}

/// Bytes as text (lossy).
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Asserts success and no panic; returns stdout.
pub fn ok(out: &Output, what: &str) -> String {
    let stderr = text(&out.stderr);
    assert!(
        out.status.success(),
        "{what}: expected success, got {:?}\nstderr: {stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
    text(&out.stdout)
}

/// Asserts failure (an exit code, not a signal) with every `needles` on
/// stderr and no panic; returns stderr.
pub fn fails(out: &Output, needles: &[&str], what: &str) -> String {
    let stderr = text(&out.stderr);
    assert!(
        !out.status.success(),
        "{what}: expected failure\nstdout: {}",
        text(&out.stdout)
    );
    assert_ne!(
        out.status.code(),
        None,
        "{what}: killed by a signal: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{what}: panicked: {stderr}");
    for n in needles {
        assert!(stderr.contains(n), "{what}: stderr lacks `{n}`:\n{stderr}");
    }
    stderr
}

/// [`fails`] with the library's error status, 1 (not a usage error of the
/// argument parser, 2).
pub fn fails_in_library(out: &Output, needles: &[&str], what: &str) -> String {
    let stderr = fails(out, needles, what);
    assert_eq!(out.status.code(), Some(1), "{what}: {stderr}");
    stderr
}

/// Writes `contents` to `dir/name` and returns the path.
pub fn write(dir: &Path, name: &str, contents: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, contents).expect("write test file");
    p
}
