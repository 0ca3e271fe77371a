//! Registration of the seven ops in tract-onnx's op register.

use super::attrs::NodeAttrs;
use super::op::DafTractOp;
use super::rules::DafInference;
use crate::kernels::Threads;
use dafc_ops::{DafOp, DOMAIN};
use tract_onnx::model::ParsingContext;
use tract_onnx::pb::NodeProto;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::internal::*;

/// Register every `ai.dafstereo` op (and those of `ai.dafstereo.runtime`) in `onnx`'s
/// op register.
///
/// tract keys the register by `op_type` alone; our names are unique (spec Part 1), and the
/// builder refuses a node of another domain rather than silently running our kernel on it.
pub fn register(onnx: &mut tract_onnx::Onnx) {
    for schema in dafc_ops::schemas() {
        onnx.op_register.insert(schema.op_type, build);
    }
    // The runtime-internal ops that `crate::rewrite` creates at load.
    for op_type in crate::rewrite::ops::OP_TYPES {
        onnx.op_register.insert(op_type, super::runtime_op::build);
    }
}

/// `tract_onnx::onnx()` with the seven ops registered.
pub fn onnx_with_dafc_ops() -> tract_onnx::Onnx {
    let mut onnx = tract_onnx::onnx();
    register(&mut onnx);
    onnx
}

/// The node's display name: its name, else its first output (as tract names it).
fn node_label(node: &NodeProto) -> String {
    if !node.name.is_empty() {
        node.name.clone()
    } else {
        node.output
            .first()
            .cloned()
            .unwrap_or_else(|| node.op_type.clone())
    }
}

/// Parse one node: domain check, attributes through the contract, optional-input layout.
fn build(
    _ctx: &ParsingContext,
    node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    let label = node_label(node);
    ensure!(
        node.domain == DOMAIN,
        "node {label}: op {} is registered for domain {DOMAIN}, but the node is in domain '{}'",
        node.op_type,
        node.domain
    );
    let op = DafOp::from_attributes(&node.op_type, &NodeAttrs(node))
        .map_err(|e| format_err!("node {label}: {e}"))?;
    let schema = op.schema();
    ensure!(
        node.input.len() <= schema.inputs.len(),
        "node {label} ({}): has {} inputs, the op takes at most {}",
        node.op_type,
        node.input.len(),
        schema.inputs.len()
    );
    // ONNX marks an absent optional input by an empty name or by leaving it off the end.
    let present: Vec<bool> = (0..schema.inputs.len())
        .map(|i| node.input.get(i).is_some_and(|n| !n.is_empty()))
        .collect();
    for (spec, p) in schema.inputs.iter().zip(&present) {
        ensure!(
            *p || spec.optional,
            "node {label} ({}): required input {} is missing",
            node.op_type,
            spec.name
        );
    }
    // All cores unless told otherwise: `Session` and `set_threads` adjust it after optimisation.
    let typed = DafTractOp {
        node: label,
        op,
        present,
        threads: Threads::default(),
    };
    Ok((expand(DafInference(typed)), vec![]))
}
