//! `SemiGlobalAggregation` (spec §1): four directional recurrences combined by a running max.
//!
//! **Order of operations.** Every output element is computed exactly as the reference kernel
//! does it: `t = c·w0; t += A[d]·w1; t += A[d−1]·w2; t += A[d+1]·w3; t += M·w4` with
//! separate multiplies and adds (no FMA), the max term `M` with the reference's NaN rule, and
//! the combine `out = down; out = where(out < up, up, out); … right; … left` with a strict `<`.
//! The result is bit-identical to `dafc_ops` (the tests compare with `==` on the bits).
//!
//! **AVX2 path: every scan vectorised over 8 independent scan lines.** Each of the four
//! recurrences runs 8 scan lines at once, with the D disparities of a pixel as D consecutive
//! vectors; the d±1 taps are carried in registers and the max term `M` is an element-wise max
//! accumulated in d order while the pixel is produced (the reference's first-index argmax:
//! `max_ps(candidate, m)` keeps `m` on ties and NaN candidates, a NaN `m` sticks). So there is
//! no horizontal reduction on any dependency chain, and `M·w4` is one product per pixel.
//! Per (n, c) slice ([D,H,W]) and thread, in two sweeps; `out` is written once, by the
//! final combine:
//! 1. `down` (rows top → bottom: the first read of `x` goes up the addresses, which the
//!    hardware prefetchers follow better), vectorised over W: the input rows `x[:, y, :]` are
//!    packed into blocked rows [⌈W/8⌉][D][8] (a block's D vectors contiguous), 8 rows at a
//!    time and two planes at a time: a plane's 8 rows are one run of `x`, where a row's D
//!    planes, H·W apart, are D short runs that the hardware prefetchers do not follow and that
//!    a power-of-two H·W maps onto a few cache sets; while a band's rows are computed the next
//!    band is prefetched into L2 (what L2 cannot hold goes on to the L3, not back to DRAM).
//!    The recurrence runs from the previous blocked row to the current one, and the rows stay
//!    in a per-thread blocked copy of the slice;
//! 2. bottom → top in bands of 8 rows: the band's `up` rows (as `down`, in two alternating
//!    blocked rows), each result merged into its `down` row as it is made, the combine's
//!    first step (`max(up, down)`, in place); then the band is turned into band layout (8
//!    rows of a column per vector, 8×8 register transposes; blocks of 8 columns interleaved
//!    per plane, so that a block's 8 columns of a plane are one run for the transposes in and
//!    out) and the `left` (kept whole) and `right` (a ring of 16 or 32 columns) scans run over
//!    it, in the same layout, vectorised over the 8 rows; every finished group of 8 (or, on
//!    64-byte-aligned rows with W a multiple of 16, 16; with W a multiple of 128, 32) columns
//!    is transposed back and combined with that max in the reference order into `out` (with
//!    streaming stores of whole cache lines in the 16- and 32-column cases: no read for
//!    ownership of `out`; see [`combine_group`]). Where `out`'s rows do not start on cache
//!    lines (W not a multiple of 16, or `out` itself off a line), the band is combined into a
//!    staging buffer in the caches instead, and each plane's rows of the band, one run of
//!    `out`, are then streamed out ([`stream_run`]).
//!
//! **Two plans for the down scan** ([`Plan`]). `Stored` keeps all H rows of it, a buffer as
//! large as the slice, and reads `x` in sweep 2 again for the up rows and the band
//! transpose. `Recomputed` keeps only the last row of every band (and its per-pixel max), and
//! sweep 2 recomputes each band's down rows from the kept row above the band, packing the
//! band's rows of `x` once for the down rows, the up rows and the band transpose: a third
//! vertical scan, for a per-thread working set of one slice instead of two. [`run`] picks
//! `Stored` while every working thread's two slices' worth fits half the last-level cache.
//!
//! The recurrence steps three disparities at a time, so that the d−1, d, d+1 taps rotate
//! through register names instead of being moved (the moves took the add pipes' slots on
//! Zen 1). The per-thread buffers are leased from a per-thread cache between runs.
//!
//! Padding lanes (x ≥ W in a row's last block, rows ≥ H in the last band) compute on zeros and
//! are never stored.
//!
//! **Scalar path** (no AVX2, or forced; what aarch64 runs): two sweeps with one row at a time
//! (`up` into `out`, then `down` with the horizontal scans and the combine), the horizontal
//! scans on a transposed [W,D] copy of the row. Its inner loops are written for LLVM to
//! vectorise (SSE2, NEON): a vertical row in blocks of 8 pixels down the D disparities, the
//! block's weights in lanes ([`vertical`]), a horizontal step over the interior disparities
//! with its max term in 8 interleaved running maxima ([`step`], [`max_term`]), the same bits:
//! [1,32,48,64,128] on 2 threads of a Zen 3 VM 98.9 → 56.2 ms (`cargo bench`), then the
//! vertical rows in blocks 0.91 of that (0.85 on one thread; calls interleaved).
//!
//! **Threads.** Work items are the N·C slices (independent scan lines grouped by slice).

use super::cache;
use super::pool;
use super::simd;
use super::transpose::{transpose, transpose4};
use super::Threads;

/// Per-thread buffers of the scalar path (each [D,W] or [W,D]).
struct Scalar {
    prev: Vec<f32>,
    cur: Vec<f32>,
    xt: Vec<f32>,
    ar: Vec<f32>,
    al: Vec<f32>,
    /// the previous row's max over D per pixel ([W])
    m: Vec<f32>,
}

impl Scalar {
    fn new(d: usize, w: usize) -> Self {
        let z = || vec![0.0f32; d * w];
        Scalar {
            prev: z(),
            cur: z(),
            xt: z(),
            ar: z(),
            al: z(),
            m: vec![0.0f32; w],
        }
    }
}

enum Scratch {
    Scalar(Scalar),
    #[cfg(target_arch = "x86_64")]
    Avx2(Box<avx2::Lease>),
}

/// Where the AVX2 path keeps the `down` scan until the combine (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// [`Plan::Stored`] while every working thread's slice and down scan fit in half the
    /// last-level cache together, else [`Plan::Recomputed`].
    Auto,
    /// The down scan of the whole slice, in a buffer as large as the slice.
    Stored,
    /// Only every band's last down row, each band's down rows recomputed from the one above.
    Recomputed,
}

/// `shape` = [N,C,D,H,W] of `x` and `out`; `g` = down, up, right, left, each [N,C,5,H,W].
pub fn run(shape: &[usize], x: &[f32], g: [&[f32]; 4], out: &mut [f32], threads: Threads) {
    run_planned(shape, x, g, out, threads, Plan::Auto);
}

/// [`run`] with the AVX2 path's [`Plan`] chosen by the caller (the scalar path has one way).
pub fn run_planned(
    shape: &[usize],
    x: &[f32],
    g: [&[f32]; 4],
    out: &mut [f32],
    threads: Threads,
    plan: Plan,
) {
    let (d, h, w) = (shape[2], shape[3], shape[4]);
    let vol = d * h * w;
    let plane = 5 * h * w;
    let avx = simd::avx2_fma();
    let stored = match plan {
        Plan::Stored => true,
        Plan::Recomputed => false,
        Plan::Auto => {
            // Measured on Zen 1 (8 MB L3, 2 threads): recomputing costs a third vertical scan,
            // 9–15% on slices whose working sets fit ([1,32,48,64,128]: 1.5 MB slices), and
            // saves 5% on GANet-deep's 4.4 MB slices and 12% on 13.8 MB ones (KITTI size),
            // where the stored scan and the slice's second read spill to DRAM. On an
            // AVX-512 Xeon VM (its L3 shown as 480 MB, believed as 32 MB: `cache`) stored
            // was 3% faster on GANet-deep's slices and recomputed ~8% on KITTI-size ones; on a
            // Zen 3 VM (32 MB L3) recomputed was 9% faster on GANet-deep's slices at 2 threads
            // (17.6 MB of working sets; calls interleaved, median of 20 pairs, twice) and 2%
            // at 1 thread. A VM's L3 is shared with its neighbours and with the rest of the
            // slice's traffic (the other slices' `x` and `out` stream through it), so the
            // working sets must fit in half of it.
            let working = pool::count(threads).min(shape[0] * shape[1]).max(1);
            working * 2 * vol * 4 <= cache::last_level_bytes() / 2
        }
    };
    pool::for_each_chunk(
        threads,
        out,
        vol,
        || {
            #[cfg(target_arch = "x86_64")]
            if avx {
                return Scratch::Avx2(Box::new(avx2::Lease::new(d, h, w, stored)));
            }
            let _ = (avx, stored);
            Scratch::Scalar(Scalar::new(d, w))
        },
        |s, i, o| {
            let gs = g.map(|gk| &gk[i * plane..(i + 1) * plane]);
            let xs = &x[i * vol..(i + 1) * vol];
            match s {
                Scratch::Scalar(s) => slice(xs, gs, d, h, w, s, o),
                // SAFETY: these buffers are only made when AVX2 and FMA are present.
                #[cfg(target_arch = "x86_64")]
                Scratch::Avx2(b) => unsafe { avx2::slice(xs, gs, h, b.bufs(), o) },
            }
        },
    );
}

