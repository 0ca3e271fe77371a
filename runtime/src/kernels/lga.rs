//! `LocalGuidedAggregation` (spec §2): a per-pixel 3×(2r+1)×(2r+1) filter, `iterations` times.
//!
//! **Order of operations.** Each output element sums its taps in the reference order
//! (od = −1..1, dy = −r..r, dx = −r..r) starting from 0 with separate multiply and add, and an
//! out-of-range tap reads the centre value, so the result is bit-identical to `dafc_ops`.
//!
//! **Threads and memory.** One pass is parallel over (n, band of [`BAND`] image rows) work
//! items; each item writes those rows of every disparity plane, walking the band innermost so
//! the input rows it shares stay in cache. Inside an item the row is cut into [`SEGMENT`]-pixel
//! segments whose filter taps are packed into a contiguous scratch (in F they are H·W apart
//! and would collide in a few cache sets), so that they stay in L2 while all D disparities
//! stream through them. The passes are separated by a barrier (each pass is one parallel call);
//! they ping-pong between `out` and one scratch volume so that the last pass lands in `out`.
//!
//! **SIMD.** 8 neighbouring pixels per vector; [`DGROUP`] disparities of two rows are computed
//! together ([`pair_chunks_avx2`]): each input vector feeds both rows and each filter vector
//! the whole group, so the kernel is bound by the multiplies rather than the loads; its input
//! rows are prefetched two chunks ahead ([`PREFETCH_AHEAD`]). The input rows that only one of
//! the two rows reads (the first and the last of each od) ran at a third of the others' rate
//! (`perf`: a third of the kernel's samples for a fifth of its work); the last of one od and
//! the first of the next now run as one step ([`two_rows`]). Rows and disparities at the
//! volume's edges (whose taps read the centre value) run one row at a time ([`chunks_avx2`]).
//! The first and last 8 pixels of a row, where horizontal taps leave the image, run as whole
//! vectors with those taps blended to the centre value ([`edge_chunk_avx2`], [`vector_span`]:
//! one-by-one on the scalar path they took 13% of a GANet-sized run for 0.8% of its pixels);
//! only segments narrower than a vector and radii above 2 are scalar.
//!
//! **Portable path** (no AVX2, or forced; what aarch64 runs): the same chunks of 8 pixels, one
//! row at a time, over `[f32; 8]` lanes that LLVM turns into SSE2 or NEON vectors
//! ([`chunks_lanes`]); the row ends pixel by pixel ([`element`]). The same bits as pixel by
//! pixel throughout, which took 5.17 s for GANet's LGA ×2 on 2 threads of a Zen 3 VM (0.40 s
//! this way, `cargo bench`).

use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;

/// Pixels per segment of a row (see the module docs).
const SEGMENT: usize = 128;
/// Floats from one tap to the next in the packed filter segment: 9 cache lines, not 8. With
/// 512 bytes (8 lines: a power of two) the 3(2r+1)² tap rows of a pixel fall into 8 of the
/// L1's 64 sets, 150 rows for a pair of rows, and evict each other between the disparity
/// groups; at 576 bytes they spread over all 64 sets (cachegrind, 32 KiB 8-way L1: the pair
/// kernel's L1 read misses 712 K → 447 K at [1,25,24,528]).
const TAP_STRIDE: usize = SEGMENT + 16;
/// How far ahead (floats) the pair kernel prefetches its input rows: every other chunk, one
/// line of each of its (DGROUP + 2)·(2r + 2) input row streams, two chunks ahead. The streams
/// are disparity planes H·W apart, too many for the hardware prefetchers. Measured on a 2-core
/// Zen 3 VM, [1,193,288,528] ×2, 2 threads, 6 alternating rounds: 163–212 ms against 187–213
/// without (24 floats ahead: 167–206; 32: 173–243).
const PREFETCH_AHEAD: usize = 16;
/// Output rows per work item (see [`pass`]).
const BAND: usize = 4;
/// Disparities computed together: independent accumulation chains that hide the add latency
/// and share each filter load. Two rows of six (12 accumulators) fit the 16 vector registers
/// with the two rows' filter vectors, the input vector and a product.
const DGROUP: usize = 6;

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
    // 117 MB at GANet's size, kept for the next call (see `kept`); every pass writes all of
    // its destination before the next reads it
    let mut tmp = super::kept::take(if iterations > 1 { out.len() } else { 0 });
    let avx = simd::avx2_fma();
    for it in 0..iterations {
        // The pass writing `out` is the last one; before it, passes alternate with `tmp`.
        let to_out = (iterations - 1 - it).is_multiple_of(2);
        match (it == 0, to_out) {
            (true, true) => pass(shape, x, f, radius, out, threads, avx),
            (true, false) => pass(shape, x, f, radius, &mut tmp, threads, avx),
            (false, true) => pass(shape, &tmp, f, radius, out, threads, avx),
            (false, false) => pass(shape, out, f, radius, &mut tmp, threads, avx),
        }
    }
}

