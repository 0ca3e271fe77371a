//! The per-pixel dilated k×k filter shared by DFN and SABF:
//! `out[p, y, x] = Σ_j Xpad[p, y+oy_j, x+ox_j] · wts[j, y, x]  (+ bias[y, x])` for every plane p
//! (a channel, or a (channel, disparity) slice of a 5-D volume), the same weights for all planes.
//!
//! **Threads.** Work items are groups of [`GROUP`] planes.
//! **Memory.** Each plane is copied into a zero-padded scratch plane (so every tap is an
//! unconditional load and the borders need no special case), each row just before the first
//! output row that reads it, with the next input row prefetched; the weights of
//! one image row (k² rows of W floats) stay in L1 while the group's planes stream through them.
//! They are regrouped first (once per call, [`Weights`]): by image row, and in a row by
//! blocks of 16 pixels, so that the weights stream through the caches in the order the
//! filter reads them. In `wts` the k² rows of one image row are H·W apart, a multiple of
//! 4 KiB at the networks' sizes: they shared a few sets of every cache level, and an 8-way
//! L2 (512 KiB on Zen) evicted them on each row. The weights and the padded scratch start on
//! a cache line, so that no weight load and fewer tap loads cross one (glibc's 16-byte
//! alignment split every other weight load: DFN 5-D −9%, SABF −3% on a Zen 3 VM).
//! **SIMD.** 8 pixels per vector; one weight load feeds the FMAs of all planes of the group.
//! If the padding would be larger than the image (huge dilations) a direct scalar path with
//! bounds checks runs instead.
//! **Portable path** (no AVX2, or forced; what aarch64 runs): the same walk in 8-pixel chunks
//! over `[f32; 8]` lanes, each weight load feeding the group's planes ([`LocalFilter::row_portable`]),
//! which LLVM turns into SSE2 or NEON vectors, with the same bits as pixel by pixel: DFN 5-D
//! [1,64,48,64,128] on 2 threads of a Zen 3 VM 361 → 73 ms, SABF 326 → 83 ms (`cargo bench`).

use super::distance::tap_offset;
use super::pool;
use super::simd;
use super::Threads;

/// Planes per work item: 4 planes share each weight load (1.25 loads per FMA).
const GROUP: usize = 4;

/// How many rows ahead of the copy the input is prefetched (into L1). One row: further ahead
/// the lines are evicted again by the weights streaming through L1 before the copy reads them.
/// Measured on a 2-core Zen 2 VM, DFN 5-D [1,64,48,64,128] k 5 and k 3 and SABF, dilation 2,
/// 1 and 2 threads, calls interleaved: 1 row 0.93–0.94 of the time with 4 rows, 2 rows
/// 0.95–0.98, none 1.05–1.16. (On a Xeon VM 4 rows had been 10–12% faster than none.)
const PREFETCH_ROWS: usize = 1;

/// The weights as the filter reads them: per image row, the pixels in blocks of 16, each
/// block's k² taps one after the other ([W/16][k²][16]), then the row's last W mod 16 pixels
/// as [k²][W mod 16]. A block's 400 weights (k = 5) are one contiguous run, read in order.
struct Weights {
    taps: usize,
    w: usize,
    data: crate::alloc::Aligned,
}

impl Weights {
    /// Floats per pixel block.
    const BLOCK: usize = 16;

    /// Where tap j of pixel (y, x) is.
    fn index(&self, y: usize, j: usize, x: usize) -> usize {
        y * self.taps * self.w + Self::in_row(self.taps, self.w, j, x)
    }

    /// Where tap j of pixel x is within its image row's `taps · w` weights.
    fn in_row(taps: usize, w: usize, j: usize, x: usize) -> usize {
        let w16 = w / Self::BLOCK * Self::BLOCK;
        if x < w16 {
            (x / Self::BLOCK * taps + j) * Self::BLOCK + x % Self::BLOCK
        } else {
            w16 * taps + j * (w - w16) + (x - w16)
        }
    }
}

pub(crate) struct LocalFilter<'a> {
    pub k: usize,
    pub dil: usize,
    pub h: usize,
    pub w: usize,
    /// [k², H, W], or [H, k², W] if `wts_by_row`
    pub wts: &'a [f32],
    /// The weights are grouped by image row already (as SABF computes them)
    pub wts_by_row: bool,
    /// [H, W], added after the sum
    pub bias: Option<&'a [f32]>,
}

