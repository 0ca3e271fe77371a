//! The ops of `ai.dafstereo.runtime` ([`crate::rewrite::ops::RuntimeOp`], created by the
//! load-time rewrites or `dafc optimize`) as onnxruntime custom ops.

use super::guard::guarded;
use crate::kernels::Threads;
use crate::rewrite::ops::{AttrLookup, RuntimeOp, OP_TYPES};
use crate::rewrite::RUNTIME_DOMAIN;
use ort::operator::{
    ComputeContext, Kernel, KernelContext, Operator, OperatorDomain, OperatorInput, OperatorOutput,
};
use ort::value::TensorElementType;

/// One op type; onnxruntime calls [`Operator::create_kernel`] once per node.
pub struct RuntimeOrtOp {
    pub op_type: &'static str,
    pub threads: Threads,
}

/// One node's kernel, with its attributes parsed once.
pub struct RuntimeOrtKernel {
    node: String,
    op: RuntimeOp,
    threads: Threads,
}

struct KernelInfo<'a, 'k>(&'a KernelContext<'k>);

impl AttrLookup for KernelInfo<'_, '_> {
    fn int(&self, name: &str) -> Option<i64> {
        self.0.get::<i64>(name)
    }
    fn ints(&self, name: &str) -> Option<Vec<i64>> {
        self.0.get::<Vec<i64>>(name)
    }
}

impl Operator for RuntimeOrtOp {
    type Kernel<'attr> = RuntimeOrtKernel;

    fn name(&self) -> &str {
        self.op_type
    }

    fn inputs(&self) -> impl IntoIterator<Item = OperatorInput> {
        [
            OperatorInput::required(TensorElementType::Float32),
            OperatorInput::required(TensorElementType::Float32),
            OperatorInput::optional(TensorElementType::Float32),
        ]
    }

    fn outputs(&self) -> impl IntoIterator<Item = OperatorOutput> {
        [OperatorOutput::required(TensorElementType::Float32)]
    }

    fn create_kernel<'attr>(
        &self,
        kctx: &KernelContext<'attr>,
    ) -> ort::Result<Self::Kernel<'attr>> {
        guarded(self.op_type, || {
            let node = kctx
                .node_name()
                .ok()
                .filter(|n| !n.is_empty())
                .unwrap_or_else(|| self.op_type.to_string());
            let op = RuntimeOp::parse(self.op_type, &KernelInfo(kctx))
                .map_err(|e| ort::Error::new(format!("node {node}: {e}")))?;
            Ok(RuntimeOrtKernel {
                node,
                op,
                threads: self.threads,
            })
        })
    }
}

impl RuntimeOrtKernel {
    fn compute_inner(&self, ctx: &ComputeContext) -> ort::Result<()> {
        let (node, op_type) = (&self.node, self.op.op_type());
        let fail = |what: String| ort::Error::new(format!("node {node} ({op_type}): {what}"));
        let n = ctx.num_inputs()?;
        let vx = ctx
            .input(0)?
            .ok_or_else(|| fail("input X is missing".into()))?;
        let vw = ctx
            .input(1)?
            .ok_or_else(|| fail("input W is missing".into()))?;
        let vb = if n > 2 { ctx.input(2)? } else { None };
        let f32s =
            |name: &str, e: ort::Error| fail(format!("input {name} must be a float32 tensor: {e}"));
        let (xs, x) = vx.try_extract_tensor::<f32>().map_err(|e| f32s("X", e))?;
        let (ws, w) = vw.try_extract_tensor::<f32>().map_err(|e| f32s("W", e))?;
        let bias = match &vb {
            Some(b) => Some(b.try_extract_tensor::<f32>().map_err(|e| f32s("B", e))?.1),
            None => None,
        };
        let xs: Vec<usize> = xs.iter().map(|&d| d as usize).collect();
        let ws: Vec<usize> = ws.iter().map(|&d| d as usize).collect();
        let os = self
            .op
            .output_shape(&xs, &ws)
            .map_err(|e| ort::Error::new(format!("node {node}: {e}")))?;
        let mut out = ctx
            .output(0, os)?
            .ok_or_else(|| fail("onnxruntime gave no output buffer".into()))?;
        let (_, buf) = out.try_extract_tensor_mut::<f32>()?;
        self.op
            .run((&xs, x), (&ws, w), bias, buf, self.threads)
            .map_err(|e| ort::Error::new(format!("node {node}: {e}")))
    }
}

impl Kernel for RuntimeOrtKernel {
    fn compute(&mut self, ctx: &ComputeContext) -> ort::Result<()> {
        let what = format!("node {} ({})", self.node, self.op.op_type());
        guarded(&what, || self.compute_inner(ctx))
    }
}

/// The `ai.dafstereo.runtime` domain with its ops, each kernel allowed `threads` threads.
pub fn runtime_domain(threads: Threads) -> ort::Result<OperatorDomain> {
    let mut domain = OperatorDomain::new(RUNTIME_DOMAIN)?;
    for op_type in OP_TYPES {
        domain = domain.add(RuntimeOrtOp { op_type, threads })?;
    }
    Ok(domain)
}
