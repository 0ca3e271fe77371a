//! LGA's two-row AVX2 kernel: rows y and y + 1 of a group of [`DGROUP`] disparities at once,
//! each input vector loaded once for both rows.

use super::{FRow, Geometry, DGROUP, SEGMENT, TAP_STRIDE};

/// How far ahead (floats) the pair kernel prefetches its input rows: every other chunk, one
/// line of each of its (DGROUP + 2)·(2r + 2) input row streams, two chunks ahead. The streams
/// are disparity planes H·W apart, too many for the hardware prefetchers. Measured on a 2-core
/// Zen 3 VM, [1,193,288,528] ×2, 2 threads, 6 alternating rounds: 163–212 ms against 187–213
/// without (24 floats ahead: 167–206; 32: 173–243).
const PREFETCH_AHEAD: usize = 16;

/// Vector chunks of 8 pixels in `[lo, hi)` of rows y and y + 1 for the [`DGROUP`] disparities `d0
/// ..` (all taps inside the volume, see [`pair_fits`](super::segment::pair_fits)); `outs[k][i][p −
/// x0]` is pixel p of row y + k, disparity d0 + i. Returns the first pixel not done.
///
/// The two rows' windows share S of their S + 1 input rows, so each input vector is loaded once
/// for both rows (and each filter vector once for the whole group): about 58 loads per 8
/// outputs instead of 84, fewer than the 75 multiplies. Each of the 12 accumulators still sees
/// its taps in the reference order (od, dy, dx).
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn pair_chunks_avx2<const S: usize>(
    g: &Geometry,
    x: &[f32],
    f: [&FRow; 2],
    d0: usize,
    y: usize,
    lo: usize,
    hi: usize,
    x0: usize,
    outs0: &mut [&mut [f32]],
    outs1: &mut [&mut [f32]],
) -> usize {
    use std::arch::x86_64::*;
    let (hw, w, r) = (g.h * g.w, g.w, g.r);
    assert!(
        2 * r + 1 == S
            && x.len() == g.d * hw
            && f.iter()
                .all(|f| f.buf.len() == 3 * S * S * TAP_STRIDE && f.x0 == x0)
            && hi - x0 <= SEGMENT
            && lo >= r
            && lo >= x0
            && hi + r <= w
            && d0 >= 1
            && d0 + DGROUP < g.d
            && y >= r
            && y + 1 + r < g.h
    );
    assert!(outs0.len() == DGROUP && outs1.len() == DGROUP);
    assert!(outs0.iter().chain(outs1.iter()).all(|o| o.len() + x0 >= hi));
    let (xp, fp0, fp1) = (x.as_ptr(), f[0].buf.as_ptr(), f[1].buf.as_ptr());
    // chunk starts as in chunks_avx2: the last chunk ends exactly at hi
    let n8 = (hi - lo) / 8;
    let last = !(hi - lo).is_multiple_of(8) && n8 > 0;
    for c in 0..n8 + last as usize {
        let xi = if c < n8 { lo + 8 * c } else { hi - 8 };
        if c % 2 == 0 {
            for p in 0..DGROUP + 2 {
                for k in 0..=S {
                    // (a hint: it never faults, so the address may wrap past the volume)
                    let row = (d0 + p - 1) * hw + (y - r + k) * w + xi - r;
                    let a = xp.wrapping_add(row + PREFETCH_AHEAD);
                    _mm_prefetch::<_MM_HINT_T0>(a as *const i8);
                }
            }
        }
        let mut acc = [[_mm256_setzero_ps(); DGROUP]; 2];
        // input row k (k = 0..=S) of od is y − r + k: dy = k for row y (k < S), k − 1 for
        // y + 1
        let xrow = |od: usize| xp.add((d0 + od - 1) * hw + (y - r) * w + xi - r);
        let f0 = |od: usize| fp0.add(od * S * S * TAP_STRIDE + xi - x0);
        let f1 = |od: usize| fp1.add(od * S * S * TAP_STRIDE + xi - x0);
        input_row::<S, true, false>(&mut acc, xrow(0), hw, f0(0), f0(0));
        for od in 0..3 {
            let (xr, fa0, fa1) = (xrow(od), f0(od), f1(od));
            for k in 1..S {
                let (fa, fb) = (
                    fa0.add(k * S * TAP_STRIDE),
                    fa1.add((k - 1) * S * TAP_STRIDE),
                );
                input_row::<S, true, true>(&mut acc, xr.add(k * w), hw, fa, fb);
            }
            let fb = fa1.add((S - 1) * S * TAP_STRIDE);
            if od < 2 {
                // row y + 1's last tap row of od with row y's first of od + 1: each row's
                // accumulators still see their taps in order
                two_rows::<S>(&mut acc, xr.add(S * w), xrow(od + 1), hw, fb, f0(od + 1));
            } else {
                input_row::<S, false, true>(&mut acc, xr.add(S * w), hw, fb, fb);
            }
        }
        for i in 0..DGROUP {
            _mm256_storeu_ps(outs0[i].as_mut_ptr().add(xi - x0), acc[0][i]);
            _mm256_storeu_ps(outs1[i].as_mut_ptr().add(xi - x0), acc[1][i]);
        }
    }
    if n8 > 0 {
        hi
    } else {
        lo
    }
}

