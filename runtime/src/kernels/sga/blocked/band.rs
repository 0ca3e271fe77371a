//! The right and left scans of a band of 8 rows, vectorised over the rows, and the combine of
//! all four directions into `out` ([`hband`]).

use super::super::keep_max;
use super::lanes::Lanes;
use super::pack::{to_band, to_band_packed};
use super::scan::{first_col, next_col};
use super::{band_at, Bufs, LEFT_STRIDE};
use crate::alloc::Aligned;

/// Columns of the right scan's ring: the widest group that [`combine_group`] combines.
pub(super) const RING: usize = 32;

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

/// Rows `i0 .. i0 + 4` (those below `nr`; the others are left zero) of an 8×8 output
/// block, in the reference's combine order: `o = down; o = where(o < up, up, o); … right;
/// … left` (each `where(o < a, a, o)` is `max_ps(a, o)`: the ordered `<` is false on NaN,
/// so a NaN `o` sticks). `ud(i)` points at row i's max(up, down).
#[inline(always)]
unsafe fn combine4<V: Lanes>(
    r: [V; 4],
    l: [V; 4],
    ud: impl Fn(usize) -> *const f32,
    i0: usize,
    nr: usize,
) -> [V; 4] {
    let mut o = [V::zero(); 4];
    for (k, ok) in o.iter_mut().enumerate() {
        if i0 + k < nr {
            *ok = V::max(l[k], V::max(r[k], V::load(ud(i0 + k))));
        }
    }
    o
}

/// Where the combine of one band reads and writes: rows y0 .. y0 + nr; `vert` (the whole slice,
/// blocked) already holds max(up, down) for these rows (see [`vrow`](super::scan::vrow)); `right`
/// (a ring of 16 or 32 columns) and `left` in band layout; `out` [D,H,W] planes `hw` apart (`out`
/// itself, or the band's staging buffer with y0 = 0). With `stream`, every row of `out` starts on a
/// 64-byte boundary and W is a multiple of 16.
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
unsafe fn combine_blocks<V: Lanes, const FULL: bool, const NB: usize>(c: &Combine, xb: usize) {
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
            let mut o = [[V::zero(); 4]; NB];
            for (oj, &(rb, lb, vb, _)) in o.iter_mut().zip(&bases) {
                // the block's 8 columns of plane dd are contiguous
                let rp = std::array::from_fn(|i| rb.add(dd * LEFT_STRIDE + i * 8));
                let lp = std::array::from_fn(|i| lb.add(dd * LEFT_STRIDE + i * 8));
                let ud = |i: usize| vb.add(i * wb * d * 8 + dd * 8);
                let (r, l) = if half == 0 {
                    (V::t8x8_half::<0>(rp), V::t8x8_half::<0>(lp))
                } else {
                    (V::t8x8_half::<1>(rp), V::t8x8_half::<1>(lp))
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
                        V::stream(p, oj[k]);
                    } else {
                        V::store(p, oj[k]);
                    }
                }
            }
        }
    }
}

/// The right and left scans of rows y0 .. y0 + nr (nr ≤ 8), vectorised over the rows, and
/// the combine of all four directions into those rows of `out` (max(up, down) from
/// `b.vert`, the band's input from its packed rows in `b.xpack`).
///
/// # Safety
/// `V`'s CPU features present; `out` [D,H,W], `gr`, `gl` [5,H,W] (asserted).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn hband<V: Lanes>(
    b: &mut Bufs,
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
    // the weights first, while they are in the cache: they were fetched for this (see
    // `fetch_rows`), and the band transpose's traffic would evict them
    to_band::<V>(gr, 5, hw, w, y0, nr, &b.zero, &mut b.wr);
    to_band::<V>(gl, 5, hw, w, y0, nr, &b.zero, &mut b.wl);
    // the band's rows of `x`, packed (and just read by the up rows)
    let xp = &b.xpack[v0 * wb * d * 8..];
    to_band_packed::<V>(xp, (d, wb), nr, &b.zero, &mut b.xh);
    let (xh, lh, ring) = (b.xh.as_ptr(), b.lh.as_mut_ptr(), b.ring.as_mut_ptr());
    // column x of the band input and of the left scan (both in band layout): its plane dd
    // at + dd·LEFT_STRIDE
    let col = |x: usize| band_at(x, 0, d);
    let lcol = col;
    let wts = |g: &[f32], x: usize| -> [V; 5] {
        std::array::from_fn(|j| V::load(g.as_ptr().add(band_at(x, j, 5))))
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
        m = next_col::<V, false>(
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
            m = next_col::<V, false>(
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
                (true, 32) => combine_blocks::<V, true, 4>(&ctx, xb),
                (true, 16) => combine_blocks::<V, true, 2>(&ctx, xb),
                (true, _) => combine_blocks::<V, true, 1>(&ctx, xb),
                (false, 32) => combine_blocks::<V, false, 4>(&ctx, xb),
                (false, 16) => combine_blocks::<V, false, 2>(&ctx, xb),
                (false, _) => combine_blocks::<V, false, 1>(&ctx, xb),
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
            stream_run::<V>(&b.staged[dd * 8 * w..][..nr * w], &mut out[at..at + nr * w]);
        }
    }
}

/// `dst = src` (one run of `out`), the whole cache lines of `dst` with streaming stores
/// and the partial lines at either end (shared with the bands above and below) with plain
/// ones.
#[inline(always)]
unsafe fn stream_run<V: Lanes>(src: &[f32], dst: &mut [f32]) {
    assert!(src.len() == dst.len());
    let n = dst.len();
    let (s, o) = (src.as_ptr(), dst.as_mut_ptr());
    // floats up to the first line boundary, and the end of the last whole line
    let head = o.align_offset(64).min(n);
    let body = head + (n - head) / 16 * 16;
    dst[..head].copy_from_slice(&src[..head]);
    for i in (head..body).step_by(16) {
        V::stream(o.add(i), V::load(s.add(i)));
        V::stream(o.add(i + 8), V::load(s.add(i + 8)));
    }
    dst[body..].copy_from_slice(&src[body..]);
}
