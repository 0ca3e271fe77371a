//! `acc[o][i] += Σ_{kx ∈ chunk} Wmat[o][kx] · col[kx][i]`: one reduction chunk of the PAC GEMM
//! for one pixel block, with a register-blocked micro-kernel.
//!
//! Layouts (all f32):
//! - `Wmat` packed once into panels `[ceil(Cout/MR)][Ktot][MR]`, zero rows past Cout, so one
//!   panel's weights for one reduction row are MR consecutive floats (broadcast one by one) and
//!   a chunk of rows is one contiguous slice of the panel;
//! - `col` `[kc][stride]`, pixels the lanes;
//! - `acc` `[panels·MR][stride]`, the same lanes.
//!
//! The micro-kernel keeps MR × NV accumulators of 8 pixels (12 of the 16 ymm registers at
//! 6 × 2): per reduction row NV loads of `col` and MR broadcasts of W feed MR·NV FMAs. The chunk
//! of `col` (kc × stride floats) stays in L1 while all panels pass over it; the accumulators go
//! through memory once per chunk (2·MR·NV accesses per kc·MR·NV FMAs).

/// Output channels per micro-tile (the packing's panel height; the last panel of a Cout that is
/// not a multiple runs a shorter kernel over the same layout).
pub(super) const MR: usize = 6;
/// Vectors of 8 pixels per micro-tile.
const NV: usize = 2;
/// Pixels per micro-tile.
pub(super) const NR: usize = 8 * NV;

/// `W` [Cout, Ktot] → panels `[ceil(Cout/MR)][Ktot][MR]`, zero rows past Cout.
pub(super) fn pack(wt: &[f32], cout: usize, ktot: usize) -> Vec<f32> {
    let tiles = cout.div_ceil(MR);
    let mut wp = vec![0.0f32; tiles * ktot * MR];
    for o in 0..cout {
        let (t, m) = (o / MR, o % MR);
        for kx in 0..ktot {
            wp[(t * ktot + kx) * MR + m] = wt[o * ktot + kx];
        }
    }
    wp
}

/// `acc[o·stride + i] += Σ_{r < kc} wp[panel(o)][kx0 + r][o % MR] · col[r·stride + i]` for
/// o < Cout and i < np (rounded up to whole micro-tiles: `stride` is a multiple of [`NR`], the
/// extra lanes compute values nobody reads).
#[allow(clippy::too_many_arguments)]
pub(super) fn accumulate(
    wp: &[f32],
    ktot: usize,
    cout: usize,
    kx0: usize,
    kc: usize,
    col: &[f32],
    stride: usize,
    np: usize,
    acc: &mut [f32],
    avx: bool,
) {
    let panels = cout.div_ceil(MR);
    assert!(stride % NR == 0 && np <= stride && kx0 + kc <= ktot && kc > 0);
    assert!(wp.len() >= panels * ktot * MR && col.len() >= kc * stride);
    assert!(acc.len() >= panels * MR * stride);
    for t in 0..panels {
        let w = &wp[(t * ktot + kx0) * MR..(t * ktot + kx0 + kc) * MR];
        let rows = MR.min(cout - t * MR);
        let acc = &mut acc[t * MR * stride..(t + 1) * MR * stride];
        for i0 in (0..np).step_by(NR) {
            #[cfg(target_arch = "x86_64")]
            if avx {
                // SAFETY: AVX2+FMA present. Reads w[..kc·MR] and col[r·stride + i0 + (0..NR)]
                // for r < kc, reads and writes acc[m·stride + i0 + (0..NR)] for m < rows ≤ MR;
                // i0 + NR ≤ stride (stride a multiple of NR, i0 < np ≤ stride): all inside
                // the slices asserted above.
                unsafe {
                    let (c, a) = (&col[i0..], &mut acc[i0..]);
                    match rows {
                        6 => tile_avx2::<6>(w, c, stride, kc, a),
                        5 => tile_avx2::<5>(w, c, stride, kc, a),
                        4 => tile_avx2::<4>(w, c, stride, kc, a),
                        3 => tile_avx2::<3>(w, c, stride, kc, a),
                        2 => tile_avx2::<2>(w, c, stride, kc, a),
                        _ => tile_avx2::<1>(w, c, stride, kc, a),
                    }
                }
                continue;
            }
            tile_scalar(w, &col[i0..], stride, kc, &mut acc[i0..], rows);
        }
    }
}

/// Portable MR × NR tile (separate mul and add: `mul_add` is a libm call on x86 without FMA).
fn tile_scalar(w: &[f32], col: &[f32], stride: usize, kc: usize, acc: &mut [f32], rows: usize) {
    let mut a = [[0.0f32; NR]; MR];
    for r in 0..kc {
        let cv = &col[r * stride..r * stride + NR];
        for (m, am) in a.iter_mut().enumerate().take(rows) {
            let wv = w[r * MR + m];
            for (ai, &ci) in am.iter_mut().zip(cv) {
                *ai += wv * ci;
            }
        }
    }
    for (m, am) in a.iter().enumerate().take(rows) {
        for (d, v) in acc[m * stride..m * stride + NR].iter_mut().zip(am) {
            *d += v;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2<const ROWS: usize>(
    w: &[f32],
    col: &[f32],
    stride: usize,
    kc: usize,
    acc: &mut [f32],
) {
    use std::arch::x86_64::*;
    let (wp, cp, ap) = (w.as_ptr(), col.as_ptr(), acc.as_mut_ptr());
    let mut a = [[_mm256_setzero_ps(); NV]; ROWS];
    for (m, am) in a.iter_mut().enumerate() {
        for (v, av) in am.iter_mut().enumerate() {
            *av = _mm256_loadu_ps(ap.add(m * stride + 8 * v));
        }
    }
    for r in 0..kc {
        let mut c = [_mm256_setzero_ps(); NV];
        for (v, cv) in c.iter_mut().enumerate() {
            *cv = _mm256_loadu_ps(cp.add(r * stride + 8 * v));
        }
        for (m, am) in a.iter_mut().enumerate() {
            let wv = _mm256_broadcast_ss(&*wp.add(r * MR + m));
            for (av, &cv) in am.iter_mut().zip(&c) {
                *av = _mm256_fmadd_ps(wv, cv, *av);
            }
        }
    }
    for (m, am) in a.iter().enumerate() {
        for (v, av) in am.iter().enumerate() {
            _mm256_storeu_ps(ap.add(m * stride + 8 * v), *av);
        }
    }
}
