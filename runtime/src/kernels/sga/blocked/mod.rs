//! SGA's blocked path: every scan vectorised over 8 independent scan lines, written once over 8
//! [`Lanes`] (an AVX2 register, [`slice_avx2`]; `[f32; 8]` elsewhere, [`slice_portable`]). Each of
//! the four recurrences runs 8 scan lines at once, with the D disparities of a pixel as D
//! consecutive vectors; the d±1 taps are carried in registers and the max term `M` is an
//! element-wise max accumulated in d order while the pixel is produced (the reference's first-index
//! argmax: `max_ps(candidate, m)` keeps `m` on ties and NaN candidates, a NaN `m` sticks). So there
//! is no horizontal reduction on any dependency chain, and `M·w4` is one product per pixel.
//! Per (n, c) slice ([D,H,W]) and thread, in two sweeps; `out` is written once, by the final
//! combine:
//! 1. `down` (rows top → bottom: the first read of `x` goes up the addresses, which the
//!    hardware prefetchers follow better), vectorised over W: the input rows `x[:, y, :]` are
//!    packed into blocked rows [⌈W/8⌉][D][8] (a block's D vectors contiguous), 8 rows at a
//!    time and two planes at a time: a plane's 8 rows are one run of `x`, where a row's D
//!    planes, H·W apart, are D short runs that the hardware prefetchers do not follow and that
//!    a power-of-two H·W maps onto a few cache sets; while a band's rows are computed the next
//!    band is prefetched into L2 (what L2 cannot hold goes on to the L3, not back to DRAM).
//!    The recurrence runs from the previous blocked row to the current one, and the rows stay
//!    in a per-thread blocked copy of the slice (with `Stored`, so do the packed input rows);
//! 2. bottom → top in bands of 8 rows: the band's `up` rows (as `down`, from the packed input rows,
//!    in two alternating blocked rows), each result merged into its `down` row as it is made, the
//!    combine's first step (`max(up, down)`, in place); then the band's packed input is turned into
//!    band layout (8 rows of a column per vector, 8×8 register transposes; blocks of 8 columns
//!    interleaved per plane, so that a block's 8 columns of a plane are one run for the transposes
//!    in and out) and the `left` (kept whole) and `right` (a ring of 16 or 32 columns) scans run
//!    over it, in the same layout, vectorised over the 8 rows; every finished group of 8 (or, on
//!    64-byte-aligned rows with W a multiple of 16, 16; with W a multiple of 128, 32) columns is
//!    transposed back and combined with that max in the reference order into `out` (with streaming
//!    stores of whole cache lines in the 16- and 32-column cases: no read for ownership of `out`;
//!    see [`band`]). Where `out`'s rows do not start on cache lines (W not a multiple of 16, or
//!    `out` itself off a line), the band is combined into a staging buffer in the caches instead,
//!    and each plane's rows of the band, one run of `out`, are then streamed out.
//!
//! **Two plans for the down scan** ([`Plan`](super::Plan)). `Stored` keeps all H rows of it,
//! a buffer as large as the slice, and all H packed input rows, another: `x` is read once, by
//! sweep 1, and sweep 2's up rows and band transposes read the packed rows (until 2026-12-24
//! sweep 2 read `x` again and packed each up row itself: the packing, D short runs H·W apart
//! per row, was an eighth of the kernel; 0.91–0.98 of the time now, see `runtime/SPEED.md`).
//! `Recomputed` keeps only the last row of every band (and its per-pixel max), and sweep 2
//! recomputes each band's down rows from the kept row above the band, packing the band's rows
//! of `x` once for the down rows, the up rows and the band transpose: a third vertical scan,
//! for a per-thread working set of one slice instead of two. [`run`](super::run) picks
//! `Stored` while every working thread's two slices' worth fits half the last-level cache.
//!
//! The recurrence steps three disparities at a time, so that the d−1, d, d+1 taps rotate
//! through register names instead of being moved (the moves took the add pipes' slots on
//! Zen 1). The per-thread buffers are leased from a per-thread cache between runs.
//!
//! Padding lanes (x ≥ W in a row's last block, rows ≥ H in the last band) compute on zeros and
//! are never stored.
//!
//! The files: [`lanes`] the 8 lanes per target, [`scan`] the recurrence (a pixel of 8 scan
//! lines, a vertical row), [`pack`] the input copied into blocked rows and band layout (with
//! its prefetches), [`band`] the horizontal scans of a band and the combine into `out`; here
//! the buffers and the sweeps.
//!
//! **The portable lanes.** Until 2026-12-24 the portable path was a different algorithm, a row
//! at a time with the horizontal scans over pixel-major [W,D] copies of each row; the blocked
//! walk over `[f32; 8]` lanes (with its 8×8 transposes written in SSE2 or NEON, where LLVM had
//! built them element by element) gives the same bits and, forced on a Zen 3 VM (SSE2), took
//! 0.53–0.66 of the time on one thread at [1,32,48,64,128] and [1,48,24,32,64] and 0.69–0.81
//! at GANet-deep's [1,32,65,96,176] (2 threads: 0.46–0.66, 0.69–0.96).

mod band;
mod lanes;
mod pack;
mod scan;

