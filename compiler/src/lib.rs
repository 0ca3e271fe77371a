//! # dafc
//!
//! The compiler: build a DAFStereoNets variant's graph ([`dafc_models`]), bind the weights a
//! user trained with the reference code ([`weights`]), run the passes ([`passes`]) and lower it to
//! ONNX with `ai.dafstereo` ops ([`onnx`]). The `dafc` binary's commands live in [`cli`].

pub mod cli;
pub mod export;
pub mod onnx;
pub mod passes;
pub mod weights;

/// The version written into every exported model.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
