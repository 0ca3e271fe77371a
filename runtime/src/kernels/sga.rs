//! `SemiGlobalAggregation` (spec §1): four directional recurrences combined by a running max.
//!
//! **Order of operations.** Every output element is computed exactly as the reference kernel
//! does it: `t = c·w0; t += A[d]·w1; t += A[d−1]·w2; t += A[d+1]·w3; t += M·w4` with
//! separate multiplies and adds (no FMA), the max term `M` with the reference's NaN rule, and
//! the combine `out = down; out = where(out < up, up, out); … right; … left` with a strict `<`.
//! The result is bit-identical to `dafc_ops` (the tests compare with `==` on the bits).
//!
//! **Memory.** One (n, c) slice ([D,H,W], 1.5 MB at the DAF shapes) at a time per thread, in two
//! sweeps, without materialising the four direction volumes:
//! 1. `up` (rows bottom → top) runs in two [D,W] row buffers (the previous row stays hot) and
//!    each finished row is copied into `out`;
//! 2. one top → bottom sweep does, per row `y`: the `down` row (same row buffers), the `right`
//!    and `left` scans of that row (on a transposed [W,D] copy
//!    of the row, so that each pixel's D-vector is contiguous), then combines down, up (from
//!    `out`), right, left in that order into `out`.
//!
//! **SIMD.** Vertical scans are vectorised over W (8 pixels of a row per vector, the recurrence
//! runs over whole rows, each input row read front to back once, the max term carried from the
//! row that produced it); horizontal scans over D (the D-vector of one pixel, with the d±1 taps
//! as unaligned loads); the right and left scans of a row are interleaved so that two
//! independent dependency chains overlap. Rows/D-vectors are transposed with 8×8 register
//! transposes.
//!
//! **Threads.** Work items are the N·C slices (independent scan lines grouped by slice).

use super::pool;
use super::simd;
use super::transpose::transpose;
use super::Threads;

/// Per-thread row buffers (each [D,W] or [W,D]).
struct Scratch {
    prev: Vec<f32>,
    cur: Vec<f32>,
    xt: Vec<f32>,
    ar: Vec<f32>,
    al: Vec<f32>,
    /// the max terms of the previous / current vertical-scan row, per pixel
    m_prev: Vec<f32>,
    m_cur: Vec<f32>,
}

impl Scratch {
    fn new(d: usize, w: usize) -> Self {
        let z = || vec![0.0f32; d * w];
        Scratch {
            prev: z(),
            cur: z(),
            xt: z(),
            ar: z(),
            al: z(),
            m_prev: vec![0.0; w],
            m_cur: vec![0.0; w],
        }
    }
}

/// `shape` = [N,C,D,H,W] of `x` and `out`; `g` = down, up, right, left, each [N,C,5,H,W].
pub fn run(shape: &[usize], x: &[f32], g: [&[f32]; 4], out: &mut [f32], threads: Threads) {
    let (d, h, w) = (shape[2], shape[3], shape[4]);
    let vol = d * h * w;
    let plane = 5 * h * w;
    let avx = simd::avx2_fma();
    pool::for_each_chunk(
        threads,
        out,
        vol,
        || Scratch::new(d, w),
        |s, i, o| {
            let gs = g.map(|gk| &gk[i * plane..(i + 1) * plane]);
            slice(&x[i * vol..(i + 1) * vol], gs, d, h, w, s, o, avx);
        },
    );
}

