//! The typed tract op that runs one of our kernels: shapes from the op contract, evaluation
//! through [`crate::kernels::run_into`].

use super::dim::{self, TractDim};
use crate::kernels::{self, Threads};
use dafc_ops::{DafOp, TensorView};
use std::panic::{catch_unwind, AssertUnwindSafe};
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::internal::*;

/// One `ai.dafstereo` node in a tract model.
#[derive(Debug, Clone, PartialEq)]
pub struct DafTractOp {
    /// The ONNX node name, for error messages.
    pub node: String,
    pub op: DafOp,
    /// Per schema input: does the node carry it? tract wires only the present inputs, so an
    /// absent optional input (PAC `B`, DFN `Bias`) must be put back in its slot by position.
    pub present: Vec<bool>,
    /// Threads the kernel may use; [`crate::Session`] sets it after optimisation.
    pub threads: Threads,
}

// `Op` needs `Eq`; the f32 attributes are never NaN (the contract rejects them).
impl Eq for DafTractOp {}

impl DafTractOp {
    /// The schema names of the inputs that are wired, in wiring order.
    pub fn wired_names(&self) -> Vec<&'static str> {
        self.op
            .schema()
            .inputs
            .iter()
            .zip(&self.present)
            .filter(|(_, p)| **p)
            .map(|(spec, _)| spec.name)
            .collect()
    }

    /// Put wired values back into schema slots (`None` where an optional input is absent).
    pub fn slots<T: Clone>(&self, wired: &[T]) -> TractResult<Vec<Option<T>>> {
        let names = self.wired_names();
        ensure!(
            wired.len() == names.len(),
            "node {} ({}): got {} inputs, expected {} ({})",
            self.node,
            self.op.op_type(),
            wired.len(),
            names.len(),
            names.join(", ")
        );
        let mut it = wired.iter();
        Ok(self
            .present
            .iter()
            .map(|p| if *p { it.next().cloned() } else { None })
            .collect())
    }

    /// The output shape for input shapes in wiring order, symbolic dimensions allowed.
    pub fn output_shape(&self, wired: &[Vec<TDim>]) -> TractResult<TVec<TDim>> {
        let dims: Vec<Vec<TractDim>> = wired.iter().map(|d| dim::wrap(d)).collect();
        let refs: Vec<&[TractDim]> = dims.iter().map(|d| d.as_slice()).collect();
        let slots = self.slots(&refs)?;
        let out = self
            .op
            .infer_shape(&slots)
            .map_err(|e| format_err!("node {}: {e}", self.node))?;
        Ok(dim::unwrap(out).into())
    }
}

impl Op for DafTractOp {
    fn name(&self) -> StaticName {
        self.op.op_type().into()
    }

    fn info(&self) -> TractResult<Vec<String>> {
        Ok(vec![format!("{:?}", self.op)])
    }

    op_as_typed_op!();
}

impl EvalOp for DafTractOp {
    op_out_of_plan!();

    fn eval(&self, _ctx: &EvalContext, inputs: TVec<TValue>) -> TractResult<TVec<TValue>> {
        let names = self.wired_names();
        let mut views = Vec::with_capacity(inputs.len());
        for (t, name) in inputs
            .iter()
            .zip(names.iter().chain(std::iter::repeat(&"?")))
        {
            let data = t.try_as_plain_ram()?.as_slice::<f32>().map_err(|_| {
                format_err!(
                    "node {} ({}): input {name} must be float32, found {:?}",
                    self.node,
                    self.op.op_type(),
                    t.datum_type()
                )
            })?;
            views.push(TensorView {
                shape: t.shape(),
                data,
            });
        }
        let slots = self.slots(&views)?;
        let shapes: Vec<Option<&[usize]>> = slots.iter().map(|v| v.map(|v| v.shape)).collect();
        let out_shape = self
            .op
            .infer_shape(&shapes)
            .map_err(|e| format_err!("node {}: {e}", self.node))?;
        // 64-byte aligned, as onnxruntime allocates: kernels write whole cache lines with
        // streaming stores there (tract's default is the vector width, 32 bytes on AVX2).
        let mut out = Tensor::zero_aligned::<f32>(&out_shape, 64)?;
        {
            let mut plain = out.try_as_plain_ram_mut()?;
            let buf = plain.as_slice_mut::<f32>()?;
            // A kernel panic is a bug, but it must surface as this node's error, not tear down
            // the caller.
            match catch_unwind(AssertUnwindSafe(|| {
                kernels::run_into(&self.op, &slots, buf, self.threads)
            })) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => bail!("node {}: {e}", self.node),
                Err(p) => bail!(
                    "node {} ({}): kernel panicked: {}",
                    self.node,
                    self.op.op_type(),
                    panic_text(&p)
                ),
            }
        }
        Ok(tvec!(out.into_tvalue()))
    }
}

impl TypedOp for DafTractOp {
    as_op!();

    fn output_facts(&self, inputs: &[&TypedFact]) -> TractResult<TVec<TypedFact>> {
        for (f, name) in inputs.iter().zip(self.wired_names()) {
            ensure!(
                f.datum_type == f32::datum_type(),
                "node {} ({}): input {name} must be float32, found {:?}",
                self.node,
                self.op.op_type(),
                f.datum_type
            );
        }
        let dims: Vec<Vec<TDim>> = inputs.iter().map(|f| f.shape.dims().to_vec()).collect();
        let shape = self.output_shape(&dims)?;
        Ok(tvec!(TypedFact::dt_shape(
            f32::datum_type(),
            ShapeFact::from_dims(shape)
        )))
    }
}

/// The message of a caught panic.
pub(crate) fn panic_text(p: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "(no message)".to_string()
    }
}
