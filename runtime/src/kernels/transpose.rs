//! Transposes for SGA: an out-of-place matrix transpose (the scalar SGA path turns each row
//! of D-vectors around with it), a 4×4 one of lanes ([`transpose4`]: the scalar path's
//! combine) and 8×8 register transposes straight from memory ([`t8x8_half`], [`t8x8_load`]:
//! the AVX2 SGA path's band layout and its way back).
//!
//! `dst[c·dst_stride + r] = src[r·src_stride + c]` for `r < rows`, `c < cols`.

use super::simd;

pub(crate) fn transpose(
    src: &[f32],
    src_stride: usize,
    rows: usize,
    cols: usize,
    dst: &mut [f32],
    dst_stride: usize,
) {
    if rows == 0 || cols == 0 {
        return;
    }
    // Bounds that every access below stays within (checked once, so the SIMD path may use raw
    // pointer arithmetic).
    assert!((rows - 1) * src_stride + cols <= src.len() && cols <= src_stride);
    assert!((cols - 1) * dst_stride + rows <= dst.len() && rows <= dst_stride);
    let (r8, c8) = (rows / 8 * 8, cols / 8 * 8);
    #[cfg(target_arch = "x86_64")]
    if simd::avx2_fma() {
        // SAFETY: AVX2 is present; every 8×8 block lies inside the bounds asserted above.
        unsafe { blocks_avx2(src, src_stride, r8, c8, dst, dst_stride) };
    } else {
        scalar(src, src_stride, 0..r8, 0..c8, dst, dst_stride);
    }
    #[cfg(not(target_arch = "x86_64"))]
    scalar(src, src_stride, 0..r8, 0..c8, dst, dst_stride);
    scalar(src, src_stride, r8..rows, 0..cols, dst, dst_stride);
    scalar(src, src_stride, 0..r8, c8..cols, dst, dst_stride);
}

/// A 4×4 transpose of `[f32; 4]` lanes, written out element by element so that LLVM turns it
/// into shuffles (SSE2, NEON).
#[inline(always)]
pub(crate) fn transpose4(r: [[f32; 4]; 4]) -> [[f32; 4]; 4] {
    [
        [r[0][0], r[1][0], r[2][0], r[3][0]],
        [r[0][1], r[1][1], r[2][1], r[3][1]],
        [r[0][2], r[1][2], r[2][2], r[3][2]],
        [r[0][3], r[1][3], r[2][3], r[3][3]],
    ]
}

fn scalar(
    src: &[f32],
    ss: usize,
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
    dst: &mut [f32],
    ds: usize,
) {
    for r in rows {
        for c in cols.clone() {
            dst[c * ds + r] = src[r * ss + c];
        }
    }
}

/// 8×8 register transposes over the `r8 × c8` top-left part.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn blocks_avx2(src: &[f32], ss: usize, r8: usize, c8: usize, dst: &mut [f32], ds: usize) {
    use std::arch::x86_64::*;
    let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
    for r0 in (0..r8).step_by(8) {
        for c0 in (0..c8).step_by(8) {
            let mut v = [_mm256_setzero_ps(); 8];
            for (i, vi) in v.iter_mut().enumerate() {
                *vi = _mm256_loadu_ps(s.add((r0 + i) * ss + c0));
            }
            let o = t8x8(v);
            for (j, oj) in o.iter().enumerate() {
                _mm256_storeu_ps(d.add((c0 + j) * ds + r0), *oj);
            }
        }
    }
}

/// An 8×8 transpose in registers: `out[j]` lane `i` = `v[i]` lane `j`.
///
/// # Safety
/// Only call from code compiled with AVX enabled (it is always inlined into its caller).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn t8x8(v: [std::arch::x86_64::__m256; 8]) -> [std::arch::x86_64::__m256; 8] {
    use std::arch::x86_64::*;
    // Classic 3-stage transpose: interleave pairs, then quads, then 128-bit halves.
    let t0 = _mm256_unpacklo_ps(v[0], v[1]);
    let t1 = _mm256_unpackhi_ps(v[0], v[1]);
    let t2 = _mm256_unpacklo_ps(v[2], v[3]);
    let t3 = _mm256_unpackhi_ps(v[2], v[3]);
    let t4 = _mm256_unpacklo_ps(v[4], v[5]);
    let t5 = _mm256_unpackhi_ps(v[4], v[5]);
    let t6 = _mm256_unpacklo_ps(v[6], v[7]);
    let t7 = _mm256_unpackhi_ps(v[6], v[7]);
    let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
    let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
    let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
    let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
    let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
    let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
    let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
    let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
    [
        _mm256_permute2f128_ps::<0x20>(u0, u4),
        _mm256_permute2f128_ps::<0x20>(u1, u5),
        _mm256_permute2f128_ps::<0x20>(u2, u6),
        _mm256_permute2f128_ps::<0x20>(u3, u7),
        _mm256_permute2f128_ps::<0x31>(u0, u4),
        _mm256_permute2f128_ps::<0x31>(u1, u5),
        _mm256_permute2f128_ps::<0x31>(u2, u6),
        _mm256_permute2f128_ps::<0x31>(u3, u7),
    ]
}

/// Half of an 8×8 transpose straight from memory: `out[k]` lane `i` = `r[i][4·H + k]`
/// (8 floats at each `r[i]`), i.e. rows 4H .. 4H + 4 of the transposed block.
///
/// Built for Zen 1, where a 256-bit lane-crossing permute (`vperm2f128`) costs 8 µops: the
/// 128-bit halves are paired by the loads (`vinsertf128` from memory), then two in-lane 4×4
/// stages (unpack, shuffle) finish the job. Two halves are a full transpose, and a caller can
/// consume the first half before building the second (4 live registers instead of 8).
///
/// # Safety
/// Each `r[i]` is valid for reading 8 floats; only call from code compiled with AVX enabled
/// (it is always inlined into its caller).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn t8x8_half<const H: usize>(
    r: [*const f32; 8],
) -> [std::arch::x86_64::__m256; 4] {
    use std::arch::x86_64::*;
    #[inline(always)]
    unsafe fn pair(lo: *const f32, hi: *const f32) -> __m256 {
        _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(_mm_loadu_ps(lo)), _mm_loadu_ps(hi))
    }
    // v[k] = [r[k][4H..4H+4] | r[k+4][4H..4H+4]]
    let v: [__m256; 4] = std::array::from_fn(|k| pair(r[k].add(4 * H), r[k + 4].add(4 * H)));
    let t0 = _mm256_unpacklo_ps(v[0], v[1]);
    let t1 = _mm256_unpackhi_ps(v[0], v[1]);
    let t2 = _mm256_unpacklo_ps(v[2], v[3]);
    let t3 = _mm256_unpackhi_ps(v[2], v[3]);
    [
        _mm256_shuffle_ps::<0x44>(t0, t2),
        _mm256_shuffle_ps::<0xEE>(t0, t2),
        _mm256_shuffle_ps::<0x44>(t1, t3),
        _mm256_shuffle_ps::<0xEE>(t1, t3),
    ]
}

/// An 8×8 transpose straight from memory: `out[j]` lane `i` = `r[i][j]` (the two halves of
/// [`t8x8_half`]).
///
/// # Safety
/// As [`t8x8_half`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn t8x8_load(r: [*const f32; 8]) -> [std::arch::x86_64::__m256; 8] {
    let a = t8x8_half::<0>(r);
    let b = t8x8_half::<1>(r);
    [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]]
}
