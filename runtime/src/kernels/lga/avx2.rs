//! LGA's AVX2 chunks of one row: the vector chunks inside the row ([`chunks_avx2`]) and its
//! ends, where horizontal taps leave the image ([`edge_chunk_avx2`]).

use super::{FRow, Geometry, TapRows, DGROUP, SEGMENT, TAP_STRIDE};

/// [`chunks_avx2`] for all disparities of `outs`: a full group at once, a partial one by one.
///
/// # Safety
/// AVX2 and FMA must be present.
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn chunks<const S: usize>(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    lo: usize,
    hi: usize,
    x0: usize,
    outs: &mut [&mut [f32]],
) -> usize {
    if outs.len() == DGROUP {
        return chunks_avx2::<DGROUP, S>(g, x, f, d0, y, lo, hi, x0, outs);
    }
    let mut end = lo;
    for (i, o) in outs.iter_mut().enumerate() {
        end = chunks_avx2::<1, S>(g, x, f, d0 + i, y, lo, hi, x0, std::slice::from_mut(o));
    }
    end
}

/// Vector chunks of 8 pixels in `[lo, hi)` (where every horizontal tap is inside) for the `G`
/// disparities `d0 ..`; `outs[i][p − x0]` is pixel p of disparity d0 + i. Returns the first
/// pixel not done. The G disparities are G independent accumulation chains (each in the
/// reference order) that share every filter load.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn chunks_avx2<const G: usize, const S: usize>(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    lo: usize,
    hi: usize,
    x0: usize,
    outs: &mut [&mut [f32]],
) -> usize {
    use std::arch::x86_64::*;
    let (hw, w, r) = (g.h * g.w, g.w, g.r);
    // The window width is a constant so that the dx loops unroll into immediate offsets.
    let s = S;
    assert!(
        2 * r + 1 == S
            && x.len() == g.d * hw
            && f.buf.len() == 3 * s * s * TAP_STRIDE
            && f.x0 == x0
            && hi - x0 <= SEGMENT
            && lo >= r
            && hi + r <= w
            && d0 + G <= g.d
    );
    assert!(outs.len() == G && outs.iter().all(|o| o.len() + x0 >= hi) && lo >= x0);
    let (xp, fp) = (x.as_ptr(), f.buf.as_ptr());
    // Chunk starts: lo, lo + 8, …, and a last chunk ending exactly at hi (it may overlap the
    // previous one; recomputing an element gives the same bits), so no pixel of [lo, hi) is
    // left to the scalar path when hi − lo ≥ 8.
    let n8 = (hi - lo) / 8;
    let last = !(hi - lo).is_multiple_of(8) && n8 > 0;
    let TapRows {
        off,
        step,
        all_inside,
    } = TapRows::<G>::new(g, S, d0, y);
    for c in 0..n8 + last as usize {
        let xi = if c < n8 { lo + 8 * c } else { hi - 8 };
        let mut acc = [_mm256_setzero_ps(); G];
        for t in 0..3 * S {
            let base: [*const f32; G] = std::array::from_fn(|i| xp.add(off[t][i] + xi));
            let fb = fp.add(t * S * TAP_STRIDE + xi - x0);
            if all_inside[t] {
                // the common case: every tap row of the group is inside the volume
                for dx in 0..S {
                    let fv = _mm256_loadu_ps(fb.add(dx * TAP_STRIDE));
                    for i in 0..G {
                        acc[i] = _mm256_add_ps(
                            acc[i],
                            _mm256_mul_ps(_mm256_loadu_ps(base[i].add(dx)), fv),
                        );
                    }
                }
            } else {
                for dx in 0..S {
                    let fv = _mm256_loadu_ps(fb.add(dx * TAP_STRIDE));
                    for i in 0..G {
                        let v = _mm256_loadu_ps(base[i].add(dx * step[t][i]));
                        acc[i] = _mm256_add_ps(acc[i], _mm256_mul_ps(v, fv));
                    }
                }
            }
        }
        for i in 0..G {
            _mm256_storeu_ps(outs[i].as_mut_ptr().add(xi - x0), acc[i]);
        }
    }
    if n8 > 0 {
        hi
    } else {
        lo
    }
}

