//! The ops of `ai.dafstereo.runtime` ([`crate::rewrite::ops::RuntimeOp`], created by the
//! load-time rewrites) as tract ops: inference rules, the typed op, evaluation.

use super::op::panic_text;
use crate::kernels::Threads;
use crate::rewrite::ops::{AttrLookup, RuntimeOp};
use crate::rewrite::RUNTIME_DOMAIN;
use std::panic::{catch_unwind, AssertUnwindSafe};
use tract_onnx::model::ParsingContext;
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::NodeProto;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::internal::*;

/// One rewritten node: its data inputs ([`RuntimeOp::data_inputs`]: `X`, or `X0`, `X1`),
/// `W` and optionally `B`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RuntimeTractOp {
    /// The ONNX node name, for error messages.
    pub node: String,
    pub op: RuntimeOp,
    pub threads: Threads,
}

struct ProtoAttrs<'a>(&'a NodeProto);

impl AttrLookup for ProtoAttrs<'_> {
    fn int(&self, name: &str) -> Option<i64> {
        let a = self.0.attribute.iter().find(|a| a.name == name)?;
        (a.r#type() == AttributeType::Int).then_some(a.i)
    }
    fn ints(&self, name: &str) -> Option<Vec<i64>> {
        let a = self.0.attribute.iter().find(|a| a.name == name)?;
        (a.r#type() == AttributeType::Ints).then(|| a.ints.clone())
    }
}

/// Parse a node of the runtime domain (the rewrites make them; a file may hold them too).
pub(crate) fn build(
    _ctx: &ParsingContext,
    node: &NodeProto,
) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    let label = if node.name.is_empty() {
        node.output.first().cloned().unwrap_or_default()
    } else {
        node.name.clone()
    };
    ensure!(
        node.domain == RUNTIME_DOMAIN,
        "node {label}: op {} is registered for domain {RUNTIME_DOMAIN}, but the node is in domain '{}'",
        node.op_type,
        node.domain
    );
    let op = RuntimeOp::parse(&node.op_type, &ProtoAttrs(node))
        .map_err(|e| format_err!("node {label}: {e}"))?;
    let data = op.data_inputs();
    ensure!(
        (data.len() + 1..=data.len() + 2).contains(&node.input.len())
            && node.input.iter().all(|i| !i.is_empty()),
        "node {label} ({}): takes inputs {}, W and optionally B, got {}",
        node.op_type,
        data.join(", "),
        node.input.len()
    );
    let op = RuntimeTractOp {
        node: label,
        op,
        threads: Threads::default(),
    };
    Ok((expand(RuntimeInference(op)), vec![]))
}

impl RuntimeTractOp {
    /// The output shape from the data inputs' shapes `xs` (which may have symbolic dims) and
    /// `W`'s (which must be concrete).
    fn output_shape(&self, xs: &[&[TDim]], w: &[TDim]) -> TractResult<TVec<TDim>> {
        let (node, op_type) = (&self.node, self.op.op_type());
        let x = xs.first().copied().unwrap_or_default();
        let w: Vec<usize> = w
            .iter()
            .map(|d| d.to_i64().ok().and_then(|v| usize::try_from(v).ok()))
            .collect::<Option<_>>()
            .ok_or_else(|| {
                format_err!("node {node} ({op_type}): input W must have a known shape, found {w:?}")
            })?;
        let rank = self.op.rank();
        ensure!(
            x.len() == rank,
            "node {node} ({op_type}): input {} must have rank {rank}, found {x:?}",
            self.op.data_inputs()[0]
        );
        // Check everything that does not depend on the symbols with a stand-in of 1 for them.
        let probes: Vec<Vec<usize>> = xs
            .iter()
            .map(|x| {
                x.iter()
                    .map(|d| d.to_i64().map_or(1, |v| v as usize))
                    .collect()
            })
            .collect();
        let probes: Vec<&[usize]> = probes.iter().map(Vec::as_slice).collect();
        let out = self
            .op
            .output_shape(&probes, &w)
            .map_err(|e| format_err!("node {node}: {e}"))?;
        let spatial = |i: usize| -> TDim {
            match self.op.axes(&w[2..]) {
                None => x[2 + i].clone(),
                Some(axes) => {
                    let a = axes[i];
                    (x[2 + i].clone() - 1) * a.stride as i64 + (a.kernel + a.output_padding) as i64
                        - (a.pad_begin + a.pad_end) as i64
                }
            }
        };
        let mut shape = tvec![x[0].clone(), out[1].to_dim()];
        shape.extend((0..rank - 2).map(spatial));
        Ok(shape)
    }
}