/// One (n, c) slice on the scalar path: `x`, `out` [D,H,W]; `g[k]` [5,H,W].
fn slice(x: &[f32], g: [&[f32]; 4], d: usize, h: usize, w: usize, s: &mut Scalar, out: &mut [f32]) {
    let hw = h * w;
    let wrow = |k: usize, y: usize| -> [&[f32]; 5] {
        std::array::from_fn(|j| &g[k][j * hw + y * w..j * hw + y * w + w])
    };
    // Sweep 1: up (previous pixel (y+1, x)), into `out`, in two [D,W] row buffers.
    for (i, y) in (0..h).rev().enumerate() {
        vertical(
            x,
            y,
            w,
            hw,
            d,
            (i > 0).then_some(&s.prev[..]),
            wrow(1, y),
            &mut s.cur,
            &mut s.m,
        );
        for dd in 0..d {
            out[dd * hw + y * w..dd * hw + y * w + w].copy_from_slice(&s.cur[dd * w..dd * w + w]);
        }
        std::mem::swap(&mut s.prev, &mut s.cur);
    }
    // Sweep 2: down, right, left, and the combine, row by row.
    for y in 0..h {
        vertical(
            x,
            y,
            w,
            hw,
            d,
            (y > 0).then_some(&s.prev[..]),
            wrow(0, y),
            &mut s.cur,
            &mut s.m,
        );
        transpose(&x[y * w..], hw, d, w, &mut s.xt, d);
        horizontal(&s.xt, d, w, wrow(2, y), wrow(3, y), &mut s.ar, &mut s.al);
        combine_row(&s.cur, &s.ar, &s.al, d, w, &mut out[y * w..], hw);
        std::mem::swap(&mut s.prev, &mut s.cur);
    }
}

/// The first pixel of a scan line, `C·w0 + C·w1 + C·w2 + C·w3 + C·w4` in that order.
///
/// Like [`elem`] the sum starts from the first product, not from `0.0 + …`: the compiled
/// reference kernel does the same (its `0.0 +` is folded away, which shows only in the sign of
/// an all-(−0) sum), and matching it keeps the results bit-identical, zeros included.
#[inline(always)]
fn first_elem(c: f32, wv: [f32; 5]) -> f32 {
    let mut t = c * wv[0];
    t += c * wv[1];
    t += c * wv[2];
    t += c * wv[3];
    t += c * wv[4];
    t
}

/// One output element of the recurrence, in the reference order (separate mul and add),
/// starting from the first product (see [`first_elem`]).
#[inline(always)]
fn elem(c: f32, t1: f32, t2: f32, t3: f32, m: f32, wv: [f32; 5]) -> f32 {
    let mut t = c * wv[0];
    t += t1 * wv[1];
    t += t2 * wv[2];
    t += t3 * wv[3];
    t += m * wv[4];
    t
}

/// `where(o < a, a, o)`: the reference's strict-`<` combine (NaN-sticky in `o`).
#[inline(always)]
fn keep_max(o: f32, a: f32) -> f32 {
    if o < a {
        a
    } else {
        o
    }
}

/// A vertical-scan row: `cur` [D,W] from `prev` [D,W] (None on the first row of the scan) and
/// the input row `x[:, y, :]`; `m` [W] is scratch.
///
/// The max term first, over the previous row's D rows, pixel-wise and in d order (the
/// reference's bits); then blocks of 8 pixels (contiguous in `x`, `prev`, `cur` and the
/// weights, `[f32; 8]` lanes that LLVM vectorises for SSE2 or NEON), each down the D disparity
/// rows with its five weights and `M·w4` held in lanes. Pixel by pixel, with D loads H·W apart
/// per pixel, it was 1.8× slower; one disparity row at a time over the W pixels, every element
/// loading its five weights again, the portable SGA took 1.17–1.21× as long on one thread and
/// 1.08–1.10× on two (a Zen 3 VM, calls interleaved).
#[allow(clippy::too_many_arguments)]
fn vertical(
    x: &[f32],
    y: usize,
    w: usize,
    hw: usize,
    d: usize,
    prev: Option<&[f32]>,
    wr: [&[f32]; 5],
    cur: &mut [f32],
    m: &mut [f32],
) {
    let xrow = |dd: usize| &x[dd * hw + y * w..dd * hw + y * w + w];
    let Some(p) = prev else {
        for (dd, out) in cur.chunks_exact_mut(w).take(d).enumerate() {
            for (xi, (o, &c)) in out.iter_mut().zip(xrow(dd)).enumerate() {
                *o = first_elem(c, std::array::from_fn(|j| wr[j][xi]));
            }
        }
        return;
    };
    let prow = |dd: usize| &p[dd * w..dd * w + w];
    let m = &mut m[..w];
    m.copy_from_slice(prow(0));
    for dd in 1..d {
        for (mi, &v) in m.iter_mut().zip(prow(dd)) {
            *mi = keep_max(*mi, v);
        }
    }
    // blocks of 8 pixels, each down all D disparity rows with its weights (and M·w4, one
    // product per pixel) held in lanes: 4 loads per element instead of 9
    let n8 = w / 8 * 8;
    for x0 in (0..n8).step_by(8) {
        let lanes = |r: &[f32]| -> [f32; 8] { r[x0..x0 + 8].try_into().expect("8 lanes") };
        let wv: [[f32; 8]; 5] = std::array::from_fn(|j| lanes(wr[j]));
        let mw4: [f32; 8] = std::array::from_fn(|l| m[x0 + l] * wv[4][l]);
        for dd in 0..d {
            let c = lanes(xrow(dd));
            // the d−1 and d+1 taps; at the ends of D the reference takes the input itself
            let lo = if dd > 0 { lanes(prow(dd - 1)) } else { c };
            let hi = if dd + 1 < d { lanes(prow(dd + 1)) } else { c };
            let a = lanes(prow(dd));
            let out = &mut cur[dd * w + x0..dd * w + x0 + 8];
            for l in 0..8 {
                // `elem` with its last product taken once per pixel (the same bits)
                let mut t = c[l] * wv[0][l];
                t += a[l] * wv[1][l];
                t += lo[l] * wv[2][l];
                t += hi[l] * wv[3][l];
                out[l] = t + mw4[l];
            }
        }
    }
    // the last W mod 8 pixels, one disparity row at a time
    for (dd, out) in cur.chunks_exact_mut(w).take(d).enumerate() {
        let c = xrow(dd);
        let lo = if dd > 0 { prow(dd - 1) } else { c };
        let hi = if dd + 1 < d { prow(dd + 1) } else { c };
        let a = prow(dd);
        for xi in n8..w {
            let wv = std::array::from_fn(|j| wr[j][xi]);
            out[xi] = elem(c[xi], a[xi], lo[xi], hi[xi], m[xi], wv);
        }
    }
}

/// The right (x = 0 → W−1) and left (x = W−1 → 0) scans of one row, on `xt` [W,D] (pixel-major),
/// into `ar`, `al` [W,D].
fn horizontal(
    xt: &[f32],
    d: usize,
    w: usize,
    wr: [&[f32]; 5],
    wl: [&[f32]; 5],
    ar: &mut [f32],
    al: &mut [f32],
) {
    let px = |xi: usize| xi * d..xi * d + d;
    let wv = |g: &[&[f32]; 5], xi: usize| -> [f32; 5] { std::array::from_fn(|j| g[j][xi]) };
    first(&xt[px(0)], wv(&wr, 0), &mut ar[px(0)]);
    first(&xt[px(w - 1)], wv(&wl, w - 1), &mut al[px(w - 1)]);
    for i in 1..w {
        let (xr, xl) = (i, w - 1 - i);
        let (done, rest) = ar.split_at_mut(xr * d);
        step(
            &done[(xr - 1) * d..],
            &xt[px(xr)],
            wv(&wr, xr),
            &mut rest[..d],
        );
        let (head, tail) = al.split_at_mut((xl + 1) * d);
        step(&tail[..d], &xt[px(xl)], wv(&wl, xl), &mut head[xl * d..]);
    }
}

