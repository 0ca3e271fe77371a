//! LGA's portable chunks (no AVX2, or forced; what aarch64 runs): 8 pixels per chunk over
//! `[f32; 8]` lanes that LLVM turns into SSE2 or NEON vectors.

use super::{FRow, Geometry, TapRows, DGROUP, TAP_STRIDE};

/// [`chunks_lanes`] for all disparities of `outs`: a full group at once, a partial one by one.
#[allow(clippy::too_many_arguments)]
pub(super) fn chunks_portable<const S: usize>(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    lo: usize,
    hi: usize,
    x0: usize,
    outs: &mut [&mut [f32]],
) -> usize {
    if outs.len() == DGROUP {
        return chunks_lanes::<DGROUP, S>(g, x, f, d0, y, lo, hi, x0, outs);
    }
    let mut end = lo;
    for (i, o) in outs.iter_mut().enumerate() {
        end = chunks_lanes::<1, S>(g, x, f, d0 + i, y, lo, hi, x0, std::slice::from_mut(o));
    }
    end
}

/// The portable path's chunks of 8 pixels in `[lo, hi)` for the `G` disparities `d0 ..`, as
/// [`chunks_avx2`] walks them, over `[f32; 8]` lanes that LLVM turns into SSE2 or NEON vectors:
/// each filter load feeds the G disparities, a separate multiply and add per tap in the reference
/// order, so the results are bit-identical to [`element`](super::element). Returns the first pixel
/// not done.
#[allow(clippy::too_many_arguments)]
fn chunks_lanes<const G: usize, const S: usize>(
    g: &Geometry,
    x: &[f32],
    f: &FRow,
    d0: usize,
    y: usize,
    lo: usize,
    hi: usize,
    x0: usize,
    outs: &mut [&mut [f32]],
) -> usize {
    let (w, r) = (g.w, g.r);
    assert!(2 * r + 1 == S && S <= 5 && f.x0 == x0 && lo >= r && lo >= x0 && hi + r <= w);
    assert!(outs.len() == G && d0 + G <= g.d);
    let n8 = (hi - lo) / 8;
    let last = !(hi - lo).is_multiple_of(8) && n8 > 0;
    let TapRows { off, step, .. } = TapRows::<G>::new(g, S, d0, y);
    for c in 0..n8 + last as usize {
        let xi = if c < n8 { lo + 8 * c } else { hi - 8 };
        let mut acc = [[0.0f32; 8]; G];
        for t in 0..3 * S {
            let fb = t * S * TAP_STRIDE + xi - x0;
            for dx in 0..S {
                let fv = &f.buf[fb + dx * TAP_STRIDE..][..8];
                for (i, a) in acc.iter_mut().enumerate() {
                    let q = off[t][i] + xi + dx * step[t][i];
                    let v = &x[q..q + 8];
                    for l in 0..8 {
                        a[l] += v[l] * fv[l];
                    }
                }
            }
        }
        for (o, a) in outs.iter_mut().zip(&acc) {
            o[xi - x0..xi - x0 + 8].copy_from_slice(a);
        }
    }
    if n8 > 0 {
        hi
    } else {
        lo
    }
}
