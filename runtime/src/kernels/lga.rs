//! `LocalGuidedAggregation` (spec §2): a per-pixel 3×(2r+1)×(2r+1) filter, `iterations` times.
//!
//! **Order of operations.** Each output element sums its taps in the reference order
//! (od = −1..1, dy = −r..r, dx = −r..r) starting from 0 with separate multiply and add, and an
//! out-of-range tap reads the centre value, so the result is bit-identical to `dafc_ops`.
//!
//! **Threads and memory.** One pass is parallel over (n, image row) work items; each item writes
//! that row of every disparity plane. Inside an item the row is cut into 64-pixel segments so
//! that the segment's filter taps (75 × 64 floats = 19 KB) stay in L1 while all D disparities
//! stream through it. The passes are separated by a barrier (each pass is one parallel call);
//! they ping-pong between `out` and one scratch volume so that the last pass lands in `out`.
//!
//! **SIMD.** 8 neighbouring pixels per vector; four disparities share each filter-tap load
//! (one filter load feeds four multiply-adds), the taps of an out-of-range row or disparity use
//! the centre vector. Pixels whose horizontal taps leave the image run the scalar path.

use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;

/// Pixels per segment of a row (see the module docs).
const SEGMENT: usize = 64;

/// `shape` = [N,D,H,W] of `x` and `out`; `f` [N,3(2r+1)²,H,W].
pub fn run(
    shape: &[usize],
    x: &[f32],
    f: &[f32],
    radius: usize,
    iterations: usize,
    out: &mut [f32],
    threads: Threads,
) {
    let mut tmp = if iterations > 1 {
        vec![0.0f32; out.len()]
    } else {
        Vec::new()
    };
    let avx = simd::avx2_fma();
    for it in 0..iterations {
        // The pass writing `out` is the last one; before it, passes alternate with `tmp`.
        let to_out = (iterations - 1 - it) % 2 == 0;
        match (it == 0, to_out) {
            (true, true) => pass(shape, x, f, radius, out, threads, avx),
            (true, false) => pass(shape, x, f, radius, &mut tmp, threads, avx),
            (false, true) => pass(shape, &tmp, f, radius, out, threads, avx),
            (false, false) => pass(shape, out, f, radius, &mut tmp, threads, avx),
        }
    }
}

/// One pass `dst = LGA(src)`, parallel over (n, row).
fn pass(
    shape: &[usize],
    src: &[f32],
    f: &[f32],
    radius: usize,
    dst: &mut [f32],
    threads: Threads,
    avx: bool,
) {
    let (n, d, h, w) = (shape[0], shape[1], shape[2], shape[3]);
    let s = 2 * radius + 1;
    let taps = 3 * s * s;
    let (vol, hw) = (d * h * w, h * w);
    let shared = SharedOut::new(dst);
    pool::for_each_index(
        threads,
        n * h,
        || (),
        |_, item| {
            let (ni, y) = (item / h, item % h);
            let g = Geometry { d, h, w, r: radius };
            let xs = &src[ni * vol..(ni + 1) * vol];
            let fs = &f[ni * taps * hw..(ni + 1) * taps * hw];
            for x0 in (0..w).step_by(SEGMENT) {
                let x1 = (x0 + SEGMENT).min(w);
                for dd in 0..d {
                    // SAFETY: item (ni, y) is the only one writing row y of volume ni; each
                    // window is one row segment of one disparity plane and is dropped at once.
                    let o = unsafe { shared.slice(ni * vol + dd * hw + y * w + x0, x1 - x0) };
                    row_segment(&g, xs, fs, dd, y, x0, o, avx);
                }
            }
        },
    );
}

struct Geometry {
    d: usize,
    h: usize,
    w: usize,
    r: usize,
}

