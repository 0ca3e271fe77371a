//! The per-node onnxruntime kernel: inputs to [`dafc_ops::TensorView`]s, the contract's shape
//! check, then [`crate::kernels::run_into`] straight into ORT's output buffer.

use super::guard::guarded;
use crate::kernels::{self, Threads};
use dafc_ops::{DafOp, TensorView};
use ort::operator::{ComputeContext, Kernel};

/// One node's kernel, with its attributes parsed once in `create_kernel`.
pub struct DafOrtKernel {
    pub node: String,
    pub op: DafOp,
    pub threads: Threads,
}

impl DafOrtKernel {
    fn compute_inner(&self, ctx: &ComputeContext) -> ort::Result<()> {
        let schema = self.op.schema();
        let n = ctx.num_inputs()?;
        let mut values = Vec::with_capacity(schema.inputs.len());
        for i in 0..schema.inputs.len() {
            // Past the node's input count, or a null value: an absent optional input.
            values.push(if i < n { ctx.input(i)? } else { None });
        }
        let mut views: Vec<Option<TensorView>> = Vec::with_capacity(values.len());
        let mut shapes: Vec<Vec<usize>> = Vec::with_capacity(values.len());
        for (v, spec) in values.iter().zip(schema.inputs) {
            let Some(v) = v else {
                shapes.push(vec![]);
                continue;
            };
            let (shape, _) = v.try_extract_tensor::<f32>().map_err(|e| {
                ort::Error::new(format!(
                    "node {} ({}): input {} must be a float32 tensor: {e}",
                    self.node, schema.op_type, spec.name
                ))
            })?;
            shapes.push(shape.iter().map(|&d| d as usize).collect());
        }
        for ((v, spec), shape) in values.iter().zip(schema.inputs).zip(&shapes) {
            views.push(match v {
                None => None,
                Some(v) => {
                    let (_, data) = v.try_extract_tensor::<f32>().map_err(|e| {
                        ort::Error::new(format!(
                            "node {} ({}): input {}: {e}",
                            self.node, schema.op_type, spec.name
                        ))
                    })?;
                    Some(TensorView { shape, data })
                }
            });
        }
        let in_shapes: Vec<Option<&[usize]>> = views.iter().map(|v| v.map(|v| v.shape)).collect();
        let out_shape = self
            .op
            .infer_shape(&in_shapes)
            .map_err(|e| ort::Error::new(format!("node {}: {e}", self.node)))?;
        let mut out = ctx.output(0, out_shape.clone())?.ok_or_else(|| {
            ort::Error::new(format!(
                "node {} ({}): onnxruntime gave no output buffer",
                self.node, schema.op_type
            ))
        })?;
        let (_, buf) = out.try_extract_tensor_mut::<f32>()?;
        kernels::run_into(&self.op, &views, buf, self.threads)
            .map_err(|e| ort::Error::new(format!("node {}: {e}", self.node)))
    }
}

impl Kernel for DafOrtKernel {
    fn compute(&mut self, ctx: &ComputeContext) -> ort::Result<()> {
        let what = format!("node {} ({})", self.node, self.op.op_type());
        guarded(&what, || self.compute_inner(ctx))
    }
}