/// First pixel of a scan line: `C·w0 + C·w1 + … + C·w4` in that order.
fn first(c: &[f32], wv: [f32; 5], out: &mut [f32]) {
    for (o, &ci) in out.iter_mut().zip(c) {
        *o = first_elem(ci, wv);
    }
}

/// One pixel of a horizontal scan: `out` (D) from the previous pixel's `prev` (D) and input `c`,
/// with the max term from [`max_term`] and the interior disparities (their taps d ± 1 both in
/// `prev`) in one loop, which LLVM vectorises.
fn step(prev: &[f32], c: &[f32], wv: [f32; 5], out: &mut [f32]) {
    let d = c.len();
    let m = max_term(&prev[..d]);
    if d == 1 {
        out[0] = elem(c[0], prev[0], c[0], c[0], m, wv);
        return;
    }
    out[0] = elem(c[0], prev[0], c[0], prev[1], m, wv);
    let inner = out[1..d - 1]
        .iter_mut()
        .zip(&c[1..d - 1])
        .zip(prev[..d].windows(3));
    for ((o, &ci), t) in inner {
        *o = elem(ci, t[1], t[0], t[2], m, wv);
    }
    out[d - 1] = elem(c[d - 1], prev[d - 1], prev[d - 2], c[d - 1], m, wv);
}

/// The reference's max term over `p`: `m = p[0]`, then `m = where(m < v, v, m)` for every
/// later v — the largest value, NaN only if `p[0]` is. Taken in 8 interleaved running maxima
/// (8 short dependency chains instead of one of D), which give the same value whenever it is
/// not zero; a zero result, whose sign depends on which zero comes first, is taken again in
/// order.
fn max_term(p: &[f32]) -> f32 {
    let in_order = || p[1..].iter().fold(p[0], |m, &v| keep_max(m, v));
    if p[0].is_nan() || p.len() < 16 {
        return in_order();
    }
    // −∞ lets every lane skip NaNs as the reference does after its first element
    let mut lanes = [f32::NEG_INFINITY; 8];
    let mut blocks = p.chunks_exact(8);
    for b in &mut blocks {
        for (l, &v) in lanes.iter_mut().zip(b) {
            *l = keep_max(*l, v);
        }
    }
    let m = (lanes.iter().chain(blocks.remainder())).fold(p[0], |m, &v| keep_max(m, v));
    if m == 0.0 {
        return in_order();
    }
    m
}

/// Row y of the output: `o = down; o = where(o < up, up, o)` (up is already in `out`), then
/// right, then left, for every disparity. `down` is [D,W]; `ar`, `al` are [W,D] (pixel-major).
/// `out[dd·hw + x]` is pixel x of row y in plane dd.
fn combine_row(
    down: &[f32],
    ar: &[f32],
    al: &[f32],
    d: usize,
    w: usize,
    out: &mut [f32],
    hw: usize,
) {
    // 4×4 tiles: 4 pixels' runs of 4 disparities of each horizontal scan, turned into 4 rows of
    // 4 pixels, so that the combine runs over lanes. Row by row, reading the scans D apart one
    // element at a time, the portable SGA took 1.02–1.12× as long ([1,32,48,64,128] and
    // [1,48,24,32,64], 1 and 2 threads, calls interleaved; GANet-deep's 0.97–1.10).
    let (d4, w4) = (d / 4 * 4, w / 4 * 4);
    let quad = |a: &[f32], i: usize| -> [f32; 4] { a[i..i + 4].try_into().expect("4 lanes") };
    for dd0 in (0..d4).step_by(4) {
        for x0 in (0..w4).step_by(4) {
            let tile = |a: &[f32]| transpose4(std::array::from_fn(|l| quad(a, (x0 + l) * d + dd0)));
            let (rt, lt) = (tile(ar), tile(al));
            for i in 0..4 {
                let dd = dd0 + i;
                let dn = quad(down, dd * w + x0);
                let o = &mut out[dd * hw + x0..dd * hw + x0 + 4];
                for l in 0..4 {
                    o[l] = keep_max(keep_max(keep_max(dn[l], o[l]), rt[i][l]), lt[i][l]);
                }
            }
        }
    }
    // the last W mod 4 pixels of the tiled planes, and the last D mod 4 planes whole
    for dd in 0..d {
        let xs = if dd < d4 { w4 } else { 0 };
        for x in xs..w {
            let o = &mut out[dd * hw + x];
            *o = keep_max(
                keep_max(keep_max(down[dd * w + x], *o), ar[x * d + dd]),
                al[x * d + dd],
            );
        }
    }
}

