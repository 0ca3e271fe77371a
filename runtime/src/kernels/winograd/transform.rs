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

/// `Bᵀ` in place along four rows (element-wise).
#[inline(always)]
fn bt_rows(r: [&mut [f32]; 4]) {
    let [r0, r1, r2, r3] = r;
    let n = r0.len();
    let (r1, r2, r3) = (&mut r1[..n], &mut r2[..n], &mut r3[..n]);
    for k in 0..n {
        let (d0, d1, d2, d3) = (r0[k], r1[k], r2[k], r3[k]);
        r0[k] = d0 - d2;
        r1[k] = d1 + d2;
        r2[k] = d2 - d1;
        r3[k] = d1 - d3;
    }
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

/// The y step of the input transform, in place on a patch of 16 rows `(pz·4 + iy)` of `pw`
/// samples: afterwards row `(pz·4 + py)` holds `Bᵀ` applied on z and y.
#[inline(always)]
fn input_y_generic(patch: &mut [f32], pw: usize) {
    for pz in 0..4 {
        bt_rows(rows4(patch, [0, 1, 2, 3].map(|r| (pz * 4 + r) * pw), pw));
    }
}

#[inline]
pub(super) fn input_y(patch: &mut [f32], pw: usize, avx: bool) {
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2+FMA were detected by the caller; the body is safe code.
        unsafe { input_y_avx2(patch, pw) };
        return;
    }
    input_y_generic(patch, pw);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn input_y_avx2(patch: &mut [f32], pw: usize) {
    input_y_generic(patch, pw);
}

/// The x step of the input transform for one row `s` (`2·lp + 2` samples, sample 0 at the x
/// of tile 0 minus one): `v[px][j]` for the `lp` tiles (`lp` a multiple of 8).
#[inline]
pub(super) fn input_x(s: &[f32], v: [&mut [f32]; 4], lp: usize, avx: bool) {
    assert!(s.len() >= 2 * lp + 2 && v.iter().all(|r| r.len() >= lp) && lp % 8 == 0);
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
    // Even and odd lanes of 16 consecutive samples, in order.
    let split = |a: __m256, b: __m256| {
        let ev = _mm256_shuffle_ps::<0b10_00_10_00>(a, b);
        let od = _mm256_shuffle_ps::<0b11_01_11_01>(a, b);
        (
            _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(ev))),
            _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(od))),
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

/// The z and y steps of the output transform for one (output channel, tile row): `m` holds the
/// 64 product rows (point `p` at `p·pstride`, `lp` long); `q` gets the 16 rows `(oz·2 + oy)·4 + px`
/// (`tmp`: 32 rows of scratch).
#[inline(always)]
fn output_zy_generic(m: &[f32], pstride: usize, lp: usize, tmp: &mut [f32], q: &mut [f32]) {
    let row = |p: usize| &m[p * pstride..p * pstride + lp];
    // z: tmp[(oz·16 + py·4 + px)] from m[(pz·16 + py·4 + px)]
    for yx in 0..16 {
        let (m0, m1, m2, m3) = (row(yx), row(16 + yx), row(32 + yx), row(48 + yx));
        let (t0, t1) = tmp.split_at_mut(16 * lp);
        let (t0, t1) = (&mut t0[yx * lp..][..lp], &mut t1[yx * lp..][..lp]);
        for k in 0..lp {
            t0[k] = m0[k] + m1[k] + m2[k];
            t1[k] = m1[k] - m2[k] - m3[k];
        }
    }
    // y: q[(oz·2 + oy)·4 + px] from tmp[oz·16 + py·4 + px]
    for oz in 0..2 {
        for px in 0..4 {
            let t = |py: usize| &tmp[(oz * 16 + py * 4 + px) * lp..][..lp];
            let (a0, a1, a2, a3) = (t(0), t(1), t(2), t(3));
            let (q0, q1) = q.split_at_mut((oz * 2 + 1) * 4 * lp);
            let (q0, q1) = (
                &mut q0[(oz * 8 + px) * lp..][..lp],
                &mut q1[px * lp..][..lp],
            );
            for k in 0..lp {
                q0[k] = a0[k] + a1[k] + a2[k];
                q1[k] = a1[k] - a2[k] - a3[k];
            }
        }
    }
}

