//! Model-local function bodies of the custom ops, made of standard ONNX ops (opset 17), so that
//! a runtime without dafc's kernels (stock onnxruntime) still runs the model, slowly. A
//! registered kernel always wins over the body.
//!
//! A body's structure may depend on the attributes (the number of taps of a window, say), which
//! an ONNX function cannot express generically; so each body is specialised to the attribute
//! values of the nodes that call it, and a model that uses one op with two attribute sets gets
//! an error rather than a wrong body. Likewise for the optional inputs (PAC `B`, DFN `Bias`):
//! a body cannot test for an absent input, so it is built for the arity the model's nodes use
//! ([`present_inputs`]), which must be the same on every node of that op.
//!
//! Every body works for any N, C, D, H, W at run time (sizes come from `Shape`, slices of padded
//! tensors use ends relative to the padded length) and, where the op allows both, for 4-D and
//! 5-D `X` (the window ops view X as 5-D internally).
//!
//! | op | module | structure |
//! |---|---|---|
//! | `SemiGlobalAggregation` | [`sga`] | 4 `Scan`s over line positions, max-combine |
//! | `LocalGuidedAggregation` | [`lga`] | masks + `Where` per tap, repeated per iteration |
//! | `PixelAdaptiveConv` | [`pac`] | Gaussian per tap × window, 1×1×1 `Conv` per tap |
//! | `DynamicLocalFilter` | [`dfn`] | window × filter per tap |
//! | `SegAwareBilateralFilter` | [`sabf`] | range × space weight per tap, normalised |
//! | `Correlation1D` | [`corr1d`] | padded Right, Slice/Mul/ReduceSum per disparity |
//! | `ConcatCostVolume` | [`ccv`] | padded Right, Slice per disparity, Concat |

mod builder;
mod ccv;
mod corr1d;
mod dfn;
mod lga;
mod pac;
mod sabf;
mod sga;

use anyhow::{bail, Result};
use dafc_ops::DafOp;
use onnx_protobuf::{FunctionProto, NodeProto};

/// The function body of `op` (specialised to its attributes and to which of its inputs are
/// `present`, one flag per schema input in order), or `None` if this op has none yet.
pub fn body(op: &DafOp, present: &[bool]) -> Result<Option<FunctionProto>> {
    let schema = op.schema();
    if present.len() != schema.inputs.len() {
        bail!(
            "{}: {} input flags for {} schema inputs",
            schema.op_type,
            present.len(),
            schema.inputs.len()
        );
    }
    for (spec, &p) in schema.inputs.iter().zip(present) {
        if !p && !spec.optional {
            bail!("{}: required input {} is absent", schema.op_type, spec.name);
        }
    }
    Ok(Some(match op {
        DafOp::SemiGlobalAggregation(_) => sga::body(op),
        DafOp::LocalGuidedAggregation(o) => lga::body(o, op),
        DafOp::PixelAdaptiveConv(o) => pac::body(o, op, present[3]),
        DafOp::DynamicLocalFilter(o) => dfn::body(o, op, present[2]),
        DafOp::SegAwareBilateralFilter(o) => sabf::body(o, op),
        DafOp::Correlation1D(o) => corr1d::body(o, op),
        DafOp::ConcatCostVolume(o) => ccv::body(o, op),
    }))
}

/// Which schema inputs the `ai.dafstereo` nodes of `op_type` in `nodes` pass (an input is
/// present if the node has it and its name is not empty). All such nodes must agree, since one
/// body serves them all; with no such node every input counts as present.
pub fn present_inputs(nodes: &[NodeProto], op_type: &str) -> Result<Vec<bool>> {
    let Some(schema) = dafc_ops::schema(op_type) else {
        bail!("{op_type} is not an {} op", dafc_ops::DOMAIN)
    };
    let mut found: Option<(Vec<bool>, &str)> = None;
    for n in nodes
        .iter()
        .filter(|n| n.domain == dafc_ops::DOMAIN && n.op_type == op_type)
    {
        let p: Vec<bool> = (0..schema.inputs.len())
            .map(|i| n.input.get(i).is_some_and(|s| !s.is_empty()))
            .collect();
        match &found {
            None => found = Some((p, &n.name)),
            Some((q, first)) if *q != p => {
                bail!("nodes {first} and {} of {op_type} pass different optional inputs ({q:?} vs {p:?}); one function body cannot serve both: export with --no-functions", n.name)
            }
            Some(_) => {}
        }
    }
    Ok(found.map_or_else(|| vec![true; schema.inputs.len()], |(p, _)| p))
}
