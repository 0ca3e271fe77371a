//! # dafc-runtime
//!
//! Optimized CPU kernels for the seven `ai.dafstereo` ops ([`kernels`]), and the adapters that
//! register them in tract ([`tract`]) and onnxruntime ([`ort`], feature `ort`). Kernels take
//! slices and shapes only; each adapter is a thin layer that turns its runtime's tensors into
//! [`dafc_ops::TensorView`]s. [`Session`] loads a model on either runtime.

pub mod alloc;
pub mod kernels;
#[cfg(feature = "ort")]
pub mod ort;
pub mod profile;
pub mod rewrite;
pub mod session;
pub mod tract;

pub use alloc::HugePageAlloc;
pub use kernels::{run, run_into, Threads};
pub use profile::{OpTime, Profile};
pub use rewrite::RewriteReport;
pub use session::{Backend, IoInfo, NamedTensor, Session, SessionOptions};
/// The ndarray version that tract and ort use (for [`Session::run_arrays`]).
pub use tract_onnx::prelude::tract_ndarray as ndarray;
