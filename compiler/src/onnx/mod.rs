//! ONNX: lowering the IR to a `ModelProto` ([`emit`]), the op's function bodies
//! ([`functions`]), and reading models back ([`read`]).

pub mod emit;
pub mod functions;
pub mod proto;
pub mod read;

pub use emit::{emit, EmitOptions, Precision};
