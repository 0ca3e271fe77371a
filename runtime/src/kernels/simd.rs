//! Which instruction set the kernels use. Every kernel has an AVX2+FMA path (x86_64, chosen at
//! run time) and a portable scalar path (every target, and the tails of the vector loops).

use std::sync::atomic::{AtomicBool, Ordering};

static FORCE_SCALAR: AtomicBool = AtomicBool::new(false);

/// Force the portable scalar path even where AVX2/FMA exist (tests of the scalar path).
#[doc(hidden)]
pub fn force_scalar(on: bool) {
    FORCE_SCALAR.store(on, Ordering::Relaxed);
}

/// True where the kernels that have a 512-bit variant may use it: the AVX2+FMA paths run, the
/// CPU has AVX-512F, and the environment does not say `DAFC_AVX512=0` (read once).
#[inline]
pub(crate) fn avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static ALLOWED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        avx2_fma()
            && std::arch::is_x86_feature_detected!("avx512f")
            && *ALLOWED.get_or_init(|| std::env::var("DAFC_AVX512").map_or(true, |v| v != "0"))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// True when the AVX2+FMA paths may run: the CPU has both features and scalar is not forced.
#[inline]
pub(crate) fn avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        !FORCE_SCALAR.load(Ordering::Relaxed)
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Ask the cache to fetch `data` (each 64-byte line of it): a hint, nothing on other targets.
#[inline]
pub(crate) fn prefetch(data: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    for i in (0..data.len()).step_by(16).chain(data.len().checked_sub(1)) {
        // SAFETY: `_mm_prefetch` only hints, and the address is inside `data`.
        unsafe {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            _mm_prefetch::<_MM_HINT_T0>(data.as_ptr().add(i) as *const i8);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}