/// The AVX2 path (see the module docs): every scan vectorised over 8 independent scan lines.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::transpose::{t8x8_half, t8x8_load};
    use super::keep_max;
    use crate::alloc::Aligned;
    use std::arch::x86_64::*;

    /// Per-thread buffers. "Blocked" rows are [⌈W/8⌉][D][8] (8 pixels of a row per vector,
    /// the D vectors of a block contiguous); band buffers are [⌈W/8⌉][P][8][8] (8 rows of a
    /// column per vector, a block's 8 columns of each of P planes consecutive, see
    /// [`band_at`]). Padding lanes (x ≥ W or y ≥ H) hold finite values that are never stored.
    /// Every buffer starts on a cache line ([`Aligned`]): their vectors are 32 bytes at
    /// multiples of 8 floats, and from glibc's 16-byte boundary every other one crossed a line
    /// (GANet-deep's shape, 2 threads, 5 alternating rounds: 39.3–47.5 → 38.3–42.0 ms).
    pub(super) struct Bufs {
        d: usize,
        h: usize,
        w: usize,
        wb: usize,
        /// the `down` scan, blocked rows, which sweep 2 turns into max(up, down): the whole
        /// slice (H rows) when `stored` ([`Plan::Stored`](super::Plan)), else the current
        /// band's 8 rows, recomputed from `ckpt`
        vert: Aligned,
        stored: bool,
        /// when not `stored`: the down rows 7, 15, … (the last of every band but the last),
        /// and the max over D per pixel of each ([⌈W/8⌉][8] each: the recurrence needs the
        /// previous row's, which [`vrow`] keeps in `row.mrow`)
        ckpt: Aligned,
        ckpt_max: Aligned,
        /// when not `stored`: the up scan's `row.mrow`, put aside while sweep 2 recomputes a
        /// band's down rows
        up_max: Aligned,
        /// a band's rows of `x`, packed by [`pack_band`]: sweep 1's, and when not `stored`
        /// also sweep 2's
        xpack: Aligned,
        /// the `up` scan (and, when not `stored`, sweep 1's rows between the kept ones), the
        /// current and the previous blocked row
        rows: Aligned,
        row: RowBufs,
        /// band input, left scan (band layout blocked by 8 columns, [⌈W/8⌉][D][8][8]: the
        /// combine reads a block's 8 columns of a plane as one run) and the right scan's last
        /// [`RING`] columns (blocks in the same layout)
        xh: Aligned,
        lh: Aligned,
        ring: Aligned,
        /// the band's right / left weights, band layout of 5 planes
        wr: Aligned,
        wl: Aligned,
        /// a row of zeros standing in for the rows below the image in a partial band
        zero: Aligned,
        /// the band's output ([D][8][W]) when it cannot be streamed into `out` as it is
        /// combined (see [`hband`]); made by the first band that needs it
        staged: Aligned,
    }

    /// The buffers of one vertical-scan row.
    struct RowBufs {
        /// packed input row (blocked)
        xb: Aligned,
        /// max over D of the previous row, per pixel ([⌈W/8⌉][8])
        mrow: Aligned,
        /// the last, partial block of the 5 weight rows of a vertical scan, zero-padded ([5][8])
        wtail: Aligned,
    }

    impl Bufs {
        pub(super) fn new(d: usize, h: usize, w: usize, stored: bool) -> Self {
            let wb = w.div_ceil(8);
            let z = Aligned::zeroed;
            let row = wb * d * 8;
            Bufs {
                d,
                h,
                w,
                wb,
                vert: z(if stored { h * row } else { 8 * row }),
                stored,
                ckpt: z(if stored { 0 } else { (h - 1) / 8 * row }),
                ckpt_max: z(if stored { 0 } else { (h - 1) / 8 * wb * 8 }),
                up_max: z(wb * 8),
                xpack: z(8 * row),
                rows: z(2 * wb * d * 8),
                row: RowBufs {
                    xb: z(wb * d * 8),
                    mrow: z(wb * 8),
                    wtail: z(5 * 8),
                },
                xh: z(wb * d * 64),
                lh: z(wb * d * LEFT_STRIDE),
                ring: z(RING * d * 8),
                wr: z(wb * 5 * 64),
                wl: z(wb * 5 * 64),
                zero: z(w.max(8)),
                staged: z(0),
            }
        }
    }

    /// Buffers a thread keeps between runs (more than one when work stealing nests a job).
    const KEEP: usize = 2;

    thread_local! {
        static CACHE: std::cell::RefCell<Vec<Bufs>> = const { std::cell::RefCell::new(Vec::new()) };
    }

    /// [`Bufs`] on loan from this thread's cache, returned on drop. `pool::for_each_chunk` makes
    /// a worker's buffers once per rayon job split, several times a run, and a slice's are
    /// up to several MB: fresh ones cost their first-touch page faults every time. Only buffers
    /// of the same (D, H, W) and plan are reused, so their padding lanes are still zero (they
    /// only ever get products of zero inputs and zero weights) and no stale value can turn into
    /// a NaN or a slow denormal there; the lanes of real pixels are always written before they
    /// are read.
    pub(super) struct Lease(Option<Bufs>);

    impl Lease {
        pub(super) fn new(d: usize, h: usize, w: usize, stored: bool) -> Lease {
            let key = (d, h, w, stored);
            let cached = CACHE
                .try_with(|c| {
                    let mut c = c.borrow_mut();
                    let i = c.iter().position(|b| (b.d, b.h, b.w, b.stored) == key)?;
                    Some(c.swap_remove(i))
                })
                .ok()
                .flatten();
            Lease(Some(cached.unwrap_or_else(|| Bufs::new(d, h, w, stored))))
        }

        pub(super) fn bufs(&mut self) -> &mut Bufs {
            self.0
                .as_mut()
                .expect("a lease holds its buffers until dropped")
        }
    }

    impl Drop for Lease {
        fn drop(&mut self) {
            if let Some(b) = self.0.take() {
                let _ = CACHE.try_with(|c| {
                    let mut c = c.borrow_mut();
                    if c.len() >= KEEP {
                        c.remove(0);
                    }
                    c.push(b);
                });
            }
        }
    }

    /// Columns of the right scan's ring: the widest group that [`combine_group`] combines.
    const RING: usize = 32;

    /// How many columns of the right scan are combined into `out` at a time, and the ring's
    /// columns in use. With streaming stores each row's 8 pixels of a block are half a
    /// cache line, and a group writes every row's lines back to back; 16 columns (one line
    /// per row) fill the L1 least. When W is a multiple of 128, a plane's 8 rows of `out`
    /// are a multiple of 512 bytes apart and a 16-column group's 8 lines share their
    /// address bits 6–8: their streaming stores ran a tenth of the kernel slower, one thread,
    /// than 32-column groups (two lines per row; the ring then no longer fits the L1 with
    /// the rest, 3–7% slower at other widths). Zen 3, [1,16,48,64,W] and [1,16,48,32,W] one
    /// thread, calls interleaved: W = 128, 256, 384, 512, 640 0.88–0.91 of the time; 96, 176,
    /// 192, 240, 320, 352 1.03–1.07.
    fn combine_group(w: usize, stream: bool) -> usize {
        match (stream, w.is_multiple_of(128)) {
            (true, true) => 32,
            (true, false) => 16,
            (false, _) => 8,
        }
    }

    /// Floats between the disparity vectors of one column in the left scan's buffer (a block
    /// of 8 columns is interleaved per plane).
    const LEFT_STRIDE: usize = 64;

    /// How many planes ahead [`prefetch_row`] fetches.
    const PREFETCH_PLANES: usize = 4;

    /// How many planes ahead [`prefetch_row`] also fetches into L2 only (`x` from DRAM is
    /// further away than 4 planes of packing). Measured on a 2-core Xeon VM, GANet-deep's
    /// [1,32,65,96,176]: 41.1–42.9 ms against 46.0–47.7 with the L1 prefetch alone, 42.1–44.4
    /// with it moved 16 planes ahead; one thread 83.0–84.3 against 88.3–89.9 ms.
    const FAR_PLANES: usize = 16;

    /// Prefetch the row [`PREFETCH_PLANES`] planes after plane `dd` of the image row at `row`
    /// (plane 0; planes `hw` apart) into L1, and the one [`FAR_PLANES`] after it into L2,
    /// continuing into the next row of the sweep (`next` floats away) past the last plane. The
    /// D rows of one image row are H·W apart, which is too far for the hardware prefetchers
    /// and, with H·W a power of two, maps them onto the same cache sets: a whole image row
    /// fetched ahead would evict itself, a few planes ahead stay (L2 has more ways). Prefetches
    /// never fault, so the addresses are computed with wrapping ops.
    #[inline(always)]
    unsafe fn prefetch_row(
        row: *const f32,
        dd: usize,
        d: usize,
        hw: usize,
        w: usize,
        next: Option<isize>,
    ) {
        let at = |ahead: usize| {
            if ahead < d {
                Some(row.wrapping_add(ahead * hw))
            } else {
                next.map(|off| row.wrapping_offset(off).wrapping_add((ahead - d) * hw))
            }
        };
        if let Some(p) = at(dd + PREFETCH_PLANES) {
            for l in (0..w).step_by(16) {
                _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(l) as *const i8);
            }
        }
        if let Some(p) = at(dd + FAR_PLANES) {
            for l in (0..w).step_by(16) {
                _mm_prefetch::<_MM_HINT_T1>(p.wrapping_add(l) as *const i8);
            }
        }
    }

    /// Start fetching rows y0 .. y0 + nr of each of the `planes` planes of `src` ([P,H,W])
    /// into the cache: the first line of each page with a real load, the others with
    /// prefetches. Measured on Zen 1: prefetching every line gained nothing, this 2–3% of
    /// the whole kernel; a prefetch that misses the TLB seems to be dropped, and the planes,
    /// H·W apart, each lie on pages of their own.
    #[inline(always)]
    unsafe fn fetch_rows(src: &[f32], planes: usize, hw: usize, w: usize, y0: usize, nr: usize) {
        assert!(src.len() >= planes * hw && (y0 + nr) * w <= hw && nr > 0);
        for p in 0..planes {
            let r = src.as_ptr().add(p * hw + y0 * w);
            for l in (0..nr * w).step_by(16) {
                let a = r.add(l);
                if l == 0 || a as usize % 4096 < 64 {
                    std::ptr::read_volatile(a);
                } else {
                    _mm_prefetch::<_MM_HINT_T0>(a as *const i8);
                }
            }
            _mm_prefetch::<_MM_HINT_T0>(r.add(nr * w - 1) as *const i8);
        }
    }

    /// First pixel of 8 scan lines: `cur[d] = C·w0 + C·w1 + C·w2 + C·w3 + C·w4` for the D
    /// vectors at `c`; returns max_d cur[d] (in d order, the reference's argmax rule). The
    /// vectors of `c` and `cur` are `vs` floats apart (8: contiguous).
    #[inline(always)]
    unsafe fn first_col(
        c: *const f32,
        cur: *mut f32,
        vs: usize,
        d: usize,
        w: &[__m256; 5],
    ) -> __m256 {
        let mut m = _mm256_setzero_ps();
        for dd in 0..d {
            let cv = _mm256_loadu_ps(c.add(vs * dd));
            let mut t = _mm256_mul_ps(cv, w[0]);
            for wj in &w[1..] {
                t = _mm256_add_ps(t, _mm256_mul_ps(cv, *wj));
            }
            _mm256_storeu_ps(cur.add(vs * dd), t);
            // max_ps(candidate, m) keeps m on a NaN candidate and on ties, and a NaN m sticks:
            // the reference's first-index argmax.
            m = if dd == 0 { t } else { _mm256_max_ps(t, m) };
        }
        m
    }

    /// `C·w0 + t1·w1 + t2·w2 + t3·w3 + M·w4` in that order (`mw4` = M·w4, one product per pixel).
    #[inline(always)]
    unsafe fn elem(
        c: __m256,
        t1: __m256,
        t2: __m256,
        t3: __m256,
        w: &[__m256; 5],
        mw4: __m256,
    ) -> __m256 {
        let mut t = _mm256_mul_ps(c, w[0]);
        t = _mm256_add_ps(t, _mm256_mul_ps(t1, w[1]));
        t = _mm256_add_ps(t, _mm256_mul_ps(t2, w[2]));
        t = _mm256_add_ps(t, _mm256_mul_ps(t3, w[3]));
        _mm256_add_ps(t, mw4)
    }

    /// `o = down; o = where(o < up, up, o)`, the combine's first step, into the down vector at
    /// `down` (`max_ps(up, down)`: a NaN `down` sticks, a NaN `up` is passed over).
    #[inline(always)]
    unsafe fn merge_into(down: *mut f32, up: __m256) {
        _mm256_storeu_ps(down, _mm256_max_ps(up, _mm256_loadu_ps(down)));
    }

    /// A further pixel of 8 scan lines from the previous pixel's D vectors `prev` and their max
    /// `m_in`; returns max_d cur[d]. The d±1 taps are carried in registers, three disparities
    /// per step so that their roles rotate through the names without register moves (the
    /// moves took the add pipes' slots). With `MERGE` (the up scan), each result is also
    /// merged into the down vectors at `merge` ([`merge_into`]). The vectors of `c`, `prev` and
    /// `cur` are `vs` floats apart (8: contiguous).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn next_col<const MERGE: bool>(
        c: *const f32,
        prev: *const f32,
        cur: *mut f32,
        d: usize,
        vs: usize,
        w: &[__m256; 5],
        m_in: __m256,
        merge: *mut f32,
    ) -> __m256 {
        let mw4 = _mm256_mul_ps(m_in, w[4]);
        let ld = |c: *const f32, i: usize| _mm256_loadu_ps(c.add(vs * i));
        let c0 = ld(c, 0);
        let prev = |i: usize| _mm256_loadu_ps(prev.add(vs * i));
        let store = |dd: usize, t: __m256| {
            _mm256_storeu_ps(cur.add(vs * dd), t);
            if MERGE {
                merge_into(merge.add(8 * dd), t);
            }
        };
        // plane 0 starts the max; max_ps(candidate, m) keeps m on ties and NaN candidates (see
        // `first_col`)
        let a0 = prev(0);
        let t0 = if d == 1 {
            elem(c0, a0, c0, c0, w, mw4)
        } else {
            elem(c0, a0, c0, prev(1), w, mw4)
        };
        store(0, t0);
        let mut m = t0;
        let mut put = |dd: usize, t: __m256| {
            store(dd, t);
            m = _mm256_max_ps(t, m);
        };
        if d == 1 {
            return m;
        }
        // a = prev[dd − 1], b = prev[dd] at the top of each step
        let (mut a, mut b) = (a0, prev(1));
        let mut dd = 1;
        while dd + 3 < d {
            let e = prev(dd + 1);
            put(dd, elem(ld(c, dd), b, a, e, w, mw4));
            let f = prev(dd + 2);
            put(dd + 1, elem(ld(c, dd + 1), e, b, f, w, mw4));
            let g = prev(dd + 3);
            put(dd + 2, elem(ld(c, dd + 2), f, e, g, w, mw4));
            (a, b) = (f, g);
            dd += 3;
        }
        while dd + 1 < d {
            let e = prev(dd + 1);
            put(dd, elem(ld(c, dd), b, a, e, w, mw4));
            (a, b) = (b, e);
            dd += 1;
        }
        let cv = ld(c, d - 1);
        put(d - 1, elem(cv, b, a, cv, w, mw4));
        m
    }

    /// One row `y` of a vertical scan: packs `x[:, y, :]` into `r.xb`, then the blocked row
    /// `cur` from the blocked row `prev` (None: the first row of the scan). `next`: offset of
    /// the next row of the scan, for the packing's prefetches. With `merge` (the up scan),
    /// that blocked down row becomes max(cur, down), the combine's first step. With `packed`,
    /// the row is already packed there (by [`pack_band`]) and `x` is not read.
    ///
    /// # Safety
    /// AVX2 present; `x` is [D,H,W] and `g` [5,H,W] with `y < H` (asserted).
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn vrow(
        r: &mut RowBufs,
        (d, w, wb): (usize, usize, usize),
        x: &[f32],
        g: &[f32],
        y: usize,
        hw: usize,
        prev: Option<&[f32]>,
        cur: &mut [f32],
        next: Option<isize>,
        merge: Option<&mut [f32]>,
        packed: Option<&[f32]>,
    ) {
        assert!(merge.as_ref().is_none_or(|u| u.len() >= wb * d * 8));
        let merge = merge.map(|u| u.as_mut_ptr());
        assert!(x.len() >= d * hw && g.len() >= 5 * hw && y * w + w <= hw);
        assert!(cur.len() >= wb * d * 8 && prev.is_none_or(|p| p.len() >= wb * d * 8));
        let w8 = w / 8 * 8;
        let xb = match packed {
            Some(row) => {
                assert!(row.len() >= wb * d * 8);
                row.as_ptr()
            }
            None => {
                let xb = r.xb.as_mut_ptr();
                for dd in 0..d {
                    prefetch_row(x.as_ptr().add(y * w), dd, d, hw, w, next);
                    let src = x.as_ptr().add(dd * hw + y * w);
                    pack_planes::<1>(src, xb.add(dd * 8), (d, w, wb), hw, 1);
                }
                xb.cast_const()
            }
        };
        // The weights of a block straight from `g`; those of a partial last block (padding
        // lanes zero) from `r.wtail`.
        let wrow = |j: usize| g.as_ptr().add(j * hw + y * w);
        for j in 0..5 {
            r.wtail[j * 8..j * 8 + w - w8].copy_from_slice(&g[j * hw + y * w + w8..][..w - w8]);
        }
        let (wt, mp) = (r.wtail.as_ptr(), r.mrow.as_mut_ptr());
        let cp = cur.as_mut_ptr();
        for k in 0..wb {
            let wv: [__m256; 5] = std::array::from_fn(|j| {
                _mm256_loadu_ps(if 8 * k < w8 {
                    wrow(j).add(8 * k)
                } else {
                    wt.add(j * 8)
                })
            });
            let o = (k * d) * 8;
            // With `merge` (the up scan), the combine's first step goes in place into the down
            // row: the combine reads one vertical result instead of two, and the up scan needs
            // only its previous row.
            let m = match prev {
                None => {
                    let m = first_col(xb.add(o), cp.add(o), 8, d, &wv);
                    if let Some(u) = merge {
                        for v in 0..d {
                            merge_into(u.add(o + 8 * v), _mm256_loadu_ps(cp.add(o + 8 * v)));
                        }
                    }
                    m
                }
                Some(p) => {
                    let (c, pv, m) = (xb.add(o), p.as_ptr().add(o), _mm256_loadu_ps(mp.add(8 * k)));
                    match merge {
                        Some(u) => next_col::<true>(c, pv, cp.add(o), d, 8, &wv, m, u.add(o)),
                        None => {
                            next_col::<false>(c, pv, cp.add(o), d, 8, &wv, m, std::ptr::null_mut())
                        }
                    }
                }
            };
            _mm256_storeu_ps(mp.add(8 * k), m);
        }
    }

    /// Rows y0 .. y0 + nr of `x` ([D,H,W]) packed into `dst` as nr blocked rows (as [`vrow`]
    /// packs one), two planes at a time: a plane's nr rows are one run of `x`, which the
    /// hardware prefetchers follow, where a row's D planes, H·W apart, are D short runs; and
    /// the two planes' vectors of a block fill one cache line of `dst`, written in one visit
    /// (plane by plane, every line of `dst` came into L1 twice; in-process interleaved calls,
    /// median ratio 0.95–0.96; four planes at a time no better).
    #[inline(always)]
    unsafe fn pack_band(
        x: &[f32],
        (d, w, wb): (usize, usize, usize),
        hw: usize,
        y0: usize,
        nr: usize,
        dst: &mut [f32],
    ) {
        let row = wb * d * 8;
        assert!(x.len() >= d * hw && (y0 + nr) * w <= hw && dst.len() >= nr * row);
        for dd in (0..d).step_by(2) {
            let (src, o) = (
                x.as_ptr().add(dd * hw + y0 * w),
                dst.as_mut_ptr().add(dd * 8),
            );
            if dd + 1 < d {
                pack_planes::<2>(src, o, (d, w, wb), hw, nr);
            } else {
                pack_planes::<1>(src, o, (d, w, wb), hw, nr);
            }
        }
    }

    /// N consecutive planes of [`pack_band`]: `src` at the first plane's row y0, `o` at its
    /// first vector in the first packed row.
    #[inline(always)]
    unsafe fn pack_planes<const N: usize>(
        src: *const f32,
        o: *mut f32,
        (d, w, wb): (usize, usize, usize),
        hw: usize,
        nr: usize,
    ) {
        let (w8, row) = (w / 8 * 8, wb * d * 8);
        for i in 0..nr {
            let (s, o) = (src.add(i * w), o.add(i * row));
            for k in 0..w / 8 {
                for p in 0..N {
                    _mm256_storeu_ps(
                        o.add(k * d * 8 + 8 * p),
                        _mm256_loadu_ps(s.add(p * hw + 8 * k)),
                    );
                }
            }
            for p in 0..N {
                for l in 0..w - w8 {
                    *o.add((wb - 1) * d * 8 + 8 * p + l) = *s.add(p * hw + w8 + l);
                }
            }
        }
    }

    /// Start fetching rows y0 .. y0 + nr of the planes `planes` of `x` ([D,H,W]) into L2 (each
    /// plane's rows are one run). Lines that L2 cannot keep until they are read go to the L3,
    /// where Zen keeps what L2 evicts: either way they no longer come from DRAM when read.
    /// [`fetch_rows`] is its twin for the band transpose's weights (into L1, all planes, with
    /// a real load on each page); the two are kept apart as each was measured in its place.
    #[inline(always)]
    unsafe fn prefetch_band(
        x: &[f32],
        hw: usize,
        w: usize,
        y0: usize,
        nr: usize,
        planes: std::ops::Range<usize>,
    ) {
        assert!(planes.end * hw <= x.len() && (y0 + nr) * w <= hw);
        for p in planes {
            let r = x.as_ptr().add(p * hw + y0 * w);
            for l in (0..nr * w).step_by(16) {
                _mm_prefetch::<_MM_HINT_T1>(r.add(l) as *const i8);
            }
        }
    }

    /// Band layout of `planes` planes of `src` ([P,H,W]) for rows y0 .. y0 + nr (nr ≤ 8),
    /// blocked by 8 columns and interleaved per plane ([⌈W/8⌉][P][8][8], see [`band_at`]):
    /// `dst[band_at(x, p, planes) + i] = src[p, y0 + i, x]`, lanes i ≥ nr zero. A block's 8
    /// columns of a plane are one run, so the transposed vectors go out as one.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn to_band(
        src: &[f32],
        planes: usize,
        hw: usize,
        w: usize,
        y0: usize,
        nr: usize,
        zero: &[f32],
        dst: &mut [f32],
    ) {
        assert!(src.len() >= planes * hw && (y0 + nr) * w <= hw && nr <= 8 && zero.len() >= w);
        assert!(dst.len() >= w.div_ceil(8) * planes * 64);
        let w8 = w / 8 * 8;
        let dp = dst.as_mut_ptr();
        for p in 0..planes {
            let rows: [*const f32; 8] = std::array::from_fn(|i| {
                if i < nr {
                    src.as_ptr().add(p * hw + (y0 + i) * w)
                } else {
                    zero.as_ptr()
                }
            });
            for x0 in (0..w8).step_by(8) {
                let v = t8x8_load(rows.map(|r| r.add(x0)));
                for (j, vj) in v.iter().enumerate() {
                    _mm256_storeu_ps(dp.add(band_at(x0, p, planes) + 8 * j), *vj);
                }
            }
            for xx in w8..w {
                for (i, r) in rows.iter().enumerate() {
                    *dp.add(band_at(xx, p, planes) + i) = if i < nr { *r.add(xx) } else { 0.0 };
                }
            }
        }
    }

    /// [`to_band`] of the D planes of a band's rows already packed into blocked rows
    /// (`packed`, nr rows of `row` floats, see [`vrow`]); lanes i ≥ nr zero.
    #[inline(always)]
    unsafe fn to_band_packed(
        packed: &[f32],
        (d, wb): (usize, usize),
        nr: usize,
        zero: &[f32],
        dst: &mut [f32],
    ) {
        let row = wb * d * 8;
        assert!(packed.len() >= nr * row && nr <= 8 && zero.len() >= 8);
        assert!(dst.len() >= wb * d * 64);
        let dp = dst.as_mut_ptr();
        let rows: [*const f32; 8] = std::array::from_fn(|i| {
            if i < nr {
                packed.as_ptr().add(i * row)
            } else {
                zero.as_ptr()
            }
        });
        for k in 0..wb {
            for p in 0..d {
                let o = (k * d + p) * 8;
                let v = t8x8_load(std::array::from_fn(|i| {
                    if i < nr {
                        rows[i].add(o)
                    } else {
                        rows[i]
                    }
                }));
                for (j, vj) in v.iter().enumerate() {
                    _mm256_storeu_ps(dp.add(band_at(8 * k, p, d) + 8 * j), *vj);
                }
            }
        }
    }

    /// Where column x, plane p of a band buffer of `planes` planes starts (its 8 rows follow):
    /// blocks of 8 columns, each [P][8 columns][8 rows]. The vectors of one column are
    /// [`LEFT_STRIDE`] floats apart.
    #[inline(always)]
    fn band_at(x: usize, p: usize, planes: usize) -> usize {
        ((x / 8 * planes + p) * 8 + x % 8) * 8
    }

    /// Rows `i0 .. i0 + 4` (those below `nr`; the others are left zero) of an 8×8 output
    /// block, in the reference's combine order: `o = down; o = where(o < up, up, o); … right;
    /// … left` (each `where(o < a, a, o)` is `max_ps(a, o)`: the ordered `<` is false on NaN,
    /// so a NaN `o` sticks). `ud(i)` points at row i's max(up, down).
    #[inline(always)]
    unsafe fn combine4(
        r: [__m256; 4],
        l: [__m256; 4],
        ud: impl Fn(usize) -> *const f32,
        i0: usize,
        nr: usize,
    ) -> [__m256; 4] {
        let mut o = [_mm256_setzero_ps(); 4];
        for (k, ok) in o.iter_mut().enumerate() {
            if i0 + k < nr {
                *ok = _mm256_max_ps(l[k], _mm256_max_ps(r[k], _mm256_loadu_ps(ud(i0 + k))));
            }
        }
        o
    }

    /// Where the combine of one band reads and writes: rows y0 .. y0 + nr; `vert` (the whole
    /// slice, blocked) already holds max(up, down) for these rows (see [`vrow`]); `right` (a
    /// ring of 16 or 32 columns) and `left` in band layout; `out` [D,H,W] planes `hw` apart
    /// (`out` itself, or the band's staging buffer with y0 = 0). With `stream`, every row of
    /// `out` starts on a 64-byte boundary and W is a multiple of 16.
    struct Combine {
        d: usize,
        w: usize,
        wb: usize,
        hw: usize,
        y0: usize,
        nr: usize,
        vert: *const f32,
        /// the right scan's ring and how many columns of it are in use
        right: *const f32,
        ring_cols: usize,
        left: *const f32,
        out: *mut f32,
        stream: bool,
    }

    /// The combine of the `NB` blocks of 8 columns from xb (a multiple of 8), every plane: the
    /// right / left columns are transposed back to rows (two halves of 4 rows) and combined
    /// with max(up, down) in the reference order ([`combine4`]). With `c.stream` (NB = 2 or 4,
    /// xb a multiple of 8·NB) the halves of each row's cache lines are written one after the
    /// other with streaming stores: no read for ownership of `out`, which would otherwise
    /// evict the slice's input and vertical result from the caches. All blocks' 4 rows are
    /// combined before any is stored, so that each line's two halves go out back to back:
    /// stored block by block, every line had three other lines' streaming stores between its
    /// halves, and at W = 256 (rows 1 KB apart) the combine took 3× as long per column as at
    /// W = 240 (Zen 3, one thread: [1,16,48,64,256] 0.84 of the time, calls interleaved; on
    /// two threads and at other widths 0.94–1.04, within the noise).
    #[inline(always)]
    unsafe fn combine_blocks<const FULL: bool, const NB: usize>(c: &Combine, xb: usize) {
        let (d, w, wb) = (c.d, c.w, c.wb);
        // a full band (all but perhaps the last) stores all 8 rows: no test per row
        let nr = if FULL { 8 } else { c.nr };
        // per block j (columns x0 = xb + 8j .. x0 + 8), plane 0: the ring's and the left
        // buffer's block (both interleaved per plane: a block's 8 columns of a plane are one
        // run), max(up, down) and `out` of row y0 (rows 1.. follow at fixed strides)
        let base = |j: usize| {
            let x0 = xb + 8 * j;
            (
                c.right.add(band_at(x0 % c.ring_cols, 0, d)),
                c.left.add(band_at(x0, 0, d)),
                c.vert.add(x0 / 8 * d * 8),
                c.out.add(c.y0 * w + x0),
            )
        };
        let bases: [_; NB] = std::array::from_fn(base);
        for dd in 0..d {
            for half in 0..2 {
                let mut o = [[_mm256_setzero_ps(); 4]; NB];
                for (oj, &(rb, lb, vb, _)) in o.iter_mut().zip(&bases) {
                    // the block's 8 columns of plane dd are contiguous
                    let rp = std::array::from_fn(|i| rb.add(dd * LEFT_STRIDE + i * 8));
                    let lp = std::array::from_fn(|i| lb.add(dd * LEFT_STRIDE + i * 8));
                    let ud = |i: usize| vb.add(i * wb * d * 8 + dd * 8);
                    let (r, l) = if half == 0 {
                        (t8x8_half::<0>(rp), t8x8_half::<0>(lp))
                    } else {
                        (t8x8_half::<1>(rp), t8x8_half::<1>(lp))
                    };
                    *oj = combine4(r, l, ud, 4 * half, nr);
                }
                for k in 0..4 {
                    let i = 4 * half + k;
                    if i >= nr {
                        break;
                    }
                    for (oj, &(.., ob)) in o.iter().zip(&bases) {
                        let p = ob.add(dd * c.hw + i * w);
                        if c.stream {
                            _mm256_stream_ps(p, oj[k]);
                        } else {
                            _mm256_storeu_ps(p, oj[k]);
                        }
                    }
                }
            }
        }
    }

    /// The right and left scans of rows y0 .. y0 + nr (nr ≤ 8), vectorised over the rows, and
    /// the combine of all four directions into those rows of `out` (max(up, down) from
    /// `b.vert`).
    ///
    /// # Safety
    /// AVX2 present; `x`, `out` [D,H,W], `gr`, `gl` [5,H,W] (asserted).
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn hband(
        b: &mut Bufs,
        x: &[f32],
        gr: &[f32],
        gl: &[f32],
        out: &mut [f32],
        y0: usize,
        nr: usize,
        hw: usize,
        v0: usize,
    ) {
        let (d, w, wb) = (b.d, b.w, b.wb);
        assert!(out.len() >= d * hw && (y0 + nr) * w <= hw && nr <= 8);
        assert!(b.vert.len() >= (v0 + nr) * wb * d * 8);
        let vert = b.vert.as_ptr().add(v0 * wb * d * 8);
        // element (row i of the band, plane dd, pixel x) of the blocked vertical rows
        let blk = |i: usize, dd: usize, x: usize| ((i * wb + x / 8) * d + dd) * 8 + x % 8;
        // the weights first: they were fetched for this (see `fetch_rows`), and the band's D
        // planes of `x`, H·W apart like theirs, would evict them from the cache sets they share
        to_band(gr, 5, hw, w, y0, nr, &b.zero, &mut b.wr);
        to_band(gl, 5, hw, w, y0, nr, &b.zero, &mut b.wl);
        if b.stored {
            to_band(x, d, hw, w, y0, nr, &b.zero, &mut b.xh);
        } else {
            to_band_packed(&b.xpack, (d, wb), nr, &b.zero, &mut b.xh);
        }
        let (xh, lh, ring) = (b.xh.as_ptr(), b.lh.as_mut_ptr(), b.ring.as_mut_ptr());
        // column x of the band input and of the left scan (both in band layout): its plane dd
        // at + dd·LEFT_STRIDE
        let col = |x: usize| band_at(x, 0, d);
        let lcol = col;
        let wts = |g: &[f32], x: usize| -> [__m256; 5] {
            std::array::from_fn(|j| _mm256_loadu_ps(g.as_ptr().add(band_at(x, j, 5))))
        };
        // Left: x = W−1 → 0, kept whole for the combine.
        let mut m = first_col(
            xh.add(col(w - 1)),
            lh.add(lcol(w - 1)),
            LEFT_STRIDE,
            d,
            &wts(&b.wl, w - 1),
        );
        for xx in (0..w - 1).rev() {
            m = next_col::<false>(
                xh.add(col(xx)),
                lh.add(lcol(xx + 1)),
                lh.add(lcol(xx)),
                d,
                LEFT_STRIDE,
                &wts(&b.wl, xx),
                m,
                std::ptr::null_mut(),
            );
        }
        // Right: x = 0 → W−1 into a ring of 16 or 32 columns; each finished group of 8, 16 or
        // 32 columns (`combine_group`) is combined into `out` (transposed back to rows on the
        // way).
        let op = out.as_mut_ptr();
        // Streaming stores need 32-byte-aligned addresses and fill whole lines only when every
        // row starts on one (onnxruntime and dafc's tract adapter allocate 64-byte aligned).
        // Otherwise the band goes to `b.staged` ([D][8][W]: planes 8·W apart, from row 0) and
        // is streamed out below: with plain stores into `out` every line of it was first read
        // for ownership, and the kernel took 6–11% longer (Zen 3, one thread, W = 120, 175,
        // 311, 312, calls interleaved; two threads 3–9%). `dst`, `dst_hw`, `dst_y0`: where
        // the combine writes row y0 of plane 0, the plane stride and the first row there.
        let stream = w % 16 == 0 && (op as usize).is_multiple_of(64);
        if !stream && b.staged.len() < d * 8 * w {
            b.staged = Aligned::zeroed(d * 8 * w);
        }
        let (dst, dst_hw, dst_y0) = if stream {
            (op, hw, y0)
        } else {
            (b.staged.as_mut_ptr(), 8 * w, 0)
        };
        let group = combine_group(w, stream);
        let ring_cols = group.max(16);
        // column x of the ring: its blocks in band layout, as the left buffer
        let slot = |x: usize| band_at(x % ring_cols, 0, d);
        let ctx = Combine {
            d,
            w,
            wb,
            hw: dst_hw,
            y0: dst_y0,
            nr,
            vert,
            right: ring,
            ring_cols,
            left: lh,
            out: dst,
            stream,
        };
        let mut m = first_col(xh, ring, LEFT_STRIDE, d, &wts(&b.wr, 0));
        for xx in 0..w {
            if xx > 0 {
                m = next_col::<false>(
                    xh.add(col(xx)),
                    ring.add(slot(xx - 1)),
                    ring.add(slot(xx)),
                    d,
                    LEFT_STRIDE,
                    &wts(&b.wr, xx),
                    m,
                    std::ptr::null_mut(),
                );
            }
            // (with streaming stores W is a multiple of the group: no partial group is left)
            if (xx + 1) % group == 0 {
                let xb = xx + 1 - group;
                match (nr == 8, group) {
                    (true, 32) => combine_blocks::<true, 4>(&ctx, xb),
                    (true, 16) => combine_blocks::<true, 2>(&ctx, xb),
                    (true, _) => combine_blocks::<true, 1>(&ctx, xb),
                    (false, 32) => combine_blocks::<false, 4>(&ctx, xb),
                    (false, 16) => combine_blocks::<false, 2>(&ctx, xb),
                    (false, _) => combine_blocks::<false, 1>(&ctx, xb),
                }
            }
        }
        for xx in w / 8 * 8..w {
            for dd in 0..d {
                for i in 0..nr {
                    let ud = *vert.add(blk(i, dd, xx));
                    let rv = *ring.add(slot(xx) + dd * LEFT_STRIDE + i);
                    let lv = *lh.add(lcol(xx) + dd * LEFT_STRIDE + i);
                    let o = dst.add(dd * dst_hw + (dst_y0 + i) * w + xx);
                    *o = keep_max(keep_max(ud, rv), lv);
                }
            }
        }
        if !stream {
            for dd in 0..d {
                // the band's nr rows of plane dd are one run of `out`
                let at = dd * hw + y0 * w;
                stream_run(&b.staged[dd * 8 * w..][..nr * w], &mut out[at..at + nr * w]);
            }
        }
    }

    /// `dst = src` (one run of `out`), the whole cache lines of `dst` with streaming stores
    /// and the partial lines at either end (shared with the bands above and below) with plain
    /// ones.
    #[inline(always)]
    unsafe fn stream_run(src: &[f32], dst: &mut [f32]) {
        assert!(src.len() == dst.len());
        let n = dst.len();
        let (s, o) = (src.as_ptr(), dst.as_mut_ptr());
        // floats up to the first line boundary, and the end of the last whole line
        let head = o.align_offset(64).min(n);
        let body = head + (n - head) / 16 * 16;
        dst[..head].copy_from_slice(&src[..head]);
        for i in (head..body).step_by(16) {
            _mm256_stream_ps(o.add(i), _mm256_loadu_ps(s.add(i)));
            _mm256_stream_ps(o.add(i + 8), _mm256_loadu_ps(s.add(i + 8)));
        }
        dst[body..].copy_from_slice(&src[body..]);
    }

    /// One (n, c) slice (`x`, `out` [D,H,W], `g[k]` [5,H,W]), see the module docs.
    ///
    /// # Safety
    /// AVX2 present.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn slice(x: &[f32], g: [&[f32]; 4], h: usize, b: &mut Bufs, out: &mut [f32]) {
        let (d, w, wb) = (b.d, b.w, b.wb);
        let (hw, row) = (h * w, wb * d * 8);
        let dims = (d, w, wb);
        let stored = b.stored;
        assert!(x.len() == d * hw && out.len() == d * hw);
        assert!(b.vert.len() == if stored { h * row } else { 8 * row });
        assert!(b.ckpt.len() == if stored { 0 } else { (h - 1) / 8 * row });
        // Sweep 1: down (top → bottom). It reads `x` for the first time, mostly from DRAM: in
        // ascending addresses, which the hardware prefetchers follow better than the
        // descending rows of an up sweep (3% faster), 8 rows at a time packed two planes at a
        // time (`pack_band`) while the next 8 are prefetched. When not `stored`, only the last row
        // of every band but the last is kept (`ckpt`), and the last band is left to sweep 2.
        let is_ckpt = |y: usize| (y + 1).is_multiple_of(8) && y + 1 < h;
        let rows1 = if stored { h } else { (h - 1) / 8 * 8 };
        for y in 0..rows1 {
            let (prev, cur): (Option<&[f32]>, &mut [f32]) = if stored {
                // each row straight into its place in `b.vert`
                let (head, tail) = b.vert.split_at_mut(y * row);
                ((y > 0).then(|| &head[(y - 1) * row..]), &mut tail[..row])
            } else {
                // the rows between alternate between the two slots of `b.rows`
                let (even, odd) = b.rows.split_at_mut(row);
                let (cur, prev) = if y % 2 == 0 {
                    (even, &odd[..])
                } else {
                    (odd, &even[..])
                };
                if is_ckpt(y) {
                    (Some(prev), &mut b.ckpt[y / 8 * row..][..row])
                } else if y > 0 && is_ckpt(y - 1) {
                    (Some(&b.ckpt[(y - 1) / 8 * row..][..row]), cur)
                } else {
                    ((y > 0).then_some(prev), cur)
                }
            };
            if y % 8 == 0 {
                pack_band(x, dims, hw, y, 8.min(h - y), &mut b.xpack);
            }
            // an eighth of the next band's planes on the way to L2 per row: as it is read from
            // DRAM, while this band's rows are computed
            let next_band = y / 8 * 8 + 8;
            if next_band < h {
                let (i, nr) = (y % 8, 8.min(h - next_band));
                prefetch_band(x, hw, w, next_band, nr, i * d / 8..(i + 1) * d / 8);
            }
            let xp = &b.xpack[y % 8 * row..][..row];
            vrow(
                &mut b.row,
                dims,
                x,
                g[0],
                y,
                hw,
                prev,
                cur,
                None,
                None,
                Some(xp),
            );
            if !stored && is_ckpt(y) {
                b.ckpt_max[y / 8 * wb * 8..][..wb * 8].copy_from_slice(&b.row.mrow);
            }
        }
        // Sweep 2: bands of 8 rows bottom → top: (when not `stored`) the band's rows of `x`
        // packed into `b.xpack` and its down rows again, from the kept row above it, then the up
        // rows (from `b.xpack`), then the band's right and left scans and the combine into `out`.
        for y0 in (0..h).step_by(8).rev() {
            let nr = 8.min(h - y0);
            // the band's first row in `b.vert`
            let v0 = if stored { y0 } else { 0 };
            if !stored {
                pack_band(x, dims, hw, y0, nr, &mut b.xpack);
                // `row.mrow`: the max of the row above the band; the up scan's is kept aside
                std::mem::swap(&mut b.row.mrow, &mut b.up_max);
                if y0 > 0 {
                    b.row
                        .mrow
                        .copy_from_slice(&b.ckpt_max[(y0 / 8 - 1) * wb * 8..][..wb * 8]);
                }
                for y in y0..y0 + nr {
                    let (head, tail) = b.vert.split_at_mut((y - y0) * row);
                    let prev = if y > y0 {
                        Some(&head[(y - y0 - 1) * row..])
                    } else {
                        (y0 > 0).then(|| &b.ckpt[(y0 / 8 - 1) * row..][..row])
                    };
                    let xp = Some(&b.xpack[(y - y0) * row..][..row]);
                    vrow(
                        &mut b.row,
                        dims,
                        x,
                        g[0],
                        y,
                        hw,
                        prev,
                        &mut tail[..row],
                        None,
                        None,
                        xp,
                    );
                }
                std::mem::swap(&mut b.row.mrow, &mut b.up_max);
            }
            for y in (y0..y0 + nr).rev() {
                if y == y0 {
                    // the band's right and left weights are read only by its band transpose,
                    // straight from DRAM: fetched now, they arrive while the last up row runs
                    fetch_rows(g[2], 5, hw, w, y0, nr);
                    fetch_rows(g[3], 5, hw, w, y0, nr);
                }
                let next = (y > 0).then_some(-(w as isize));
                // rows alternate between the two slots of `b.rows`
                let (even, odd) = b.rows.split_at_mut(row);
                let (cur, prev) = if y % 2 == 0 {
                    (even, &odd[..])
                } else {
                    (odd, &even[..])
                };
                let vy = v0 + y - y0;
                vrow(
                    &mut b.row,
                    dims,
                    x,
                    g[1],
                    y,
                    hw,
                    (y + 1 < h).then_some(prev),
                    cur,
                    next,
                    Some(&mut b.vert[vy * row..(vy + 1) * row]),
                    (!stored).then(|| &b.xpack[(y - y0) * row..][..row]),
                );
            }
            hband(b, x, g[2], g[3], out, y0, nr, hw, v0);
        }
        // Streaming stores are weakly ordered: make them visible before the slice is handed
        // back (another thread may read `out` next).
        _mm_sfence();
    }
}

