//! A row segment's pixels sent to the kernels: the vector span to the vector chunks (one row
//! or a pair of rows), the row ends to the edge chunks or to [`element`].

#[cfg(target_arch = "x86_64")]
use super::avx2::{chunks, edge_chunks};
#[cfg(target_arch = "x86_64")]
use super::pair::pair_chunks_avx2;
use super::portable::chunks_portable;
use super::{element, FRow, Geometry, DGROUP};

/// Output pixels `x0 .. x0 + outs[i].len()` of row y for disparities `d0 + i`.
#[allow(clippy::too_many_arguments)]
pub(super) fn row_segment(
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

/// Whether rows y and y + 1 of the disparities `d0 .. d0 + dg` can run [`pair_segment`]: a full
/// group whose every tap row and disparity is inside the volume, for a window the vector code
/// unrolls.
pub(super) fn pair_fits(g: &Geometry, d0: usize, dg: usize, y: usize) -> bool {
    dg == DGROUP && d0 >= 1 && d0 + dg < g.d && y >= g.r && y + 1 + g.r < g.h && g.r <= 2
}

/// [`row_segment`] for rows y and y + 1 at once (see [`pair_chunks_avx2`]); only called where
/// [`pair_fits`] and AVX2 is present.
pub(super) fn pair_segment(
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
