//! # dafc-runtime
//!
//! Optimized CPU kernels for the seven `ai.dafstereo` ops ([`kernels`]), and the adapters that
//! register them in tract and onnxruntime. Kernels take slices and shapes only; each adapter is
//! a thin layer that turns its runtime's tensors into [`dafc_ops::TensorView`]s.

pub mod kernels;

pub use kernels::{run, run_into, Threads};
