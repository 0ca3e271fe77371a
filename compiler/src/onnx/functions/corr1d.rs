//! `Correlation1D` body: `Y[:, d] = Σ_c Left · Right shifted right by d` (zero where x < d).
//!
//! Right is zero-padded on the left of W by D−1 once; the shift by d is then a constant Slice of
//! the padded tensor (start D−1−d, end −d), so no run-time size is needed and x < d reads the
//! padding. One Mul + ReduceSum per disparity, one Concat.

use super::builder::{Builder, END};
use dafc_ops::ops::corr1d::Correlation1D;
use onnx_protobuf::FunctionProto;

pub fn body(op: &Correlation1D, dafop: &dafc_ops::DafOp) -> FunctionProto {
    let d = op.max_disparity as i64;
    let mut b = Builder::new();
    let pads = b.const_i64s(&[0, 0, 0, d - 1, 0, 0, 0, 0]);
    let rp = b.op("Pad", &["Right", &pads], vec![]);
    let mut planes = Vec::with_capacity(op.max_disparity);
    for di in 0..d {
        let rs = b.slice(&rp, &[d - 1 - di], &[if di > 0 { -di } else { END }], &[3]);
        let prod = b.mul("Left", &rs);
        planes.push(b.reduce_sum(&prod, &[1]));
    }
    let refs: Vec<&str> = planes.iter().map(String::as_str).collect();
    b.op_to(
        "Concat",
        &refs,
        "Y",
        vec![crate::onnx::proto::attr_int("axis", 1)],
    );
    b.function(
        dafop,
        &format!("Correlation1D body specialised to max_disparity = {d}"),
    )
}
