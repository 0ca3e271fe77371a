//! The per-tap GEMMs of one pixel block: `acc[o][i] += Σ_j K_j(i) · Σ_c W[o,c,j] · X[c, i+off_j]`,
//! with a register-blocked micro-kernel on the layouts of [`super::layout`].
//!
//! The micro-kernel keeps MR × NV sums of 8 pixels (12 of the 16 ymm registers at 6 × 2) for
//! one tap: per input channel NV loads of the shifted X row and MR broadcasts of W feed MR·NV
//! FMAs. After the Cin channels of the tap it adds `K_j ⊙ sums` to the accumulators in memory
//! (2·MR·NV accesses and MR·NV FMAs per Cin·MR·NV FMAs: 1.6 % at Cin = 64). Keeping the
//! accumulators in registers too would need 24 of them.
//!
//! Loop order per block: kernel row (its k padded X rows, ≈ 14 KB at Cin = 64, stay in L1 while
//! every panel passes over them), weight panel (its weights for that kernel row, 7.5 KB,
//! stay in L1 across the pixel tiles), pixel tile, then the k taps of the row in the kernel.

use super::super::distance::tap_offset;
use super::layout::Geo;

/// Output channels per micro-tile (the packing's panel height; the last panel of a Cout that is
/// not a multiple runs a shorter kernel over the same layout).
pub(super) const MR: usize = 6;
/// Vectors of 8 pixels per micro-tile.
const NV: usize = 2;
/// Pixels per micro-tile.
pub(super) const NR: usize = 8 * NV;

impl Geo {
    /// `acc[o·stride + i] += Σ_j K_j(y, x0 + i) · Σ_c W[o, c, j] · X[c, y + oy_j, x0 + i + ox_j]`
    /// for o < Cout and i < np, rounded up to whole micro-tiles (`stride` a multiple of [`NR`];
    /// the extra lanes compute values nobody reads). `xp` is the slice's padded rows, `kern`
    /// the Gaussian rows, `wp` the packed weights ([`super::layout`]).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn block(
        &self,
        xp: &[f32],
        kern: &[f32],
        wp: &[f32],
        cout: usize,
        y: usize,
        x0: usize,
        np: usize,
        acc: &mut [f32],
        stride: usize,
        avx: bool,
    ) {
        let (k, dil, cin, xs, wk) = (self.k, self.dil, self.cin, self.xs, self.wk);
        let kk = k * k;
        let panels = cout.div_ceil(MR);
        let r = (k - 1) / 2;
        assert!(stride.is_multiple_of(NR) && x0.is_multiple_of(NR) && np > 0 && np <= stride);
        assert!(x0 + np <= self.w && y < self.h && acc.len() >= panels * MR * stride);
        assert!(xp.len() == self.padded_len() && kern.len() == self.h * kk * wk);
        assert!(wp.len() == k * panels * k * cin * MR);
        if cin == 0 {
            return; // no terms: the accumulators keep the bias
        }
        let i_last = (np - 1) / NR * NR;
        // Padded column of tap kx = 0 for pixel x0 (`padh ≥ r·dil`), and the bounds of every
        // access of the tiles below: a tile reads columns base + i0 + kx·dil + (0..NR) of each
        // channel's padded row and Gaussian columns x0 + i0 + (0..NR).
        let base = x0 + self.padh - r * dil;
        assert!(base + i_last + (k - 1) * dil + NR <= xs && x0 + i_last + NR <= wk);
        let krows = &kern[y * kk * wk..(y + 1) * kk * wk];
        let s = Strides {
            xs,
            wk,
            acc: stride,
            cin,
            k,
            dil,
        };
        for ky in 0..k {
            let yy = y as isize + tap_offset(ky * k, k, dil).0;
            if yy < 0 || yy as usize >= self.h {
                continue; // zero padding: the whole kernel row adds nothing
            }
            let yy = yy as usize;
            let xrow = &xp[yy * cin * xs..(yy + 1) * cin * xs];
            let kr = &krows[ky * k * wk..(ky + 1) * k * wk];
            for t in 0..panels {
                let wrow =
                    &wp[(ky * panels + t) * k * cin * MR..(ky * panels + t + 1) * k * cin * MR];
                let rows = MR.min(cout - t * MR);
                let acc = &mut acc[t * MR * stride..(t + 1) * MR * stride];
                for i0 in (0..np).step_by(NR) {
                    let (b, kv, a) = (&xrow[base + i0..], &kr[x0 + i0..], &mut acc[i0..]);
                    #[cfg(target_arch = "x86_64")]
                    if avx {
                        // SAFETY: AVX2+FMA present. Reads wrow[..k·cin·MR],
                        // b[c·xs + kx·dil + (0..NR)] for c < cin, kx < k (inside xrow by the
                        // assert on base above), kv[kx·wk + (0..NR)] (inside kr: x0 + i0 + NR ≤
                        // wk), reads and writes a[m·stride + (0..NR)] for m < rows ≤ MR
                        // (inside this panel's rows: i0 + NR ≤ stride).
                        unsafe {
                            match rows {
                                6 => tile_avx2::<6>(wrow, b, kv, a, s),
                                5 => tile_avx2::<5>(wrow, b, kv, a, s),
                                4 => tile_avx2::<4>(wrow, b, kv, a, s),
                                3 => tile_avx2::<3>(wrow, b, kv, a, s),
                                2 => tile_avx2::<2>(wrow, b, kv, a, s),
                                _ => tile_avx2::<1>(wrow, b, kv, a, s),
                            }
                        }
                        continue;
                    }
                    match rows {
                        6 => tile_portable::<6>(wrow, b, kv, a, s),
                        5 => tile_portable::<5>(wrow, b, kv, a, s),
                        4 => tile_portable::<4>(wrow, b, kv, a, s),
                        3 => tile_portable::<3>(wrow, b, kv, a, s),
                        2 => tile_portable::<2>(wrow, b, kv, a, s),
                        _ => tile_portable::<1>(wrow, b, kv, a, s),
                    }
                }
            }
        }
    }
}

