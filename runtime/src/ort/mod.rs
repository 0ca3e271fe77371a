//! The onnxruntime adapter (cargo feature `ort`): the seven ops as `ort::operator::Operator`s,
//! and the loading of `libonnxruntime.so` at run time.
//!
//! - [`operator_domain`]: the `ai.dafstereo` domain for `SessionBuilder::with_operators`; also
//!   what `libdafc_ort.so` registers from `RegisterCustomOps`.
//! - [`runtime_domain`]: `ai.dafstereo.runtime`, the ops dafc's load-time rewrites create
//!   ([`crate::rewrite`]).
//! - [`environment`] / [`dylib_path`]: the ORT library from `ORT_DYLIB_PATH` or
//!   `.venv/ort_dylib_path`; a missing library is an error, not a panic.

mod attrs;
mod env;
mod guard;
mod kernel;
mod operator;
mod runtime_op;
pub(crate) mod session;

pub use attrs::KernelAttrs;
pub use env::{dylib_path, environment};
pub use guard::guarded;
pub use kernel::DafOrtKernel;
pub use operator::{operator_domain, DafOrtOp};
pub use runtime_op::{runtime_domain, RuntimeOrtOp};
