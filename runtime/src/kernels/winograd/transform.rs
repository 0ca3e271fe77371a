//! The three linear maps of Winograd F(2, 3) (Lavin & Gray 2016; interpolation points 0, ±1, ∞),
//! applied separably on the z, y and x axes of a 4×4×4 tile.
//!
//! For one axis, with input d0..d3 (four consecutive samples, the first one at output − 1),
//! weights g0..g2 and outputs y0 = d0g0 + d1g1 + d2g2, y1 = d1g0 + d2g1 + d3g2 (the
//! cross-correlation ONNX Conv computes):
//! - weights `u = G g`:  u0 = g0, u1 = (g0 + g1 + g2)/2, u2 = (g0 − g1 + g2)/2, u3 = g2;
//! - input `t = Bᵀ d`:   t0 = d0 − d2, t1 = d1 + d2, t2 = d2 − d1, t3 = d1 − d3;
//! - output `y = Aᵀ m`:  y0 = m0 + m1 + m2, y1 = m1 − m2 − m3, where m = u ⊙ t.
//!
//! Data layout: the kernel keeps one *tile row* (up to `lp` tiles that are consecutive along x)
//! in the lanes of a vector, so every transform is an element-wise operation between rows of
//! `lp` floats (unit stride, vectorised by the compiler), except the x-axis step, which
//! (de)interleaves the even and odd samples of an image row. That step has an AVX2 version.

/// `U = G ⊗ G ⊗ G · g` for one 3×3×3 filter `g` (`[kz][ky][kx]`, ONNX order), in f64 and rounded
/// once; point `p = (pz·4 + py)·4 + px`.
pub(super) fn weight_tile(g: &[f32]) -> [f32; 64] {
    const G: [[f64; 3]; 4] = [
        [1.0, 0.0, 0.0],
        [0.5, 0.5, 0.5],
        [0.5, -0.5, 0.5],
        [0.0, 0.0, 1.0],
    ];
    let mut u = [0.0f32; 64];
    for (p, up) in u.iter_mut().enumerate() {
        let (a, b, e) = (p / 16, p / 4 % 4, p % 4);
        let mut s = 0.0f64;
        for (i, gi) in G[a].iter().enumerate() {
            for (j, gj) in G[b].iter().enumerate() {
                for (k, gk) in G[e].iter().enumerate() {
                    s += gi * gj * gk * f64::from(g[(i * 3 + j) * 3 + k]);
                }
            }
        }
        *up = s as f32;
    }
    u
}

/// Four disjoint windows `start[i] .. start[i] + len` of `buf` (`start[i] + len ≤ start[i + 1]`).
#[inline]
pub(super) fn rows4(buf: &mut [f32], start: [usize; 4], len: usize) -> [&mut [f32]; 4] {
    let (r0, rest) = buf[start[0]..].split_at_mut(len);
    let (_, rest) = rest.split_at_mut(start[1] - start[0] - len);
    let (r1, rest) = rest.split_at_mut(len);
    let (_, rest) = rest.split_at_mut(start[2] - start[1] - len);
    let (r2, rest) = rest.split_at_mut(len);
    let r3 = &mut rest[start[3] - start[2] - len..][..len];
    [r0, r1, r2, r3]
}

/// The z step of the input transform, fused with the gather: `dst[pz][k] = Bᵀ(src[·][k])`
/// element-wise, `src` being the four input rows along z (a zero row outside the volume).
#[inline(always)]
fn input_z_generic(src: [&[f32]; 4], dst: [&mut [f32]; 4]) {
    let [r0, r1, r2, r3] = dst;
    let n = r0.len();
    let (r1, r2, r3) = (&mut r1[..n], &mut r2[..n], &mut r3[..n]);
    let [s0, s1, s2, s3] = src.map(|s| &s[..n]);
    for k in 0..n {
        let (d0, d1, d2, d3) = (s0[k], s1[k], s2[k], s3[k]);
        r0[k] = d0 - d2;
        r1[k] = d1 + d2;
        r2[k] = d2 - d1;
        r3[k] = d1 - d3;
    }
}

