//! The independent products of one block, `M[p] = U[p] · V[p]` (cout × cin times cin × tiles)
//! for every transform point p (64 for F(2×2×2, 3×3×3), 16 for F(2×2, 3×3)), with a
//! register-blocked micro-kernel.
//!
//! Layouts (all f32):
//! - `U` packed once: `[points][cout panels of MR][cin][MR]`, zero rows past cout, so one
//!   panel's weights for one input channel are MR consecutive floats (broadcast one by one);
//! - `V` `[points][cin][ts]`: tiles are the lanes (ts a multiple of 8), one vector load per
//!   8 tiles;
//! - `M` `[points][cout_pad][ts]`: the same lanes, so the output transform reads rows of tiles.
//!
//! The micro-kernel keeps MR × NV accumulators of 8 tiles (12 of the 16 ymm registers at 6 × 2;
//! 4 × 3 needs the same 12 plus 3 loads and made LLVM spill an accumulator in the inner loop):
//! per input channel NV loads of V and MR broadcasts of U feed MR·NV FMAs. For one point the
//! operands are small (V[p]: cin·ts floats, 8 KB at cin = 64, ts = 32; U[p]: cin·cout) and
//! stay in L1 while every panel and tile group is computed.
//!
//! Where AVX-512 is available ([`simd::avx512`](super::super::simd::avx512)) the full groups of
//! 16 tiles run a 512-bit micro-kernel of the same shape (MR × up to 4 vectors of 16 tiles, in
//! 32 registers): the same FMAs in the same order per tile, so the results are the same bits
//! as the 256-bit kernel's.

/// Output channels per micro-tile (the packing's panel height; the last panel of a cout that is
/// not a multiple runs a shorter kernel over the same layout).
pub(super) const MR: usize = 6;
/// Vectors of 8 tiles per micro-tile (1 in the last tile group of a block if ts % 16 == 8).
const NV: usize = 2;
/// Tiles per micro-tile.
const NR: usize = 8 * NV;

/// `u[(o·cin + c)·points + p]` → `[points][panels][cin][MR]`.
pub(super) fn pack(u: &[f32], cout: usize, cin: usize, points: usize) -> Vec<f32> {
    let panels = cout.div_ceil(MR);
    let mut up = vec![0.0f32; points * panels * cin * MR];
    for o in 0..cout {
        let (t, m) = (o / MR, o % MR);
        for c in 0..cin {
            for p in 0..points {
                up[((p * panels + t) * cin + c) * MR + m] = u[(o * cin + c) * points + p];
            }
        }
    }
    up
}

