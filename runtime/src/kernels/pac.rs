//! `PixelAdaptiveConv` (spec §3.3): a convolution whose taps are modulated per pixel by
//! `K_j = exp(−½‖g_j − g_centre‖²)`, computed as a GEMM.
//!
//! Per batch item the k² Gaussians of every pixel are computed once ([`distance`], same order as
//! the reference: `K` is bit-identical), parallel over taps. Then for each work item (disparity
//! slice d, block of [`P`] consecutive pixels):
//! 1. gather the K-modulated im2col block `col[c·k² + j][p] = K_j(p) · X[c, d, p + off_j]`
//!    (zero outside the image) — Cin·k² × P, 300 KB at Cin = 64, k = 5, sized for L2;
//! 2. `out[:, d, block] = B + Wmat · col` with `Wmat` = W as [Cout, Cin·k²] (its memory layout),
//!    packed once into [`MR`]-row panels; an AVX2 FMA micro-kernel computes [`MR`] × [`NR`]
//!    output tiles (12 accumulators, one column load feeds 4 FMAs, one weight broadcast 3).
//!
//! The same K and the same packed W serve every disparity slice of a 5-D `X`. Work items write
//! disjoint (channel, slice, pixel-block) segments of the output.

use super::distance::{tap_offset, tap_sq_distance};
use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;

/// Output channels per micro-tile.
const MR: usize = 4;
/// Pixels per micro-tile (3 vectors).
const NR: usize = 24;
/// Pixels per work item (2 micro-tile columns).
const P: usize = 2 * NR;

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
    let wp = pack_weights(wt, cout, ktot);
    let mut kern = vec![0.0f32; kk * hw];
    let geo = Geo {
        cin,
        dd,
        h,
        w,
        k,
        dil: p.dilation,
        cout,
        ktot,
    };
    let avx = simd::avx2_fma();
    let blocks = hw.div_ceil(P);
    for ni in 0..n {
        let gn = &g[ni * f * hw..(ni + 1) * f * hw];
        pool::for_each_chunk(
            threads,
            &mut kern,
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
        let xn = &x[ni * cin * dd * hw..(ni + 1) * cin * dd * hw];
        let on = &mut out[ni * cout * dd * hw..(ni + 1) * cout * dd * hw];
        let shared = SharedOut::new(on);
        let kern = &kern;
        let wp = &wp;
        pool::for_each_index(
            threads,
            dd * blocks,
            || vec![0.0f32; ktot * P],
            |col, item| {
                let (di, p0) = (item / blocks, item % blocks * P);
                let np = P.min(hw - p0);
                geo.gather(xn, kern, di, p0, np, col);
                geo.gemm(wp, col, b, di, p0, np, &shared, avx);
            },
        );
    }
}

/// `W` [Cout, Ktot] → panels `[ceil(Cout/MR)][Ktot][MR]`, zero rows past Cout.
fn pack_weights(wt: &[f32], cout: usize, ktot: usize) -> Vec<f32> {
    let tiles = cout.div_ceil(MR);
    let mut wp = vec![0.0f32; tiles * ktot * MR];
    for o in 0..cout {
        let (t, m) = (o / MR, o % MR);
        for kx in 0..ktot {
            wp[(t * ktot + kx) * MR + m] = wt[o * ktot + kx];
        }
    }
    wp
}

struct Geo {
    cin: usize,
    dd: usize,
    h: usize,
    w: usize,
    k: usize,
    dil: usize,
    cout: usize,
    ktot: usize,
}

