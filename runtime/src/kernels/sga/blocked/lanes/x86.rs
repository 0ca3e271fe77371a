//! The lanes on x86-64: [`Lanes`] for an AVX2 register, and SSE2 (part of x86-64) for
//! [`P8`]'s transposes, streaming stores, prefetches and fence.

use super::{Lanes, P8};
use std::arch::x86_64::*;

// Only inlined into functions compiled with AVX2 and FMA (see `Lanes`).
impl Lanes for __m256 {
    #[inline(always)]
    unsafe fn zero() -> Self {
        _mm256_setzero_ps()
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        _mm256_loadu_ps(p)
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self) {
        _mm256_storeu_ps(p, v)
    }
    #[inline(always)]
    unsafe fn stream(p: *mut f32, v: Self) {
        _mm256_stream_ps(p, v)
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        _mm256_add_ps(self, b)
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        _mm256_mul_ps(self, b)
    }
    #[inline(always)]
    unsafe fn max(self, b: Self) -> Self {
        _mm256_max_ps(self, b)
    }
    #[inline(always)]
    unsafe fn t8x8_half<const H: usize>(r: [*const f32; 8]) -> [Self; 4] {
        t8x8_half_avx::<H>(r)
    }
    #[inline(always)]
    unsafe fn prefetch<const L: u8>(p: *const f32) {
        prefetch::<L>(p)
    }
    #[inline(always)]
    unsafe fn fence() {
        _mm_sfence()
    }
}

/// SSE2 (part of x86-64) for [`P8`]'s streaming stores, prefetches and fence.
#[inline(always)]
pub(super) unsafe fn stream(p: *mut f32, v: &P8) {
    _mm_stream_ps(p, _mm_loadu_ps(v.0.as_ptr()));
    _mm_stream_ps(p.add(4), _mm_loadu_ps(v.0.as_ptr().add(4)));
}
/// [`Lanes::t8x8_half`] of [`P8`] in SSE2 registers: two 4×4 transposes (rows 0–3 and
/// 4–7) of unpacks and moves, where LLVM had built the columns element by element.
#[inline(always)]
pub(super) unsafe fn t8x8_half<const H: usize>(r: [*const f32; 8]) -> [P8; 4] {
    let t4 = |i0: usize| {
        let q: [__m128; 4] = std::array::from_fn(|i| _mm_loadu_ps(r[i0 + i].add(4 * H)));
        let (t0, t1) = (_mm_unpacklo_ps(q[0], q[1]), _mm_unpackhi_ps(q[0], q[1]));
        let (t2, t3) = (_mm_unpacklo_ps(q[2], q[3]), _mm_unpackhi_ps(q[2], q[3]));
        [
            _mm_movelh_ps(t0, t2),
            _mm_movehl_ps(t2, t0),
            _mm_movelh_ps(t1, t3),
            _mm_movehl_ps(t3, t1),
        ]
    };
    let (lo, hi) = (t4(0), t4(4));
    std::array::from_fn(|j| {
        let mut v = P8([0.0; 8]);
        _mm_storeu_ps(v.0.as_mut_ptr(), lo[j]);
        _mm_storeu_ps(v.0.as_mut_ptr().add(4), hi[j]);
        v
    })
}
/// `prefetcht0` (L = 1) or `prefetcht1` (L = 2, into L2 and beyond); it never faults.
#[inline(always)]
pub(super) unsafe fn prefetch<const L: u8>(p: *const f32) {
    if L == 1 {
        _mm_prefetch::<_MM_HINT_T0>(p as *const i8)
    } else {
        _mm_prefetch::<_MM_HINT_T1>(p as *const i8)
    }
}
#[inline(always)]
pub(super) fn fence() {
    // SAFETY: SSE is part of x86-64.
    unsafe { _mm_sfence() }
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
#[inline(always)]
unsafe fn t8x8_half_avx<const H: usize>(r: [*const f32; 8]) -> [__m256; 4] {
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
