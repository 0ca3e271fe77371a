//! SGA's portable path (no AVX2, or forced; what aarch64 runs): two sweeps with one row at a
//! time (`up` into `out`, then `down` with the horizontal scans and the combine), the
//! horizontal scans on a transposed [W,D] copy of the row. Its inner loops are written for
//! LLVM to vectorise (SSE2, NEON): a vertical row in blocks of 8 pixels down the D
//! disparities, the block's weights in lanes ([`vertical`]), a horizontal step over the
//! interior disparities with its max term in 8 interleaved running maxima ([`step`],
//! [`max_term`]), the combine over 4×4 tiles ([`combine_row`]); the same bits as the
//! reference kernel: [1,32,48,64,128] on 2 threads of a Zen 3 VM 98.9 → 56.2 ms (`cargo
//! bench`), then the vertical rows in blocks 0.91 of that (0.85 on one thread; calls
//! interleaved).

use super::super::transpose::{transpose, transpose4};
use super::keep_max;

/// Per-thread buffers of the scalar path (each [D,W] or [W,D]).
pub(super) struct Scalar {
    prev: Vec<f32>,
    cur: Vec<f32>,
    xt: Vec<f32>,
    ar: Vec<f32>,
    al: Vec<f32>,
    /// the previous row's max over D per pixel ([W])
    m: Vec<f32>,
}

impl Scalar {
    pub(super) fn new(d: usize, w: usize) -> Self {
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

/// One (n, c) slice on the scalar path: `x`, `out` [D,H,W]; `g[k]` [5,H,W].
pub(super) fn slice(
    x: &[f32],
    g: [&[f32]; 4],
    d: usize,
    h: usize,
    w: usize,
    s: &mut Scalar,
    out: &mut [f32],
) {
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

#[cfg(test)]
mod tests {
    use super::super::keep_max;
    use super::max_term;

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
