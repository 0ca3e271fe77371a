//! `Correlation1D` (spec §6.1): `out[n,d,y,x] = Σ_c L[c,y,x]·R[c,y,x−d]` for x ≥ d, else 0.
//!
//! **Threads.** Work items are (n, image row); an item writes that row of every disparity plane.
//! **Memory.** The item copies its right-image row, for all channels, into a scratch row with
//! `min(D, W)` zeros in front, so `R[c, y, x−d]` is an unconditional load for every d < W, and
//! its left-image row into blocks of 8 pixels × all channels ([W/8][C][8], each block a cache
//! line longer): a block's channel sum then reads one contiguous run of the left row, where in
//! `L` its channels are H·W apart (a multiple of 4 KiB on the networks' sizes: all in the same
//! few L1 sets, and on as many pages as channels). Those copies wait on memory (the C rows,
//! H·W apart, share the same few cache sets, so the prefetchers cannot run ahead): each
//! channel's copy asks for the rows of the channel [`AHEAD`] further on.
//! **SIMD.** Tiles of 8 pixels × 8 disparities, three at a time along a diagonal (two where the
//! disparity blocks do not come in threes), where their right-image vectors coincide
//! ([`tiles_avx2`]): 7 loads per 12 FMAs. The channel sum runs in order (FMA). Planes d ≥ W and
//! the triangle x < d are written as zeros.
//! **Portable path** (no AVX2, or forced; what aarch64 runs): tiles of 8 pixels × 4
//! disparities over the same blocks, as `[f32; 8]` lanes that LLVM turns into SSE2 or NEON
//! vectors ([`tiles_portable`]), with the same bits as pixel by pixel (channels H·W apart):
//! [1,128,64,128] D48 on 2 threads of a Zen 3 VM 66.6 → 4.4 ms (`cargo bench`).

use super::pool::{self, SharedOut};
use super::simd;
use super::Threads;

/// Disparities per tile.
const DB: usize = 8;
/// How many channels ahead the row copies prefetch. The rows of one image row, H·W apart, fall
/// into the same L1 sets: with 2 channels ahead, 6 of their lines (2 channels, left and right,
/// and the one being copied) share a set of 8 ways. Measured on a 2-core Zen 3 VM, [1,128,64,128]
/// D48, one thread, best of 30, 3 rounds: 2.47–2.87 ms (2 ahead), 2.47–2.75 (3), 2.59–2.80 (6),
/// 3.07–3.41 without.
const AHEAD: usize = 2;

