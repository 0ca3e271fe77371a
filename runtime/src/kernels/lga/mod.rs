//! `LocalGuidedAggregation` (spec §2): a per-pixel 3×(2r+1)×(2r+1) filter, `iterations`
//! times.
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
//! together ([`pair::pair_chunks_avx2`]): each input vector feeds both rows and each filter vector
//! the whole group, so the kernel is bound by the multiplies rather than the loads; its input rows
//! are prefetched two chunks ahead (`pair::PREFETCH_AHEAD`). The input rows that only one of the
//! two rows reads (the first and the last of each od) ran at a third of the others' rate (`perf`: a
//! third of the kernel's samples for a fifth of its work); the last of one od and the first of the
//! next now run as one step (`pair::two_rows`). Rows and disparities at the volume's edges (whose
//! taps read the centre value) run one row at a time ([`avx2::chunks_avx2`]). The first and last 8
//! pixels of a row, where horizontal taps leave the image, run as whole vectors with those taps
//! blended to the centre value ([`avx2::edge_chunk_avx2`], `segment::vector_span`: one-by-one on
//! the scalar path they took 13% of a GANet-sized run for 0.8% of its pixels); only segments
//! narrower than a vector and radii above 2 are scalar.
//!
//! **Portable path** (no AVX2, or forced; what aarch64 runs): the same chunks of 8 pixels, one
//! row at a time, over `[f32; 8]` lanes that LLVM turns into SSE2 or NEON vectors
//! (`portable::chunks_lanes`); the row ends pixel by pixel ([`element`]). The same bits as pixel by
//! pixel throughout, which took 5.17 s for GANet's LGA ×2 on 2 threads of a Zen 3 VM (0.40 s
//! this way, `cargo bench`).
//!
//! The files: [`segment`] sends a row segment's pixels to the kernels, [`avx2`] the
//! single-row vector chunks and the row ends, [`pair`] the two-row kernel, [`portable`] the
//! portable chunks; here the passes, the packed filter segments and the reference-order
//! [`element`].

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod pair;
mod portable;
mod segment;

use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;

use segment::{pair_fits, pair_segment, row_segment};

/// Pixels per segment of a row (see the module docs).
const SEGMENT: usize = 128;
/// Floats from one tap to the next in the packed filter segment: 9 cache lines, not 8. With
/// 512 bytes (8 lines: a power of two) the 3(2r+1)² tap rows of a pixel fall into 8 of the
/// L1's 64 sets, 150 rows for a pair of rows, and evict each other between the disparity
/// groups; at 576 bytes they spread over all 64 sets (cachegrind, 32 KiB 8-way L1: the pair
/// kernel's L1 read misses 712 K → 447 K at [1,25,24,528]).
const TAP_STRIDE: usize = SEGMENT + 16;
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
