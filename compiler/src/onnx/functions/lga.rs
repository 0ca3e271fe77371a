//! `LocalGuidedAggregation` body: per iteration, `Y = Σ_j v_j · F[:, j]` over the 3·(2r+1)² taps
//! (disparity offset outermost, then row, then column), where `v_j` is the tap of X if it lies
//! inside the (D, H, W) volume and the CENTRE value X[n,d,y,x] otherwise.
//!
//! The "inside" test is a bool mask: a ones tensor of X's shape, zero-padded like X (by 1 on D,
//! r on H and W) and sliced per tap, so it is false exactly where the padded X is padding; then
//! `Where(mask_j, X_j, X)`. The masks and the filter slices do not depend on the iteration and
//! are built once; each iteration repeats the tap sum on the previous output. Taps are summed in
//! the reference's order.

use super::builder::Builder;
use crate::onnx::proto;
use dafc_ops::ops::lga::LocalGuidedAggregation;
use onnx_protobuf::tensor_proto::DataType;
use onnx_protobuf::FunctionProto;

pub fn body(op: &LocalGuidedAggregation, dafop: &dafc_ops::DafOp) -> FunctionProto {
    let r = op.radius as i64;
    let mut b = Builder::new();
    let pad = [1, r, r];
    let pads = b.const_i64s(&[0, 1, r, r, 0, 1, r, r]);
    let shape = b.shape("X", 0, None);
    let one = proto::tensor_f32("", &[1], &[1.0]);
    let ones = b.op(
        "ConstantOfShape",
        &[&shape],
        vec![proto::attr_tensor("value", one)],
    );
    let mp = b.op("Pad", &[&ones, &pads], vec![]);
    let mb = b.op(
        "Cast",
        &[&mp],
        vec![proto::attr_int("to", DataType::BOOL as i64)],
    );
    let fs = b.split("F", 1, op.taps());
    let mut offsets = Vec::with_capacity(op.taps());
    for od in 0..3 {
        for dy in 0..=2 * r {
            for dx in 0..=2 * r {
                offsets.push([od, dy, dx]);
            }
        }
    }
    let masks: Vec<String> = offsets
        .iter()
        .map(|o| b.window(&mb, o, &pad, &[1, 2, 3]))
        .collect();
    let mut cur = "X".to_string();
    for _ in 0..op.iterations {
        let xp = b.op("Pad", &[&cur, &pads], vec![]);
        let mut terms = Vec::with_capacity(op.taps());
        for (j, o) in offsets.iter().enumerate() {
            let xj = b.window(&xp, o, &pad, &[1, 2, 3]);
            let v = b.op("Where", &[&masks[j], &xj, &cur], vec![]);
            terms.push(b.mul(&v, &fs[j]));
        }
        cur = b.sum_chain(&terms);
    }
    b.op_to("Identity", &[&cur], "Y", vec![]);
    b.function(
        dafop,
        &format!(
            "LocalGuidedAggregation body specialised to radius = {r}, iterations = {}",
            op.iterations
        ),
    )
}