/// `m[p][o][0..ts] = Σ_c u[p][o][c] · v[p][c][0..ts]` for all `points` and cout rows
/// (`ts` a multiple of 8).
#[allow(clippy::too_many_arguments)]
pub(super) fn block(
    points: usize,
    up: &[f32],
    cin: usize,
    cout: usize,
    panels: usize,
    v: &[f32],
    m: &mut [f32],
    ts: usize,
    avx: bool,
) {
    assert!(ts.is_multiple_of(8) && cin > 0);
    let wide = avx && super::super::simd::avx512();
    let (usz, vsz, msz) = (panels * cin * MR, cin * ts, panels * MR * ts);
    assert!(up.len() >= points * usz && v.len() >= points * vsz && m.len() >= points * msz);
    for p in 0..points {
        let (u, v, m) = (&up[p * usz..], &v[p * vsz..], &mut m[p * msz..]);
        for t in 0..panels {
            let u = &u[t * cin * MR..(t + 1) * cin * MR];
            let rows = MR.min(cout - t * MR);
            // A panel of ≤ 2 rows (the last one of a cout of 6k + 1 or 6k + 2, e.g. 32) takes
            // 32 tiles per micro-tile: with 16, its 2–4 accumulator chains leave the FMA pipes
            // waiting on the FMA latency (5 cycles on Zen 1) instead of ≥ 6 chains.
            let step = match (wide, avx && rows <= 2) {
                // 512-bit: 2 vectors of 16 tiles per row (12 chains at 6 rows), 4 at ≤ 2 rows
                (true, true) => 4 * 16,
                (true, false) => 2 * 16,
                (false, true) => 2 * NR,
                (false, false) => NR,
            };
            for t0 in (0..ts).step_by(step) {
                let nr = step.min(ts - t0);
                let m = &mut m[t * MR * ts + t0..];
                #[cfg(target_arch = "x86_64")]
                if wide && nr >= 16 {
                    // SAFETY: AVX-512F, AVX2 and FMA present; the same bounds as below, the
                    // 512-bit kernel covering tiles t0 .. t0 + 16·(nr / 16) and the 256-bit one
                    // the 8 after them when nr % 16 = 8.
                    unsafe {
                        let v = &v[t0..];
                        tile_avx512_rows(rows, nr / 16, u, v, ts, cin, m);
                        if nr % 16 == 8 {
                            let (v, m) = (&v[nr - 8..], &mut m[nr - 8..]);
                            tile_avx2_rows(rows, u, v, ts, cin, m);
                        }
                    }
                    continue;
                }
                #[cfg(target_arch = "x86_64")]
                if avx {
                    // SAFETY: AVX2+FMA present. Reads u[..cin·MR] and v[t0 + c·ts + (0..nr)] for
                    // c < cin (t0 + nr ≤ ts, the kernel's 8·NVEC = nr), writes
                    // m[i·ts + (0..nr)] for i < rows ≤ MR (this panel's rows): all inside the
                    // slices asserted above.
                    unsafe {
                        let v = &v[t0..];
                        match (rows, nr) {
                            (6, 16) => tile_avx2::<6, 2>(u, v, ts, cin, m),
                            (6, _) => tile_avx2::<6, 1>(u, v, ts, cin, m),
                            (5, 16) => tile_avx2::<5, 2>(u, v, ts, cin, m),
                            (5, _) => tile_avx2::<5, 1>(u, v, ts, cin, m),
                            (4, 16) => tile_avx2::<4, 2>(u, v, ts, cin, m),
                            (4, _) => tile_avx2::<4, 1>(u, v, ts, cin, m),
                            (3, 16) => tile_avx2::<3, 2>(u, v, ts, cin, m),
                            (3, _) => tile_avx2::<3, 1>(u, v, ts, cin, m),
                            (2, 32) => tile_avx2::<2, 4>(u, v, ts, cin, m),
                            (2, 24) => tile_avx2::<2, 3>(u, v, ts, cin, m),
                            (2, 16) => tile_avx2::<2, 2>(u, v, ts, cin, m),
                            (2, _) => tile_avx2::<2, 1>(u, v, ts, cin, m),
                            (_, 32) => tile_avx2::<1, 4>(u, v, ts, cin, m),
                            (_, 24) => tile_avx2::<1, 3>(u, v, ts, cin, m),
                            (_, 16) => tile_avx2::<1, 2>(u, v, ts, cin, m),
                            (_, _) => tile_avx2::<1, 1>(u, v, ts, cin, m),
                        }
                    }
                    continue;
                }
                let v = &v[t0..];
                match rows {
                    6 => tile_portable::<6>(u, v, ts, cin, m, nr),
                    5 => tile_portable::<5>(u, v, ts, cin, m, nr),
                    4 => tile_portable::<4>(u, v, ts, cin, m, nr),
                    3 => tile_portable::<3>(u, v, ts, cin, m, nr),
                    2 => tile_portable::<2>(u, v, ts, cin, m, nr),
                    _ => tile_portable::<1>(u, v, ts, cin, m, nr),
                }
            }
        }
    }
}

/// The 256-bit kernel for `rows` rows and 8 tiles.
///
/// # Safety
/// As [`tile_avx2`].
#[cfg(target_arch = "x86_64")]
unsafe fn tile_avx2_rows(rows: usize, u: &[f32], v: &[f32], ts: usize, cin: usize, m: &mut [f32]) {
    match rows {
        6 => tile_avx2::<6, 1>(u, v, ts, cin, m),
        5 => tile_avx2::<5, 1>(u, v, ts, cin, m),
        4 => tile_avx2::<4, 1>(u, v, ts, cin, m),
        3 => tile_avx2::<3, 1>(u, v, ts, cin, m),
        2 => tile_avx2::<2, 1>(u, v, ts, cin, m),
        _ => tile_avx2::<1, 1>(u, v, ts, cin, m),
    }
}

/// The 512-bit kernel for `rows` rows and `nz` (1–4) vectors of 16 tiles.
///
/// # Safety
/// As [`tile_avx512`].
#[cfg(target_arch = "x86_64")]
unsafe fn tile_avx512_rows(
    rows: usize,
    nz: usize,
    u: &[f32],
    v: &[f32],
    ts: usize,
    cin: usize,
    m: &mut [f32],
) {
    macro_rules! by_rows {
        ($nz:literal) => {
            match rows {
                6 => tile_avx512::<6, $nz>(u, v, ts, cin, m),
                5 => tile_avx512::<5, $nz>(u, v, ts, cin, m),
                4 => tile_avx512::<4, $nz>(u, v, ts, cin, m),
                3 => tile_avx512::<3, $nz>(u, v, ts, cin, m),
                2 => tile_avx512::<2, $nz>(u, v, ts, cin, m),
                _ => tile_avx512::<1, $nz>(u, v, ts, cin, m),
            }
        };
    }
    match nz {
        1 => by_rows!(1),
        2 => by_rows!(2),
        3 => by_rows!(3),
        _ => by_rows!(4),
    }
}

