//! `ConcatCostVolume` (spec §6.2): `out[:, :C, d] = Left` (zeroed for x < d if `mask_left`),
//! `out[:, C:, d, y, x] = Right[..., x − d]` for x ≥ d, else 0. Pure data movement: bit-exact.
//!
//! Work items are output planes (n, channel, d), each written once, front to back; the inputs (a
//! few MB) stay in cache while the volume streams out. On x86_64 the volume is written with
//! non-temporal stores: it is far larger than the caches and is not read back by this op, so
//! streaming it past the caches saves the read-for-ownership of every output line. Every
//! 32-byte-aligned chunk of a plane is one streaming store, its value assembled in a register
//! (zeros, a shifted load of the source row, or a lane-by-lane mix where a chunk straddles the
//! zero border or a row end): mixing plain stores into lines that streaming stores also write
//! (the unaligned ends of every shifted row) costs those lines a read and two partial writes.

use super::pool;
use super::simd;
use super::Threads;

/// The source of one output plane: the input plane it copies and how its rows are shifted.
#[derive(Clone, Copy)]
struct Plane<'a> {
    src: &'a [f32],
    w: usize,
    /// columns x < zeros are 0 in every row
    zeros: usize,
    /// output column x reads source column x − shift (shift = d for the right half, else 0)
    shift: usize,
}

// (what the streaming writer needs; the portable path copies whole rows)
#[cfg(target_arch = "x86_64")]
impl Plane<'_> {
    /// Output element (y, x) of the plane.
    #[inline(always)]
    fn get(&self, y: usize, x: usize) -> f32 {
        if x < self.zeros {
            0.0
        } else {
            self.src[y * self.w + x - self.shift]
        }
    }

    /// Output element i of the plane (row-major).
    #[inline(always)]
    fn at(&self, i: usize) -> f32 {
        self.get(i / self.w, i % self.w)
    }

    /// The 8 output elements from (y, x) on, continuing into the next rows.
    #[inline(always)]
    fn chunk(&self, (mut y, mut x): (usize, usize)) -> [f32; 8] {
        std::array::from_fn(|_| {
            while x >= self.w {
                x -= self.w;
                y += 1;
            }
            let v = self.get(y, x);
            x += 1;
            v
        })
    }
}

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
    let stream = simd::avx2_fma();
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
            let z = d.min(w); // columns x < d
            let p = Plane {
                src: if right {
                    &r[src..src + hw]
                } else {
                    &l[src..src + hw]
                },
                w,
                zeros: if right || mask_left { z } else { 0 },
                shift: if right { z } else { 0 },
            };
            #[cfg(target_arch = "x86_64")]
            if stream {
                // SAFETY: AVX2 present (checked once above).
                unsafe { write_streaming(&p, o) };
                return;
            }
            let _ = stream;
            // row by row: the zero columns, then one copy of the shifted source row
            let z = p.zeros.min(w);
            for (y, row) in o.chunks_mut(w).enumerate() {
                let s0 = y * w + z - p.shift;
                row[..z].fill(0.0);
                row[z..].copy_from_slice(&p.src[s0..s0 + w - z]);
            }
        },
    );
}

/// One plane with a streaming store per aligned 8-float chunk (module doc); the few elements
/// before the first and after the last aligned chunk with plain stores.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn write_streaming(p: &Plane, out: &mut [f32]) {
    use std::arch::x86_64::*;
    let n = out.len();
    assert!(p.src.len() >= n && p.w > 0 && p.shift <= p.zeros);
    let head = out.as_ptr().align_offset(32).min(n);
    let body = (n - head) / 8 * 8;
    for (i, v) in out[..head].iter_mut().enumerate() {
        *v = p.at(i);
    }
    let op = out.as_mut_ptr();
    let sp = p.src.as_ptr();
    // (row, column) of element i, advanced without a division per chunk
    let (mut y, mut x) = (head / p.w, head % p.w);
    let mut i = head;
    while i < head + body {
        let v = if x + 8 <= p.w && x >= p.zeros {
            // inside one row, all copied: source columns x − shift .. x − shift + 8
            _mm256_loadu_ps(sp.add(y * p.w + x - p.shift))
        } else if x + 8 <= p.w && x + 8 <= p.zeros {
            _mm256_setzero_ps()
        } else {
            _mm256_loadu_ps(p.chunk((y, x)).as_ptr())
        };
        _mm256_stream_ps(op.add(i), v);
        i += 8;
        x += 8;
        while x >= p.w {
            x -= p.w;
            y += 1;
        }
    }
    // Streaming stores are weakly ordered: fence before the plane is handed back.
    _mm_sfence();
    for (k, v) in out[head + body..].iter_mut().enumerate() {
        *v = p.at(head + body + k);
    }
}
