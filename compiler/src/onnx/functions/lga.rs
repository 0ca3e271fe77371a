//! `LocalGuidedAggregation` body: per iteration, `Y = Σ_j v_j · F[:, j]` over the 3·(2r+1)² taps
//! (disparity offset outermost, then row, then column), where `v_j` is the tap of X if it lies
//! inside the (D, H, W) volume and the CENTRE value X[n,d,y,x] otherwise.
//!
//! The "inside" test factorises over the three axes: per axis a ones vector of that axis'
//! length (from Shape), zero-padded like X (by 1 on D, r on H and W), Cast to bool and sliced per
//! offset, is true exactly where the padded X is not padding. The row × column masks ([1,1,H,W],
//! one per spatial offset) are built once; each tap And-s one with its disparity mask [1,D,1,1]
//! and selects with `Where(mask, X_j, X)`. (Keeping 3·(2r+1)² full [N,D,H,W] masks alive would
//! cost 75 bytes per voxel: 7 GB for GANet's 193×384×1248 volume.) The filter slices do not
//! depend on the iteration and are split once; each iteration repeats the tap sum on the
//! previous output. Taps are summed in the reference's order.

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
    // per axis (1 = D, 2 = H, 3 = W): bool[len + 2·pad], true on the original extent
    let axis_masks: Vec<String> = (1..4)
        .map(|axis| {
            let p = pad[axis as usize - 1];
            let len = b.shape("X", axis, Some(axis + 1));
            let one = proto::tensor_f32("", &[1], &[1.0]);
            let ones = b.op(
                "ConstantOfShape",
                &[&len],
                vec![proto::attr_tensor("value", one)],
            );
            let pp = b.const_i64s(&[p, p]);
            let padded = b.op("Pad", &[&ones, &pp], vec![]);
            b.op(
                "Cast",
                &[&padded],
                vec![proto::attr_int("to", DataType::BOOL as i64)],
            )
        })
        .collect();
    // the valid slice of one axis for offset `o`, shaped to broadcast along that axis of X
    let axis_window = |b: &mut Builder, axis: usize, o: i64| {
        let p = pad[axis];
        let w = b.window(&axis_masks[axis], &[o], &[p], &[-1]);
        let others: Vec<i64> = (0..4).filter(|&a| a != axis as i64 + 1).collect();
        b.unsqueeze(&w, &others)
    };
    let d_masks: Vec<String> = (0..3).map(|od| axis_window(&mut b, 0, od)).collect();
    let h_masks: Vec<String> = (0..=2 * r).map(|dy| axis_window(&mut b, 1, dy)).collect();
    let w_masks: Vec<String> = (0..=2 * r).map(|dx| axis_window(&mut b, 2, dx)).collect();
    let mut hw_masks = Vec::new();
    for hm in &h_masks {
        for wm in &w_masks {
            hw_masks.push(b.op("And", &[hm, wm], vec![]));
        }
    }
    let fs = b.split("F", 1, op.taps());
    let mut offsets = Vec::with_capacity(op.taps());
    for od in 0..3 {
        for dy in 0..=2 * r {
            for dx in 0..=2 * r {
                offsets.push([od, dy, dx]);
            }
        }
    }
    let side = (2 * r + 1) as usize;
    let mut cur = "X".to_string();
    for _ in 0..op.iterations {
        let xp = b.op("Pad", &[&cur, &pads], vec![]);
        let mut terms = Vec::with_capacity(op.taps());
        for (j, o) in offsets.iter().enumerate() {
            let xj = b.window(&xp, o, &pad, &[1, 2, 3]);
            let [od, dy, dx] = o.map(|v| v as usize);
            let m = b.op("And", &[&d_masks[od], &hw_masks[dy * side + dx]], vec![]);
            let v = b.op("Where", &[&m, &xj, &cur], vec![]);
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