use crate::alloc::Aligned;
use band::{hband, RING};
use lanes::{Lanes, P8};
use pack::{fetch_rows, pack_band, prefetch_band};
use scan::vrow;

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
    /// `x` packed into blocked rows by [`pack_band`]: when `stored`, all H rows (sweep 1
    /// packs them, sweep 2's up rows and band transposes read them again); else the current
    /// band's 8 rows (sweep 1's, then sweep 2's, packed again)
    xpack: Aligned,
    /// the `up` scan (and, when not `stored`, sweep 1's rows between the kept ones), the
    /// current and the previous blocked row
    rows: Aligned,
    row: RowBufs,
    /// band input, left scan (band layout blocked by 8 columns, [⌈W/8⌉][D][8][8]: the
    /// combine reads a block's 8 columns of a plane as one run) and the right scan's last
    /// [`RING`](band::RING) columns (blocks in the same layout)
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
            xpack: z(if stored { h * row } else { 8 * row }),
            rows: z(2 * wb * d * 8),
            row: RowBufs {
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

/// Floats between the disparity vectors of one column in the left scan's buffer (a block
/// of 8 columns is interleaved per plane).
const LEFT_STRIDE: usize = 64;

/// Where column x, plane p of a band buffer of `planes` planes starts (its 8 rows follow):
/// blocks of 8 columns, each [P][8 columns][8 rows]. The vectors of one column are
/// [`LEFT_STRIDE`] floats apart.
#[inline(always)]
fn band_at(x: usize, p: usize, planes: usize) -> usize {
    ((x / 8 * planes + p) * 8 + x % 8) * 8
}

/// One (n, c) slice (`x`, `out` [D,H,W], `g[k]` [5,H,W]) on AVX2 lanes.
///
/// # Safety
/// AVX2 and FMA present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn slice_avx2(
    x: &[f32],
    g: [&[f32]; 4],
    h: usize,
    b: &mut Bufs,
    out: &mut [f32],
) {
    slice::<std::arch::x86_64::__m256>(x, g, h, b, out)
}

/// One (n, c) slice on portable lanes ([`P8`]).
pub(super) fn slice_portable(x: &[f32], g: [&[f32]; 4], h: usize, b: &mut Bufs, out: &mut [f32]) {
    // SAFETY: the portable lanes need no CPU feature; the bounds are asserted inside.
    unsafe { slice::<P8>(x, g, h, b, out) }
}

/// One (n, c) slice (`x`, `out` [D,H,W], `g[k]` [5,H,W]), see the module docs.
///
/// # Safety
/// `V`'s CPU features present.
#[inline(always)]
unsafe fn slice<V: Lanes>(x: &[f32], g: [&[f32]; 4], h: usize, b: &mut Bufs, out: &mut [f32]) {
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
        // where this band's packed rows start in `b.xpack`
        let xp0 = if stored { y / 8 * 8 * row } else { 0 };
        if y % 8 == 0 {
            pack_band::<V>(x, dims, hw, y, 8.min(h - y), &mut b.xpack[xp0..]);
        }
        // an eighth of the next band's planes on the way to L2 per row: as it is read from
        // DRAM, while this band's rows are computed
        let next_band = y / 8 * 8 + 8;
        if next_band < h {
            let (i, nr) = (y % 8, 8.min(h - next_band));
            prefetch_band::<V>(x, hw, w, next_band, nr, i * d / 8..(i + 1) * d / 8);
        }
        let xp = &b.xpack[xp0 + y % 8 * row..][..row];
        vrow::<V>(&mut b.row, dims, g[0], y, hw, prev, cur, None, xp);
        if !stored && is_ckpt(y) {
            b.ckpt_max[y / 8 * wb * 8..][..wb * 8].copy_from_slice(&b.row.mrow);
        }
    }
    // Sweep 2: bands of 8 rows bottom → top: (when not `stored`) the band's rows of `x`
    // packed into `b.xpack` and its down rows again, from the kept row above it, then the up
    // rows (from `b.xpack`), then the band's right and left scans and the combine into `out`.
    for y0 in (0..h).step_by(8).rev() {
        let nr = 8.min(h - y0);
        // the band's first row in `b.vert` and `b.xpack`
        let v0 = if stored { y0 } else { 0 };
        if !stored {
            pack_band::<V>(x, dims, hw, y0, nr, &mut b.xpack);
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
                let xp = &b.xpack[(y - y0) * row..][..row];
                vrow::<V>(
                    &mut b.row,
                    dims,
                    g[0],
                    y,
                    hw,
                    prev,
                    &mut tail[..row],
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
                fetch_rows::<V>(g[2], 5, hw, w, y0, nr);
                fetch_rows::<V>(g[3], 5, hw, w, y0, nr);
            }
            // rows alternate between the two slots of `b.rows`
            let (even, odd) = b.rows.split_at_mut(row);
            let (cur, prev) = if y % 2 == 0 {
                (even, &odd[..])
            } else {
                (odd, &even[..])
            };
            let vy = v0 + y - y0;
            vrow::<V>(
                &mut b.row,
                dims,
                g[1],
                y,
                hw,
                (y + 1 < h).then_some(prev),
                cur,
                Some(&mut b.vert[vy * row..(vy + 1) * row]),
                &b.xpack[vy * row..][..row],
            );
        }
        hband::<V>(b, g[2], g[3], out, y0, nr, hw, v0);
    }
    // Streaming stores are weakly ordered: make them visible before the slice is handed
    // back (another thread may read `out` next).
    V::fence();
}
