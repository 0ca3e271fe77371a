//! The operand layouts of the per-tap GEMMs, and the geometry they share.
//!
//! - Gaussians `[H][k²][wk]`: the k² rows of one image row in one span (as `[k²][H][W]` planes
//!   32 KB apart, a block's rows shared their L1 sets and evicted each other);
//! - X of one disparity slice `[H][Cin][xs]`, each row zero-padded by `padh` on both sides and
//!   out to `wk`, so tap (oy, ox) of pixels `x0 + i` of row y reads
//!   `[(y + oy)·Cin + c][padh + ox + x0 + i]` with no bounds logic; rows y + oy outside the
//!   image contribute nothing and are skipped;
//! - W `[k (kernel row)][ceil(Cout/MR) panels][k (tap in the row)][Cin][MR]`, zero rows past
//!   Cout: the weights of one panel and one kernel row are one contiguous slice, MR floats per
//!   (tap, channel) broadcast one by one.
//!
//! `wk` is W rounded up to the micro-tile width, so a tile's full-width loads stay inside the
//! row even where the block ends mid-tile (those lanes are computed and never stored).

use super::super::distance::tap_offset;
use super::super::pool;
use super::super::Threads;
use super::gemm::{MR, NR};

pub(super) struct Geo {
    pub cin: usize,
    pub h: usize,
    pub w: usize,
    pub k: usize,
    pub dil: usize,
    /// the largest |ox| of a tap
    pub padh: usize,
    /// W rounded up to [`NR`]
    pub wk: usize,
    /// padded row length, `wk + 2·padh`
    pub xs: usize,
}

impl Geo {
    pub(super) fn new(cin: usize, h: usize, w: usize, k: usize, dil: usize) -> Self {
        let padh = (0..k)
            .map(|kx| tap_offset(kx, k, dil).1.unsigned_abs())
            .max()
            .unwrap_or(0);
        let wk = w.div_ceil(NR) * NR;
        Geo {
            cin,
            h,
            w,
            k,
            dil,
            padh,
            wk,
            xs: wk + 2 * padh,
        }
    }

    /// Length of the padded X rows of one slice.
    pub(super) fn padded_len(&self) -> usize {
        self.h * self.cin * self.xs
    }

    /// `W` [Cout, Cin, k, k] → `[ky][panel][kx][c][MR]`.
    pub(super) fn pack_weights(&self, wt: &[f32], cout: usize) -> Vec<f32> {
        let (k, cin) = (self.k, self.cin);
        let panels = cout.div_ceil(MR);
        let mut wp = vec![0.0f32; k * panels * k * cin * MR];
        for o in 0..cout {
            let (t, m) = (o / MR, o % MR);
            for c in 0..cin {
                for ky in 0..k {
                    for kx in 0..k {
                        let dst = (((ky * panels + t) * k + kx) * cin + c) * MR + m;
                        wp[dst] = wt[((o * cin + c) * k + ky) * k + kx];
                    }
                }
            }
        }
        wp
    }

    /// `planes` [k²][H][W] → `kern` [H][k²][wk] (the lanes past W are left as they are).
    pub(super) fn gaussian_rows(&self, planes: &[f32], kern: &mut [f32], threads: Threads) {
        let (h, w, wk, kk) = (self.h, self.w, self.wk, self.k * self.k);
        let hw = h * w;
        assert!(planes.len() == kk * hw && kern.len() == h * kk * wk);
        pool::for_each_chunk(
            threads,
            kern,
            kk * wk,
            || (),
            |_, y, rows| {
                for (j, row) in rows.chunks_exact_mut(wk).enumerate() {
                    row[..w].copy_from_slice(&planes[j * hw + y * w..j * hw + y * w + w]);
                }
            },
        );
    }

    /// Slice `di` of one batch item `x` [Cin, D, H, W] → `xp` [H][Cin][xs] at columns
    /// `padh..padh + W`; the padding columns are never written (zero from the allocation).
    pub(super) fn padded_rows(
        &self,
        x: &[f32],
        dd: usize,
        di: usize,
        xp: &mut [f32],
        threads: Threads,
    ) {
        let (h, w, cin, xs, padh) = (self.h, self.w, self.cin, self.xs, self.padh);
        assert!(x.len() == cin * dd * h * w && di < dd && xp.len() == self.padded_len());
        pool::for_each_chunk(
            threads,
            xp,
            cin * xs,
            || (),
            |_, y, rows| {
                for (c, row) in rows.chunks_exact_mut(xs).enumerate() {
                    let src = ((c * dd + di) * h + y) * w;
                    row[padh..padh + w].copy_from_slice(&x[src..src + w]);
                }
            },
        );
    }
}