impl LocalFilter<'_> {
    /// Filter the planes of `x` (a whole number of [H,W] planes) into `out`.
    pub(crate) fn run(&self, x: &[f32], out: &mut [f32], threads: Threads) {
        let hw = self.h * self.w;
        let pad = (self.k - 1) / 2 * self.dil;
        let avx = simd::avx2_fma();
        let wb = self.weights(threads);
        if pad > self.h.max(self.w) {
            pool::for_each_chunk(
                threads,
                out,
                hw,
                || (),
                |_, i, o| self.direct(&x[i * hw..(i + 1) * hw], &wb, o),
            );
            return;
        }
        let (hs, ws) = (self.h + 2 * pad, self.w + 2 * pad);
        pool::for_each_chunk(
            threads,
            out,
            GROUP * hw,
            || crate::alloc::Aligned::zeroed(GROUP * hs * ws),
            |padded, i, o| {
                let planes = o.len() / hw;
                let xin = &x[i * GROUP * hw..i * GROUP * hw + planes * hw];
                self.padded_planes(xin, &wb, padded, planes, pad, o, avx);
            },
        );
    }

    /// `wts` in the filter's layout ([`Weights`]).
    /// Parallel over image rows (each row's weights are one run of the result).
    fn weights(&self, threads: Threads) -> Weights {
        let (taps, h, w) = (self.k * self.k, self.h, self.w);
        let mut data = crate::alloc::Aligned::zeroed(taps * h * w);
        let (b, w16) = (Weights::BLOCK, w / Weights::BLOCK * Weights::BLOCK);
        let at = |j, x| Weights::in_row(taps, w, j, x);
        pool::for_each_chunk(
            threads,
            &mut data[..],
            taps * w,
            || (),
            |_, y, dst| {
                for j in 0..taps {
                    let src = if self.wts_by_row {
                        y * taps + j
                    } else {
                        j * h + y
                    } * w;
                    let row = &self.wts[src..src + w];
                    // block by block (16 floats at a time), then the tail
                    for x in (0..w16).step_by(b) {
                        let i = at(j, x);
                        dst[i..i + b].copy_from_slice(&row[x..x + b]);
                    }
                    let i = at(j, w16);
                    dst[i..i + w - w16].copy_from_slice(&row[w16..]);
                }
            },
        );
        Weights { taps, w, data }
    }

    /// `xin` [planes, H, W] → `o` [planes, H, W] with the weights `wb`, through `padded`:
    /// planes of stride `(h + 2·pad) · (w + 2·pad)` whose border is zero. Each input row is
    /// copied into the interior just before the first output row that reads it: the copy
    /// streams `xin` from memory, and spread over the rows' arithmetic it overlaps it (copied
    /// up front, all planes of a group at once, it took a quarter of the time, single-threaded
    /// at [1,64,48,64,128]).
    #[allow(clippy::too_many_arguments)]
    fn padded_planes(
        &self,
        xin: &[f32],
        wb: &Weights,
        padded: &mut [f32],
        planes: usize,
        pad: usize,
        o: &mut [f32],
        avx: bool,
    ) {
        let (h, w, k, dil) = (self.h, self.w, self.k, self.dil);
        let (hw, ws) = (h * w, w + 2 * pad);
        let ps = (h + 2 * pad) * ws;
        let taps = k * k;
        // input row yy of every plane into the interior (the border stays zero for the
        // scratch's lifetime)
        let copy_row = |padded: &mut [f32], yy: usize| {
            for p in 0..planes {
                let dst = p * ps + (yy + pad) * ws + pad;
                padded[dst..dst + w].copy_from_slice(&xin[p * hw + yy * w..p * hw + yy * w + w]);
            }
        };
        // Tap j = (ky, kx) of pixel (y, x) is padded[(y + ky·dil)·ws + x + kx·dil]; with
        // ky·dil, kx·dil ≤ 2·pad this is inside the padded plane for every x + 7 < w. Built
        // here once, not per row: per row it was 6–7% of the kernel (a Zen 2 VM, DFN and SABF
        // 5-D, 1 and 2 threads, calls interleaved).
        let toff: Vec<usize> = (0..taps)
            .map(|j| (j / k) * dil * ws + (j % k) * dil)
            .collect();
        for yy in 0..pad.min(h) {
            copy_row(padded, yy);
        }
        for y in 0..h {
            // output row y reads input rows up to y + pad
            if y + pad < h {
                copy_row(padded, y + pad);
            }
            // and the row PREFETCH_ROWS further on is asked for now: its planes are H·W apart,
            // four short streams that the hardware prefetchers pick up late
            if y + pad + PREFETCH_ROWS < h {
                let yy = y + pad + PREFETCH_ROWS;
                for p in 0..planes {
                    simd::prefetch(&xin[p * hw + yy * w..p * hw + yy * w + w]);
                }
            }
            let padded = &*padded;
            let mut x0 = 0;
            #[cfg(target_arch = "x86_64")]
            if avx {
                // SAFETY: AVX2+FMA present; bounds of every access are asserted in the callee.
                // A full group runs with all planes in registers, a partial one plane by plane.
                if planes == GROUP {
                    x0 = unsafe { self.row_avx2::<GROUP>(padded, wb, pad, y, o, &toff) };
                } else {
                    for p in 0..planes {
                        x0 = unsafe {
                            let (pp, op) = (&padded[p * ps..], &mut o[p * hw..]);
                            self.row_avx2::<1>(pp, wb, pad, y, op, &toff)
                        };
                    }
                }
            }
            if !avx {
                x0 = if planes == GROUP {
                    self.row_portable::<GROUP>(padded, wb, pad, y, o, &toff)
                } else {
                    let mut x0 = 0;
                    for p in 0..planes {
                        let (pp, op) = (&padded[p * ps..], &mut o[p * hw..]);
                        x0 = self.row_portable::<1>(pp, wb, pad, y, op, &toff);
                    }
                    x0
                };
            }
            for x in x0..w {
                for p in 0..planes {
                    let base = p * ps + y * ws + x;
                    let mut acc = 0.0f32;
                    for (j, &t) in toff.iter().enumerate() {
                        acc += padded[base + t] * wb.data[wb.index(y, j, x)];
                    }
                    o[p * hw + y * w + x] = acc + self.bias.map_or(0.0, |b| b[y * w + x]);
                }
            }
        }
    }

    /// The portable path's 8-pixel chunks of row `y` for all `P` planes, over `[f32; 8]` lanes
    /// that LLVM turns into SSE2 or NEON vectors: each weight load feeds the P planes, a
    /// separate multiply and add per tap in tap order (the portable path has no FMA), as the
    /// scalar loop. Returns where the scalar tail starts.
    fn row_portable<const P: usize>(
        &self,
        padded: &[f32],
        wb: &Weights,
        pad: usize,
        y: usize,
        o: &mut [f32],
        toff: &[usize],
    ) -> usize {
        let (h, w, k) = (self.h, self.w, self.k);
        let (hw, ws) = (h * w, w + 2 * pad);
        let ps = (h + 2 * pad) * ws;
        let taps = k * k;
        let row0 = &padded[y * ws..];
        // this row's weights ([`Weights`])
        let wrow = &wb.data[y * taps * w..(y + 1) * taps * w];
        let (w16, w8) = (w / 16 * 16, w / 8 * 8);
        for x in (0..w8).step_by(8) {
            // an 8-pixel chunk of a 16-pixel block, or of the row's tail of W mod 16 pixels
            let (wof, wstep) = if x < w16 {
                (x / 16 * taps * 16 + x % 16, 16)
            } else {
                (w16 * taps + (x - w16), w - w16)
            };
            let mut acc = [[0.0f32; 8]; P];
            for (j, &t) in toff.iter().enumerate() {
                let wv = &wrow[wof + j * wstep..][..8];
                for (p, a) in acc.iter_mut().enumerate() {
                    let v = &row0[p * ps + t + x..][..8];
                    for l in 0..8 {
                        a[l] += v[l] * wv[l];
                    }
                }
            }
            let bias = self.bias.map(|b| &b[y * w + x..y * w + x + 8]);
            for (p, a) in acc.iter().enumerate() {
                let dst = &mut o[p * hw + y * w + x..][..8];
                for l in 0..8 {
                    dst[l] = a[l] + bias.map_or(0.0, |b| b[l]);
                }
            }
        }
        w8
    }

    /// The 8-pixel chunks of row `y` for all `P` planes; returns where the scalar tail starts.
    /// Two chunks per step: 2·P independent FMA chains (8 for a full group) cover the FMA
    /// latency, and each weight load feeds P FMAs.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn row_avx2<const P: usize>(
        &self,
        padded: &[f32],
        wb: &Weights,
        pad: usize,
        y: usize,
        o: &mut [f32],
        toff: &[usize],
    ) -> usize {
        use std::arch::x86_64::*;
        let (h, w, k) = (self.h, self.w, self.k);
        let (hw, ws) = (h * w, w + 2 * pad);
        let ps = (h + 2 * pad) * ws;
        let taps = k * k;
        assert!(
            padded.len() >= (P - 1) * ps + (h + 2 * pad) * ws
                && o.len() >= (P - 1) * hw + hw
                && wb.data.len() >= taps * hw
                && wb.taps == taps
                && wb.w == w
        );
        assert!(toff.len() == taps && toff.iter().all(|&t| t <= 2 * pad * (ws + 1)));
        let row0 = padded.as_ptr().add(y * ws);
        // this row's weights ([`Weights`]): block b's tap j at wrow + (b·k² + j)·16, the
        // tail's at wrow + w16·k² + j·(w − w16)
        let wrow = wb.data.as_ptr().add(y * taps * w);
        let op = o.as_mut_ptr().add(y * w);
        let bias = self.bias.map(|b| b.as_ptr().add(y * w));
        let w16 = w / 16 * 16;
        let mut x = 0;
        while x < w16 {
            let mut a0 = [_mm256_setzero_ps(); P];
            let mut a1 = [_mm256_setzero_ps(); P];
            for (j, &t) in toff.iter().enumerate() {
                let blk = wrow.add((x / 16 * taps + j) * 16);
                let (wv0, wv1) = (_mm256_loadu_ps(blk), _mm256_loadu_ps(blk.add(8)));
                for p in 0..P {
                    let src = row0.add(p * ps + t + x);
                    a0[p] = _mm256_fmadd_ps(_mm256_loadu_ps(src), wv0, a0[p]);
                    a1[p] = _mm256_fmadd_ps(_mm256_loadu_ps(src.add(8)), wv1, a1[p]);
                }
            }
            let (b0, b1) = match bias {
                Some(b) => (_mm256_loadu_ps(b.add(x)), _mm256_loadu_ps(b.add(x + 8))),
                None => (_mm256_setzero_ps(), _mm256_setzero_ps()),
            };
            for p in 0..P {
                _mm256_storeu_ps(op.add(p * hw + x), _mm256_add_ps(a0[p], b0));
                _mm256_storeu_ps(op.add(p * hw + x + 8), _mm256_add_ps(a1[p], b1));
            }
            x += 16;
        }
        if x + 8 <= w {
            let mut a0 = [_mm256_setzero_ps(); P];
            for (j, &t) in toff.iter().enumerate() {
                let wv0 = _mm256_loadu_ps(wrow.add(w16 * taps + j * (w - w16)));
                for (p, a) in a0.iter_mut().enumerate() {
                    *a = _mm256_fmadd_ps(_mm256_loadu_ps(row0.add(p * ps + t + x)), wv0, *a);
                }
            }
            let b0 = bias.map_or(_mm256_setzero_ps(), |b| _mm256_loadu_ps(b.add(x)));
            for (p, a) in a0.iter().enumerate() {
                _mm256_storeu_ps(op.add(p * hw + x), _mm256_add_ps(*a, b0));
            }
            x += 8;
        }
        x
    }

    /// Bounds-checked scalar filter of one plane (only for paddings larger than the image).
    fn direct(&self, x: &[f32], wb: &Weights, o: &mut [f32]) {
        let (h, w, taps) = (self.h, self.w, self.k * self.k);
        for y in 0..h {
            for xi in 0..w {
                let mut acc = 0.0f32;
                for j in 0..taps {
                    let (oy, ox) = tap_offset(j, self.k, self.dil);
                    let (yy, xx) = (y as isize + oy, xi as isize + ox);
                    if yy >= 0 && (yy as usize) < h && xx >= 0 && (xx as usize) < w {
                        acc += x[yy as usize * w + xx as usize] * wb.data[wb.index(y, j, xi)];
                    }
                }
                o[y * w + xi] = acc + self.bias.map_or(0.0, |b| b[y * w + xi]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Weights;

    /// The layout is a permutation: every (y, j, x) has its own place inside the buffer, and a
    /// full block's 16 pixels of one tap are consecutive (the vector loads read them so).
    #[test]
    fn weights_layout_is_a_permutation_with_consecutive_blocks() {
        for (taps, h, w) in [(9, 3, 8), (25, 2, 16), (25, 3, 20), (9, 2, 33), (1, 1, 1)] {
            let wb = Weights {
                taps,
                w,
                data: crate::alloc::Aligned::zeroed(0),
            };
            let mut seen = vec![false; taps * h * w];
            for y in 0..h {
                for j in 0..taps {
                    for x in 0..w {
                        let i = wb.index(y, j, x);
                        assert!(!seen[i], "taps {taps} w {w}: ({y}, {j}, {x}) reuses {i}");
                        seen[i] = true;
                        if x % 16 != 0 && x < w / 16 * 16 {
                            assert_eq!(i, wb.index(y, j, x - 1) + 1);
                        }
                    }
                }
            }
            assert!(seen.iter().all(|&s| s));
        }
    }
}