/// `shape` = [N,C,H,W] of `l` and `r`; `out` [N,D,H,W].
pub fn run(shape: &[usize], l: &[f32], r: &[f32], dmax: usize, out: &mut [f32], threads: Threads) {
    let (n, c, h, w) = (shape[0], shape[1], shape[2], shape[3]);
    let hw = h * w;
    let de = dmax.min(w); // disparities with any x ≥ d
    let pad = de;
    let stride = pad + w;
    // floats from one left block to the next: a cache line more than its C·8, so that the
    // blocks (4 KiB apart at C = 128) do not all fall into one L1 set as the copy writes them
    // (one thread, interleaved calls: medians −3 to −5%)
    let lblock = c * 8 + 16;
    let shared = SharedOut::new(out);
    let avx = simd::avx2_fma();
    pool::for_each_index(
        threads,
        n * h,
        || (vec![0.0f32; c * stride], vec![0.0f32; w / 8 * lblock]),
        |(rp, lp), item| {
            let (ni, y) = (item / h, item % h);
            for ci in 0..c {
                let src = (ni * c + ci) * hw + y * w;
                if ci + AHEAD < c {
                    let s2 = src + AHEAD * hw;
                    simd::prefetch(&r[s2..s2 + w]);
                    simd::prefetch(&l[s2..s2 + w]);
                }
                rp[ci * stride + pad..ci * stride + pad + w].copy_from_slice(&r[src..src + w]);
                for (xb, l8) in l[src..src + w / 8 * 8].chunks_exact(8).enumerate() {
                    lp[xb * lblock + ci * 8..][..8].copy_from_slice(l8);
                }
            }
            let lrow = &l[ni * c * hw + y * w..];
            // SAFETY: item (ni, y) alone writes row y of the planes of batch item ni; the
            // windows are rows of distinct planes (disjoint).
            let row = |d: usize| unsafe { shared.slice((ni * dmax + d) * hw + y * w, w) };
            let g = Geom {
                c,
                w,
                hw,
                pad,
                stride,
                lblock,
            };
            // every disparity row of image row y (distinct planes)
            let mut rows: Vec<&mut [f32]> = (0..de).map(row).collect();
            // full blocks of DB disparities: vector pixels along diagonals, the rest one by one
            let full = if avx { de / DB * DB } else { 0 };
            let mut x0 = 0;
            #[cfg(target_arch = "x86_64")]
            if full > 0 {
                // SAFETY: AVX2+FMA present; the callee asserts the bounds of every access.
                x0 = unsafe { tiles_avx2(&g, lp, rp, &mut rows[..full]) };
            }
            if avx {
                scalar(&g, lrow, rp, 0, x0, &mut rows[..full]);
                scalar(&g, lrow, rp, full, 0, &mut rows[full..]);
            } else {
                x0 = tiles_portable(&g, lp, rp, &mut rows);
                scalar(&g, lrow, rp, 0, x0, &mut rows);
            }
            for (d, o) in rows.iter_mut().enumerate() {
                o[..d.min(w)].fill(0.0);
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
    /// floats between the left blocks
    lblock: usize,
}

/// Pixels `x0..` of the disparities `d0 .. d0 + rows.len()` of one row, one by one:
/// `rows[i][x]` = correlation at d0 + i. `lrow`: the left row in `L`.
fn scalar(g: &Geom, lrow: &[f32], rp: &[f32], d0: usize, x0: usize, rows: &mut [&mut [f32]]) {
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

/// Disparities per tile of the portable path: 4 × 8 accumulators (8 SSE2 or NEON registers).
const PD: usize = 4;

/// The portable path's vector pixels (the first W/8·8) of `rows` (disparities 0 ..): tiles of
/// 8 pixels × [`PD`] disparities as `[f32; 8]` lanes, which LLVM turns into SSE2 or NEON
/// vectors (two per lane array); per channel one left block feeds PD products. Separate
/// multiplies and adds (the portable path has no FMA). Returns the first pixel not done.
fn tiles_portable(g: &Geom, lp: &[f32], rp: &[f32], rows: &mut [&mut [f32]]) -> usize {
    let w8 = g.w / 8 * 8;
    for b in 0..w8 / 8 {
        let lblk = &lp[b * g.lblock..b * g.lblock + g.c * 8];
        for d0 in (0..rows.len()).step_by(PD) {
            // tiles wholly in the zero triangle x < d
            if 8 * b + 7 < d0 {
                continue;
            }
            let nd = PD.min(rows.len() - d0);
            let mut acc = [[0.0f32; 8]; PD];
            for (ci, lv) in lblk.chunks_exact(8).enumerate() {
                // pixel 8b at disparity d0 + i reads the padded right row at pad + 8b − d0 − i
                // (≥ 0 for i < nd: d0 + i < pad); lanes i ≥ nd read a clamped index and are
                // not stored
                let base = ci * g.stride + g.pad + 8 * b;
                for (i, a) in acc.iter_mut().enumerate() {
                    let ri = base.saturating_sub(d0 + i);
                    let rv = &rp[ri..ri + 8];
                    for l in 0..8 {
                        a[l] += lv[l] * rv[l];
                    }
                }
            }
            for (i, a) in acc.iter().take(nd).enumerate() {
                rows[d0 + i][8 * b..8 * b + 8].copy_from_slice(a);
            }
        }
    }
    w8
}

/// The vector pixels (the first W/8·8) of `rows` (disparities 0 .., a whole number of blocks
/// of [`DB`]) in tiles of 8 pixels × [`DB`] disparities; returns the first pixel not done.
///
/// Tile (b, k) (pixels 8b.., disparities 8k..) reads `R[x − d]` at `8(b − k) + lane − i` for
/// its disparity 8k + i, exactly where tiles (b + 1, k + 1) and (b + 2, k + 2) read for their
/// 8(k + j) + i: the three are computed together ([`diagonal_avx2`]), each right vector
/// feeding the three tiles' FMAs. In halves of 4 disparities (12 accumulators) that is 3 left
/// and 4 right loads per 12 FMAs, against 1 + 8 per 8 for one tile, whose unaligned right loads
/// (half of them crossing a cache line) bound it; and 12 independent FMA chains, where two
/// tiles' 8 only just cover the latency of two FMA units (two tiles: 1.03–1.10× the time at
/// D = 40 and 48, see `runtime/SPEED.md`). Where the disparity blocks do not come in threes,
/// some diagonals are of two tiles ([`diagonal_groups`]); a last pixel block or two end their
/// diagonals early. Tiles wholly in the zero triangle (b < k) are skipped; the caller zeroes
/// x < d.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tiles_avx2(g: &Geom, lp: &[f32], rp: &[f32], rows: &mut [&mut [f32]]) -> usize {
    let w8 = g.w / 8 * 8;
    let (nxb, nkb) = (w8 / 8, rows.len() / DB);
    assert!(rows.len().is_multiple_of(DB) && rows.iter().all(|o| o.len() == g.w));
    assert!(lp.len() >= w8 / 8 * g.lblock && g.lblock >= g.c * 8);
    assert!(rp.len() >= g.c * g.stride && rows.len() <= g.pad);
    // Right index pad + 8(b − k) − i + lane with b ≥ k, i < DB ≤ pad: ≥ 1, and ≤ pad + w8 − 1.
    let (lpp, rpp) = (lp.as_ptr(), rp.as_ptr());
    // left block b, channel ci; right row ci from pixel 8(b − k)
    let lb = |b: usize| lpp.add(b * g.lblock);
    let rb = |b: usize, k: usize| rpp.add(g.pad + 8 * b - 8 * k);
    let rowp: Vec<*mut f32> = rows.iter_mut().map(|o| o.as_mut_ptr()).collect();
    let out = |d: usize, b: usize| rowp[d].add(8 * b);
    // the disparity blocks in groups of three along the diagonal, or two where three do not
    // come out even (a lone block would run alone at every pixel block)
    let groups = diagonal_groups(nkb);
    for b in 0..nxb {
        for &(k, m) in &groups {
            if b < k {
                continue;
            }
            // tiles (b + j, k + j) that exist (fewer at the last pixel blocks); all read the
            // right row where tile (b, k) does
            let t = Tiles {
                c: g.c,
                stride: g.stride,
                l: lb(b),
                lblock: g.lblock,
                r: rb(b, k),
                rows: &rowp,
                b,
                k,
            };
            match m.min(nxb - b) {
                3 => diagonal_avx2::<3>(&t),
                2 => diagonal_avx2::<2>(&t),
                _ => tile_avx2(
                    g.c,
                    g.stride,
                    t.l,
                    t.r,
                    std::array::from_fn(|i| out(8 * k + i, b)),
                ),
            }
        }
    }
    w8
}

/// `nkb` disparity blocks as (first block, count) groups of three, with one or two groups of
/// two where three do not divide them: 4 → 2 + 2, 5 → 3 + 2, 7 → 3 + 2 + 2 (a block alone
/// would run as single tiles at every pixel block, load-bound).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn diagonal_groups(nkb: usize) -> Vec<(usize, usize)> {
    let pairs = match nkb % 3 {
        _ if nkb < 2 => 0,
        1 => 2,
        2 => 1,
        _ => 0,
    };
    let triples = (nkb - 2 * pairs) / 3;
    let sizes = std::iter::repeat_n(3, triples).chain(std::iter::repeat_n(2, pairs));
    let mut k = 0;
    let mut v: Vec<(usize, usize)> = sizes
        .map(|m| {
            k += m;
            (k - m, m)
        })
        .collect();
    if nkb == 1 {
        v.push((0, 1));
    }
    v
}

/// Where the tiles of one diagonal ([`diagonal_avx2`]) read and write: the first tile (b, k)'s
/// left block `l` (the next ones `lblock` floats apart) and right row `r` (at disparity 8k),
/// and the disparity rows of the image row.
#[cfg(target_arch = "x86_64")]
struct Tiles<'a> {
    c: usize,
    stride: usize,
    l: *const f32,
    lblock: usize,
    r: *const f32,
    rows: &'a [*mut f32],
    b: usize,
    k: usize,
}

/// `N` tiles (b + j, k + j) along a diagonal ([`tiles_avx2`]), in halves of DB / 2
/// disparities: per channel N left loads and DB / 2 right loads feed N · DB / 2 FMAs (N = 3:
/// 12 accumulators, with the 3 left vectors and the right one all 16 registers).
///
/// # Safety
/// AVX2+FMA present; the pointers as [`tiles_avx2`] makes them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn diagonal_avx2<const N: usize>(t: &Tiles) {
    use std::arch::x86_64::*;
    for half in [0, DB / 2] {
        let mut acc = [[_mm256_setzero_ps(); DB / 2]; N];
        for ci in 0..t.c {
            let mut v = [_mm256_setzero_ps(); N];
            for (j, v) in v.iter_mut().enumerate() {
                *v = _mm256_loadu_ps(t.l.add(j * t.lblock + ci * 8));
            }
            let r = t.r.add(ci * t.stride).sub(half);
            // `i` also selects the right vector (disparity 8k + half + i), so it stays an index
            #[allow(clippy::needless_range_loop)]
            for i in 0..DB / 2 {
                let rv = _mm256_loadu_ps(r.sub(i));
                for j in 0..N {
                    acc[j][i] = _mm256_fmadd_ps(v[j], rv, acc[j][i]);
                }
            }
        }
        for (j, a) in acc.iter().enumerate() {
            for (i, &a) in a.iter().enumerate() {
                let d = 8 * (t.k + j) + half + i;
                _mm256_storeu_ps(t.rows[d].add(8 * (t.b + j)), a);
            }
        }
    }
}

