//! The unfold (im2col) window convention shared by PAC, DFN and SABF (`spec/ops.md` §0.1):
//! tap `j = ky·k + kx`; for output pixel (y, x) it samples
//! `(y + (ky − r)·dil, x + (kx − r)·dil)` with `r = (k − 1)/2`; outside the image the sample is 0.

/// Signed offsets of the taps of one axis: `(t − r)·dil` for `t` in `0..k`.
pub(crate) fn tap_offsets(k: usize, dil: usize) -> Vec<isize> {
    let r = (k as isize - 1) / 2;
    (0..k as isize).map(|t| (t - r) * dil as isize).collect()
}

/// `p + off` if it lies in `0..len`.
#[inline]
pub(crate) fn inside(p: usize, off: isize, len: usize) -> Option<usize> {
    let q = p as isize + off;
    (q >= 0 && (q as usize) < len).then_some(q as usize)
}

/// `Σ_f (g[f, tap] − g[f, centre])²` for every tap of pixel (y, x) of batch item `ni` of a guide
/// `g` [N,F,H,W] (`hw` = (H, W)), in tap order `ky·k + kx`, summed in f order; a tap outside the
/// image reads 0 (the zero-padded guide of PAC and SABF).
pub(crate) fn tap_sq_distances(
    g: &[f32],
    f: usize,
    (h, w): (usize, usize),
    ni: usize,
    (y, x): (usize, usize),
    offs: &[isize],
) -> Vec<f32> {
    let mut d = Vec::with_capacity(offs.len() * offs.len());
    for &oy in offs {
        for &ox in offs {
            let pos = inside(y, oy, h).zip(inside(x, ox, w));
            let mut s = 0.0f32;
            for fi in 0..f {
                let base = (ni * f + fi) * h * w;
                let centre = g[base + y * w + x];
                let gj = pos.map_or(0.0, |(yy, xc)| g[base + yy * w + xc]);
                s += (gj - centre) * (gj - centre);
            }
            d.push(s);
        }
    }
    d
}