/// The S horizontal taps of one input row (`xrow`, disparity planes `hw` apart) for the rows
/// that use it: row y with filter taps `f0` if `R0`, row y + 1 with `f1` if `R1`.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn input_row<const S: usize, const R0: bool, const R1: bool>(
    acc: &mut [[std::arch::x86_64::__m256; DGROUP]; 2],
    xrow: *const f32,
    hw: usize,
    f0: *const f32,
    f1: *const f32,
) {
    use std::arch::x86_64::*;
    for dx in 0..S {
        let zero = _mm256_setzero_ps();
        let fv0 = if R0 {
            _mm256_loadu_ps(f0.add(dx * TAP_STRIDE))
        } else {
            zero
        };
        let fv1 = if R1 {
            _mm256_loadu_ps(f1.add(dx * TAP_STRIDE))
        } else {
            zero
        };
        // `i` also selects the disparity plane of the input, so it stays an index
        #[allow(clippy::needless_range_loop)]
        for i in 0..DGROUP {
            let v = _mm256_loadu_ps(xrow.add(i * hw + dx));
            if R0 {
                acc[0][i] = _mm256_add_ps(acc[0][i], _mm256_mul_ps(v, fv0));
            }
            if R1 {
                acc[1][i] = _mm256_add_ps(acc[1][i], _mm256_mul_ps(v, fv1));
            }
        }
    }
}

/// Two half rows of [`input_row`] at once: row y + 1's taps `f1` over the input row `xa` and
/// row y's taps `f0` over the input row `xb` (of other planes).
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn two_rows<const S: usize>(
    acc: &mut [[std::arch::x86_64::__m256; DGROUP]; 2],
    xa: *const f32,
    xb: *const f32,
    hw: usize,
    f1: *const f32,
    f0: *const f32,
) {
    use std::arch::x86_64::*;
    for dx in 0..S {
        let fv1 = _mm256_loadu_ps(f1.add(dx * TAP_STRIDE));
        let fv0 = _mm256_loadu_ps(f0.add(dx * TAP_STRIDE));
        #[allow(clippy::needless_range_loop)]
        for i in 0..DGROUP {
            let v = _mm256_loadu_ps(xa.add(i * hw + dx));
            acc[1][i] = _mm256_add_ps(acc[1][i], _mm256_mul_ps(v, fv1));
            let u = _mm256_loadu_ps(xb.add(i * hw + dx));
            acc[0][i] = _mm256_add_ps(acc[0][i], _mm256_mul_ps(u, fv0));
        }
    }
}
