//! `ConcatCostVolume` body: `Y[:, :C, d] = Left` (zeroed for x < d when `mask_left`),
//! `Y[:, C:, d] = Right shifted right by d` (zero for x < d).
//!
//! As in the correlation body, the shift is a constant Slice of Right zero-padded on the left by
//! D−1. The left-half mask is a ones row of length W (from Shape) padded the same way, so it is
//! 0 exactly where the shifted Right reads padding; `Where` (not a multiply) keeps an infinite
//! Left from turning into NaN.

use super::builder::{Builder, END};
use crate::onnx::proto;
use dafc_ops::ops::ccv::ConcatCostVolume;
use onnx_protobuf::tensor_proto::DataType;
use onnx_protobuf::FunctionProto;

pub fn body(op: &ConcatCostVolume, dafop: &dafc_ops::DafOp) -> FunctionProto {
    let d = op.max_disparity as i64;
    let mut b = Builder::new();
    let lu = b.unsqueeze("Left", &[2]); // [N,C,1,H,W]
    let ru = b.unsqueeze("Right", &[2]);
    let pads = b.const_i64s(&[0, 0, 0, 0, d - 1, 0, 0, 0, 0, 0]);
    let rp = b.op("Pad", &[&ru, &pads], vec![]);
    let shift = |b: &mut Builder, x: &str, di: i64, axis: i64| {
        b.slice(x, &[d - 1 - di], &[if di > 0 { -di } else { END }], &[axis])
    };
    let mask = if op.mask_left {
        let w = b.shape("Left", -1, None);
        let one = proto::tensor_f32("", &[1], &[1.0]);
        let ones = b.op(
            "ConstantOfShape",
            &[&w],
            vec![proto::attr_tensor("value", one)],
        );
        let mpads = b.const_i64s(&[d - 1, 0]);
        let mp = b.op("Pad", &[&ones, &mpads], vec![]);
        Some(b.op(
            "Cast",
            &[&mp],
            vec![proto::attr_int("to", DataType::BOOL as i64)],
        ))
    } else {
        None
    };
    let zero = b.const_f32(0.0);
    let mut left = Vec::new();
    let mut right = Vec::new();
    for di in 0..d {
        left.push(match &mask {
            Some(m) => {
                let md = shift(&mut b, m, di, 0);
                b.op("Where", &[&md, &lu, &zero], vec![])
            }
            None => lu.clone(),
        });
        right.push(shift(&mut b, &rp, di, 4));
    }
    let lrefs: Vec<&str> = left.iter().map(String::as_str).collect();
    let rrefs: Vec<&str> = right.iter().map(String::as_str).collect();
    let lv = b.concat(&lrefs, 2);
    let rv = b.concat(&rrefs, 2);
    b.op_to("Concat", &[&lv, &rv], "Y", vec![proto::attr_int("axis", 1)]);
    b.function(
        dafop,
        &format!(
            "ConcatCostVolume body specialised to max_disparity = {d}, mask_left = {}",
            op.mask_left as i64
        ),
    )
}