/// Output pixels `x0 .. x0 + o.len()` of row y, disparity dd.
#[allow(clippy::too_many_arguments)]
fn row_segment(
    g: &Geometry,
    x: &[f32],
    f: &[f32],
    dd: usize,
    y: usize,
    x0: usize,
    o: &mut [f32],
    avx: bool,
) {
    let x1 = x0 + o.len();
    // Vector chunks need all horizontal taps inside: x − r ≥ 0 and x + 7 + r < W.
    let (lo, hi) = (g.r.max(x0).min(x1), (g.w - g.r.min(g.w)).min(x1));
    let mut vec_end = lo;
    #[cfg(target_arch = "x86_64")]
    if avx && hi > lo {
        // SAFETY: AVX2 present; [lo, end) keeps every tap x ± r inside the row (see callee).
        vec_end = unsafe { chunks_avx2(g, x, f, dd, y, lo, hi, &mut o[lo - x0..]) };
    }
    let _ = avx;
    for xi in (x0..lo).chain(vec_end..x1) {
        o[xi - x0] = element(g, x, f, dd, y, xi);
    }
}

/// One output element, exactly as the reference.
fn element(g: &Geometry, x: &[f32], f: &[f32], dd: usize, y: usize, xi: usize) -> f32 {
    let (hw, r) = (g.h * g.w, g.r as isize);
    let s = 2 * g.r + 1;
    let centre = x[dd * hw + y * g.w + xi];
    let mut acc = 0.0f32;
    let mut j = 0;
    for od in -1isize..=1 {
        let dz = dd as isize + od;
        for dy in -r..=r {
            let yy = y as isize + dy;
            for dx in -r..=r {
                let xc = xi as isize + dx;
                let inside = dz >= 0
                    && (dz as usize) < g.d
                    && yy >= 0
                    && (yy as usize) < g.h
                    && xc >= 0
                    && (xc as usize) < g.w;
                let v = if inside {
                    x[dz as usize * hw + yy as usize * g.w + xc as usize]
                } else {
                    centre
                };
                acc += v * f[j * hw + y * g.w + xi];
                j += 1;
            }
        }
    }
    debug_assert_eq!(j, 3 * s * s);
    acc
}

/// Vector chunks of 8 pixels in `[lo, hi)` (where every horizontal tap is inside); `o[0]` is
/// pixel `lo`. Returns the first pixel not done.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn chunks_avx2(
    g: &Geometry,
    x: &[f32],
    f: &[f32],
    dd: usize,
    y: usize,
    lo: usize,
    hi: usize,
    o: &mut [f32],
) -> usize {
    use std::arch::x86_64::*;
    let (hw, w, r) = (g.h * g.w, g.w, g.r);
    let s = 2 * r + 1;
    assert!(
        x.len() == g.d * hw
            && f.len() == 3 * s * s * hw
            && lo >= r
            && hi + r <= w
            && o.len() >= hi - lo
    );
    let (xp, fp) = (x.as_ptr(), f.as_ptr());
    let zero = _mm256_setzero_ps();
    let mut xi = lo;
    while xi + 8 <= hi {
        let centre = _mm256_loadu_ps(xp.add(dd * hw + y * w + xi));
        let mut acc = zero;
        let mut j = 0;
        for od in 0..3 {
            // disparity dd + od − 1
            let dz = (dd + od).wrapping_sub(1);
            for dy in 0..s {
                let yy = (y + dy).wrapping_sub(r);
                let fb = fp.add(j * hw + y * w + xi);
                if dz < g.d && yy < g.h {
                    let xb = xp.add(dz * hw + yy * w + xi - r);
                    for dx in 0..s {
                        let v = _mm256_loadu_ps(xb.add(dx));
                        acc =
                            _mm256_add_ps(acc, _mm256_mul_ps(v, _mm256_loadu_ps(fb.add(dx * hw))));
                    }
                } else {
                    for dx in 0..s {
                        acc = _mm256_add_ps(
                            acc,
                            _mm256_mul_ps(centre, _mm256_loadu_ps(fb.add(dx * hw))),
                        );
                    }
                }
                j += s;
            }
        }
        _mm256_storeu_ps(o.as_mut_ptr().add(xi - lo), acc);
        xi += 8;
    }
    xi
}
