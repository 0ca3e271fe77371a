//! The 8 lanes the blocked SGA path computes on: an AVX2 register on x86-64 CPUs that have it,
//! `[f32; 8]` elsewhere ([`P8`], which LLVM turns into two SSE2 or NEON registers). The
//! algorithm is written once over [`Lanes`]; every method is `#[inline(always)]`, so that the
//! AVX2 instance compiles inside the `avx2,fma` entry point ([`super::slice_avx2`]) to the
//! intrinsics themselves.

/// Eight f32 lanes and the operations the blocked path needs, with x86's semantics where they
/// could differ: [`Lanes::max`] is `maxps`.
///
/// Every method is `unsafe`: the AVX2 lanes' methods may only run inside code compiled with
/// AVX2 and FMA (the intrinsics are inlined there), which is the caller's to ensure.
pub(crate) trait Lanes: Copy {
    /// # Safety
    /// The lane type's CPU features are present (for all the methods below).
    unsafe fn zero() -> Self;
    /// # Safety
    /// `p .. p + 8` readable.
    unsafe fn load(p: *const f32) -> Self;
    /// # Safety
    /// `p .. p + 8` writable.
    unsafe fn store(p: *mut f32, v: Self);
    /// A store that bypasses the caches where the target has one (x86: `movntps`); see
    /// [`Lanes::fence`].
    ///
    /// # Safety
    /// As [`Lanes::store`], and `p` 32-byte aligned.
    unsafe fn stream(p: *mut f32, v: Self);
    unsafe fn add(self, b: Self) -> Self;
    unsafe fn mul(self, b: Self) -> Self;
    /// `self > b ? self : b` lane by lane (x86's `maxps`): `b` on ties and where either is NaN.
    unsafe fn max(self, b: Self) -> Self;
    /// Half of an 8×8 transpose straight from memory: `out[j]` lane `i` = `r[i][4H + j]`.
    ///
    /// # Safety
    /// `r[i] + 4H .. r[i] + 4H + 4` readable for every i.
    unsafe fn t8x8_half<const H: usize>(r: [*const f32; 8]) -> [Self; 4];
    /// A prefetch of the line at `p` into level `L` of the caches (1 or 2).
    ///
    /// # Safety
    /// None: a prefetch never faults (the address may be anywhere).
    unsafe fn prefetch<const L: u8>(p: *const f32);
    /// Orders the streaming stores before any later store (x86: `sfence`).
    unsafe fn fence();
}

/// An 8×8 transpose straight from memory: `out[j]` lane `i` = `r[i][j]`.
///
/// # Safety
/// `r[i] .. r[i] + 8` readable for every i.
#[inline(always)]
pub(crate) unsafe fn t8x8_load<V: Lanes>(r: [*const f32; 8]) -> [V; 8] {
    let a = V::t8x8_half::<0>(r);
    let b = V::t8x8_half::<1>(r);
    [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]]
}

#[cfg(target_arch = "aarch64")]
mod arm;
#[cfg(target_arch = "x86_64")]
mod x86;

/// Eight lanes as `[f32; 8]`, each operation a loop over them that LLVM vectorises (two SSE2 or
/// NEON registers); `max` is the compare-and-select that LLVM turns into `maxps` on x86 and
/// into `fcmgt` + `bsl` on aarch64 (NEON's `fmax` treats NaN otherwise).
#[derive(Clone, Copy)]
pub(crate) struct P8(pub(crate) [f32; 8]);

impl P8 {
    #[inline(always)]
    fn zip(self, b: Self, f: impl Fn(f32, f32) -> f32) -> Self {
        P8(std::array::from_fn(|l| f(self.0[l], b.0[l])))
    }
}

impl Lanes for P8 {
    #[inline(always)]
    unsafe fn zero() -> Self {
        P8([0.0; 8])
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self {
        P8(std::ptr::read_unaligned(p as *const [f32; 8]))
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self) {
        std::ptr::write_unaligned(p as *mut [f32; 8], v.0)
    }
    #[inline(always)]
    unsafe fn stream(p: *mut f32, v: Self) {
        #[cfg(target_arch = "x86_64")]
        x86::stream(p, &v);
        #[cfg(not(target_arch = "x86_64"))]
        Self::store(p, v);
    }
    #[inline(always)]
    unsafe fn add(self, b: Self) -> Self {
        self.zip(b, |x, y| x + y)
    }
    #[inline(always)]
    unsafe fn mul(self, b: Self) -> Self {
        self.zip(b, |x, y| x * y)
    }
    #[inline(always)]
    unsafe fn max(self, b: Self) -> Self {
        self.zip(b, |x, y| if x > y { x } else { y })
    }
    #[inline(always)]
    unsafe fn t8x8_half<const H: usize>(r: [*const f32; 8]) -> [Self; 4] {
        #[cfg(target_arch = "x86_64")]
        return x86::t8x8_half::<H>(r);
        #[cfg(target_arch = "aarch64")]
        return arm::t8x8_half::<H>(r);
        #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
        {
            // element by element (other targets)
            std::array::from_fn(|j| P8(std::array::from_fn(|i| *r[i].add(4 * H + j))))
        }
    }
    #[inline(always)]
    unsafe fn prefetch<const L: u8>(p: *const f32) {
        #[cfg(target_arch = "x86_64")]
        x86::prefetch::<L>(p);
        #[cfg(target_arch = "aarch64")]
        arm::prefetch::<L>(p);
        #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
        let _ = p;
    }
    #[inline(always)]
    unsafe fn fence() {
        #[cfg(target_arch = "x86_64")]
        x86::fence();
    }
}