#[cfg(test)]
mod tests {
    use super::{keep_max, max_term};

    /// The reference's max term, element by element in d order (spec §1).
    fn in_order(p: &[f32]) -> f32 {
        p[1..].iter().fold(p[0], |m, &v| keep_max(m, v))
    }

    /// `max_term`'s interleaved maxima against the in-order definition, bit for bit, on lengths
    /// around its lanes with zeros of both signs, NaNs (first or later) and infinities.
    #[test]
    fn max_term_has_the_reference_bits() {
        let mut s = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        let pool = [
            0.0,
            -0.0,
            -1.5,
            -0.25,
            2.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
        ];
        for len in [1, 2, 8, 15, 16, 17, 24, 31, 48, 65] {
            for case in 0..2000 {
                // mostly zeros and negatives, so that the maximum is often a zero of either sign
                let p: Vec<f32> = (0..len)
                    .map(|_| {
                        let r = next();
                        let k = (r % 16) as usize;
                        match (case % 4, k) {
                            (0, _) => pool[k % 4],
                            (1, _) => pool[k % 8],
                            (2, 0) => f32::NAN,
                            (2, _) => pool[k % 4],
                            _ => -(((r >> 8) % 5) as f32) * 0.5,
                        }
                    })
                    .collect();
                let (want, got) = (in_order(&p), max_term(&p));
                assert_eq!(
                    got.to_bits(),
                    want.to_bits(),
                    "len {len} case {case}: {p:?}"
                );
            }
        }
    }
}
