//! The tract adapter: the seven `ai.dafstereo` ops as tract ops.
//!
//! - [`register`] / [`onnx_with_dafc_ops`]: hook the ops into `tract_onnx::onnx()`.
//! - [`DafTractOp`]: the typed op (shapes from the op contract, so symbolic H/W survive
//!   `into_optimized()`; evaluation through [`crate::kernels`]).
//! - [`set_threads`]: give every dafc node of a typed model a thread budget.
//! - [`read_model`]: tract's model of a user's bytes; a panic inside tract while loading or
//!   planning becomes an error naming the model (see `guard.rs`).

mod attrs;
mod dim;
mod guard;
mod op;
mod register;
mod rules;
mod runtime_op;
pub(crate) mod session;

pub use attrs::NodeAttrs;
pub use dim::TractDim;
pub use guard::{read_model, read_model_rewritten};
pub use op::DafTractOp;
pub use register::{onnx_with_dafc_ops, register};
pub use runtime_op::RuntimeTractOp;

use crate::kernels::Threads;
use tract_onnx::prelude::TypedModel;

/// Set the thread budget of every dafc node (our ops and those of the load-time rewrites) in `model`. Returns how many nodes were set.
pub fn set_threads(model: &mut TypedModel, threads: Threads) -> usize {
    let mut n = 0;
    for node in model.nodes_mut() {
        if let Some(op) = node.op_as_mut::<DafTractOp>() {
            op.threads = threads;
            n += 1;
        } else if let Some(op) = node.op_as_mut::<RuntimeTractOp>() {
            op.threads = threads;
            n += 1;
        }
    }
    n
}
