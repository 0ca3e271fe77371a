//! The 2-D maps of Winograd F(2×2, 3×3) that differ from the 3-D ones (see `transform.rs` for
//! the 1-D formulas): the weight transform `G g Gᵀ` and the y step of the output transform. The
//! input transform reuses `transform::input_z` (`Bᵀ` across four rows, fused with the gather;
//! here the rows are along y) and `transform::input_x`; the output's x step is
//! `transform::output_x`.

/// `U = G g Gᵀ` for one 3×3 filter `g` (`[ky][kx]`, ONNX order), in f64 and rounded once;
/// point `p = py·4 + px`.
pub(super) fn weight_tile(g: &[f32]) -> [f32; 16] {
    const G: [[f64; 3]; 4] = [
        [1.0, 0.0, 0.0],
        [0.5, 0.5, 0.5],
        [0.5, -0.5, 0.5],
        [0.0, 0.0, 1.0],
    ];
    let mut u = [0.0f32; 16];
    for (p, up) in u.iter_mut().enumerate() {
        let (a, e) = (p / 4, p % 4);
        let mut s = 0.0f64;
        for (j, gj) in G[a].iter().enumerate() {
            for (k, gk) in G[e].iter().enumerate() {
                s += gj * gk * f64::from(g[j * 3 + k]);
            }
        }
        *up = s as f32;
    }
    u
}

/// The y step of the output transform for one (output channel, tile row): `m` holds the 16
/// product rows (point `p` at `p·pstride`, `lp` long); `q` gets the 8 rows `oy·4 + px`.
#[inline(always)]
fn output_y_generic(m: &[f32], pstride: usize, lp: usize, q: &mut [f32]) {
    let row = |p: usize| &m[p * pstride..p * pstride + lp];
    let (q0, q1) = q.split_at_mut(4 * lp);
    for px in 0..4 {
        let (a0, a1, a2, a3) = (row(px), row(4 + px), row(8 + px), row(12 + px));
        let (q0, q1) = (&mut q0[px * lp..][..lp], &mut q1[px * lp..][..lp]);
        for k in 0..lp {
            q0[k] = a0[k] + a1[k] + a2[k];
            q1[k] = a1[k] - a2[k] - a3[k];
        }
    }
}

#[inline]
pub(super) fn output_y(m: &[f32], pstride: usize, lp: usize, q: &mut [f32], avx: bool) {
    assert!(m.len() >= 15 * pstride + lp && q.len() >= 8 * lp);
    #[cfg(target_arch = "x86_64")]
    if avx {
        // SAFETY: AVX2+FMA were detected by the caller; the body is safe code.
        unsafe { output_y_avx2(m, pstride, lp, q) };
        return;
    }
    output_y_generic(m, pstride, lp, q);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn output_y_avx2(m: &[f32], pstride: usize, lp: usize, q: &mut [f32]) {
    output_y_generic(m, pstride, lp, q);
}
