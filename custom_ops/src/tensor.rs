//! Minimal dense f32 tensors for the reference kernels (row-major, contiguous).

use crate::shape::fmt_shape;

/// A borrowed contiguous f32 tensor.
#[derive(Debug, Clone, Copy)]
pub struct TensorView<'a> {
    pub shape: &'a [usize],
    pub data: &'a [f32],
}

impl<'a> TensorView<'a> {
    /// # Panics
    /// If `data.len()` is not the product of `shape` (a programming error of the caller).
    pub fn new(shape: &'a [usize], data: &'a [f32]) -> Self {
        assert_eq!(
            shape.iter().product::<usize>(),
            data.len(),
            "TensorView: shape {} does not match {} values",
            fmt_shape(shape),
            data.len()
        );
        TensorView { shape, data }
    }
}

/// An owned contiguous f32 tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl Tensor {
    pub fn zeros(shape: &[usize]) -> Self {
        Tensor {
            shape: shape.to_vec(),
            data: vec![0.0; shape.iter().product()],
        }
    }

    pub fn view(&self) -> TensorView<'_> {
        TensorView {
            shape: &self.shape,
            data: &self.data,
        }
    }
}
