//! `Correlation1D` (spec §6.1): `out[n,d,y,x] = Σ_c L[c,y,x]·R[c,y,x−d]` for x ≥ d, else 0.
//!
//! **Threads.** Work items are (n, image row); an item writes that row of every disparity plane.
//! **Memory.** The item copies its right-image row, for all channels, into a scratch row with
//! `min(D, W)` zeros in front, so `R[c, y, x−d]` is an unconditional load for every d < W, and
//! its left-image row into blocks of 8 pixels × all channels ([W/8][C][8]): a block's channel
//! sum then reads one contiguous run of the left row, where in `L` its channels are H·W apart
//! (a multiple of 4 KiB on the networks' sizes: all in the same few L1 sets, and on as many
//! pages as channels).
//! **SIMD.** A block of 8 pixels × 8 disparities is kept in 8 accumulators: per channel one
//! left load feeds 8 FMAs (1.125 loads per FMA). The channel sum runs in order (FMA).
//! Planes d ≥ W and the triangle x < d are written as zeros.

use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;

/// Disparities per register block.
const DB: usize = 8;

/// `shape` = [N,C,H,W] of `l` and `r`; `out` [N,D,H,W].
pub fn run(shape: &[usize], l: &[f32], r: &[f32], dmax: usize, out: &mut [f32], threads: Threads) {
    let (n, c, h, w) = (shape[0], shape[1], shape[2], shape[3]);
    let hw = h * w;
    let de = dmax.min(w); // disparities with any x ≥ d
    let pad = de;
    let stride = pad + w;
    let shared = SharedOut::new(out);
    let avx = simd::avx2_fma();
    pool::for_each_index(
        threads,
        n * h,
        || (vec![0.0f32; c * stride], vec![0.0f32; c * (w / 8 * 8)]),
        |(rp, lp), item| {
            let (ni, y) = (item / h, item % h);
            for ci in 0..c {
                let src = (ni * c + ci) * hw + y * w;
                rp[ci * stride + pad..ci * stride + pad + w].copy_from_slice(&r[src..src + w]);
                // (only the AVX2 kernel reads the blocks; the scalar path reads `l` itself)
                let blocked = if avx { w / 8 * 8 } else { 0 };
                for (xb, l8) in l[src..src + blocked].chunks_exact(8).enumerate() {
                    lp[(xb * c + ci) * 8..][..8].copy_from_slice(l8);
                }
            }
            let lrow = &l[ni * c * hw + y * w..];
            // SAFETY: item (ni, y) alone writes row y of the planes of batch item ni; one
            // window per plane row, dropped before the next is made.
            let row = |d: usize| unsafe { shared.slice((ni * dmax + d) * hw + y * w, w) };
            let g = Geom {
                c,
                w,
                hw,
                pad,
                stride,
            };
            let mut d0 = 0;
            while d0 < de {
                let nb = DB.min(de - d0);
                let mut rows: Vec<&mut [f32]> = (d0..d0 + nb).map(row).collect();
                block(&g, lrow, lp, rp, d0, &mut rows, avx);
                for (i, o) in rows.iter_mut().enumerate() {
                    o[..(d0 + i).min(w)].fill(0.0);
                }
                d0 += nb;
            }
            for d in de..dmax {
                row(d).fill(0.0);
            }
        },
    );
}

struct Geom {
    c: usize,
    w: usize,
    hw: usize,
    pad: usize,
    stride: usize,
}

/// Disparities `d0 .. d0 + rows.len()` of one row: `rows[i][x]` = correlation at d0 + i.
/// `lrow`: the left row in `L`; `lp`: its full blocks of 8 pixels, blocked (see the module docs).
fn block(
    g: &Geom,
    lrow: &[f32],
    lp: &[f32],
    rp: &[f32],
    d0: usize,
    rows: &mut [&mut [f32]],
    avx: bool,
) {
    let mut x0 = 0;
    #[cfg(target_arch = "x86_64")]
    if avx && rows.len() == DB {
        // SAFETY: AVX2+FMA present; the callee asserts the bounds of every access.
        x0 = unsafe { block_avx2(g, lp, rp, d0, rows) };
    }
    let _ = (avx, lp);
    for (i, o) in rows.iter_mut().enumerate() {
        let d = d0 + i;
        // x < d is zeroed by the caller; start at the first x with a real right pixel.
        for x in x0.max(d)..g.w {
            let mut acc = 0.0f32;
            for ci in 0..g.c {
                acc += lrow[ci * g.hw + x] * rp[ci * g.stride + g.pad + x - d];
            }
            o[x] = acc;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn block_avx2(
    g: &Geom,
    lp: &[f32],
    rp: &[f32],
    d0: usize,
    rows: &mut [&mut [f32]],
) -> usize {
    use std::arch::x86_64::*;
    let w8 = g.w / 8 * 8;
    assert!(rows.len() == DB && rows.iter().all(|o| o.len() == g.w));
    assert!(lp.len() >= g.c * w8 && rp.len() >= g.c * g.stride && d0 + DB <= g.pad);
    // Right index pad + x − d ≥ pad − (d0 + DB − 1) ≥ 1 and ≤ pad + w − 1: inside the row.
    let (lpp, rpp) = (lp.as_ptr(), rp.as_ptr());
    for x in (0..w8).step_by(8) {
        if x + 7 < d0 {
            continue; // the whole block is in the zero triangle
        }
        let mut acc = [_mm256_setzero_ps(); DB];
        // the block's channels, 8 floats each, one after the other
        let lb = lpp.add(x * g.c);
        for ci in 0..g.c {
            let lv = _mm256_loadu_ps(lb.add(ci * 8));
            let rb = rpp.add(ci * g.stride + g.pad + x - d0);
            for (i, a) in acc.iter_mut().enumerate() {
                *a = _mm256_fmadd_ps(lv, _mm256_loadu_ps(rb.sub(i)), *a);
            }
        }
        for (i, a) in acc.iter().enumerate() {
            _mm256_storeu_ps(rows[i].as_mut_ptr().add(x), *a);
        }
    }
    w8
}