impl Op for RuntimeTractOp {
    fn name(&self) -> StaticName {
        self.op.op_type().into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!("{:?}", self.op)])
    }

    op_as_typed_op!();
}

impl EvalOp for RuntimeTractOp {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let (node, op_type) = (&self.node, self.op.op_type());
        let k = self.op.data_inputs().len();
        let names: Vec<&str> = self
            .op
            .data_inputs()
            .iter()
            .copied()
            .chain(["W", "B"])
            .collect();
        let mut plain = Vec::with_capacity(inputs.len());
        for t in &inputs {
            plain.push(t.try_as_plain_ram()?);
        }
        let mut data = Vec::with_capacity(inputs.len());
        for (p, name) in plain.iter().zip(names) {
            data.push(p.as_slice::<f32>().map_err(|_| {
                format_err!("node {node} ({op_type}): input {name} must be float32")
            })?);
        }
        let xs: Vec<&[usize]> = inputs[..k].iter().map(|t| t.shape()).collect();
        let ws = inputs[k].shape();
        let out_shape = self
            .op
            .output_shape(&xs, ws)
            .map_err(|e| format_err!("node {node}: {e}"))?;
        let x: Vec<(&[usize], &[f32])> =
            xs.iter().copied().zip(data[..k].iter().copied()).collect();
        // SAFETY: the kernels write every element of `out` (their contract) before anyone
        // reads it; on an error the tensor is dropped unread.
        let mut out = unsafe { Tensor::uninitialized::<f32>(&out_shape)? };
        let result = catch_unwind(AssertUnwindSafe(|| -> TractResult<()> {
            let mut o = out.try_as_plain_ram_mut()?;
            self.op
                .run(
                    &x,
                    (ws, data[k]),
                    data.get(k + 1).copied(),
                    o.as_slice_mut::<f32>()?,
                    self.threads,
                )
                .map_err(|e| format_err!("node {node}: {e}"))
        }));
        match result {
            Ok(r) => r?,
            Err(p) => bail!(
                "node {node} ({op_type}): kernel panicked: {}",
                panic_text(&p)
            ),
        }
        Ok(tvec!(out.into_tvalue()))
    }
}

impl TypedOp for RuntimeTractOp {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        for f in inputs {
            ensure!(
                f.datum_type == f32::datum_type(),
                "node {} ({}): inputs must be float32, found {:?}",
                self.node,
                self.op.op_type(),
                f.datum_type
            );
        }
        let k = self.op.data_inputs().len();
        ensure!(
            inputs.len() > k,
            "node {} ({}): takes {} data inputs and W, got {} inputs",
            self.node,
            self.op.op_type(),
            k,
            inputs.len()
        );
        let xs: Vec<&[TDim]> = inputs[..k].iter().map(|f| f.shape.dims()).collect();
        let shape = self.output_shape(&xs, inputs[k].shape.dims())?;
        Ok(tvec!(f32::fact(shape)))
    }
}

/// The inference-stage face of [`RuntimeTractOp`].
#[derive(Debug, Clone)]
struct RuntimeInference(RuntimeTractOp);

impl Expansion for RuntimeInference {
    fn name(&self) -> StaticName {
        self.0.op.op_type().into()
    }

    fn rules<'r, 'p: 'r, 's: 'r>(
        &'s self,
        s: &mut Solver<'r>,
        inputs: &'p [TensorProxy],
        outputs: &'p [TensorProxy],
    ) -> InferenceResult {
        check_output_arity(outputs, 1)?;
        for i in inputs {
            s.equals(&i.datum_type, f32::datum_type())?;
        }
        s.equals(&outputs[0].datum_type, f32::datum_type())?;
        // the data inputs, then W
        let k = self.0.op.data_inputs().len();
        ensure!(
            inputs.len() > k,
            "node {} ({}): takes {} data inputs and W, got {} inputs",
            self.0.node,
            self.0.op.op_type(),
            k,
            inputs.len()
        );
        s.given_all(
            inputs[..=k].iter().map(|i| &i.shape),
            move |s, shapes: Vec<TVec<TDim>>| {
                let xs: Vec<&[TDim]> = shapes[..k].iter().map(|x| &x[..]).collect();
                let out = self.0.output_shape(&xs, &shapes[k])?;
                s.equals(&outputs[0].shape, ShapeFactoid::from(out.to_vec()))
            },
        )
    }

    fn wire(
        &self,
        prefix: &str,
        model: &mut TypedModel,
        inputs: &[OutletId],
    ) -> TractResult<TVec<OutletId>> {
        model.wire_node(prefix, self.0.clone(), inputs)
    }
}
