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
