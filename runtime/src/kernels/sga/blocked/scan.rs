//! The recurrence of 8 scan lines at once: a first pixel ([`first_col`]), a further pixel
//! from the previous one ([`next_col`]), and one row of a vertical scan ([`vrow`]).

use super::lanes::Lanes;
use super::RowBufs;

/// First pixel of 8 scan lines: `cur[d] = C·w0 + C·w1 + C·w2 + C·w3 + C·w4` for the D
/// vectors at `c`; returns max_d cur[d] (in d order, the reference's argmax rule). The
/// vectors of `c` and `cur` are `vs` floats apart (8: contiguous).
#[inline(always)]
pub(super) unsafe fn first_col<V: Lanes>(
    c: *const f32,
    cur: *mut f32,
    vs: usize,
    d: usize,
    w: &[V; 5],
) -> V {
    let mut m = V::zero();
    for dd in 0..d {
        let cv = V::load(c.add(vs * dd));
        let mut t = V::mul(cv, w[0]);
        for wj in &w[1..] {
            t = V::add(t, V::mul(cv, *wj));
        }
        V::store(cur.add(vs * dd), t);
        // max_ps(candidate, m) keeps m on a NaN candidate and on ties, and a NaN m sticks:
        // the reference's first-index argmax.
        m = if dd == 0 { t } else { V::max(t, m) };
    }
    m
}

/// `C·w0 + t1·w1 + t2·w2 + t3·w3 + M·w4` in that order (`mw4` = M·w4, one product per pixel).
#[inline(always)]
unsafe fn elem<V: Lanes>(c: V, t1: V, t2: V, t3: V, w: &[V; 5], mw4: V) -> V {
    let mut t = V::mul(c, w[0]);
    t = V::add(t, V::mul(t1, w[1]));
    t = V::add(t, V::mul(t2, w[2]));
    t = V::add(t, V::mul(t3, w[3]));
    V::add(t, mw4)
}

/// `o = down; o = where(o < up, up, o)`, the combine's first step, into the down vector at
/// `down` (`max_ps(up, down)`: a NaN `down` sticks, a NaN `up` is passed over).
#[inline(always)]
unsafe fn merge_into<V: Lanes>(down: *mut f32, up: V) {
    V::store(down, V::max(up, V::load(down)));
}

/// A further pixel of 8 scan lines from the previous pixel's D vectors `prev` and their max
/// `m_in`; returns max_d cur[d]. The d±1 taps are carried in registers, three disparities
/// per step so that their roles rotate through the names without register moves (the
/// moves took the add pipes' slots). With `MERGE` (the up scan), each result is also
/// merged into the down vectors at `merge` ([`merge_into`]). The vectors of `c`, `prev` and
/// `cur` are `vs` floats apart (8: contiguous).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn next_col<V: Lanes, const MERGE: bool>(
    c: *const f32,
    prev: *const f32,
    cur: *mut f32,
    d: usize,
    vs: usize,
    w: &[V; 5],
    m_in: V,
    merge: *mut f32,
) -> V {
    let mw4 = V::mul(m_in, w[4]);
    let ld = |c: *const f32, i: usize| V::load(c.add(vs * i));
    let c0 = ld(c, 0);
    let prev = |i: usize| V::load(prev.add(vs * i));
    let store = |dd: usize, t: V| {
        V::store(cur.add(vs * dd), t);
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
    let mut put = |dd: usize, t: V| {
        store(dd, t);
        m = V::max(t, m);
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

/// One row `y` of a vertical scan: the blocked row `cur` from the blocked row `prev` (None: the
/// first row of the scan) and the row's input `xb`, packed by
/// [`pack_band`](super::pack::pack_band). With `merge` (the up scan), that blocked down row
/// becomes max(cur, down), the combine's first step.
///
/// # Safety
/// `V`'s CPU features present; `g` is [5,H,W] with `y < H` (asserted).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn vrow<V: Lanes>(
    r: &mut RowBufs,
    (d, w, wb): (usize, usize, usize),
    g: &[f32],
    y: usize,
    hw: usize,
    prev: Option<&[f32]>,
    cur: &mut [f32],
    merge: Option<&mut [f32]>,
    xb: &[f32],
) {
    assert!(merge.as_ref().is_none_or(|u| u.len() >= wb * d * 8));
    let merge = merge.map(|u| u.as_mut_ptr());
    assert!(g.len() >= 5 * hw && y * w + w <= hw && xb.len() >= wb * d * 8);
    assert!(cur.len() >= wb * d * 8 && prev.is_none_or(|p| p.len() >= wb * d * 8));
    let w8 = w / 8 * 8;
    let xb = xb.as_ptr();
    // The weights of a block straight from `g`; those of a partial last block (padding
    // lanes zero) from `r.wtail`.
    let wrow = |j: usize| g.as_ptr().add(j * hw + y * w);
    for j in 0..5 {
        r.wtail[j * 8..j * 8 + w - w8].copy_from_slice(&g[j * hw + y * w + w8..][..w - w8]);
    }
    let (wt, mp) = (r.wtail.as_ptr(), r.mrow.as_mut_ptr());
    let cp = cur.as_mut_ptr();
    for k in 0..wb {
        let wv: [V; 5] = std::array::from_fn(|j| {
            V::load(if 8 * k < w8 {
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
                        merge_into(u.add(o + 8 * v), V::load(cp.add(o + 8 * v)));
                    }
                }
                m
            }
            Some(p) => {
                let (c, pv, m) = (xb.add(o), p.as_ptr().add(o), V::load(mp.add(8 * k)));
                match merge {
                    Some(u) => next_col::<V, true>(c, pv, cp.add(o), d, 8, &wv, m, u.add(o)),
                    None => {
                        next_col::<V, false>(c, pv, cp.add(o), d, 8, &wv, m, std::ptr::null_mut())
                    }
                }
            }
        };
        V::store(mp.add(8 * k), m);
    }
}
