//! `SegAwareBilateralFilter` body: per tap j, `w_j = exp((−½ S_j) / σr²) · sg_j` with
//! `S_j = Σ_f (E_j − E)²` on the zero-padded embedding; `Y = (Σ_j w_j X_j) / (1e−20 + Σ_j w_j)`.
//!
//! The spatial Gaussian `sg` (f64, rounded to f32) and σr² (f32) come from the op's own helpers,
//! so the body's constants are the reference's. The out-of-image taps keep their (non-zero)
//! weight in the denominator while the zero-padded X adds nothing: the reference's border
//! darkening. X is viewed as 5-D (M = 1 for 4-D); the weights broadcast over C and M.

use super::builder::Builder;
use dafc_ops::ops::sabf::{SegAwareBilateralFilter, WEIGHT_SUM_EPS};
use onnx_protobuf::FunctionProto;

pub fn body(op: &SegAwareBilateralFilter, dafop: &dafc_ops::DafOp) -> FunctionProto {
    let (k, dil) = (op.kernel_size() as i64, op.dilation as i64);
    let p = dil * (k - 1) / 2;
    let sg = op.spatial_weights();
    let mut b = Builder::new();
    let x5 = b.as_5d("X");
    let xp = b.pad_hw(&x5, 5, p);
    let e5 = b.unsqueeze("Embedding", &[2]); // [N,F,1,H,W]
    let ep = b.pad_hw(&e5, 5, p);
    let half = b.const_f32(-0.5);
    let sr2 = b.const_f32(op.sigma_r_squared());
    let mut weights = Vec::new();
    let mut terms = Vec::new();
    for ky in 0..k {
        for kx in 0..k {
            let ej = b.window(&ep, &[ky * dil, kx * dil], &[p, p], &[3, 4]);
            let diff = b.op("Sub", &[&ej, &e5], vec![]);
            let sq = b.mul(&diff, &diff);
            let s = b.reduce_sum(&sq, &[1]); // [N,1,1,H,W]
            let m = b.mul(&s, &half);
            let q = b.op("Div", &[&m, &sr2], vec![]);
            let r = b.op("Exp", &[&q], vec![]);
            let sgj = b.const_f32(sg[(ky * k + kx) as usize]);
            let wj = b.mul(&r, &sgj);
            let xj = b.window(&xp, &[ky * dil, kx * dil], &[p, p], &[3, 4]);
            terms.push(b.mul(&wj, &xj));
            weights.push(wj);
        }
    }
    let num = b.sum_chain(&terms);
    let wsum = b.sum_chain(&weights);
    let eps = b.const_f32(WEIGHT_SUM_EPS);
    let z = b.add(&eps, &wsum);
    let out = b.op("Div", &[&num, &z], vec![]);
    let shape = b.shape("X", 0, None);
    b.op_to("Reshape", &[&out, &shape], "Y", vec![]);
    b.function(
        dafop,
        &format!("SegAwareBilateralFilter body specialised to sigma_s = {}, sigma_r = {}, dilation = {dil} (window {k}x{k})", op.sigma_s, op.sigma_r),
    )
}