#[inline]
pub(super) fn input_z(src: [&[f32]; 4], dst: [&mut [f32]; 4], avx: bool) {
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2+FMA were detected by the caller; the body is safe code.
        unsafe { input_z_avx2(src, dst) };
        return;
    }
    input_z_generic(src, dst);
}

/// The same safe code, compiled with 8-wide vectors.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn input_z_avx2(src: [&[f32]; 4], dst: [&mut [f32]; 4]) {
    input_z_generic(src, dst);
}

/// `Bᵀ` of four values (one axis of the input transform).
#[inline(always)]
fn bt(d0: f32, d1: f32, d2: f32, d3: f32) -> [f32; 4] {
    [d0 - d2, d1 + d2, d2 - d1, d1 - d3]
}

/// The z and y steps of the input transform, fused with the gather: `src[iy][iz]` are the 16
/// input rows (at least `k1 − k0` samples each, a zero row outside the volume); patch row
/// `pz·4 + py` (`pw` samples, 16 rows) gets `Bᵀ` along z, then along y, at samples `k0 .. k1`
/// and zeros around them. One pass instead of a z pass and an in-place y pass over the 16
/// rows: per 8 samples 24 loads and 16 stores rather than 32 and 32 (the same operations in
/// the same order, so the same results).
#[inline]
pub(super) fn input_zy(
    src: [[&[f32]; 4]; 4],
    patch: &mut [f32],
    pw: usize,
    k0: usize,
    k1: usize,
    avx: bool,
) {
    let n = k1 - k0;
    assert!(k0 <= k1 && k1 <= pw && patch.len() >= 16 * pw);
    assert!(src.iter().flatten().all(|r| r.len() >= n));
    for r in patch[..16 * pw].chunks_exact_mut(pw) {
        r[..k0].fill(0.0);
        r[k1..].fill(0.0);
    }
    let mut j0 = 0;
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2 present; reads src rows and writes patch rows at k0 + (0..n) only, as
        // asserted above.
        j0 = unsafe { input_zy_avx2(&src, patch, pw, k0, n) };
    }
    for k in j0..n {
        let t = src.map(|r| bt(r[0][k], r[1][k], r[2][k], r[3][k]));
        for pz in 0..4 {
            let q = bt(t[0][pz], t[1][pz], t[2][pz], t[3][pz]);
            for (py, q) in q.into_iter().enumerate() {
                patch[(pz * 4 + py) * pw + k0 + k] = q;
            }
        }
    }
}

/// The full groups of 8 samples of [`input_zy`]; returns the first sample left for the tail.
/// Two passes per group (pz ∈ {1, 2}, which need input rows iz = 1, 2, then pz ∈ {0, 3}) keep
/// 8 partial rows in registers instead of 16 plus temporaries.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn input_zy_avx2(
    src: &[[&[f32]; 4]; 4],
    patch: &mut [f32],
    pw: usize,
    k0: usize,
    n: usize,
) -> usize {
    use std::arch::x86_64::*;
    let sp = src.map(|r| r.map(|r| r.as_ptr()));
    let dp = patch.as_mut_ptr().add(k0);
    let store_bt = |row0: usize, t: [__m256; 4], k: usize| {
        let [d0, d1, d2, d3] = t;
        _mm256_storeu_ps(dp.add(row0 * pw + k), _mm256_sub_ps(d0, d2));
        _mm256_storeu_ps(dp.add((row0 + 1) * pw + k), _mm256_add_ps(d1, d2));
        _mm256_storeu_ps(dp.add((row0 + 2) * pw + k), _mm256_sub_ps(d2, d1));
        _mm256_storeu_ps(dp.add((row0 + 3) * pw + k), _mm256_sub_ps(d1, d3));
    };
    let zero = _mm256_setzero_ps();
    let mut k = 0;
    while k + 8 <= n {
        let (mut t1, mut t2) = ([zero; 4], [zero; 4]);
        for iy in 0..4 {
            let d1 = _mm256_loadu_ps(sp[iy][1].add(k));
            let d2 = _mm256_loadu_ps(sp[iy][2].add(k));
            t1[iy] = _mm256_add_ps(d1, d2);
            t2[iy] = _mm256_sub_ps(d2, d1);
        }
        store_bt(4, t1, k);
        store_bt(8, t2, k);
        let (mut t0, mut t3) = ([zero; 4], [zero; 4]);
        for iy in 0..4 {
            let d = |iz: usize| _mm256_loadu_ps(sp[iy][iz].add(k));
            t0[iy] = _mm256_sub_ps(d(0), d(2));
            t3[iy] = _mm256_sub_ps(d(1), d(3));
        }
        store_bt(0, t0, k);
        store_bt(12, t3, k);
        k += 8;
    }
    k
}