impl Geo {
    /// `col[(c·k² + j)·P + i]` for pixels `p0 + i`, i < np, of slice `di`.
    fn gather(&self, x: &[f32], kern: &[f32], di: usize, p0: usize, np: usize, col: &mut [f32]) {
        let (h, w, kk) = (self.h, self.w, self.k * self.k);
        let hw = h * w;
        for j in 0..kk {
            let (oy, ox) = tap_offset(j, self.k, self.dil);
            let krow = &kern[j * hw..(j + 1) * hw];
            for c in 0..self.cin {
                let plane = &x[(c * self.dd + di) * hw..(c * self.dd + di + 1) * hw];
                let dst = &mut col[(c * kk + j) * P..(c * kk + j) * P + np];
                // Walk the image-row segments of the block.
                let mut p = p0;
                while p < p0 + np {
                    let y = p / w;
                    let (xa, xb) = (p - y * w, (p0 + np).min((y + 1) * w) - y * w);
                    let seg = &mut dst[p - p0..p - p0 + xb - xa];
                    let yy = y as isize + oy;
                    if yy < 0 || yy as usize >= h {
                        seg.fill(0.0);
                    } else {
                        // valid x: 0 ≤ x + ox < w
                        let va = ((-ox).max(xa as isize) as usize).min(xb);
                        let vb = ((w as isize - ox).min(xb as isize).max(va as isize)) as usize;
                        seg[..va - xa].fill(0.0);
                        seg[vb - xa..].fill(0.0);
                        let srow = &plane[yy as usize * w..yy as usize * w + w];
                        let kr = &krow[y * w..y * w + w];
                        for xi in va..vb {
                            seg[xi - xa] = kr[xi] * srow[(xi as isize + ox) as usize];
                        }
                    }
                    p = (y + 1) * w;
                }
            }
        }
    }

    /// `out[o, di, p0..p0+np] = b[o] + Σ_kx W[o, kx] · col[kx, ·]` for every o.
    #[allow(clippy::too_many_arguments)]
    fn gemm(
        &self,
        wp: &[f32],
        col: &[f32],
        b: Option<&[f32]>,
        di: usize,
        p0: usize,
        np: usize,
        out: &SharedOut,
        avx: bool,
    ) {
        let hw = self.h * self.w;
        for t in 0..self.cout.div_ceil(MR) {
            let panel = &wp[t * self.ktot * MR..(t + 1) * self.ktot * MR];
            for pt in (0..np).step_by(NR) {
                let mut acc = [[0.0f32; NR]; MR];
                tile(panel, &col[pt..], self.ktot, &mut acc, avx);
                for (m, a) in acc.iter().enumerate() {
                    let o = t * MR + m;
                    if o >= self.cout {
                        break;
                    }
                    let bias = b.map_or(0.0, |b| b[o]);
                    let len = NR.min(np - pt);
                    // SAFETY: this item (di, block p0) is the only writer of pixels
                    // p0..p0+np of slice di in every channel; the window lives for this loop.
                    let dst = unsafe { out.slice((o * self.dd + di) * hw + p0 + pt, len) };
                    for (d, v) in dst.iter_mut().zip(a) {
                        *d = bias + v;
                    }
                }
            }
        }
    }
}

/// One MR × NR tile: `acc[m][i] = Σ_kx panel[kx][m] · col[kx·P + i]`.
fn tile(panel: &[f32], col: &[f32], ktot: usize, acc: &mut [[f32; NR]; MR], avx: bool) {
    assert!(panel.len() >= ktot * MR && col.len() >= (ktot - 1) * P + NR);
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2+FMA present; the bounds of every access were asserted above.
        unsafe { tile_avx2(panel, col, ktot, acc) };
        return;
    }
    let _ = avx;
    for kx in 0..ktot {
        let cv = &col[kx * P..kx * P + NR];
        for (m, a) in acc.iter_mut().enumerate() {
            let wv = panel[kx * MR + m];
            for (ai, &ci) in a.iter_mut().zip(cv) {
                *ai += wv * ci;
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2(panel: &[f32], col: &[f32], ktot: usize, acc: &mut [[f32; NR]; MR]) {
    use std::arch::x86_64::*;
    let (wp, cp) = (panel.as_ptr(), col.as_ptr());
    let mut a = [[_mm256_setzero_ps(); 3]; MR];
    for kx in 0..ktot {
        let c0 = _mm256_loadu_ps(cp.add(kx * P));
        let c1 = _mm256_loadu_ps(cp.add(kx * P + 8));
        let c2 = _mm256_loadu_ps(cp.add(kx * P + 16));
        for (m, am) in a.iter_mut().enumerate() {
            let wv = _mm256_broadcast_ss(&*wp.add(kx * MR + m));
            am[0] = _mm256_fmadd_ps(wv, c0, am[0]);
            am[1] = _mm256_fmadd_ps(wv, c1, am[1]);
            am[2] = _mm256_fmadd_ps(wv, c2, am[2]);
        }
    }
    for (m, am) in a.iter().enumerate() {
        for (v, av) in am.iter().enumerate() {
            _mm256_storeu_ps(acc[m].as_mut_ptr().add(v * 8), *av);
        }
    }
}
