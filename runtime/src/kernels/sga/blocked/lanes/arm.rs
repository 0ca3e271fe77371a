//! The lanes on aarch64: NEON (part of aarch64) for [`P8`]'s transposes and prefetches.

use super::P8;
use std::arch::aarch64::*;

/// [`Lanes::t8x8_half`](super::Lanes::t8x8_half) of [`P8`] in NEON registers: two 4×4
/// transposes (rows 0–3 and 4–7) of `trn1`/`trn2` on 32- and 64-bit lanes.
#[inline(always)]
pub(super) unsafe fn t8x8_half<const H: usize>(r: [*const f32; 8]) -> [P8; 4] {
    let t4 = |i0: usize| {
        let q: [float32x4_t; 4] = std::array::from_fn(|i| vld1q_f32(r[i0 + i].add(4 * H)));
        let (t0, t1) = (vtrn1q_f32(q[0], q[1]), vtrn2q_f32(q[0], q[1]));
        let (t2, t3) = (vtrn1q_f32(q[2], q[3]), vtrn2q_f32(q[2], q[3]));
        let pair = |a: float32x4_t, b: float32x4_t, second: bool| {
            let (a, b) = (vreinterpretq_f64_f32(a), vreinterpretq_f64_f32(b));
            vreinterpretq_f32_f64(if second {
                vtrn2q_f64(a, b)
            } else {
                vtrn1q_f64(a, b)
            })
        };
        [
            pair(t0, t2, false),
            pair(t1, t3, false),
            pair(t0, t2, true),
            pair(t1, t3, true),
        ]
    };
    let (lo, hi) = (t4(0), t4(4));
    std::array::from_fn(|j| {
        let mut v = P8([0.0; 8]);
        vst1q_f32(v.0.as_mut_ptr(), lo[j]);
        vst1q_f32(v.0.as_mut_ptr().add(4), hi[j]);
        v
    })
}

/// `prfm pld{L}keep`: a prefetch into level L (1 or 2); it never faults.
#[inline(always)]
pub(super) unsafe fn prefetch<const L: u8>(p: *const f32) {
    use std::arch::asm;
    if L == 1 {
        asm!("prfm pldl1keep, [{0}]", in(reg) p, options(nostack, readonly, preserves_flags));
    } else {
        asm!("prfm pldl2keep, [{0}]", in(reg) p, options(nostack, readonly, preserves_flags));
    }
}