/// One (n, c) slice: `x`, `out` [D,H,W]; `g[k]` [5,H,W].
#[allow(clippy::too_many_arguments)]
fn slice(
    x: &[f32],
    g: [&[f32]; 4],
    d: usize,
    h: usize,
    w: usize,
    s: &mut Scratch,
    out: &mut [f32],
    avx: bool,
) {
    let hw = h * w;
    let wrow = |k: usize, y: usize| -> [&[f32]; 5] {
        std::array::from_fn(|j| &g[k][j * hw + y * w..j * hw + y * w + w])
    };
    // Sweep 1: up (previous pixel (y+1, x)), into `out`. The recurrence runs in two
    // contiguous [D,W] row buffers: `out`'s rows of one image row are H·W apart (often a power
    // of two), so the D rows would all fall into the same few cache sets.
    for (i, y) in (0..h).rev().enumerate() {
        let cur = Rows {
            base: s.cur.as_mut_ptr(),
            stride: w,
        };
        let prev = (i > 0).then_some(Rows {
            base: s.prev.as_mut_ptr(),
            stride: w,
        });
        let next = (y > 0).then_some(-(w as isize));
        // SAFETY: `prev` and `cur` are distinct [D,W] scratch buffers.
        unsafe {
            vertical(
                x,
                y,
                w,
                hw,
                d,
                prev,
                wrow(1, y),
                cur,
                (&s.m_prev, &mut s.m_cur),
                next,
                avx,
            )
        };
        std::mem::swap(&mut s.m_prev, &mut s.m_cur);
        for dd in 0..d {
            out[dd * hw + y * w..dd * hw + y * w + w].copy_from_slice(&s.cur[dd * w..dd * w + w]);
        }
        std::mem::swap(&mut s.prev, &mut s.cur);
    }
    // Sweep 2: down, right, left, and the combine, row by row.
    for y in 0..h {
        let cur = Rows {
            base: s.cur.as_mut_ptr(),
            stride: w,
        };
        let prev = (y > 0).then_some(Rows {
            base: s.prev.as_mut_ptr(),
            stride: w,
        });
        let next = (y + 1 < h).then_some(w as isize);
        // SAFETY: `prev` and `cur` are distinct [D,W] scratch buffers.
        unsafe {
            vertical(
                x,
                y,
                w,
                hw,
                d,
                prev,
                wrow(0, y),
                cur,
                (&s.m_prev, &mut s.m_cur),
                next,
                avx,
            )
        };
        std::mem::swap(&mut s.m_prev, &mut s.m_cur);
        transpose(&x[y * w..], hw, d, w, &mut s.xt, d);
        horizontal(
            &s.xt,
            d,
            w,
            wrow(2, y),
            wrow(3, y),
            &mut s.ar,
            &mut s.al,
            avx,
        );
        combine_row(&s.cur, &s.ar, &s.al, d, w, &mut out[y * w..], hw, avx);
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

/// `D` rows of `W` floats: row `d` starts at `base + d·stride`.
#[derive(Clone, Copy)]
struct Rows {
    base: *mut f32,
    stride: usize,
}

impl Rows {
    #[inline(always)]
    unsafe fn at(self, d: usize, x: usize) -> *mut f32 {
        self.base.add(d * self.stride + x)
    }
}

/// A vertical-scan row: `cur` from `prev` (None on the first row of the scan) and the input row
/// `x[:, y, :]`.
///
/// # Safety
/// Every row of `cur` and `prev` is valid for `w` floats, and no `cur` row overlaps a `prev` row.
#[allow(clippy::too_many_arguments)]
unsafe fn vertical(
    x: &[f32],
    y: usize,
    w: usize,
    hw: usize,
    d: usize,
    prev: Option<Rows>,
    wr: [&[f32]; 5],
    cur: Rows,
    m: (&[f32], &mut [f32]),
    next: Option<isize>,
    avx: bool,
) {
    assert!(x.len() >= (d - 1) * hw + y * w + w);
    let xrow = &x[y * w..];
    let mut x0 = 0;
    #[cfg(target_arch = "x86_64")]
    if avx {
        // AVX2 present; the input rows are inside `x` (asserted), the others by the contract.
        x0 = vertical_avx2(xrow, hw, w, d, prev, wr, cur, m.0, m.1, next);
    }
    let _ = (avx, &m, next);
    for xi in x0..w {
        let wv: [f32; 5] = std::array::from_fn(|j| wr[j][xi]);
        match prev {
            None => {
                for dd in 0..d {
                    *cur.at(dd, xi) = first_elem(xrow[dd * hw + xi], wv);
                }
            }
            Some(p) => {
                let pv = |dd: usize| *p.at(dd, xi);
                let mut m = pv(0);
                for dd in 1..d {
                    m = keep_max(m, pv(dd));
                }
                for dd in 0..d {
                    let c = xrow[dd * hw + xi];
                    let t2 = if dd > 0 { pv(dd - 1) } else { c };
                    let t3 = if dd + 1 < d { pv(dd + 1) } else { c };
                    *cur.at(dd, xi) = elem(c, pv(dd), t2, t3, m, wv);
                }
            }
        }
    }
}

/// The 8-pixel chunks of [`vertical`]; returns where the scalar tail starts.
///
/// The loop runs over disparities outside and pixels inside, so each input row (W contiguous
/// floats) is read front to back once: the D rows of one image row are H·W apart in `x`,
/// which maps them onto a few cache sets, and visiting them pixel-chunk by pixel-chunk would
/// re-miss every line. `m_in` holds `max_d prev[d]` per pixel (from the previous row), `m_out`
/// receives `max_d cur[d]`, accumulated as `cur` is produced.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn vertical_avx2(
    xrow: &[f32],
    hw: usize,
    w: usize,
    d: usize,
    prev: Option<Rows>,
    wr: [&[f32]; 5],
    cur: Rows,
    m_in: &[f32],
    m_out: &mut [f32],
    next: Option<isize>,
) -> usize {
    use std::arch::x86_64::*;
    let w8 = w / 8 * 8;
    assert!(m_in.len() >= w8 && m_out.len() >= w8);
    let (xp, mi, mo) = (xrow.as_ptr(), m_in.as_ptr(), m_out.as_mut_ptr());
    let wp: [*const f32; 5] = std::array::from_fn(|j| wr[j].as_ptr());
    // max_ps(candidate, m) returns m when the candidate is NaN and keeps a NaN m: the reference's
    // argmax rule (M is NaN iff A[0] is NaN, other NaNs are ignored), whatever the order.
    for dd in 0..d {
        let crow = xp.add(dd * hw);
        // Prefetch this plane's row of the *next* image row of the scan: the rows of one image
        // row are a plane (H·W floats) apart, too far apart for the hardware prefetchers, and
        // an image row of work is ample lead time.
        if let Some(off) = next {
            for l in (0..w).step_by(16) {
                _mm_prefetch::<_MM_HINT_T0>(crow.wrapping_offset(off).wrapping_add(l) as *const i8);
            }
        }
        for x0 in (0..w8).step_by(8) {
            let wv = |j: usize| _mm256_loadu_ps(wp[j].add(x0));
            let c = _mm256_loadu_ps(crow.add(x0));
            let t = match prev {
                None => {
                    let mut t = _mm256_mul_ps(c, wv(0));
                    for j in 1..5 {
                        t = _mm256_add_ps(t, _mm256_mul_ps(c, wv(j)));
                    }
                    t
                }
                Some(p) => {
                    let t1 = _mm256_loadu_ps(p.at(dd, x0));
                    let t2 = if dd > 0 {
                        _mm256_loadu_ps(p.at(dd - 1, x0))
                    } else {
                        c
                    };
                    let t3 = if dd + 1 < d {
                        _mm256_loadu_ps(p.at(dd + 1, x0))
                    } else {
                        c
                    };
                    let mut t = _mm256_mul_ps(c, wv(0));
                    t = _mm256_add_ps(t, _mm256_mul_ps(t1, wv(1)));
                    t = _mm256_add_ps(t, _mm256_mul_ps(t2, wv(2)));
                    t = _mm256_add_ps(t, _mm256_mul_ps(t3, wv(3)));
                    t = _mm256_add_ps(t, _mm256_mul_ps(_mm256_loadu_ps(mi.add(x0)), wv(4)));
                    t
                }
            };
            _mm256_storeu_ps(cur.at(dd, x0), t);
            let m = if dd == 0 {
                t
            } else {
                _mm256_max_ps(t, _mm256_loadu_ps(mo.add(x0)))
            };
            _mm256_storeu_ps(mo.add(x0), m);
        }
    }
    w8
}

/// The right (x = 0 → W−1) and left (x = W−1 → 0) scans of one row, on `xt` [W,D] (pixel-major),
/// into `ar`, `al` [W,D]. The two scans are interleaved: independent chains overlap.
#[allow(clippy::too_many_arguments)]
fn horizontal(
    xt: &[f32],
    d: usize,
    w: usize,
    wr: [&[f32]; 5],
    wl: [&[f32]; 5],
    ar: &mut [f32],
    al: &mut [f32],
    avx: bool,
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
            avx,
        );
        let (head, tail) = al.split_at_mut((xl + 1) * d);
        step(
            &tail[..d],
            &xt[px(xl)],
            wv(&wl, xl),
            &mut head[xl * d..],
            avx,
        );
    }
}

