//! The optimized kernels, one module per op (a file, or a folder of parts), behind one entry
//! point: [`run`] / [`run_into`].
//!
//! Shapes are validated with the op contract ([`dafc_ops::DafOp::infer_shape`]) before any kernel
//! runs, so a kernel may index without re-checking. Kernels take plain slices, shapes and
//! attribute values (no runtime types), parallelise with [`Threads`] and pick an AVX2+FMA or a
//! portable scalar inner loop at run time ([`simd`]).
//!
//! | op | kernel | bit-exact with the reference kernel? |
//! |---|---|---|
//! | `SemiGlobalAggregation` | [`sga`] | yes (same order, separate mul and add) |
//! | `LocalGuidedAggregation` | [`lga`] | yes (same order, separate mul and add) |
//! | `PixelAdaptiveConv` | [`pac`] | no: per-tap FMA GEMMs; the Gaussian kernel itself is bit-exact |
//! | `DynamicLocalFilter` | [`dfn`] | no: FMA, same tap order |
//! | `SegAwareBilateralFilter` | [`sabf`] | no: normalised weights (bit-exact) applied with FMA |
//! | `Correlation1D` | [`corr1d`] | no: FMA, same channel order |
//! | `ConcatCostVolume` | [`ccv`] | yes (data movement) |
//! | ONNX `Conv` 3×3×3, stride 1, pad 1 (not an `ai.dafstereo` op; called directly) | [`winograd`] | no: Winograd F(2×2×2, 3×3×3), FMA GEMM |
//! | ONNX `Conv` 3×3 (2-D), stride 1, pad 1, dilation 1 (likewise) | [`winograd`] | no: Winograd F(2×2, 3×3), FMA GEMM |

// Off x86_64 the SIMD branches are compiled out, which leaves their bookkeeping (`let mut`
// chunk starts, the `avx` flags, the detection import) unused there; that is expected.
#![cfg_attr(
    not(target_arch = "x86_64"),
    allow(unused_mut, unused_variables, unused_imports, dead_code)
)]

mod cache;
pub mod ccv;
pub mod corr1d;
pub mod deconv;
pub mod dfn;
mod distance;
mod kept;
pub mod lga;
mod local_filter;
pub mod pac;
mod pool;
pub mod sabf;
pub mod sga;
pub mod simd;
pub mod winograd;

use dafc_ops::{DafOp, OpError, Tensor, TensorView};

/// How many threads a kernel may use. `Threads::default()` is the number of available cores;
/// `Threads(1)` runs on the calling thread; `Threads(0)` is the same as the default.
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
/// Every element of `out` is written; its previous content does not matter.
pub fn run_into(
    op: &DafOp,
    inputs: &[Option<TensorView>],
    out: &mut [f32],
    threads: Threads,
) -> Result<(), OpError> {
    let shapes: Vec<Option<&[usize]>> = inputs.iter().map(|t| t.map(|t| t.shape)).collect();
    let shape = op.infer_shape(&shapes)?;
    let size: usize = shape.iter().product();
    if out.len() != size {
        return Err(OpError::Input {
            op: op.op_type(),
            input: "(output)",
            problem: format!(
                "buffer has {} elements, the output {shape:?} needs {size}",
                out.len()
            ),
        });
    }
    let get = |i: usize| inputs.get(i).copied().flatten();
    let req = |i: usize| get(i).expect("infer_shape checked the arity");
    match op {
        DafOp::SemiGlobalAggregation(_) => {
            let x = req(0);
            sga::run(
                x.shape,
                x.data,
                [req(1).data, req(2).data, req(3).data, req(4).data],
                out,
                threads,
            );
        }
        DafOp::LocalGuidedAggregation(a) => {
            let x = req(0);
            lga::run(
                x.shape,
                x.data,
                req(1).data,
                a.radius,
                a.iterations,
                out,
                threads,
            );
        }
        DafOp::PixelAdaptiveConv(a) => {
            let (x, g, w) = (req(0), req(1), req(2));
            let p = pac::Params {
                kernel_size: a.kernel_size,
                dilation: a.dilation,
            };
            pac::run(
                x.shape,
                x.data,
                g.shape,
                g.data,
                w.shape,
                w.data,
                get(3).map(|b| b.data),
                p,
                out,
                threads,
            );
        }
        DafOp::DynamicLocalFilter(a) => {
            let x = req(0);
            dfn::run(
                x.shape,
                x.data,
                req(1).data,
                get(2).map(|b| b.data),
                a.kernel_size,
                a.dilation,
                out,
                threads,
            );
        }
        DafOp::SegAwareBilateralFilter(a) => {
            let (x, e) = (req(0), req(1));
            let p = sabf::Params {
                radius: a.radius(),
                dilation: a.dilation,
                spatial: a.spatial_weights(),
                sigma_r_squared: a.sigma_r_squared(),
            };
            sabf::run(x.shape, x.data, e.shape, e.data, &p, out, threads);
        }
        DafOp::Correlation1D(a) => {
            let l = req(0);
            corr1d::run(l.shape, l.data, req(1).data, a.max_disparity, out, threads);
        }
        DafOp::ConcatCostVolume(a) => {
            let l = req(0);
            ccv::run(
                l.shape,
                l.data,
                req(1).data,
                a.max_disparity,
                a.mask_left,
                out,
                threads,
            );
        }
    }
    Ok(())
}
