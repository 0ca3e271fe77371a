//! `SegAwareBilateralFilter` (spec §5.3): a normalised bilateral filter whose range term comes
//! from an embedding.
//!
//! Per batch item, the k² weights of every pixel are computed once:
//! `w_j = exp((−½ S_j) / σr²) · sg_j` with `S_j` the squared embedding distance
//! ([`distance`](super::distance), the same per-pixel order as the reference, so `w_j` and
//! `Z = 1e−20 + Σ_j w_j` are bit-identical), parallel over the image rows, grouped by row
//! ([H][k²][W]). They are stored normalised (`w_j / Z`) and applied to every channel and
//! disparity slice by the shared [`local_filter`](super::local_filter) core. (Normalising the
//! weights instead of the sum moves results by an ulp or so, well inside the contract
//! tolerance.)

use super::distance::window_sq_distances;
use super::local_filter::LocalFilter;
use super::pool;
use super::Threads;
use dafc_ops::ops::sabf::WEIGHT_SUM_EPS;

/// The derived attributes of the op (`dafc_ops::ops::sabf::SegAwareBilateralFilter`).
#[derive(Debug, Clone)]
pub struct Params {
    /// window radius r (k = 2r + 1)
    pub radius: usize,
    pub dilation: usize,
    /// the spatial Gaussian, k² values
    pub spatial: Vec<f32>,
    /// σr² as the f32 divisor
    pub sigma_r_squared: f32,
}

/// `shape` = [N,C,H,W] or [N,C,D,H,W] of `x` and `out`; `eshape` = [N,F,H,W] of `emb`.
pub fn run(
    shape: &[usize],
    x: &[f32],
    eshape: &[usize],
    emb: &[f32],
    p: &Params,
    out: &mut [f32],
    threads: Threads,
) {
    let r = shape.len();
    let (n, h, w) = (shape[0], shape[r - 2], shape[r - 1]);
    let f = eshape[1];
    let (hw, k) = (h * w, 2 * p.radius + 1);
    let per_n = x.len() / n;
    let mut wts = vec![0.0f32; k * k * hw];
    for ni in 0..n {
        weights(
            &emb[ni * f * hw..(ni + 1) * f * hw],
            f,
            h,
            w,
            k,
            p,
            &mut wts,
            threads,
        );
        let lf = LocalFilter {
            k,
            dil: p.dilation,
            h,
            w,
            wts: &wts,
            wts_by_row: true,
            bias: None,
        };
        lf.run(
            &x[ni * per_n..(ni + 1) * per_n],
            &mut out[ni * per_n..(ni + 1) * per_n],
            threads,
        );
    }
}

/// The normalised weights of one batch item grouped by image row ([H][k²][W], the layout the
/// filter reads), parallel over the rows: all k² distances of a row are summed channel by
/// channel while that channel's rows around y are in L1 ([`window_sq_distances`]).
#[allow(clippy::too_many_arguments)]
fn weights(
    e: &[f32],
    f: usize,
    h: usize,
    w: usize,
    k: usize,
    p: &Params,
    wts: &mut [f32],
    threads: Threads,
) {
    pool::for_each_chunk(
        threads,
        wts,
        k * k * w,
        || vec![0.0f32; w],
        |z, y, rows| {
            window_sq_distances(e, f, (h, w), (k, p.dilation), y, rows);
            for (j, row) in rows.chunks_exact_mut(w).enumerate() {
                for s in row.iter_mut() {
                    *s = ((-0.5 * *s) / p.sigma_r_squared).exp() * p.spatial[j];
                }
            }
            // Z in the reference's order (j ascending, per pixel), then normalise.
            z.fill(-0.0);
            for row in rows.chunks_exact(w) {
                for (zi, &wi) in z.iter_mut().zip(row) {
                    *zi += wi;
                }
            }
            for zi in z.iter_mut() {
                *zi += WEIGHT_SUM_EPS;
            }
            for row in rows.chunks_exact_mut(w) {
                for (wi, &zi) in row.iter_mut().zip(z.iter()) {
                    *wi /= zi;
                }
            }
        },
    );
}
