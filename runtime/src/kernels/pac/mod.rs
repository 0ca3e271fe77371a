//! `PixelAdaptiveConv` (spec §3.3): a convolution whose taps are modulated per pixel by
//! `K_j = exp(−½‖g_j − g_centre‖²)`, computed as a GEMM.
//!
//! Per batch item the k² Gaussians of every pixel are computed once ([`distance`], same order as
//! the reference: `K` is bit-identical), parallel over taps. Then each work item (disparity
//! slice d, block of [`P`] consecutive pixels) computes `out[:, d, block] = B + Wmat · col`,
//! where `col[c·k² + j][p] = K_j(p) · X[c, d, p + off_j]` (zero outside the image) is the
//! K-modulated im2col block and `Wmat` is W as [Cout, Cin·k²] (its memory layout).
//!
//! The reduction (Cin·k² = 1600 rows at Cin = 64, k = 5) is split into chunks of whole input
//! channels of about [`KC`] rows: per chunk the [`gather`] writes the chunk's `col` rows
//! (≈ 19 KB, so they stay in L1 while every weight panel passes over them) and the [`gemm`]
//! micro-kernel adds `Wmat[:, chunk] · col[chunk]` to a per-item accumulator block. Gathering
//! the whole block first (300 KB) made the GEMM stream `col` from L2 once per weight panel and
//! evicted the packed weights (400 KB) from L2.
//!
//! The same K and the same packed W serve every disparity slice of a 5-D `X`. Work items write
//! disjoint (channel, slice, pixel-block) segments of the output.
//!
//! [`distance`]: super::distance

mod gather;
mod gemm;

use super::distance::{tap_offset, tap_sq_distance};
use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;
use gather::Geo;

/// Pixels per work item (a multiple of the micro-tile width [`gemm::NR`]).
const P: usize = 3 * gemm::NR;
/// Target rows of the reduction per chunk (whole input channels: k² rows each).
const KC: usize = 100;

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
    let ktot = cin * kk;
    let wp = gemm::pack(wt, cout, ktot);
    let panels = cout.div_ceil(gemm::MR);
    let mut planes = vec![0.0f32; kk * hw];
    let mut kern = vec![0.0f32; kk * hw];
    let geo = Geo {
        cin,
        dd,
        h,
        w,
        k,
        dil: p.dilation,
    };
    // Input channels per chunk.
    let cc = (KC / kk).clamp(1, cin.max(1));
    let avx = simd::avx2_fma();
    // Blocks are row segments: one run of valid taps per tap and channel in the gather.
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
        // [k²][H][W] → [H][k²][W]: a block's k² Gaussian rows in one 13 KB span (as planes,
        // 32 KB apart, they share their L1 sets and evicted each other).
        let planes = &planes;
        pool::for_each_chunk(
            threads,
            &mut kern,
            kk * w,
            || (),
            |_, y, rows| {
                for (j, row) in rows.chunks_exact_mut(w).enumerate() {
                    row.copy_from_slice(&planes[j * hw + y * w..j * hw + y * w + w]);
                }
            },
        );
        let xn = &x[ni * cin * dd * hw..(ni + 1) * cin * dd * hw];
        let on = &mut out[ni * cout * dd * hw..(ni + 1) * cout * dd * hw];
        let shared = SharedOut::new(on);
        let kern = &kern;
        let wp = &wp;
        pool::for_each_index(
            threads,
            dd * h * bpr,
            // per worker: one chunk of col, the accumulators of every output channel, the taps
            || {
                let col = vec![0.0f32; cc * kk * P];
                (
                    col,
                    vec![0.0f32; panels * gemm::MR * P],
                    gather::Block::default(),
                )
            },
            |(col, acc, blk), item| {
                let (di, y, x0) = (item / (h * bpr), item / bpr % h, item % bpr * P);
                let np = P.min(w - x0);
                let p0 = y * w + x0;
                geo.block(y, x0, np, blk);
                let krows = &kern[y * kk * w..(y + 1) * kk * w];
                for (o, row) in acc.chunks_exact_mut(P).enumerate() {
                    row.fill(b.map_or(0.0, |b| b.get(o).copied().unwrap_or(0.0)));
                }
                for c0 in (0..cin).step_by(cc) {
                    let c1 = (c0 + cc).min(cin);
                    let kc = (c1 - c0) * kk;
                    geo.gather(xn, krows, blk, di, x0, c0..c1, P, col, avx);
                    gemm::accumulate(wp, ktot, cout, c0 * kk, kc, col, P, np, acc, avx);
                }
                for (o, row) in acc.chunks_exact(P).take(cout).enumerate() {
                    // SAFETY: this item (di, block p0) is the only writer of pixels
                    // p0..p0+np of slice di in every channel; the window lives for this line.
                    let dst = unsafe { shared.slice((o * dd + di) * hw + p0, np) };
                    dst.copy_from_slice(&row[..np]);
                }
            },
        );
    }
}
