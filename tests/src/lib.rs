//! Shared helpers of the conformance tests: the op fixtures, tolerances, model rewriting.

pub mod compare;
pub mod fixtures;
pub mod models;
pub mod rewrite;
pub mod runner;

pub use compare::{check_close, max_abs_diff, Tolerance};
pub use fixtures::{op_cases, reference_dir, OpCase};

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