/// The x step of the input transform for one row `s` (`2·lp + 2` samples, sample 0 at the x
/// of tile 0 minus one): `v[px][lane(j)]` for the `lp` tiles (`lp` a multiple of 8; see
/// [`lane`] for the order).
#[inline]
pub(super) fn input_x(s: &[f32], v: [&mut [f32]; 4], lp: usize, avx: bool) {
    assert!(s.len() >= 2 * lp + 2 && v.iter().all(|r| r.len() >= lp) && lp.is_multiple_of(8));
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2 present; the lengths were asserted above.
        unsafe { input_x_avx2(s, v, lp) };
        return;
    }
    let [v0, v1, v2, v3] = v;
    for j in 0..lp {
        let (d0, d1, d2, d3) = (s[2 * j], s[2 * j + 1], s[2 * j + 2], s[2 * j + 3]);
        v0[j] = d0 - d2;
        v1[j] = d1 + d2;
        v2[j] = d2 - d1;
        v3[j] = d1 - d3;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn input_x_avx2(s: &[f32], v: [&mut [f32]; 4], lp: usize) {
    use std::arch::x86_64::*;
    let sp = s.as_ptr();
    let [v0, v1, v2, v3] = v;
    // Even and odd samples of 16 consecutive ones, within 128-bit halves: tiles 0 1 4 5 | 2 3 6 7
    // (the [`lane`] order; putting them in order would take a cross-lane permute per vector,
    // 3 µops on Zen 1, and the output steps undo this order with the interleave they need
    // anyway).
    let split = |a: __m256, b: __m256| {
        (
            _mm256_shuffle_ps::<0b10_00_10_00>(a, b),
            _mm256_shuffle_ps::<0b11_01_11_01>(a, b),
        )
    };
    for j in (0..lp).step_by(8) {
        // d0 = s[2j], d1 = s[2j+1] from s[2j..2j+16]; d2, d3 from s[2j+2..2j+18] (≤ 2lp+2).
        let (d0, d1) = split(
            _mm256_loadu_ps(sp.add(2 * j)),
            _mm256_loadu_ps(sp.add(2 * j + 8)),
        );
        let (d2, d3) = split(
            _mm256_loadu_ps(sp.add(2 * j + 2)),
            _mm256_loadu_ps(sp.add(2 * j + 10)),
        );
        _mm256_storeu_ps(v0.as_mut_ptr().add(j), _mm256_sub_ps(d0, d2));
        _mm256_storeu_ps(v1.as_mut_ptr().add(j), _mm256_add_ps(d1, d2));
        _mm256_storeu_ps(v2.as_mut_ptr().add(j), _mm256_sub_ps(d2, d1));
        _mm256_storeu_ps(v3.as_mut_ptr().add(j), _mm256_sub_ps(d1, d3));
    }
}

/// The z step of the output transform for one (output channel, tile row): `m` holds the 64
/// product rows (point `p` at `p·pstride`, `lp` long); `tmp` gets the 32 rows
/// `oz·16 + py·4 + px`.
#[inline(always)]
fn output_z_generic(m: &[f32], pstride: usize, lp: usize, tmp: &mut [f32]) {
    let row = |p: usize| &m[p * pstride..p * pstride + lp];
    let (t0, t1) = tmp.split_at_mut(16 * lp);
    for yx in 0..16 {
        let (m0, m1, m2, m3) = (row(yx), row(16 + yx), row(32 + yx), row(48 + yx));
        let (t0, t1) = (&mut t0[yx * lp..][..lp], &mut t1[yx * lp..][..lp]);
        for k in 0..lp {
            t0[k] = m0[k] + m1[k] + m2[k];
            t1[k] = m1[k] - m2[k] - m3[k];
        }
    }
}

#[inline]
pub(super) fn output_z(m: &[f32], pstride: usize, lp: usize, tmp: &mut [f32], avx: bool) {
    assert!(m.len() >= 63 * pstride + lp && tmp.len() >= 32 * lp);
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2+FMA were detected by the caller; the body is safe code.
        unsafe { output_z_avx2(m, pstride, lp, tmp) };
        return;
    }
    output_z_generic(m, pstride, lp, tmp);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn output_z_avx2(m: &[f32], pstride: usize, lp: usize, tmp: &mut [f32]) {
    output_z_generic(m, pstride, lp, tmp);
}

/// The y and x steps of the output transform, bias and ReLU, fused: `t` holds the 16 rows
/// `py·4 + px` (row `i` at `i·stride`; lanes of [`lane`] order, at least `out0.len()` / 2 rounded
/// up to 8 long) of one output plane of a tile row; `out0` and `out1` are the cropped output
/// rows `oy = 0` and `oy = 1` (`out1` None past the volume's edge, otherwise as long as `out0`).
/// Computes `q[oy][px] = Aᵀ(t[·][px])`, then `out[oy][2j], out[oy][2j + 1] = Aᵀ(q[oy][·]) + bias`
/// with the association of separate steps, without storing and reloading `q`.
#[inline]
pub(super) fn output_yx(
    t: &[f32],
    stride: usize,
    out0: &mut [f32],
    mut out1: Option<&mut [f32]>,
    bias: f32,
    relu: bool,
    avx: bool,
) {
    let len = out0.len();
    let half = len.div_ceil(2);
    assert!(out1.as_ref().is_none_or(|o| o.len() == len));
    assert!(len == 0 || t.len() >= 15 * stride + half.next_multiple_of(8));
    let mut j0 = 0;
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2 present; groups of 8 tiles are read (rows `i·stride + j .. + 8` with
        // j + 8 ≤ half) and written (16 outputs) only while 2j + 16 ≤ len, inside the lengths
        // asserted above.
        j0 = unsafe { output_yx_avx2(t, stride, out0, out1.as_deref_mut(), bias, relu) };
    }
    let act = |v: f32| if relu { v.max(0.0) } else { v };
    for j in j0..half {
        let k = lane(j, avx);
        let r = |i: usize| t[i * stride + k];
        // column px: the four py rows
        let col = [0, 1, 2, 3].map(|px| [r(px), r(4 + px), r(8 + px), r(12 + px)]);
        let q = [
            col.map(|[a0, a1, a2, _]| a0 + a1 + a2),
            col.map(|[_, a1, a2, a3]| a1 - a2 - a3),
        ];
        let rows: [Option<&mut [f32]>; 2] = [Some(&mut *out0), out1.as_deref_mut()];
        for (o, q) in rows.into_iter().zip(q) {
            let Some(o) = o else { continue };
            o[2 * j] = act(q[0] + q[1] + q[2] + bias);
            if 2 * j + 1 < len {
                o[2 * j + 1] = act(q[1] - q[2] - q[3] + bias);
            }
        }
    }
}

/// The full groups of 8 tiles of [`output_yx`]; returns the first tile left for the scalar tail.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn output_yx_avx2(
    t: &[f32],
    stride: usize,
    out0: &mut [f32],
    out1: Option<&mut [f32]>,
    bias: f32,
    relu: bool,
) -> usize {
    use std::arch::x86_64::*;
    let tp = t.as_ptr();
    let len = out0.len();
    let o0 = out0.as_mut_ptr();
    let o1 = out1.map(|o| o.as_mut_ptr());
    let mut j = 0;
    while 2 * j + 16 <= len {
        let zero = _mm256_setzero_ps();
        let mut q0 = [zero; 4];
        let mut q1 = [zero; 4];
        for px in 0..4 {
            let a = |py: usize| _mm256_loadu_ps(tp.add((py * 4 + px) * stride + j));
            let (a0, a1, a2, a3) = (a(0), a(1), a(2), a(3));
            q0[px] = _mm256_add_ps(_mm256_add_ps(a0, a1), a2);
            q1[px] = _mm256_sub_ps(_mm256_sub_ps(a1, a2), a3);
        }
        x_step_store(o0.add(2 * j), q0, bias, relu);
        if let Some(o1) = o1 {
            x_step_store(o1.add(2 * j), q1, bias, relu);
        }
        j += 8;
    }
    j
}

