//! The seven ops as `ort::operator::Operator`s in the `ai.dafstereo` domain. Shared by the
//! Rust adapter (`SessionBuilder::with_operators`) and by `libdafc_ort.so`.

use super::attrs::KernelAttrs;
use super::guard::guarded;
use super::kernel::DafOrtKernel;
use crate::kernels::Threads;
use dafc_ops::{shape::fmt_shape, DafOp, Dim, OpSchema, DOMAIN};
use ort::operator::{KernelContext, Operator, OperatorDomain, OperatorInput, OperatorOutput};
use ort::value::{TensorElementType, ValueType};

/// One op type; ORT calls [`Operator::create_kernel`] once per node.
pub struct DafOrtOp {
    pub schema: &'static OpSchema,
    pub threads: Threads,
}

impl DafOrtOp {
    fn create(&self, kctx: &KernelContext<'_>) -> ort::Result<DafOrtKernel> {
        let node = kctx.node_name().unwrap_or_default();
        let node = if node.is_empty() {
            self.schema.op_type.to_string()
        } else {
            node
        };
        let op = DafOp::from_attributes(self.schema.op_type, &KernelAttrs(kctx))
            .map_err(|e| ort::Error::new(format!("node {node}: {e}")))?;
        check_static_shapes(&node, &op, kctx)?;
        Ok(DafOrtKernel {
            node,
            op,
            threads: self.threads,
        })
    }
}

/// Shapes known when the session is built are checked then, so that a bad graph fails at load
/// with the node and input named (unknown dims become symbols and are checked at run time).
fn check_static_shapes(node: &str, op: &DafOp, kctx: &KernelContext<'_>) -> ort::Result<()> {
    let Ok(outlets) = kctx.inputs() else {
        return Ok(());
    };
    let n = op.schema().inputs.len();
    let mut shapes: Vec<Option<Vec<Dim>>> = vec![None; n];
    for (i, o) in outlets.iter().enumerate().take(n) {
        // An empty name is an absent optional input.
        if o.name().is_empty() {
            continue;
        }
        let ValueType::Tensor {
            shape,
            dimension_symbols,
            ..
        } = o.dtype()
        else {
            return Ok(());
        };
        // ORT reports an input whose shape it does not know (not even the rank) as rank 0.
        // None of our inputs is a scalar, so this means "unknown": leave every check to run
        // time rather than call a present input missing.
        if shape.is_empty() {
            return Ok(());
        }
        let dims = shape
            .iter()
            .enumerate()
            .map(|(k, &d)| {
                if d >= 0 {
                    Dim::Known(d as usize)
                } else {
                    let s = dimension_symbols.get(k).cloned().unwrap_or_default();
                    Dim::Symbol(if s.is_empty() { "?".into() } else { s })
                }
            })
            .collect();
        shapes[i] = Some(dims);
    }
    let refs: Vec<Option<&[Dim]>> = shapes.iter().map(|s| s.as_deref()).collect();
    op.infer_shape(&refs).map(|_| ()).map_err(|e| {
        let got: Vec<String> = refs
            .iter()
            .map(|s| s.map_or("-".to_string(), fmt_shape))
            .collect();
        ort::Error::new(format!(
            "node {node}: {e} (input shapes {})",
            got.join(", ")
        ))
    })
}

impl Operator for DafOrtOp {
    type Kernel<'attr> = DafOrtKernel;

    fn name(&self) -> &str {
        self.schema.op_type
    }

    fn inputs(&self) -> impl IntoIterator<Item = OperatorInput> {
        self.schema.inputs.iter().map(|i| {
            if i.optional {
                OperatorInput::optional(TensorElementType::Float32)
            } else {
                OperatorInput::required(TensorElementType::Float32)
            }
        })
    }

    fn outputs(&self) -> impl IntoIterator<Item = OperatorOutput> {
        [OperatorOutput::required(TensorElementType::Float32)]
    }

    fn create_kernel<'attr>(
        &self,
        kctx: &KernelContext<'attr>,
    ) -> ort::Result<Self::Kernel<'attr>> {
        guarded(self.schema.op_type, || self.create(kctx))
    }
}

/// The `ai.dafstereo` domain with all seven ops, each kernel allowed `threads` threads.
pub fn operator_domain(threads: Threads) -> ort::Result<OperatorDomain> {
    let mut domain = OperatorDomain::new(DOMAIN)?;
    for schema in dafc_ops::schemas() {
        domain = domain.add(DafOrtOp { schema, threads })?;
    }
    Ok(domain)
}