/// One pass `dst = LGA(src)`, parallel over (n, band of [`BAND`] rows).
///
/// A band's rows share most of their input rows (y ± r): walking the band inside each
/// (segment, disparity group) reads every input row segment about (BAND + 2r)/BAND times
/// instead of 2r + 1 times, while it is still in L1/L2.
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
    let bands = h.div_ceil(BAND);
    let shared = SharedOut::new(dst);
    pool::for_each_index(
        threads,
        n * bands,
        // on a cache line: a `Vec` this size is 16 bytes past one (glibc's mmap'd blocks), and
        // every other chunk's filter loads then crossed a line (a Zen 2 VM, [1,193,288,528] ×2,
        // calls interleaved: 0.93–1.00 of the time, median of six runs ~0.97)
        || crate::alloc::Aligned::zeroed(BAND * taps * TAP_STRIDE),
        |fseg, item| {
            let (ni, y0) = (item / bands, item % bands * BAND);
            let y1 = (y0 + BAND).min(h);
            let g = Geometry { d, h, w, r: radius };
            let xs = &src[ni * vol..(ni + 1) * vol];
            let fs = &f[ni * taps * hw..(ni + 1) * taps * hw];
            for x0 in (0..w).step_by(SEGMENT) {
                let x1 = (x0 + SEGMENT).min(w);
                // The segment's filter taps, packed per row: the planes of F are H·W apart,
                // which maps all 3(2r+1)² rows onto a few cache sets; packed they do not collide.
                for y in y0..y1 {
                    let fb = (y - y0) * taps * TAP_STRIDE;
                    for j in 0..taps {
                        let src = j * hw + y * w;
                        fseg[fb + j * TAP_STRIDE..fb + j * TAP_STRIDE + x1 - x0]
                            .copy_from_slice(&fs[src + x0..src + x1]);
                    }
                }
                for d0 in (0..d).step_by(DGROUP) {
                    let dg = DGROUP.min(d - d0);
                    let mut y = y0;
                    while y < y1 {
                        let fr = |y: usize| {
                            let fb = (y - y0) * taps * TAP_STRIDE;
                            FRow {
                                buf: &fseg[fb..fb + taps * TAP_STRIDE],
                                x0,
                            }
                        };
                        // SAFETY: item (ni, band) is the only one writing rows y0..y1 of volume
                        // ni; the windows are row segments of distinct disparity planes or rows
                        // (disjoint) and are dropped before the next ones are made.
                        // (an array, not a Vec: one allocation per row segment and group was
                        // 4% of a run)
                        let row_outs = |y: usize| -> [&mut [f32]; DGROUP] {
                            std::array::from_fn(|i| match i < dg {
                                true => unsafe {
                                    shared.slice(ni * vol + (d0 + i) * hw + y * w + x0, x1 - x0)
                                },
                                false => &mut [],
                            })
                        };
                        if y + 1 < y1 && avx && pair_fits(&g, d0, dg, y) {
                            let (mut o0, mut o1) = (row_outs(y), row_outs(y + 1));
                            pair_segment(
                                &g,
                                xs,
                                [&fr(y), &fr(y + 1)],
                                d0,
                                y,
                                x0,
                                [&mut o0[..dg], &mut o1[..dg]],
                            );
                            y += 2;
                        } else {
                            let mut o = row_outs(y);
                            row_segment(&g, xs, &fr(y), d0, y, x0, &mut o[..dg], avx);
                            y += 1;
                        }
                    }
                }
            }
        },
    );
}