/// [`tile_avx2`] with 512-bit vectors: `NZ` vectors of 16 tiles.
///
/// # Safety
/// AVX-512F present; reads u[..cin·MR] and v[c·ts + (0..16·NZ)] for c < cin, writes
/// m[i·ts + (0..16·NZ)] for i < ROWS.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn tile_avx512<const ROWS: usize, const NZ: usize>(
    u: &[f32],
    v: &[f32],
    ts: usize,
    cin: usize,
    m: &mut [f32],
) {
    use std::arch::x86_64::*;
    let (up, vp, mp) = (u.as_ptr(), v.as_ptr(), m.as_mut_ptr());
    let mut acc = [[_mm512_setzero_ps(); NZ]; ROWS];
    for c in 0..cin {
        let mut x = [_mm512_setzero_ps(); NZ];
        for (k, xk) in x.iter_mut().enumerate() {
            *xk = _mm512_loadu_ps(vp.add(c * ts + 16 * k));
        }
        for (i, ai) in acc.iter_mut().enumerate() {
            let w = _mm512_set1_ps(*up.add(c * MR + i));
            for (a, &xk) in ai.iter_mut().zip(&x) {
                *a = _mm512_fmadd_ps(w, xk, *a);
            }
        }
    }
    for (i, ai) in acc.iter().enumerate() {
        for (k, a) in ai.iter().enumerate() {
            _mm512_storeu_ps(mp.add(i * ts + 16 * k), *a);
        }
    }
}

/// The portable ROWS × nr tile (no AVX2, or forced; what aarch64 runs), 8 tiles at a time:
/// ROWS × 8 sums (12 SSE2 registers at 6 rows; NEON has 32) over `[f32; 8]` lanes that LLVM
/// vectorises, each over the input channels in order. Separate multiply and add (`mul_add`
/// is a libm call on x86 without FMA). All 16 tiles' 6 rows at once (24 SSE2 registers'
/// worth) with the row count a run-time bound took 1.6–2.2× as long (`winograd` bench).
fn tile_portable<const ROWS: usize>(
    u: &[f32],
    v: &[f32],
    ts: usize,
    cin: usize,
    m: &mut [f32],
    nr: usize,
) {
    for l0 in (0..nr).step_by(8) {
        let mut acc = [[0.0f32; 8]; ROWS];
        for (c, uc) in u.chunks_exact(MR).take(cin).enumerate() {
            let vc = &v[c * ts + l0..c * ts + l0 + 8];
            for (a, &w) in acc.iter_mut().zip(uc) {
                for l in 0..8 {
                    a[l] += w * vc[l];
                }
            }
        }
        for (i, a) in acc.iter().enumerate() {
            m[i * ts + l0..i * ts + l0 + 8].copy_from_slice(a);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2<const ROWS: usize, const NVEC: usize>(
    u: &[f32],
    v: &[f32],
    ts: usize,
    cin: usize,
    m: &mut [f32],
) {
    use std::arch::x86_64::*;
    let (up, vp, mp) = (u.as_ptr(), v.as_ptr(), m.as_mut_ptr());
    let mut acc = [[_mm256_setzero_ps(); NVEC]; ROWS];
    for c in 0..cin {
        let mut x = [_mm256_setzero_ps(); NVEC];
        for (k, xk) in x.iter_mut().enumerate() {
            *xk = _mm256_loadu_ps(vp.add(c * ts + 8 * k));
        }
        for (i, ai) in acc.iter_mut().enumerate() {
            let w = _mm256_broadcast_ss(&*up.add(c * MR + i));
            for (a, &xk) in ai.iter_mut().zip(&x) {
                *a = _mm256_fmadd_ps(w, xk, *a);
            }
        }
    }
    for (i, ai) in acc.iter().enumerate() {
        for (k, a) in ai.iter().enumerate() {
            _mm256_storeu_ps(mp.add(i * ts + 8 * k), *a);
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// The 512-bit kernel gives the 256-bit kernel's bits, for every row count and width.
    #[test]
    fn wide_kernel_matches_the_avx2_kernel_bit_for_bit() {
        if !(super::super::super::simd::avx2_fma()
            && std::arch::is_x86_feature_detected!("avx512f"))
        {
            return;
        }
        let (cin, ts) = (37, 64);
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        };
        let u: Vec<f32> = (0..cin * MR).map(|_| rnd()).collect();
        let v: Vec<f32> = (0..cin * ts).map(|_| rnd()).collect();
        for rows in 1..=MR {
            for nz in 1..=4 {
                let mut wide = vec![f32::NAN; MR * ts];
                let mut narrow = vec![f32::NAN; MR * ts];
                // SAFETY: AVX-512F, AVX2 and FMA checked above; 16·nz ≤ ts tiles, rows ≤ MR.
                unsafe {
                    tile_avx512_rows(rows, nz, &u, &v, ts, cin, &mut wide);
                    for k in 0..2 * nz {
                        tile_avx2_rows(rows, &u, &v[8 * k..], ts, cin, &mut narrow[8 * k..]);
                    }
                }
                let bits = |m: &[f32]| -> Vec<u32> {
                    (0..rows)
                        .flat_map(|i| m[i * ts..i * ts + 16 * nz].iter().map(|x| x.to_bits()))
                        .collect()
                };
                assert_eq!(bits(&wide), bits(&narrow), "rows {rows}, {nz} vectors");
            }
        }
    }
}
