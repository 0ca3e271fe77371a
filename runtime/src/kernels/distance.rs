//! Squared feature distances between each pixel and the taps of its window: one tap over the
//! whole image ([`tap_sq_distance`], PAC) or every tap for one image row
//! ([`window_sq_distances`], SABF).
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
    for y in 0..h {
        let row = &mut s[y * w..y * w + w];
        row.fill(0.0);
        for fi in 0..f {
            let plane = &g[fi * hw..fi * hw + hw];
            add_sq_differences(row, [plane], h, w, y, oy, ox);
        }
    }
}

/// The squared distances of every tap of the k×k window (dilation `dil`) for the pixels of
/// row y: `s[j·W + x]` for tap j, each summed over f in order exactly as [`tap_sq_distance`].
/// The taps are the inner loop, so each channel's rows y + oy are read once for all k² taps
/// while they are in L1 (tap by tap over whole planes, every row of the F channels, H·W
/// apart, went through the caches k²·2 times), four channels per pass over the k² rows of
/// `s` (SABF with a 64-channel embedding on 64 planes at 64×128, one thread: 3.52–3.57 →
/// 2.89–3.00 ms).
pub(crate) fn window_sq_distances(
    g: &[f32],
    f: usize,
    (h, w): (usize, usize),
    (k, dil): (usize, usize),
    y: usize,
    s: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if super::simd::avx2_fma() {
        // SAFETY: AVX2 is present.
        unsafe { window_avx2(g, f, (h, w), (k, dil), y, s) };
        return;
    }
    window(g, f, (h, w), (k, dil), y, s);
}

/// [`window`] compiled for AVX2, as [`sq_distance_avx2`].
///
/// # Safety
/// AVX2 present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn window_avx2(
    g: &[f32],
    f: usize,
    hw: (usize, usize),
    kd: (usize, usize),
    y: usize,
    s: &mut [f32],
) {
    window(g, f, hw, kd, y, s);
}

#[inline(always)]
fn window(
    g: &[f32],
    f: usize,
    (h, w): (usize, usize),
    (k, dil): (usize, usize),
    y: usize,
    s: &mut [f32],
) {
    let hw = h * w;
    let s = &mut s[..k * k * w];
    s.fill(0.0);
    // four channels per pass over the k² rows: each sum is still taken in f order, and the
    // rows of `s` are loaded and stored a quarter as often
    let mut fi = 0;
    while fi + 4 <= f {
        let planes: [&[f32]; 4] = std::array::from_fn(|q| &g[(fi + q) * hw..(fi + q + 1) * hw]);
        for (j, row) in s.chunks_exact_mut(w).enumerate() {
            let (oy, ox) = tap_offset(j, k, dil);
            add_sq_differences(row, planes, h, w, y, oy, ox);
        }
        fi += 4;
    }
    for fi in fi..f {
        let plane = &g[fi * hw..fi * hw + hw];
        for (j, row) in s.chunks_exact_mut(w).enumerate() {
            let (oy, ox) = tap_offset(j, k, dil);
            add_sq_differences(row, [plane], h, w, y, oy, ox);
        }
    }
}

/// `row[x] += (t − c)²` for row y of each of the N channel `planes` [H,W] in turn (each
/// element's N terms added one after the other, in channel order): c the channel's value at
/// (y, x), t at (y + oy, x + ox), 0 outside the image.
#[inline(always)]
fn add_sq_differences<const N: usize>(
    row: &mut [f32],
    planes: [&[f32]; N],
    h: usize,
    w: usize,
    y: usize,
    oy: isize,
    ox: isize,
) {
    // Columns whose tap x + ox is inside: [xa, xb).
    let xa = (-ox).clamp(0, w as isize) as usize;
    let xb = (w as isize - ox).clamp(xa as isize, w as isize) as usize;
    let row = &mut row[..w];
    let c: [&[f32]; N] = planes.map(|p| &p[y * w..y * w + w]);
    let yy = y as isize + oy;
    // where the tap is outside the image it is 0
    let outside = |row: &mut [f32], range: std::ops::Range<usize>| {
        for x in range {
            let mut r = row[x];
            for cq in &c {
                r += (0.0 - cq[x]) * (0.0 - cq[x]);
            }
            row[x] = r;
        }
    };
    if yy >= 0 && (yy as usize) < h {
        outside(row, 0..xa);
        if xa < xb {
            // xa + ox ≥ 0 and xb + ox ≤ w by the clamps above.
            let ta = yy as usize * w + (xa as isize + ox) as usize;
            let ts: [&[f32]; N] = planes.map(|p| &p[ta..ta + xb - xa]);
            let cs: [&[f32]; N] = c.map(|c| &c[xa..xb]);
            for (i, r) in row[xa..xb].iter_mut().enumerate() {
                let mut v = *r;
                for q in 0..N {
                    let d = ts[q][i] - cs[q][i];
                    v += d * d;
                }
                *r = v;
            }
        }
        outside(row, xb..w);
    } else {
        outside(row, 0..w);
    }
}

/// The (oy, ox) offset of tap j of a k×k window with dilation `dil` (spec §0.1).
pub(crate) fn tap_offset(j: usize, k: usize, dil: usize) -> (isize, isize) {
    let r = (k as isize - 1) / 2;
    let (ky, kx) = ((j / k) as isize, (j % k) as isize);
    ((ky - r) * dil as isize, (kx - r) * dil as isize)
}