/// The filter taps of one row segment: tap j of pixel xi is `buf[j·TAP_STRIDE + xi − x0]`
/// ([`TAP_STRIDE`] ≥ the segment's width).
struct FRow<'a> {
    buf: &'a [f32],
    x0: usize,
}

struct Geometry {
    d: usize,
    h: usize,
    w: usize,
    r: usize,
}

/// Output pixels `x0 .. x0 + outs[i].len()` of row y for disparities `d0 + i`.
#[allow(clippy::too_many_arguments)]
fn row_segment(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    x0: usize,
    outs: &mut [&mut [f32]],
    avx: bool,
) {
    let x1 = x0 + outs[0].len();
    let (lo, hi) = vector_span(g, x0, x1, avx);
    let mut vec_end = lo;
    #[cfg(target_arch = "x86_64")]
    if avx && hi > lo {
        // SAFETY: AVX2 present; [lo, hi) keeps every tap x ± r inside the row (see callee).
        // Window widths 1, 3, 5 (radius 0..2, every model uses 2) get unrolled vector code;
        // larger radii run the scalar path.
        vec_end = unsafe {
            match 2 * g.r + 1 {
                1 => chunks::<1>(g, x, f, d0, y, lo, hi, x0, outs),
                3 => chunks::<3>(g, x, f, d0, y, lo, hi, x0, outs),
                5 => chunks::<5>(g, x, f, d0, y, lo, hi, x0, outs),
                _ => lo,
            }
        };
    }
    if !avx && hi > lo {
        vec_end = match 2 * g.r + 1 {
            1 => chunks_portable::<1>(g, x, f, d0, y, lo, hi, x0, outs),
            3 => chunks_portable::<3>(g, x, f, d0, y, lo, hi, x0, outs),
            5 => chunks_portable::<5>(g, x, f, d0, y, lo, hi, x0, outs),
            _ => lo,
        };
    }
    edges(g, x, f, d0, y, x0, [(x0, lo), (vec_end, x1)], outs, avx);
}

/// The pixels [lo, hi) of the segment [x0, x1) that the vector chunks compute: all their
/// horizontal taps inside the row (x − r ≥ 0 and x + 7 + r < W). On the AVX2 path the row
/// ends left to the edge chunks are whole vectors (r rounded up to 8), so that each edge chunk
/// computes 8 pixels, not r of them beside 8 − r that a vector chunk computes again: a row
/// of 528 pixels runs 66 chunks instead of 68, and narrow rows (24–40 pixels) take 0.8 of the
/// time (one thread, calls interleaved). The portable path's row ends run pixel by pixel, so
/// there they stay r wide.
fn vector_span(g: &Geometry, x0: usize, x1: usize, avx: bool) -> (usize, usize) {
    let e = if avx && g.r <= 2 {
        g.r.next_multiple_of(8)
    } else {
        g.r
    };
    let lo = e.max(x0).min(x1);
    (lo, (g.w - e.min(g.w)).min(x1).max(lo))
}

/// Where each of the 3·S tap rows (od, dy) of row y reads for each disparity of the group
/// d0 .., relative to a chunk's start, and with which step per dx: 1 inside the volume, 0 (the
/// centre value for every dx) outside. It does not depend on the chunk, so the vector kernels
/// build it once per call.
struct TapRows<const G: usize> {
    off: [[usize; G]; 15],
    step: [[usize; G]; 15],
    /// every disparity's tap row t is inside the volume
    all_inside: [bool; 15],
}

impl<const G: usize> TapRows<G> {
    fn new(g: &Geometry, s: usize, d0: usize, y: usize) -> Self {
        assert!(s <= 5 && s == 2 * g.r + 1);
        let (hw, w, r) = (g.h * g.w, g.w, g.r);
        let mut t = TapRows {
            off: [[0; G]; 15],
            step: [[0; G]; 15],
            all_inside: [true; 15],
        };
        for od in 0..3 {
            for dy in 0..s {
                let row = od * s + dy;
                let yy = (y + dy).wrapping_sub(r);
                for i in 0..G {
                    let dz = (d0 + i + od).wrapping_sub(1);
                    if dz < g.d && yy < g.h {
                        (t.off[row][i], t.step[row][i]) = (dz * hw + yy * w - r, 1);
                    } else {
                        t.off[row][i] = (d0 + i) * hw + y * w;
                        t.all_inside[row] = false;
                    }
                }
            }
        }
        t
    }
}