/// One tile of 8 pixels × [`DB`] disparities ([`tiles_avx2`]): per channel one left load feeds
/// DB FMAs. `l`: the tile's left block; `r`: its right row at disparity 8k; `outs[i]`: the
/// pixels of disparity 8k + i.
///
/// # Safety
/// AVX2+FMA present; the pointers as [`tiles_avx2`] makes them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2(c: usize, stride: usize, l: *const f32, r: *const f32, outs: [*mut f32; DB]) {
    use std::arch::x86_64::*;
    let mut acc = [_mm256_setzero_ps(); DB];
    for ci in 0..c {
        let lv = _mm256_loadu_ps(l.add(ci * 8));
        let rb = r.add(ci * stride);
        for (i, a) in acc.iter_mut().enumerate() {
            *a = _mm256_fmadd_ps(lv, _mm256_loadu_ps(rb.sub(i)), *a);
        }
    }
    for (o, a) in outs.into_iter().zip(acc) {
        _mm256_storeu_ps(o, a);
    }
}

#[cfg(test)]
mod tests {
    use super::diagonal_groups;

    /// The groups cover the blocks 0..nkb in order, each of 2 or 3 (1 only when there is one
    /// block), with as many threes as a cover without ones allows.
    #[test]
    fn diagonal_groups_cover_the_blocks_in_twos_and_threes() {
        for nkb in 0..40 {
            let g = diagonal_groups(nkb);
            let mut next = 0;
            for &(k, m) in &g {
                assert_eq!(k, next, "nkb {nkb}: {g:?}");
                assert!(
                    (2..=3).contains(&m) || (nkb == 1 && m == 1),
                    "nkb {nkb}: {g:?}"
                );
                next += m;
            }
            assert_eq!(next, nkb, "nkb {nkb}: {g:?}");
            let twos = g.iter().filter(|&&(_, m)| m == 2).count();
            assert!(twos <= 2, "nkb {nkb}: {g:?}");
        }
        assert_eq!(diagonal_groups(6), [(0, 3), (3, 3)]);
        assert_eq!(diagonal_groups(4), [(0, 2), (2, 2)]);
    }
}