/// [`edge_chunk_avx2`] for all disparities of `outs`: a full group at once, a partial one by
/// one (window widths 3 and 5; a radius of 0 has no row ends).
///
/// # Safety
/// As [`edge_chunk_avx2`].
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn edge_chunks(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    cx: usize,
    keep: std::ops::Range<usize>,
    outs: &mut [&mut [f32]],
) {
    match (outs.len() == DGROUP, 2 * g.r + 1) {
        (true, 3) => edge_chunk_avx2::<DGROUP, 3>(g, x, f, d0, y, cx, keep, outs),
        (true, 5) => edge_chunk_avx2::<DGROUP, 5>(g, x, f, d0, y, cx, keep, outs),
        (_, s) => {
            for (i, o) in outs.iter_mut().enumerate() {
                let (o, keep) = (std::slice::from_mut(o), keep.clone());
                match s {
                    3 => edge_chunk_avx2::<1, 3>(g, x, f, d0 + i, y, cx, keep, o),
                    5 => edge_chunk_avx2::<1, 5>(g, x, f, d0 + i, y, cx, keep, o),
                    _ => unreachable!("edges() sends only radii 1 and 2 here"),
                }
            }
        }
    }
}

/// Pixels `keep` (within [cx, cx + 8)) of row y for the G disparities d0 .., exactly as
/// [`element`](super::element): the 8 pixels from cx as one vector per disparity (G independent
/// accumulation chains, each in the reference order, sharing each filter load); the lanes whose tap
/// leaves the row take the pixel's centre value (a blend), and the tap rows outside the volume read
/// it through [`TapRows`] (step 0 from the centre). The window width is a constant so that the tap
/// loops unroll: with a run-time width and every tap address recomputed per load, an edge chunk
/// took about three vector chunks' time (`perf`: a tenth of a GANet-sized run). `outs[i][p − f.x0]`
/// is pixel p of disparity d0 + i.
///
/// # Safety
/// AVX2 present; [cx, cx + 8) inside the row and the segment of `f`.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn edge_chunk_avx2<const G: usize, const S: usize>(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    cx: usize,
    keep: std::ops::Range<usize>,
    outs: &mut [&mut [f32]],
) {
    use std::arch::x86_64::*;
    let (hw, w, r) = (g.h * g.w, g.w, g.r);
    assert!(x.len() == g.d * hw && f.buf.len() == 3 * S * S * TAP_STRIDE && S == 2 * r + 1);
    assert!(cx + 8 <= w && cx >= f.x0 && cx + 8 - f.x0 <= SEGMENT && d0 + G <= g.d && y < g.h);
    assert!(outs.len() == G && keep.start >= cx && keep.end <= cx + 8);
    assert!(outs.iter().all(|o| keep.end - f.x0 <= o.len()));
    let TapRows { off, step, .. } = TapRows::<G>::new(g, S, d0, y);
    let xp = x.as_ptr();
    let centre: [__m256; G] =
        std::array::from_fn(|i| _mm256_loadu_ps(xp.add((d0 + i) * hw + y * w + cx)));
    // Per dx: which lanes' taps (pixel cx + l + dx − r) are inside the row.
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let inside_row: [__m256i; S] = std::array::from_fn(|dx| {
        let pix = _mm256_add_epi32(lane, _mm256_set1_epi32((cx + dx) as i32 - r as i32));
        _mm256_andnot_si256(
            _mm256_cmpgt_epi32(_mm256_setzero_si256(), pix),
            _mm256_cmpgt_epi32(_mm256_set1_epi32(w as i32), pix),
        )
    });
    let all_in: [bool; S] =
        std::array::from_fn(|dx| _mm256_movemask_ps(_mm256_castsi256_ps(inside_row[dx])) == 0xff);
    let fb = f.buf.as_ptr().add(cx - f.x0);
    let mut acc = [_mm256_setzero_ps(); G];
    for t in 0..3 * S {
        let fr = fb.add(t * S * TAP_STRIDE);
        for dx in 0..S {
            let fv = _mm256_loadu_ps(fr.add(dx * TAP_STRIDE));
            for i in 0..G {
                let q = off[t][i].wrapping_add(cx + dx * step[t][i]);
                let v = if all_in[dx] {
                    _mm256_loadu_ps(xp.add(q))
                } else {
                    // The lanes outside the row read the neighbouring row (blended away
                    // below); only where that would leave the volume (its first and last
                    // pixels) a masked load, whose masked-off lanes are not accessed.
                    let ok = inside_row[dx];
                    let l = if q < x.len() && x.len() - q >= 8 {
                        _mm256_loadu_ps(xp.add(q))
                    } else {
                        _mm256_maskload_ps(xp.wrapping_add(q), ok)
                    };
                    _mm256_blendv_ps(centre[i], l, _mm256_castsi256_ps(ok))
                };
                acc[i] = _mm256_add_ps(acc[i], _mm256_mul_ps(v, fv));
            }
        }
    }
    for (o, a) in outs.iter_mut().zip(acc) {
        let mut lanes = [0.0f32; 8];
        _mm256_storeu_ps(lanes.as_mut_ptr(), a);
        for p in keep.clone() {
            o[p - f.x0] = lanes[p - cx];
        }
    }
}
