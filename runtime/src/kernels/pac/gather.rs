//! The K-modulated im2col rows of one chunk of input channels for one block of pixels.
//!
//! A block is `np` pixels `x0..x0 + np` of one image row y, so for tap j the pixels whose tap
//! lies inside the image are one interval, reading a contiguous run of X (row y + oy, shifted by
//! ox) and of `K_j`: the row is one product of two slices, the parts outside are zero (the
//! reference's zero padding, exactly: no out-of-image value is read). The intervals depend only
//! on the tap and the block ([`Geo::taps`], once per block), not on the channel.

use super::super::distance::tap_offset;
use std::ops::Range;

/// Shape of one batch item's problem.
pub(super) struct Geo {
    pub cin: usize,
    pub dd: usize,
    pub h: usize,
    pub w: usize,
    pub k: usize,
    pub dil: usize,
}

/// The taps of one block, and the X row spans they read (flat plane index ranges, one per
/// kernel row inside the image).
#[derive(Default)]
pub(super) struct Block {
    taps: Vec<Tap>,
    spans: Vec<(usize, usize)>,
}

/// Tap j of a block: columns `lo..hi` read X at flat plane index `src + (i − lo)`, the other
/// columns of `0..np` are zero (`lo == hi` if the tap is outside for the whole block).
#[derive(Clone, Copy)]
pub(super) struct Tap {
    lo: usize,
    hi: usize,
    np: usize,
    src: usize,
}

impl Geo {
    /// The k² taps of the block `x0..x0 + np` of row `y`.
    pub(super) fn block(&self, y: usize, x0: usize, np: usize, blk: &mut Block) {
        let (h, w) = (self.h as isize, self.w as isize);
        let (y, x0) = (y as isize, x0 as isize);
        let taps = &mut blk.taps;
        taps.clear();
        for j in 0..self.k * self.k {
            let (oy, ox) = tap_offset(j, self.k, self.dil);
            let yy = y + oy;
            // valid x: x0 ≤ x < x0 + np and 0 ≤ x + ox < w
            let xlo = x0.max(-ox);
            let xhi = (x0 + np as isize).min(w - ox).max(xlo);
            let t = if yy < 0 || yy >= h || xhi == xlo {
                Tap {
                    lo: 0,
                    hi: 0,
                    np,
                    src: 0,
                }
            } else {
                Tap {
                    lo: (xlo - x0) as usize,
                    hi: (xhi - x0) as usize,
                    np,
                    src: (yy * w + xlo + ox) as usize,
                }
            };
            taps.push(t);
        }
        blk.spans.clear();
        for row in taps.chunks_exact(self.k) {
            let live = row.iter().filter(|t| t.hi > t.lo);
            let lo = live.clone().map(|t| t.src).min();
            let hi = live.map(|t| t.src + t.hi - t.lo).max();
            if let (Some(lo), Some(hi)) = (lo, hi) {
                blk.spans.push((lo, hi));
            }
        }
    }

