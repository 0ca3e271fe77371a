//! Shared helpers of the conformance tests: the op fixtures, tolerances, model rewriting.

pub mod cli;
pub mod compare;
pub mod fixtures;
pub mod models;
pub mod rewrite;
pub mod runner;

pub use compare::{check_close, max_abs_diff, Tolerance};
pub use fixtures::{op_cases, reference_dir, OpCase};

pub use cli::dafc_binary;