/// Where tile `j` of a row sits among the lanes: the AVX2 input transform leaves each group of
/// 8 tiles in the order 0 1 4 5 2 3 6 7 (what `vshufps` of 16 samples gives, see
/// [`input_x`]), which the GEMM does not care about and the AVX2 output steps undo for free;
/// the portable path keeps the natural order. (The permutation is its own inverse.)
#[inline(always)]
pub(super) fn lane(j: usize, avx: bool) -> usize {
    const P: [usize; 8] = [0, 1, 4, 5, 2, 3, 6, 7];
    if avx && cfg!(target_arch = "x86_64") {
        (j & !7) + P[j & 7]
    } else {
        j
    }
}

/// The x step of the output transform for 8 tiles (lanes in [`lane`] order), bias and ReLU,
/// into 16 consecutive outputs at `o`: `o[2j] = q0 + q1 + q2 + b`, `o[2j + 1] = q1 − q2 − q3 + b`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn x_step_store(o: *mut f32, q: [std::arch::x86_64::__m256; 4], bias: f32, relu: bool) {
    use std::arch::x86_64::*;
    let [a0, a1, a2, a3] = q;
    let b = _mm256_set1_ps(bias);
    // Same association as the scalar tails: ((a0 + a1) + a2) + b.
    let mut y0 = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(a0, a1), a2), b);
    let mut y1 = _mm256_add_ps(_mm256_sub_ps(_mm256_sub_ps(a1, a2), a3), b);
    if relu {
        y0 = _mm256_max_ps(y0, _mm256_setzero_ps());
        y1 = _mm256_max_ps(y1, _mm256_setzero_ps());
    }
    // Lanes hold tiles 0 1 4 5 | 2 3 6 7, so interleaving within 128-bit halves gives the
    // outputs in order: lo = tiles 0 0 1 1 | 2 2 3 3, hi = tiles 4 4 5 5 | 6 6 7 7.
    _mm256_storeu_ps(o, _mm256_unpacklo_ps(y0, y1));
    _mm256_storeu_ps(o.add(8), _mm256_unpackhi_ps(y0, y1));
}