    /// `col[((c − c0)·k² + j)·stride + i] = K_j(y, x0 + i) · X[c, di, y + oy_j, x0 + i + ox_j]`
    /// (0 where the tap is outside the image) for `c ∈ cs`, every tap j and `i < np`; columns
    /// `np..stride` are left as they are. `x` is one batch item [Cin, D, H, W], `krows` the
    /// block's row of Gaussians [k²][W], `taps` from [`Geo::taps`] for the same block.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn gather(
        &self,
        x: &[f32],
        krows: &[f32],
        blk: &Block,
        di: usize,
        x0: usize,
        cs: Range<usize>,
        stride: usize,
        col: &mut [f32],
        avx: bool,
    ) {
        let kk = self.k * self.k;
        assert!(blk.taps.len() == kk && krows.len() == kk * self.w);
        assert!(cs.end <= self.cin && di < self.dd && col.len() >= cs.len() * kk * stride);
        #[cfg(target_arch = "x86_64")]
        if avx {
            // SAFETY: AVX2 is present (the caller checked `simd::avx2_fma`).
            unsafe { self.gather_avx2(x, krows, blk, di, x0, cs, stride, col) };
            return;
        }
        let _ = avx;
        // SAFETY: AVX = false needs no CPU feature.
        unsafe { self.gather_body::<false>(x, krows, blk, di, x0, cs, stride, col) };
    }

    /// [`Geo::gather_body`] compiled for AVX2, so that the row products inline into it (one
    /// call per row and channel was a third of the gather's time).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn gather_avx2(
        &self,
        x: &[f32],
        krows: &[f32],
        blk: &Block,
        di: usize,
        x0: usize,
        cs: Range<usize>,
        stride: usize,
        col: &mut [f32],
    ) {
        self.gather_body::<true>(x, krows, blk, di, x0, cs, stride, col)
    }

    /// # Safety
    /// `AVX` only where AVX2 is present.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn gather_body<const AVX: bool>(
        &self,
        x: &[f32],
        krows: &[f32],
        blk: &Block,
        di: usize,
        x0: usize,
        cs: Range<usize>,
        stride: usize,
        col: &mut [f32],
    ) {
        let (w, kk) = (self.w, self.k * self.k);
        let hw = self.h * w;
        // Channel outer: the k source rows of one channel stay in L1 for its k² taps.
        for (cl, c) in cs.enumerate() {
            let plane = &x[(c * self.dd + di) * hw..(c * self.dd + di + 1) * hw];
            // The rows of a channel two ahead (of the next chunk at the end of this one): they
            // come from L3 or memory (reused 5 image rows later, 300 KB of other rows and the
            // weights in between), and one row was too short a stream for the hardware
            // prefetcher to hide that.
            if c + PREFETCH < self.cin {
                let c = c + PREFETCH;
                prefetch(
                    &x[(c * self.dd + di) * hw..(c * self.dd + di + 1) * hw],
                    &blk.spans,
                );
            }
            for (j, t) in blk.taps.iter().enumerate() {
                let row = &mut col[(cl * kk + j) * stride..(cl * kk + j) * stride + t.np];
                if t.lo > 0 {
                    row[..t.lo].fill(0.0);
                }
                if t.hi < t.np {
                    row[t.hi..].fill(0.0);
                }
                let n = t.hi - t.lo;
                let kr = &krows[j * w + x0 + t.lo..j * w + x0 + t.hi];
                let (d, s) = (&mut row[t.lo..t.hi], &plane[t.src..t.src + n]);
                if AVX {
                    // SAFETY: AVX2 present (this function's contract); the three slices have
                    // length n.
                    #[cfg(target_arch = "x86_64")]
                    mul_avx2(d.as_mut_ptr(), kr.as_ptr(), s.as_ptr(), n);
                } else {
                    for ((d, &a), &b) in d.iter_mut().zip(kr).zip(s) {
                        *d = a * b;
                    }
                }
            }
        }
    }
}

/// Channels ahead whose rows [`Geo::gather`] prefetches.
const PREFETCH: usize = 2;

/// Hint that `plane[lo..hi]` will be read soon, for every span.
fn prefetch(plane: &[f32], spans: &[(usize, usize)]) {
    #[cfg(target_arch = "x86_64")]
    for &(lo, hi) in spans {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let s = &plane[lo..hi];
        for i in (0..s.len()).step_by(16) {
            // SAFETY: the address is inside `s` (i < s.len()); a prefetch never faults and has
            // no architectural effect.
            unsafe { _mm_prefetch(s.as_ptr().add(i) as *const i8, _MM_HINT_T0) };
        }
        // the last line, when the span does not start on one
        if let Some(last) = s.last() {
            // SAFETY: as above.
            unsafe { _mm_prefetch(last as *const f32 as *const i8, _MM_HINT_T0) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (plane, spans);
}

/// `dst[i] = a[i] · b[i]`, i < n: whole vectors, then the (short: a border tap's) tail one by one. LLVM's own vectorisation of
/// the slice loop unrolls by 4 vectors and left a typical 48-pixel row two thirds scalar.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn mul_avx2(dst: *mut f32, a: *const f32, b: *const f32, n: usize) {
    use std::arch::x86_64::*;
    let mut i = 0;
    while i + 8 <= n {
        let v = _mm256_mul_ps(_mm256_loadu_ps(a.add(i)), _mm256_loadu_ps(b.add(i)));
        _mm256_storeu_ps(dst.add(i), v);
        i += 8;
    }
    while i < n {
        *dst.add(i) = *a.add(i) * *b.add(i);
        i += 1;
    }
}