/// First pixel of a scan line: `C·w0 + C·w1 + … + C·w4` in that order.
fn first(c: &[f32], wv: [f32; 5], out: &mut [f32]) {
    for (o, &ci) in out.iter_mut().zip(c) {
        *o = first_elem(ci, wv);
    }
}

/// One pixel of a horizontal scan: `out` (D) from the previous pixel's `prev` (D) and input `c`.
fn step(prev: &[f32], c: &[f32], wv: [f32; 5], out: &mut [f32], avx: bool) {
    let d = c.len();
    #[cfg(target_arch = "x86_64")]
    if avx && d >= 8 {
        // SAFETY: AVX2 present; prev, c and out have D ≥ 8 elements (checked in the callee).
        unsafe { step_avx2(&prev[..d], c, wv, &mut out[..d]) };
        return;
    }
    let _ = avx;
    let mut m = prev[0];
    for &v in &prev[1..d] {
        m = keep_max(m, v);
    }
    for dd in 0..d {
        let t2 = if dd > 0 { prev[dd - 1] } else { c[dd] };
        let t3 = if dd + 1 < d { prev[dd + 1] } else { c[dd] };
        out[dd] = elem(c[dd], prev[dd], t2, t3, m, wv);
    }
}

/// [`step`] vectorised over D: interior disparities 1..D−1 in chunks of 8 with the d±1 taps as
/// unaligned loads; the two ends (input-cost fallbacks) and the tail in scalar.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn step_avx2(prev: &[f32], c: &[f32], wv: [f32; 5], out: &mut [f32]) {
    use std::arch::x86_64::*;
    let d = c.len();
    assert!(d >= 8 && prev.len() == d && out.len() == d);
    let (pp, cp, op) = (prev.as_ptr(), c.as_ptr(), out.as_mut_ptr());
    // max over prev with the reference's NaN rule: start every lane at prev[0] so that a NaN
    // prev[0] poisons all lanes and any other NaN candidate is ignored by max_ps(cand, m).
    let d8 = d / 8 * 8;
    let mut mv = _mm256_set1_ps(prev[0]);
    for i in (0..d8).step_by(8) {
        mv = _mm256_max_ps(_mm256_loadu_ps(pp.add(i)), mv);
    }
    let m4 = _mm_max_ps(_mm256_extractf128_ps::<1>(mv), _mm256_castps256_ps128(mv));
    let m2 = _mm_max_ps(_mm_movehl_ps(m4, m4), m4);
    let m1 = _mm_max_ss(_mm_shuffle_ps::<1>(m2, m2), m2);
    let mut m = _mm_cvtss_f32(m1);
    for &v in &prev[d8..] {
        m = keep_max(m, v);
    }
    let w: [__m256; 5] = std::array::from_fn(|j| _mm256_set1_ps(wv[j]));
    // M·w4 is the same product for every disparity: one scalar multiply (same bits).
    let mw4 = _mm256_set1_ps(m * wv[4]);
    // All disparities in chunks of 8; the last chunk is placed to end at D and may overlap the
    // previous one (recomputing an element stores the same bits). The d−1 tap of d = 0 and the
    // d+1 tap of d = D−1 are the input cost: the shifted vectors are built with a lane permute
    // and the end lane blended with `c`, so no element is left to scalar code.
    let shr = _mm256_setr_epi32(0, 0, 1, 2, 3, 4, 5, 6); // lane i ← lane i−1
    let shl = _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 7); // lane i ← lane i+1
    let chunks = d.div_ceil(8);
    for k in 0..chunks {
        let dd = if k + 1 < chunks { 8 * k } else { d - 8 };
        let cv = _mm256_loadu_ps(cp.add(dd));
        let t1 = _mm256_loadu_ps(pp.add(dd));
        let t2 = if dd == 0 {
            _mm256_blend_ps::<0x01>(_mm256_permutevar8x32_ps(t1, shr), cv)
        } else {
            _mm256_loadu_ps(pp.add(dd - 1))
        };
        let t3 = if dd + 8 == d {
            _mm256_blend_ps::<0x80>(_mm256_permutevar8x32_ps(t1, shl), cv)
        } else {
            _mm256_loadu_ps(pp.add(dd + 1))
        };
        let mut t = _mm256_mul_ps(cv, w[0]);
        t = _mm256_add_ps(t, _mm256_mul_ps(t1, w[1]));
        t = _mm256_add_ps(t, _mm256_mul_ps(t2, w[2]));
        t = _mm256_add_ps(t, _mm256_mul_ps(t3, w[3]));
        t = _mm256_add_ps(t, mw4);
        _mm256_storeu_ps(op.add(dd), t);
    }
}

