//! `DynamicLocalFilter` (spec §4.3): `out = Σ_j X_j · Filters_j + Bias`, zero padding, one
//! filter and bias per pixel shared by every channel and disparity slice.
//!
//! The filters are applied directly from the input tensor by the shared
//! [`local_filter`](super::local_filter) core (threads over groups of planes, zero-padded scratch
//! planes, AVX2 FMA over 8 pixels with each filter load feeding 4 planes). A 5-D `X` is simply
//! C·D planes per batch item.

use super::local_filter::LocalFilter;
use super::Threads;

/// `shape` = [N,C,H,W] or [N,C,D,H,W] of `x` and `out`; `filters` [N,k²,H,W]; `bias` [N,1,H,W].
#[allow(clippy::too_many_arguments)]
pub fn run(
    shape: &[usize],
    x: &[f32],
    filters: &[f32],
    bias: Option<&[f32]>,
    k: usize,
    dilation: usize,
    out: &mut [f32],
    threads: Threads,
) {
    let r = shape.len();
    let (n, h, w) = (shape[0], shape[r - 2], shape[r - 1]);
    let hw = h * w;
    let per_n = x.len() / n;
    for ni in 0..n {
        let f = LocalFilter {
            k,
            dil: dilation,
            h,
            w,
            wts: &filters[ni * k * k * hw..(ni + 1) * k * k * hw],
            wts_by_row: false,
            bias: bias.map(|b| &b[ni * hw..(ni + 1) * hw]),
        };
        f.run(
            &x[ni * per_n..(ni + 1) * per_n],
            &mut out[ni * per_n..(ni + 1) * per_n],
            threads,
        );
    }
}
