//! Running the `dafc` binary from tests, and what a readable failure looks like.

use std::ffi::OsStr;
use std::process::{Command, Output};

/// The `dafc` binary of this build (`target/<profile>/dafc`, next to the `deps/` folder the
/// calling test runs from; `cargo test --workspace` and `scripts/test.sh` build it).
pub fn dafc_binary() -> std::path::PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    let bin = exe
        .parent()
        .and_then(std::path::Path::parent)
        .expect("target/<profile>/deps")
        .join("dafc");
    assert!(
        bin.exists(),
        "{} is missing: cargo build -p dafc first",
        bin.display()
    );
    bin
}

/// `dafc ARGS...`, waited for.
pub fn run<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> Output {
    Command::new(dafc_binary())
        .args(args)
        .output()
        .expect("run dafc")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

/// A failure a user can read: exit code 1 (a panic exits with 101, an abort by signal has no
/// code), no panic message, every part in the message.
pub fn assert_fails_with(o: &Output, parts: &[&str]) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(1), "exit code; stderr: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    for p in parts {
        assert!(e.contains(p), "stderr lacks {p:?}: {e}");
    }
    eprintln!("ok: {}", e.lines().next().unwrap_or(""));
}