/// Row y of the output: `o = down; o = where(o < up, up, o)` (up is already in `out`), then
/// right, then left, for every disparity. `down` is [D,W]; `ar`, `al` are [W,D] (pixel-major):
/// they are transposed 8×8 block by block on the way, never written back.
/// `out[dd·hw + x]` is pixel x of row y in plane dd.
#[allow(clippy::too_many_arguments)]
fn combine_row(
    down: &[f32],
    ar: &[f32],
    al: &[f32],
    d: usize,
    w: usize,
    out: &mut [f32],
    hw: usize,
    avx: bool,
) {
    assert!(
        down.len() >= d * w
            && ar.len() >= d * w
            && al.len() >= d * w
            && out.len() >= (d - 1) * hw + w
    );
    let (mut d8, mut w8) = (0, 0);
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2 present; the blocks stay below (d/8·8, w/8·8), inside the asserted sizes.
        unsafe { combine_avx2(down, ar, al, d, w, out, hw) };
        (d8, w8) = (d / 8 * 8, w / 8 * 8);
    }
    let _ = avx;
    for dd in 0..d {
        // Scalar for everything outside the [0, d8) × [0, w8) block grid.
        let xs = if dd < d8 { w8 } else { 0 };
        for x in xs..w {
            let o = &mut out[dd * hw + x];
            *o = keep_max(
                keep_max(keep_max(down[dd * w + x], *o), ar[x * d + dd]),
                al[x * d + dd],
            );
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn combine_avx2(
    down: &[f32],
    ar: &[f32],
    al: &[f32],
    d: usize,
    w: usize,
    out: &mut [f32],
    hw: usize,
) {
    use super::transpose::t8x8;
    use std::arch::x86_64::*;
    // where(o < a, a, o): the ordered `<` is false for NaN, so a NaN `o` sticks.
    #[inline(always)]
    unsafe fn keep(o: __m256, a: __m256) -> __m256 {
        _mm256_blendv_ps(o, a, _mm256_cmp_ps::<_CMP_LT_OQ>(o, a))
    }
    let (dp, rp, lp, op) = (down.as_ptr(), ar.as_ptr(), al.as_ptr(), out.as_mut_ptr());
    // Planes outside, pixels inside: the D rows are H·W apart (same cache sets), so each output
    // line is finished before the next plane's lines push it out. The same rows of the next
    // image row (read by the next call) are prefetched block by block; prefetches never fault.
    for d0 in (0..d / 8 * 8).step_by(8) {
        for j in 0..8 {
            for x in (0..w).step_by(16) {
                _mm_prefetch::<_MM_HINT_T0>(op.wrapping_add((d0 + j) * hw + w + x) as *const i8);
            }
        }
        for x0 in (0..w / 8 * 8).step_by(8) {
            // rows = 8 pixels, each 8 disparities; transposed: 8 disparities, each 8 pixels
            let r = t8x8(std::array::from_fn(|i| {
                _mm256_loadu_ps(rp.add((x0 + i) * d + d0))
            }));
            let l = t8x8(std::array::from_fn(|i| {
                _mm256_loadu_ps(lp.add((x0 + i) * d + d0))
            }));
            for j in 0..8 {
                let dd = d0 + j;
                let mut o = _mm256_loadu_ps(dp.add(dd * w + x0));
                o = keep(o, _mm256_loadu_ps(op.add(dd * hw + x0)));
                o = keep(o, r[j]);
                o = keep(o, l[j]);
                _mm256_storeu_ps(op.add(dd * hw + x0), o);
            }
        }
    }
}
