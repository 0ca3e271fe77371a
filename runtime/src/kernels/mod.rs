//! The optimized kernels, one file per op, behind one entry point: [`run`] / [`run_into`].
//!
//! Shapes are validated with the op contract ([`dafc_ops::DafOp::infer_shape`]) before any kernel
//! runs, so a kernel may index without re-checking.

use dafc_ops::{DafOp, OpError, Tensor, TensorView};

/// How many threads a kernel may use. `Threads::default()` is the number of available cores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Threads(pub usize);

impl Default for Threads {
    fn default() -> Self {
        Threads(std::thread::available_parallelism().map_or(1, |n| n.get()))
    }
}

/// Validate `inputs` against `op`, allocate the output and run the kernel.
pub fn run(op: &DafOp, inputs: &[Option<TensorView>], threads: Threads) -> Result<Tensor, OpError> {
    let shapes: Vec<Option<&[usize]>> = inputs.iter().map(|t| t.map(|t| t.shape)).collect();
    let shape = op.infer_shape(&shapes)?;
    let mut out = Tensor::zeros(&shape);
    run_into(op, inputs, &mut out.data, threads)?;
    Ok(out)
}

/// Validate `inputs` against `op` and run the kernel into `out` (which must have the output size).
pub fn run_into(op: &DafOp, inputs: &[Option<TensorView>], out: &mut [f32], threads: Threads) -> Result<(), OpError> {
    let _ = threads;
    // Until the optimized kernels land (issue 6), every op runs its reference kernel.
    let y = op.reference(inputs)?;
    out.copy_from_slice(&y.data);
    Ok(())
}