/// The x step of the output transform, bias and ReLU, into one cropped output row segment:
/// `out[2j] = q0 + q1 + q2 + b`, `out[2j + 1] = q1 − q2 − q3 + b` for `2j + 1 < out.len()`
/// (tile j at [`lane`]`(j)` of the rows `q`).
#[inline]
pub(super) fn output_x(q: [&[f32]; 4], out: &mut [f32], bias: f32, relu: bool, avx: bool) {
    let half = out.len().div_ceil(2);
    assert!(q.iter().all(|r| r.len() >= half.next_multiple_of(8)));
    let act = |v: f32| if relu { v.max(0.0) } else { v };
    let [q0, q1, q2, q3] = q;
    let mut j0 = 0;
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2 present; groups of 8 tiles are written only while 16 outputs fit.
        j0 = unsafe { output_x_avx2(q, out, bias, relu) };
    }
    for j in j0..half {
        let k = lane(j, avx);
        out[2 * j] = act(q0[k] + q1[k] + q2[k] + bias);
        if 2 * j + 1 < out.len() {
            out[2 * j + 1] = act(q1[k] - q2[k] - q3[k] + bias);
        }
    }
}

/// The full groups of 8 tiles; returns the first tile left for the scalar tail.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn output_x_avx2(q: [&[f32]; 4], out: &mut [f32], bias: f32, relu: bool) -> usize {
    use std::arch::x86_64::*;
    let [q0, q1, q2, q3] = q.map(|r| r.as_ptr());
    let op = out.as_mut_ptr();
    let mut j = 0;
    while 2 * j + 16 <= out.len() {
        let (a0, a1) = (_mm256_loadu_ps(q0.add(j)), _mm256_loadu_ps(q1.add(j)));
        let (a2, a3) = (_mm256_loadu_ps(q2.add(j)), _mm256_loadu_ps(q3.add(j)));
        x_step_store(op.add(2 * j), [a0, a1, a2, a3], bias, relu);
        j += 8;
    }
    j
}
