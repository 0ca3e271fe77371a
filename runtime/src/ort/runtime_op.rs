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

/// No attributes: every op type parses with its defaults, which is all [`Operator::inputs`]
/// needs to know.
struct NoAttrs;

impl AttrLookup for NoAttrs {
    fn int(&self, _: &str) -> Option<i64> {
        None
    }
    fn ints(&self, _: &str) -> Option<Vec<i64>> {
        None
    }
}

impl Operator for RuntimeOrtOp {
    type Kernel<'attr> = RuntimeOrtKernel;

    fn name(&self) -> &str {
        self.op_type
    }

    fn inputs(&self) -> impl IntoIterator<Item = OperatorInput> {
        // the data inputs, W, then the optional B
        let data = match RuntimeOp::parse(self.op_type, &NoAttrs) {
            Ok(op) => op.data_inputs().len(),
            Err(_) => 1,
        };
        let f32 = TensorElementType::Float32;
        (0..=data)
            .map(move |_| OperatorInput::required(f32))
            .chain([OperatorInput::optional(f32)])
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
        let names = self.op.data_inputs();
        let k = names.len();
        let get = |i: usize, name: &str| {
            ctx.input(i)?
                .ok_or_else(|| fail(format!("input {name} is missing")))
        };
        let mut values = Vec::with_capacity(k + 1);
        for (i, name) in names.iter().chain(&["W"]).enumerate() {
            values.push(get(i, name)?);
        }
        let vb = if n > k + 1 { ctx.input(k + 1)? } else { None };
        let f32s =
            |name: &str, e: ort::Error| fail(format!("input {name} must be a float32 tensor: {e}"));
        let mut shapes = Vec::with_capacity(k + 1);
        let mut data = Vec::with_capacity(k + 1);
        for (v, name) in values.iter().zip(names.iter().chain(&["W"])) {
            let (s, d) = v.try_extract_tensor::<f32>().map_err(|e| f32s(name, e))?;
            shapes.push(s.iter().map(|&d| d as usize).collect::<Vec<usize>>());
            data.push(d);
        }
        let bias = match &vb {
            Some(b) => Some(b.try_extract_tensor::<f32>().map_err(|e| f32s("B", e))?.1),
            None => None,
        };
        let xs: Vec<&[usize]> = shapes[..k].iter().map(Vec::as_slice).collect();
        let ws = &shapes[k];
        let os = self
            .op
            .output_shape(&xs, ws)
            .map_err(|e| ort::Error::new(format!("node {node}: {e}")))?;
        let mut out = ctx
            .output(0, os)?
            .ok_or_else(|| fail("onnxruntime gave no output buffer".into()))?;
        let (_, buf) = out.try_extract_tensor_mut::<f32>()?;
        let x: Vec<(&[usize], &[f32])> =
            xs.iter().copied().zip(data[..k].iter().copied()).collect();
        self.op
            .run(&x, (ws, data[k]), bias, buf, self.threads)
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
