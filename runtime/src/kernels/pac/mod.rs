//! `PixelAdaptiveConv` (spec §3.3): a convolution whose taps are modulated per pixel by
//! `K_j = exp(−½‖g_j − g_centre‖²)`, computed as k² GEMMs over shifted rows, without im2col.
//!
//! `out[o, p] = B[o] + Σ_j K_j(p) · Σ_c W[o, c, j] · X[c, p + off_j]`: for each tap j the inner
//! sum over channels is a plain GEMM whose right operand is X itself, shifted by the tap's
//! offset; the micro-kernel ([`gemm`]) scales its result by `K_j(p)` in registers and adds it
//! to the block's accumulators. The same FLOPs as the im2col formulation, but the K-modulated
//! im2col block (Cin·k² × pixels, written and re-read per block) is never built: at Cin = 64,
//! k = 5 that gather was an eighth of the time.
//!
//! Per batch item:
//! 1. the k² Gaussians of every pixel ([`distance`], same order as the reference: `K` is
//!    bit-identical), parallel over taps, laid out per image row ([`layout::gaussian_rows`]);
//! 2. per disparity slice d: `X[:, d]` copied into zero-padded rows, channels interleaved per
//!    image row ([`layout::padded_rows`]): a tap's operand is then one strided window, the
//!    padding is the reference's zero padding, and the k rows a block reads are ≈ 14 KB each
//!    (they stay in L1 while every weight panel passes over them);
//! 3. work items (image row y, block of [`P`] pixels) of the slice: for each kernel row inside
//!    the image, for each weight panel and pixel tile, the k taps of that kernel row.
//!
//! The same K and the same packed W serve every disparity slice of a 5-D `X`. Work items write
//! disjoint (channel, slice, pixel-block) segments of the output.
//!
//! [`distance`]: super::distance

mod gemm;
mod layout;

use super::distance::{tap_offset, tap_sq_distance};
use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;

/// Pixels per work item (a multiple of the micro-tile width [`gemm::NR`]).
const P: usize = 3 * gemm::NR;

#[derive(Debug, Clone, Copy)]
pub struct Params {
    pub kernel_size: usize,
    pub dilation: usize,
}

/// `xshape` [N,Cin,H,W] or [N,Cin,D,H,W]; `gshape` [N,F,H,W]; `wshape` [Cout,Cin,k,k];
/// `b` [Cout]; `out` [N,Cout,H,W] or [N,Cout,D,H,W].
#[allow(clippy::too_many_arguments)]
pub fn run(
    xshape: &[usize],
    x: &[f32],
    gshape: &[usize],
    g: &[f32],
    wshape: &[usize],
    wt: &[f32],
    b: Option<&[f32]>,
    p: Params,
    out: &mut [f32],
    threads: Threads,
) {
    let r = xshape.len();
    let (n, cin) = (xshape[0], xshape[1]);
    let dd = if r == 5 { xshape[2] } else { 1 };
    let (h, w) = (xshape[r - 2], xshape[r - 1]);
    let (f, cout, k) = (gshape[1], wshape[0], p.kernel_size);
    let (hw, kk) = (h * w, k * k);
    if out.is_empty() {
        return;
    }
    let geo = layout::Geo::new(cin, h, w, k, p.dilation);
    let wp = geo.pack_weights(wt, cout);
    let panels = cout.div_ceil(gemm::MR);
    let mut planes = vec![0.0f32; kk * hw];
    let mut kern = vec![0.0f32; h * kk * geo.wk];
    let mut xp = vec![0.0f32; geo.padded_len()];
    let avx = simd::avx2_fma();
    // Blocks are row segments, so a tap's pixels read one contiguous (padded) run of X.
    let bpr = w.div_ceil(P);
    for ni in 0..n {
        let gn = &g[ni * f * hw..(ni + 1) * f * hw];
        pool::for_each_chunk(
            threads,
            &mut planes,
            hw,
            || (),
            |_, j, plane| {
                let (oy, ox) = tap_offset(j, k, p.dilation);
                tap_sq_distance(gn, f, h, w, oy, ox, plane);
                for s in plane.iter_mut() {
                    *s = (-0.5 * *s).exp();
                }
            },
        );
        geo.gaussian_rows(&planes, &mut kern, threads);
        let xn = &x[ni * cin * dd * hw..(ni + 1) * cin * dd * hw];
        let on = &mut out[ni * cout * dd * hw..(ni + 1) * cout * dd * hw];
        let shared = SharedOut::new(on);
        let (kern, wp) = (&kern, &wp);
        for di in 0..dd {
            geo.padded_rows(xn, dd, di, &mut xp, threads);
            let xp = &xp;
            pool::for_each_index(
                threads,
                h * bpr,
                // per worker: the accumulators of every output channel for one block
                || vec![0.0f32; panels * gemm::MR * P],
                |acc, item| {
                    let (y, x0) = (item / bpr, item % bpr * P);
                    let np = P.min(w - x0);
                    for (o, row) in acc.chunks_exact_mut(P).enumerate() {
                        row.fill(b.map_or(0.0, |b| b.get(o).copied().unwrap_or(0.0)));
                    }
                    geo.block(xp, kern, wp, cout, y, x0, np, acc, P, avx);
                    for (o, row) in acc.chunks_exact(P).take(cout).enumerate() {
                        // SAFETY: this item (di, row y, block x0) is the only writer of pixels
                        // x0..x0+np of row y of slice di in every channel; the window lives
                        // for this line.
                        let dst = unsafe { shared.slice((o * dd + di) * hw + y * w + x0, np) };
                        dst.copy_from_slice(&row[..np]);
                    }
                },
            );
        }
    }
}
