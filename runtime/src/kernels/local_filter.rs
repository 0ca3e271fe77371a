//! The per-pixel dilated k×k filter shared by DFN and SABF:
//! `out[p, y, x] = Σ_j Xpad[p, y+oy_j, x+ox_j] · wts[j, y, x]  (+ bias[y, x])` for every plane p
//! (a channel, or a (channel, disparity) slice of a 5-D volume), the same weights for all planes.
//!
//! **Threads.** Work items are groups of [`GROUP`] planes.
//! **Memory.** Each plane is copied into a zero-padded scratch plane (so every tap is an
//! unconditional load and the borders need no special case), each row just before the first
//! output row that reads it, with the input a few rows further on prefetched; the weights of
//! one image row (k² rows of W floats) stay in L1 while the group's planes stream through them.
//! They are regrouped by image row first ([H][k²][W], once per call): in `wts` the k² rows
//! of one image row are H·W apart, a multiple of 4 KiB at the networks' sizes, so they share
//! a few sets of every cache level, and an 8-way L2 (512 KiB on Zen) evicts them on each row.
//! **SIMD.** 8 pixels per vector; one weight load feeds the FMAs of all planes of the group.
//! If the padding would be larger than the image (huge dilations) a direct scalar path with
//! bounds checks runs instead.

use super::distance::tap_offset;
use super::pool;
use super::simd;
use super::Threads;

/// Planes per work item: 4 planes share each weight load (1.25 loads per FMA).
const GROUP: usize = 4;