/// [`chunks_lanes`] for all disparities of `outs`: a full group at once, a partial one by one.
#[allow(clippy::too_many_arguments)]
fn chunks_portable<const S: usize>(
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
        return chunks_lanes::<DGROUP, S>(g, x, f, d0, y, lo, hi, x0, outs);
    }
    let mut end = lo;
    for (i, o) in outs.iter_mut().enumerate() {
        end = chunks_lanes::<1, S>(g, x, f, d0 + i, y, lo, hi, x0, std::slice::from_mut(o));
    }
    end
}

/// The portable path's chunks of 8 pixels in `[lo, hi)` for the `G` disparities `d0 ..`, as
/// [`chunks_avx2`] walks them, over `[f32; 8]` lanes that LLVM turns into SSE2 or NEON vectors:
/// each filter load feeds the G disparities, a separate multiply and add per tap in the
/// reference order, so the results are bit-identical to [`element`]. Returns the first pixel
/// not done.
#[allow(clippy::too_many_arguments)]
fn chunks_lanes<const G: usize, const S: usize>(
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
    let (w, r) = (g.w, g.r);
    assert!(2 * r + 1 == S && S <= 5 && f.x0 == x0 && lo >= r && lo >= x0 && hi + r <= w);
    assert!(outs.len() == G && d0 + G <= g.d);
    let n8 = (hi - lo) / 8;
    let last = !(hi - lo).is_multiple_of(8) && n8 > 0;
    let TapRows { off, step, .. } = TapRows::<G>::new(g, S, d0, y);
    for c in 0..n8 + last as usize {
        let xi = if c < n8 { lo + 8 * c } else { hi - 8 };
        let mut acc = [[0.0f32; 8]; G];
        for t in 0..3 * S {
            let fb = t * S * TAP_STRIDE + xi - x0;
            for dx in 0..S {
                let fv = &f.buf[fb + dx * TAP_STRIDE..][..8];
                for (i, a) in acc.iter_mut().enumerate() {
                    let q = off[t][i] + xi + dx * step[t][i];
                    let v = &x[q..q + 8];
                    for l in 0..8 {
                        a[l] += v[l] * fv[l];
                    }
                }
            }
        }
        for (o, a) in outs.iter_mut().zip(&acc) {
            o[xi - x0..xi - x0 + 8].copy_from_slice(a);
        }
    }
    if n8 > 0 {
        hi
    } else {
        lo
    }
}

/// Whether rows y and y + 1 of the disparities `d0 .. d0 + dg` can run [`pair_segment`]: a full
/// group whose every tap row and disparity is inside the volume, for a window the vector code
/// unrolls.
fn pair_fits(g: &Geometry, d0: usize, dg: usize, y: usize) -> bool {
    dg == DGROUP && d0 >= 1 && d0 + dg < g.d && y >= g.r && y + 1 + g.r < g.h && g.r <= 2
}

/// [`row_segment`] for rows y and y + 1 at once (see [`pair_chunks_avx2`]); only called where
/// [`pair_fits`] and AVX2 is present.
fn pair_segment(
    g: &Geometry,
    x: &[f32],
    f: [&FRow; 2],
    d0: usize,
    y: usize,
    x0: usize,
    outs: [&mut [&mut [f32]]; 2],
) {
    let [o0, o1] = outs;
    let x1 = x0 + o0[0].len();
    let (lo, hi) = vector_span(g, x0, x1, true);
    let mut vec_end = lo;
    #[cfg(target_arch = "x86_64")]
    if hi > lo {
        // SAFETY: the caller checked AVX2; [lo, hi) keeps every tap x ± r inside the row.
        vec_end = unsafe {
            match 2 * g.r + 1 {
                1 => pair_chunks_avx2::<1>(g, x, f, d0, y, lo, hi, x0, o0, o1),
                3 => pair_chunks_avx2::<3>(g, x, f, d0, y, lo, hi, x0, o0, o1),
                _ => pair_chunks_avx2::<5>(g, x, f, d0, y, lo, hi, x0, o0, o1),
            }
        };
    }
    for (k, rows) in [o0, o1].into_iter().enumerate() {
        edges(
            g,
            x,
            f[k],
            d0,
            y + k,
            x0,
            [(x0, lo), (vec_end, x1)],
            rows,
            true,
        );
    }
}

