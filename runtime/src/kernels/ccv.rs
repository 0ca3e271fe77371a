//! `ConcatCostVolume` (spec §6.2): `out[:, :C, d] = Left` (zeroed for x < d if `mask_left`),
//! `out[:, C:, d, y, x] = Right[..., x − d]` for x ≥ d, else 0. Pure data movement: bit-exact.
//!
//! Work items are output planes (n, channel, d), each written once, front to back; the inputs (a
//! few MB) stay in cache while the volume streams out. On x86_64 the volume is written with
//! non-temporal stores: it is far larger than the caches and is not read back by this op, so
//! streaming it past the caches saves the read-for-ownership of every output line.

use super::pool;
use super::simd;
use super::Threads;

/// `shape` = [N,C,H,W] of `l` and `r`; `out` [N,2C,D,H,W].
pub fn run(
    shape: &[usize],
    l: &[f32],
    r: &[f32],
    dmax: usize,
    mask_left: bool,
    out: &mut [f32],
    threads: Threads,
) {
    let (c, h, w) = (shape[1], shape[2], shape[3]);
    let hw = h * w;
    pool::for_each_chunk(
        threads,
        out,
        hw,
        || (),
        |_, plane, o| {
            let d = plane % dmax;
            let ch = plane / dmax; // n·2C + channel
            let (ni, cc) = (ch / (2 * c), ch % (2 * c));
            let right = cc >= c;
            let src = (ni * c + cc % c) * hw;
            let s = if right {
                &r[src..src + hw]
            } else {
                &l[src..src + hw]
            };
            let z = d.min(w); // columns x < d
            let mut put = Writer::new(o);
            if !right && !mask_left {
                put.copy(s);
            } else {
                for y in 0..h {
                    let srow = &s[y * w..y * w + w];
                    put.zeros(z);
                    put.copy(if right { &srow[..w - z] } else { &srow[z..] });
                }
            }
            put.finish();
        },
    );
}

/// Sequential writer of one output plane: plain stores, or streaming stores on AVX machines.
struct Writer<'a> {
    out: &'a mut [f32],
    pos: usize,
    stream: bool,
}

impl<'a> Writer<'a> {
    fn new(out: &'a mut [f32]) -> Self {
        Writer {
            out,
            pos: 0,
            stream: simd::avx2_fma(),
        }
    }

    fn copy(&mut self, src: &[f32]) {
        let dst = &mut self.out[self.pos..self.pos + src.len()];
        self.pos += src.len();
        #[cfg(target_arch = "x86_64")]
        if self.stream {
            // SAFETY: AVX present; `dst` and `src` have the same length.
            unsafe { stream(dst, Some(src)) };
            return;
        }
        dst.copy_from_slice(src);
    }

    fn zeros(&mut self, n: usize) {
        let dst = &mut self.out[self.pos..self.pos + n];
        self.pos += n;
        #[cfg(target_arch = "x86_64")]
        if self.stream {
            // SAFETY: AVX present.
            unsafe { stream(dst, None) };
            return;
        }
        dst.fill(0.0);
    }

    fn finish(self) {
        debug_assert_eq!(self.pos, self.out.len());
        #[cfg(target_arch = "x86_64")]
        if self.stream {
            // Streaming stores are weakly ordered: fence before the plane is handed back.
            // SAFETY: SSE is part of x86_64.
            unsafe { std::arch::x86_64::_mm_sfence() };
        }
    }
}

/// `dst = src` (or 0) with aligned 32-byte streaming stores for the aligned middle part.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn stream(dst: &mut [f32], src: Option<&[f32]>) {
    use std::arch::x86_64::*;
    let n = dst.len();
    let val = |i: usize| src.map_or(0.0, |s| s[i]);
    // elements before the first 32-byte boundary
    let head = (dst.as_ptr().align_offset(32)).min(n);
    for (i, d) in dst[..head].iter_mut().enumerate() {
        *d = val(i);
    }
    let body = (n - head) / 8 * 8;
    let dp = dst.as_mut_ptr().add(head);
    match src {
        Some(s) => {
            assert!(s.len() == n);
            let sp = s.as_ptr().add(head);
            for i in (0..body).step_by(8) {
                _mm256_stream_ps(dp.add(i), _mm256_loadu_ps(sp.add(i)));
            }
        }
        None => {
            let z = _mm256_setzero_ps();
            for i in (0..body).step_by(8) {
                _mm256_stream_ps(dp.add(i), z);
            }
        }
    }
    for (i, d) in dst.iter_mut().enumerate().skip(head + body) {
        *d = val(i);
    }
}
