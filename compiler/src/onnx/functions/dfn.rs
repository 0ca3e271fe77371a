//! `DynamicLocalFilter` body: `Y = Σ_j X_j · Filters[:, j] (+ Bias)` with X_j the tap-j window of
//! the zero-padded X.
//!
//! X is viewed as 5-D `[N,C,M,H,W]` (M = 1 for a 4-D X) so one node list serves both ranks;
//! Filters/Bias get a unit M axis and broadcast over C and M. The taps are summed in the
//! reference's order j = 0..k²−1 (out-of-image taps read the padding and add 0), then the bias.

use super::builder::Builder;
use dafc_ops::ops::dfn::DynamicLocalFilter;
use onnx_protobuf::FunctionProto;

pub fn body(op: &DynamicLocalFilter, dafop: &dafc_ops::DafOp, has_bias: bool) -> FunctionProto {
    let (k, dil) = (op.kernel_size as i64, op.dilation as i64);
    let p = dil * (k - 1) / 2;
    let mut b = Builder::new();
    let x5 = b.as_5d("X");
    let xp = b.pad_hw(&x5, 5, p);
    let f5 = b.unsqueeze("Filters", &[2]); // [N,k²,1,H,W]
    let fs = b.split(&f5, 1, (k * k) as usize);
    let mut terms = Vec::with_capacity(fs.len());
    for ky in 0..k {
        for kx in 0..k {
            let xj = b.window(&xp, &[ky * dil, kx * dil], &[p, p], &[3, 4]);
            terms.push(b.mul(&xj, &fs[(ky * k + kx) as usize]));
        }
    }
    let mut acc = b.sum_chain(&terms);
    if has_bias {
        let b5 = b.unsqueeze("Bias", &[2]);
        acc = b.add(&acc, &b5);
    }
    let shape = b.shape("X", 0, None);
    b.op_to("Reshape", &[&acc, &shape], "Y", vec![]);
    b.function(
        dafop,
        &format!(
            "DynamicLocalFilter body specialised to kernel_size = {k}, dilation = {dil}, Bias {}",
            if has_bias { "present" } else { "absent" }
        ),
    )
}
