//! Squared feature distances between each pixel and one tap of its window (PAC, SABF).
//!
//! `s[y,x] = Σ_f (g[f, y+oy, x+ox] − g[f, y, x])²` with the tap value 0 outside the image (the
//! reference zero-pads the guide/embedding too). The sum runs over f in order for every pixel,
//! exactly as the reference, so the Gaussians built from it are bit-identical; the loops over x
//! are plain slice loops the compiler vectorises (no FMA contraction in Rust).

/// `g` [F,H,W]; writes `s` [H,W] for the tap at offset (oy, ox).
pub(crate) fn tap_sq_distance(
    g: &[f32],
    f: usize,
    h: usize,
    w: usize,
    oy: isize,
    ox: isize,
    s: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if super::simd::avx2_fma() {
        // SAFETY: AVX2 is present.
        unsafe { sq_distance_avx2(g, f, h, w, oy, ox, s) };
        return;
    }
    sq_distance(g, f, h, w, oy, ox, s);
}

/// [`sq_distance`] compiled for AVX2, whose loops the compiler then vectorises 8 wide (the same
/// operations in the same order: AVX2 is enabled without FMA, and Rust never contracts).
///
/// # Safety
/// AVX2 present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sq_distance_avx2(
    g: &[f32],
    f: usize,
    h: usize,
    w: usize,
    oy: isize,
    ox: isize,
    s: &mut [f32],
) {
    sq_distance(g, f, h, w, oy, ox, s);
}

#[inline(always)]
fn sq_distance(g: &[f32], f: usize, h: usize, w: usize, oy: isize, ox: isize, s: &mut [f32]) {
    let hw = h * w;
    // Columns whose tap x + ox is inside: [xa, xb).
    let xa = (-ox).clamp(0, w as isize) as usize;
    let xb = (w as isize - ox).clamp(xa as isize, w as isize) as usize;
    for y in 0..h {
        let row = &mut s[y * w..y * w + w];
        row.fill(0.0);
        let yy = y as isize + oy;
        let inside_row = yy >= 0 && (yy as usize) < h;
        for fi in 0..f {
            let c = &g[fi * hw + y * w..fi * hw + y * w + w];
            if inside_row {
                let t = &g[fi * hw + yy as usize * w..fi * hw + yy as usize * w + w];
                for x in 0..xa {
                    row[x] += (0.0 - c[x]) * (0.0 - c[x]);
                }
                if xa < xb {
                    // xa + ox ≥ 0 and xb + ox ≤ w by the clamps above.
                    let ts = &t[(xa as isize + ox) as usize..(xb as isize + ox) as usize];
                    for ((r, &cv), &tv) in row[xa..xb].iter_mut().zip(&c[xa..xb]).zip(ts) {
                        *r += (tv - cv) * (tv - cv);
                    }
                }
                for x in xb..w {
                    row[x] += (0.0 - c[x]) * (0.0 - c[x]);
                }
            } else {
                for (r, &cv) in row.iter_mut().zip(c) {
                    *r += (0.0 - cv) * (0.0 - cv);
                }
            }
        }
    }
}

/// The (oy, ox) offset of tap j of a k×k window with dilation `dil` (spec §0.1).
pub(crate) fn tap_offset(j: usize, k: usize, dil: usize) -> (isize, isize) {
    let r = (k as isize - 1) / 2;
    let (ky, kx) = ((j / k) as isize, (j % k) as isize);
    ((ky - r) * dil as isize, (kx - r) * dil as isize)
}
