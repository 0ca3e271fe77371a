//! `PixelAdaptiveConv` body: per tap j, the Gaussian `K_j = exp(−½ Σ_f (Guide_j − Guide)²)` of
//! the zero-padded Guide, times the tap-j window of the zero-padded X, mixed over channels by
//! the 1×1×1 Conv with `W[:, :, ky, kx]`; the taps are summed in order, then `B` is added.
//!
//! X is viewed as 5-D `[N,Cin,M,H,W]` (M = 1 for 4-D) and Guide gets a unit M axis, so the
//! kernel broadcasts over M and the per-tap channel mix is a 3-D Conv for either rank. One Conv
//! per tap (rather than stacking all k² windows into one big Conv) keeps the memory at one
//! window at a time: the 3-D nets run PAC on [N,64,48,H/4,W/4] volumes.

use super::builder::Builder;
use crate::onnx::proto;
use dafc_ops::ops::pac::PixelAdaptiveConv;
use onnx_protobuf::FunctionProto;

pub fn body(op: &PixelAdaptiveConv, dafop: &dafc_ops::DafOp, has_bias: bool) -> FunctionProto {
    let (k, dil) = (op.kernel_size as i64, op.dilation as i64);
    let p = dil * (k - 1) / 2;
    let mut b = Builder::new();
    let x5 = b.as_5d("X");
    let xp = b.pad_hw(&x5, 5, p);
    let g5 = b.unsqueeze("Guide", &[2]); // [N,F,1,H,W]
    let gp = b.pad_hw(&g5, 5, p);
    let w5 = b.unsqueeze("W", &[2]); // [Cout,Cin,1,k,k]
    let half = b.const_f32(-0.5);
    let mut terms = Vec::new();
    for ky in 0..k {
        for kx in 0..k {
            let gj = b.window(&gp, &[ky * dil, kx * dil], &[p, p], &[3, 4]);
            let diff = b.op("Sub", &[&gj, &g5], vec![]);
            let sq = b.mul(&diff, &diff);
            let s = b.reduce_sum(&sq, &[1]); // [N,1,1,H,W]
            let e = b.mul(&s, &half);
            let kj = b.op("Exp", &[&e], vec![]);
            let xj = b.window(&xp, &[ky * dil, kx * dil], &[p, p], &[3, 4]);
            let y = b.mul(&kj, &xj);
            let wj = b.slice(&w5, &[ky, kx], &[ky + 1, kx + 1], &[3, 4]); // [Cout,Cin,1,1,1]
            terms.push(b.op(
                "Conv",
                &[&y, &wj],
                vec![proto::attr_ints("kernel_shape", &[1, 1, 1])],
            ));
        }
    }
    let mut acc = b.sum_chain(&terms);
    if has_bias {
        let bb = b.unsqueeze("B", &[1, 2, 3]); // [Cout,1,1,1]
        acc = b.add(&bb, &acc);
    }
    // [N, Cout, H, W] or [N, Cout, D, H, W]: X's shape with Cout for Cin
    let n = b.shape("X", 0, Some(1));
    let rest = b.shape("X", 2, None);
    let m1 = b.const_i64s(&[-1]);
    let shape = b.concat(&[&n, &m1, &rest], -1);
    b.op_to("Reshape", &[&acc, &shape], "Y", vec![]);
    b.function(
        dafop,
        &format!(
            "PixelAdaptiveConv body specialised to kernel_size = {k}, dilation = {dil}, B {}",
            if has_bias { "present" } else { "absent" }
        ),
    )
}
