//! The inference-stage face of [`DafTractOp`]: type and shape rules for tract's solver, then
//! wiring of the typed op. (An own `Expansion` rather than `inference_wrap`, so that the rules
//! can capture the op and use `given_all` with the solver's lifetimes.)

use super::op::DafTractOp;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::internal::*;

#[derive(Debug, Clone)]
pub struct DafInference(pub DafTractOp);

impl Expansion for DafInference {
    fn name(&self) -> StaticName {
        self.0.op.op_type().into()
    }

    fn rules<'r, 'p: 'r, 's: 'r>(
        &'s self,
        s: &mut Solver<'r>,
        inputs: &'p [TensorProxy],
        outputs: &'p [TensorProxy],
    ) -> InferenceResult {
        let names = self.0.wired_names();
        if inputs.len() != names.len() {
            bail!(
                "node {} ({}): got {} inputs, expected {} ({})",
                self.0.node,
                self.0.op.op_type(),
                inputs.len(),
                names.len(),
                names.join(", ")
            );
        }
        check_output_arity(outputs, 1)?;
        for i in inputs {
            s.equals(&i.datum_type, f32::datum_type())?;
        }
        s.equals(&outputs[0].datum_type, f32::datum_type())?;
        // Once every input rank and dim is known (dims may be symbols), the contract gives the
        // output shape, or an error naming the node and the input.
        s.given_all(
            inputs.iter().map(|i| &i.shape),
            move |s, shapes: Vec<TVec<TDim>>| {
                let shapes: Vec<Vec<TDim>> = shapes.into_iter().map(|d| d.to_vec()).collect();
                let out = self.0.output_shape(&shapes)?;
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