#[inline]
pub(super) fn output_zy(
    m: &[f32],
    pstride: usize,
    lp: usize,
    tmp: &mut [f32],
    q: &mut [f32],
    avx: bool,
) {
    assert!(m.len() >= 63 * pstride + lp && tmp.len() >= 32 * lp && q.len() >= 16 * lp);
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2+FMA were detected by the caller; the body is safe code.
        unsafe { output_zy_avx2(m, pstride, lp, tmp, q) };
        return;
    }
    output_zy_generic(m, pstride, lp, tmp, q);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn output_zy_avx2(m: &[f32], pstride: usize, lp: usize, tmp: &mut [f32], q: &mut [f32]) {
    output_zy_generic(m, pstride, lp, tmp, q);
}

/// The x step of the output transform, bias and ReLU, into one cropped output row segment:
/// `out[2j] = q0 + q1 + q2 + b`, `out[2j + 1] = q1 − q2 − q3 + b` for `2j + 1 < out.len()`.
#[inline]
pub(super) fn output_x(q: [&[f32]; 4], out: &mut [f32], bias: f32, relu: bool, avx: bool) {
    let half = out.len().div_ceil(2);
    assert!(q.iter().all(|r| r.len() >= half));
    let act = |v: f32| if relu { v.max(0.0) } else { v };
    let [q0, q1, q2, q3] = q;
    let mut j0 = 0;
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2 present; groups of 8 tiles are written only while 16 outputs fit.
        j0 = unsafe { output_x_avx2(q, out, bias, relu) };
    }
    for j in j0..half {
        out[2 * j] = act(q0[j] + q1[j] + q2[j] + bias);
        if 2 * j + 1 < out.len() {
            out[2 * j + 1] = act(q1[j] - q2[j] - q3[j] + bias);
        }
    }
}

/// The full groups of 8 tiles; returns the first tile left for the scalar tail.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn output_x_avx2(q: [&[f32]; 4], out: &mut [f32], bias: f32, relu: bool) -> usize {
    use std::arch::x86_64::*;
    let [q0, q1, q2, q3] = q.map(|r| r.as_ptr());
    let (b, zero) = (_mm256_set1_ps(bias), _mm256_setzero_ps());
    let op = out.as_mut_ptr();
    let mut j = 0;
    while 2 * j + 16 <= out.len() {
        let (a0, a1) = (_mm256_loadu_ps(q0.add(j)), _mm256_loadu_ps(q1.add(j)));
        let (a2, a3) = (_mm256_loadu_ps(q2.add(j)), _mm256_loadu_ps(q3.add(j)));
        // Same association as the scalar tail: ((a0 + a1) + a2) + b.
        let mut y0 = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(a0, a1), a2), b);
        let mut y1 = _mm256_add_ps(_mm256_sub_ps(_mm256_sub_ps(a1, a2), a3), b);
        if relu {
            y0 = _mm256_max_ps(y0, zero);
            y1 = _mm256_max_ps(y1, zero);
        }
        // Interleave: lo = y0₀ y1₀ y0₁ y1₁ | y0₄ y1₄ y0₅ y1₅, hi = y0₂ y1₂ y0₃ y1₃ | y0₆ …
        let lo = _mm256_unpacklo_ps(y0, y1);
        let hi = _mm256_unpackhi_ps(y0, y1);
        _mm256_storeu_ps(op.add(2 * j), _mm256_permute2f128_ps::<0x20>(lo, hi));
        _mm256_storeu_ps(op.add(2 * j + 8), _mm256_permute2f128_ps::<0x31>(lo, hi));
        j += 8;
    }
    j
}