/// Row strides and loop bounds of one tile.
#[derive(Clone, Copy)]
struct Strides {
    /// padded X row (one channel)
    xs: usize,
    /// Gaussian row (one tap)
    wk: usize,
    /// accumulator row (one output channel)
    acc: usize,
    cin: usize,
    k: usize,
    dil: usize,
}

/// The portable ROWS × NR tile (no AVX2, or forced; what aarch64 runs), in two halves of 8
/// pixels: ROWS × 8 sums (12 SSE2 registers at 6 rows, which the 16 registers hold with the
/// input lanes and a weight; NEON has 32) over `[f32; 8]` lanes that LLVM vectorises, each
/// sum over the channels in order, then scaled by `K_j` into the accumulators. Separate
/// multiply and add (`mul_add` is a libm call on x86 without FMA). All 16 pixels' 6 rows at
/// once (24 SSE2 registers' worth) with the row count a run-time bound took 2.6× as long (PAC
/// 5-D [1,64,48,64,128] k5 d2 on 2 threads of a Zen 3 VM: 3.69 → 1.43 s, `cargo bench`).
fn tile_portable<const ROWS: usize>(w: &[f32], b: &[f32], kv: &[f32], acc: &mut [f32], s: Strides) {
    for kx in 0..s.k {
        let wk = &w[kx * s.cin * MR..(kx + 1) * s.cin * MR];
        let kr = &kv[kx * s.wk..kx * s.wk + NR];
        for half in [0, 8] {
            let mut t = [[0.0f32; 8]; ROWS];
            for (c, wc) in wk.chunks_exact(MR).enumerate() {
                let o = c * s.xs + kx * s.dil + half;
                let bv = &b[o..o + 8];
                for (tm, &wv) in t.iter_mut().zip(wc) {
                    for l in 0..8 {
                        tm[l] += wv * bv[l];
                    }
                }
            }
            for (m, tm) in t.iter().enumerate() {
                let a = &mut acc[m * s.acc + half..m * s.acc + half + 8];
                for l in 0..8 {
                    a[l] += kr[half + l] * tm[l];
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2<const ROWS: usize>(
    w: &[f32],
    b: &[f32],
    kv: &[f32],
    acc: &mut [f32],
    s: Strides,
) {
    use std::arch::x86_64::*;
    let (wp, ap) = (w.as_ptr(), acc.as_mut_ptr());
    for kx in 0..s.k {
        let (bp, wq) = (b.as_ptr().add(kx * s.dil), wp.add(kx * s.cin * MR));
        let mut t = [[_mm256_setzero_ps(); NV]; ROWS];
        for c in 0..s.cin {
            let mut x = [_mm256_setzero_ps(); NV];
            for (v, xv) in x.iter_mut().enumerate() {
                *xv = _mm256_loadu_ps(bp.add(c * s.xs + 8 * v));
            }
            for (m, tm) in t.iter_mut().enumerate() {
                let wv = _mm256_broadcast_ss(&*wq.add(c * MR + m));
                for (tv, &xv) in tm.iter_mut().zip(&x) {
                    *tv = _mm256_fmadd_ps(wv, xv, *tv);
                }
            }
        }
        let kp = kv.as_ptr().add(kx * s.wk);
        for (m, tm) in t.iter().enumerate() {
            for (v, tv) in tm.iter().enumerate() {
                let a = ap.add(m * s.acc + 8 * v);
                _mm256_storeu_ps(
                    a,
                    _mm256_fmadd_ps(_mm256_loadu_ps(kp.add(8 * v)), *tv, _mm256_loadu_ps(a)),
                );
            }
        }
    }
}
