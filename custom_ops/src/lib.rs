//! # The `ai.dafstereo` op contract
//!
//! This crate is what the compiler (which writes these nodes into `.onnx` files) and the runtime
//! (which executes them under tract and onnxruntime) agree on. For each of the seven custom ops
//! it holds:
//!
//! - its **schema** ([`OpSchema`]): op_type, domain [`DOMAIN`] version [`VERSION`], the named
//!   inputs in order (optional ones marked), the attributes with their types and defaults, and a
//!   doc text with the math;
//! - the **validation** of attributes and input shapes, with errors ([`OpError`]) that name the op,
//!   the input or attribute, what was expected and what was found;
//! - **output shape inference**, generic over the dimension type ([`DimLike`]) so that runtimes can
//!   infer with symbolic H and W;
//! - a **reference kernel** in f32: plain loops that follow `spec/ops.md` Part 2 line by line.
//!   They are the oracle for every optimized kernel and are deliberately not fast.
//!
//! | op | module |
//! |---|---|
//! | `SemiGlobalAggregation` | [`ops::sga`] |
//! | `LocalGuidedAggregation` | [`ops::lga`] |
//! | `PixelAdaptiveConv` | [`ops::pac`] |
//! | `DynamicLocalFilter` | [`ops::dfn`] |
//! | `SegAwareBilateralFilter` | [`ops::sabf`] |
//! | `Correlation1D` | [`ops::corr1d`] |
//! | `ConcatCostVolume` | [`ops::ccv`] |
//!
//! ```
//! use dafc_ops::{DafOp, AttrMap, TensorView};
//! // A 1-D correlation with 2 disparities of a 1×1×1×3 pair.
//! let op = DafOp::from_attributes("Correlation1D", &AttrMap::new().int("max_disparity", 2)).unwrap();
//! let l = [1.0, 2.0, 3.0];
//! let r = [4.0, 5.0, 6.0];
//! let y = op.reference(&[Some(TensorView::new(&[1, 1, 1, 3], &l)), Some(TensorView::new(&[1, 1, 1, 3], &r))]).unwrap();
//! assert_eq!(y.shape, vec![1, 2, 1, 3]);
//! // d = 0: L·R at the same x; d = 1: L(x)·R(x-1), zero where x < 1.
//! assert_eq!(y.data, vec![4.0, 10.0, 18.0, 0.0, 8.0, 15.0]);
//! ```

pub mod attrs;
pub mod error;
pub mod op;
pub mod ops;
pub mod schema;
pub mod shape;
pub mod tensor;
mod window;

pub use attrs::{AttrMap, AttrSource, AttrValue};
pub use error::OpError;
pub use op::DafOp;
pub use schema::{AttrKind, AttrSpec, InputSpec, OpSchema};
pub use shape::{Dim, DimLike};
pub use tensor::{Tensor, TensorView};

/// The ONNX domain of every dafc op.
pub const DOMAIN: &str = "ai.dafstereo";
/// The opset version of [`DOMAIN`] this crate implements.
pub const VERSION: i64 = 1;

/// The schemas of all seven ops, in the order of `spec/ops.md` Part 1.
pub fn schemas() -> [&'static OpSchema; 7] {
    [
        &ops::sga::SCHEMA,
        &ops::lga::SCHEMA,
        &ops::pac::SCHEMA,
        &ops::dfn::SCHEMA,
        &ops::sabf::SCHEMA,
        &ops::corr1d::SCHEMA,
        &ops::ccv::SCHEMA,
    ]
}

/// The schema of `op_type`, if it is one of ours.
pub fn schema(op_type: &str) -> Option<&'static OpSchema> {
    schemas().into_iter().find(|s| s.op_type == op_type)
}