/// How many rows ahead of the copy the input is prefetched. Measured at [1,64,48,64,128], k 5,
/// dilation 2, on a 2-core Xeon VM: 4 rows −12% (1 thread) / −10% (2 threads), 12 rows −9% / −8%
/// (the copy spread over the rows alone: −4% / within noise).
const PREFETCH_ROWS: usize = 4;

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
        let by_row = self.weights_by_row();
        if pad > self.h.max(self.w) {
            pool::for_each_chunk(
                threads,
                out,
                hw,
                || (),
                |_, i, o| self.direct(&x[i * hw..(i + 1) * hw], &by_row, o),
            );
            return;
        }
        let (hs, ws) = (self.h + 2 * pad, self.w + 2 * pad);
        pool::for_each_chunk(
            threads,
            out,
            GROUP * hw,
            || vec![0.0f32; GROUP * hs * ws],
            |padded, i, o| {
                let planes = o.len() / hw;
                let xin = &x[i * GROUP * hw..i * GROUP * hw + planes * hw];
                self.padded_planes(xin, &by_row, padded, planes, pad, o, avx);
            },
        );
    }

    /// The weights as [H, k², W]: tap j of pixel (y, x) at `(y·k² + j)·W + x` (`wts` regrouped
    /// unless it is grouped by row already).
    fn weights_by_row(&self) -> std::borrow::Cow<'_, [f32]> {
        if self.wts_by_row {
            return std::borrow::Cow::Borrowed(self.wts);
        }
        let (taps, h, w) = (self.k * self.k, self.h, self.w);
        let mut by_row = vec![0.0f32; taps * h * w];
        for (y, rows) in by_row.chunks_exact_mut(taps * w).enumerate() {
            for (j, row) in rows.chunks_exact_mut(w).enumerate() {
                row.copy_from_slice(&self.wts[(j * h + y) * w..(j * h + y + 1) * w]);
            }
        }
        std::borrow::Cow::Owned(by_row)
    }

    /// `xin` [planes, H, W] → `o` [planes, H, W] with the weights `by_row` ([H, k², W], see
    /// [`Self::weights_by_row`]), through `padded`: planes of stride
    /// `(h + 2·pad) · (w + 2·pad)` whose border is zero. Each input row is copied into the
    /// interior just before the first output row that reads it: the copy streams `xin` from
    /// memory, and spread over the rows' arithmetic it overlaps it (copied up front, all planes
    /// of a group at once, it took a quarter of the time, single-threaded at [1,64,48,64,128]).
    #[allow(clippy::too_many_arguments)]
    fn padded_planes(
        &self,
        xin: &[f32],
        by_row: &[f32],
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
                    x0 = unsafe { self.row_avx2::<GROUP>(padded, by_row, pad, y, o) };
                } else {
                    for p in 0..planes {
                        x0 = unsafe {
                            let (pp, op) = (&padded[p * ps..], &mut o[p * hw..]);
                            self.row_avx2::<1>(pp, by_row, pad, y, op)
                        };
                    }
                }
            }
            let _ = avx;
            for x in x0..w {
                for p in 0..planes {
                    let base = p * ps + y * ws + x;
                    let mut acc = 0.0f32;
                    for j in 0..taps {
                        let (ky, kx) = (j / k, j % k);
                        acc += padded[base + ky * dil * ws + kx * dil]
                            * by_row[(y * taps + j) * w + x];
                    }
                    o[p * hw + y * w + x] = acc + self.bias.map_or(0.0, |b| b[y * w + x]);
                }
            }
        }
    }

    /// The 8-pixel chunks of row `y` for all `P` planes; returns where the scalar tail starts.
    /// Two chunks per step: 2·P independent FMA chains (8 for a full group) cover the FMA
    /// latency, and each weight load feeds P FMAs.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn row_avx2<const P: usize>(
        &self,
        padded: &[f32],
        by_row: &[f32],
        pad: usize,
        y: usize,
        o: &mut [f32],
    ) -> usize {
        use std::arch::x86_64::*;
        let (h, w, k, dil) = (self.h, self.w, self.k, self.dil);
        let (hw, ws) = (h * w, w + 2 * pad);
        let ps = (h + 2 * pad) * ws;
        let taps = k * k;
        assert!(
            padded.len() >= (P - 1) * ps + (h + 2 * pad) * ws
                && o.len() >= (P - 1) * hw + hw
                && by_row.len() >= taps * hw
        );
        // Tap j = (ky, kx) of pixel (y, x) is padded[(y + ky·dil)·ws + x + kx·dil]; with
        // ky·dil, kx·dil ≤ 2·pad this is inside the padded plane for every x + 7 < w.
        let mut toff = [0usize; 64];
        let big = taps > toff.len();
        let toff_vec: Vec<usize>;
        let toff: &[usize] = if big {
            toff_vec = (0..taps)
                .map(|j| (j / k) * dil * ws + (j % k) * dil)
                .collect();
            &toff_vec
        } else {
            for (j, t) in toff.iter_mut().enumerate().take(taps) {
                *t = (j / k) * dil * ws + (j % k) * dil;
            }
            &toff[..taps]
        };
        let row0 = padded.as_ptr().add(y * ws);
        // this row's weights: tap j at wrow + j·w
        let wrow = by_row.as_ptr().add(y * taps * w);
        let op = o.as_mut_ptr().add(y * w);
        let bias = self.bias.map(|b| b.as_ptr().add(y * w));
        let w16 = w / 16 * 16;
        let mut x = 0;
        while x < w16 {
            let mut a0 = [_mm256_setzero_ps(); P];
            let mut a1 = [_mm256_setzero_ps(); P];
            for (j, &t) in toff.iter().enumerate() {
                let wv0 = _mm256_loadu_ps(wrow.add(j * w + x));
                let wv1 = _mm256_loadu_ps(wrow.add(j * w + x + 8));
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
                let wv0 = _mm256_loadu_ps(wrow.add(j * w + x));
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
    fn direct(&self, x: &[f32], by_row: &[f32], o: &mut [f32]) {
        let (h, w, taps) = (self.h, self.w, self.k * self.k);
        for y in 0..h {
            for xi in 0..w {
                let mut acc = 0.0f32;
                for j in 0..taps {
                    let (oy, ox) = tap_offset(j, self.k, self.dil);
                    let (yy, xx) = (y as isize + oy, xi as isize + ox);
                    if yy >= 0 && (yy as usize) < h && xx >= 0 && (xx as usize) < w {
                        acc += x[yy as usize * w + xx as usize] * by_row[(y * taps + j) * w + xi];
                    }
                }
                o[y * w + xi] = acc + self.bias.map_or(0.0, |b| b[y * w + xi]);
            }
        }
    }
}
