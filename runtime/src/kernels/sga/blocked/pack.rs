//! The input copied into SGA's layouts: image rows of `x` into blocked rows ([`pack_band`])
//! and band layout ([`to_band`], [`to_band_packed`]), and the prefetches that bring the next
//! rows while a band is computed.

use super::band_at;
use super::lanes::t8x8_load;
use super::lanes::Lanes;

/// Start fetching rows y0 .. y0 + nr of each of the `planes` planes of `src` ([P,H,W])
/// into the cache: the first line of each page with a real load, the others with
/// prefetches. Measured on Zen 1: prefetching every line gained nothing, this 2–3% of
/// the whole kernel; a prefetch that misses the TLB seems to be dropped, and the planes,
/// H·W apart, each lie on pages of their own.
#[inline(always)]
pub(super) unsafe fn fetch_rows<V: Lanes>(
    src: &[f32],
    planes: usize,
    hw: usize,
    w: usize,
    y0: usize,
    nr: usize,
) {
    assert!(src.len() >= planes * hw && (y0 + nr) * w <= hw && nr > 0);
    for p in 0..planes {
        let r = src.as_ptr().add(p * hw + y0 * w);
        for l in (0..nr * w).step_by(16) {
            let a = r.add(l);
            if l == 0 || a as usize % 4096 < 64 {
                std::ptr::read_volatile(a);
            } else {
                V::prefetch::<1>(a);
            }
        }
        V::prefetch::<1>(r.add(nr * w - 1));
    }
}

/// Rows y0 .. y0 + nr of `x` ([D,H,W]) packed into `dst` as nr blocked rows (what
/// [`vrow`](super::scan::vrow) reads), two planes at a time: a plane's nr rows are one run of
/// `x`, which the hardware prefetchers follow, where a row's D planes, H·W apart, are D short runs;
/// and the two planes' vectors of a block fill one cache line of `dst`, written in one visit (plane
/// by plane, every line of `dst` came into L1 twice; in-process interleaved calls, median ratio
/// 0.95–0.96; four planes at a time no better).
#[inline(always)]
pub(super) unsafe fn pack_band<V: Lanes>(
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
            pack_planes::<V, 2>(src, o, (d, w, wb), hw, nr);
        } else {
            pack_planes::<V, 1>(src, o, (d, w, wb), hw, nr);
        }
    }
}

/// N consecutive planes of [`pack_band`]: `src` at the first plane's row y0, `o` at its
/// first vector in the first packed row.
#[inline(always)]
unsafe fn pack_planes<V: Lanes, const N: usize>(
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
                V::store(o.add(k * d * 8 + 8 * p), V::load(s.add(p * hw + 8 * k)));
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
pub(super) unsafe fn prefetch_band<V: Lanes>(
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
            V::prefetch::<2>(r.add(l));
        }
    }
}

/// Band layout of `planes` planes of `src` ([P,H,W]) for rows y0 .. y0 + nr (nr ≤ 8),
/// blocked by 8 columns and interleaved per plane ([⌈W/8⌉][P][8][8], see [`band_at`]):
/// `dst[band_at(x, p, planes) + i] = src[p, y0 + i, x]`, lanes i ≥ nr zero. A block's 8
/// columns of a plane are one run, so the transposed vectors go out as one.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn to_band<V: Lanes>(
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
            let v = t8x8_load::<V>(rows.map(|r| r.add(x0)));
            for (j, vj) in v.iter().enumerate() {
                V::store(dp.add(band_at(x0, p, planes) + 8 * j), *vj);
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
/// (`packed`, nr rows of `row` floats, see [`vrow`](super::scan::vrow)); lanes i ≥ nr zero.
#[inline(always)]
pub(super) unsafe fn to_band_packed<V: Lanes>(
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
            let v = t8x8_load::<V>(std::array::from_fn(|i| {
                if i < nr {
                    rows[i].add(o)
                } else {
                    rows[i]
                }
            }));
            for (j, vj) in v.iter().enumerate() {
                V::store(dp.add(band_at(8 * k, p, d) + 8 * j), *vj);
            }
        }
    }
}