/// The pixels of row y in the `parts` ([a, b) ranges of the segment starting at x0) that the
/// vector chunks leave (see [`vector_span`]): the row's ends, where horizontal taps leave the
/// image, for every disparity of `outs`. With AVX2 and a segment of at least 8 pixels they run
/// [`edge_chunk_avx2`] (8 pixels at a time, the taps outside the row blended to the centre
/// value); otherwise, and for windows wider than 5, [`element`] one by one.
#[allow(clippy::too_many_arguments)]
fn edges(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    x0: usize,
    parts: [(usize, usize); 2],
    outs: &mut [&mut [f32]],
    avx: bool,
) {
    let x1 = x0 + outs[0].len();
    for (a, b) in parts {
        if a >= b {
            continue;
        }
        #[cfg(target_arch = "x86_64")]
        // (the lane masks are 32-bit pixel indices)
        if avx && x1 - x0 >= 8 && (1..=2).contains(&g.r) && g.w < i32::MAX as usize {
            // chunks of 8 from a, the last one ending at b, all inside the segment
            let mut c = a;
            while c < b {
                let (cx, keep) = (c.min(x1 - 8), c..b.min(c + 8));
                // SAFETY: AVX2 present; [cx, cx + 8) lies in the segment and the row.
                unsafe { edge_chunks(g, x, f, d0, y, cx, keep, outs) };
                c += 8;
            }
            continue;
        }
        let _ = avx;
        for (i, o) in outs.iter_mut().enumerate() {
            for xi in a..b {
                o[xi - x0] = element(g, x, f, d0 + i, y, xi);
            }
        }
    }
}

/// [`edge_chunk_avx2`] for all disparities of `outs`: a full group at once, a partial one by
/// one (window widths 3 and 5; a radius of 0 has no row ends).
///
/// # Safety
/// As [`edge_chunk_avx2`].
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
unsafe fn edge_chunks(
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
/// [`element`]: the 8 pixels from cx as one vector per disparity (G independent accumulation
/// chains, each in the reference order, sharing each filter load); the lanes whose tap leaves
/// the row take the pixel's centre value (a blend), and the tap rows outside the volume read
/// it through [`TapRows`] (step 0 from the centre). The window width is a constant so that
/// the tap loops unroll: with a run-time width and every tap address recomputed per load, an
/// edge chunk took about three vector chunks' time (`perf`: a tenth of a GANet-sized run).
/// `outs[i][p − f.x0]` is pixel p of disparity d0 + i.
///
/// # Safety
/// AVX2 present; [cx, cx + 8) inside the row and the segment of `f`.
#[cfg(target_arch = "x86_64")]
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

/// One output element, exactly as the reference.
fn element(g: &Geometry, x: &[f32], f: &FRow, dd: usize, y: usize, xi: usize) -> f32 {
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
                acc += v * f.buf[j * TAP_STRIDE + xi - f.x0];
                j += 1;
            }
        }
    }
    debug_assert_eq!(j, 3 * s * s);
    acc
}

/// [`chunks_avx2`] for all disparities of `outs`: a full group at once, a partial one by one.
///
/// # Safety
/// AVX2 and FMA must be present.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
unsafe fn chunks<const S: usize>(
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
#[cfg(target_arch = "x86_64")]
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

/// Vector chunks of 8 pixels in `[lo, hi)` of rows y and y + 1 for the [`DGROUP`] disparities
/// `d0 ..` (all taps inside the volume, see [`pair_fits`]); `outs[k][i][p − x0]` is pixel p of
/// row y + k, disparity d0 + i. Returns the first pixel not done.
///
/// The two rows' windows share S of their S + 1 input rows, so each input vector is loaded once
/// for both rows (and each filter vector once for the whole group): about 58 loads per 8
/// outputs instead of 84, fewer than the 75 multiplies. Each of the 12 accumulators still sees
/// its taps in the reference order (od, dy, dx).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn pair_chunks_avx2<const S: usize>(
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
#[cfg(target_arch = "x86_64")]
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
#[cfg(target_arch = "x86_64")]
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
