//! `ConcatCostVolume` (spec §6.2): `out[:, :C, d] = Left` (zeroed for x < d if `mask_left`),
//! `out[:, C:, d, y, x] = Right[..., x − d]` for x ≥ d, else 0. Pure data movement: bit-exact.
//!
//! Work items are output planes (n, channel, d), each written once, front to back, with row
//! `copy_from_slice`/`fill` (memcpy/memset speed); the inputs (a few MB) stay in cache while the
//! volume streams out, so this runs at the machine's write bandwidth.

use super::pool;
use super::Threads;

/// `shape` = [N,C,H,W] of `l` and `r`; `out` [N,2C,D,H,W].
pub fn run(
    shape: &[usize],
    l: &[f32],
    r: &[f32],
    dmax: usize,
    mask_left: bool,
    out: &mut [f32],
    threads: Threads,
) {
    let (c, h, w) = (shape[1], shape[2], shape[3]);
    let hw = h * w;
    pool::for_each_chunk(
        threads,
        out,
        hw,
        || (),
        |_, plane, o| {
            let d = plane % dmax;
            let ch = plane / dmax; // n·2C + channel
            let (ni, cc) = (ch / (2 * c), ch % (2 * c));
            let right = cc >= c;
            let src = (ni * c + cc % c) * hw;
            let s = if right {
                &r[src..src + hw]
            } else {
                &l[src..src + hw]
            };
            let z = d.min(w); // columns x < d
            if !right && !mask_left {
                o.copy_from_slice(s);
                return;
            }
            for y in 0..h {
                let (orow, srow) = (&mut o[y * w..y * w + w], &s[y * w..y * w + w]);
                orow[..z].fill(0.0);
                if right {
                    orow[z..].copy_from_slice(&srow[..w - z]);
                } else {
                    orow[z..].copy_from_slice(&srow[z..]);
                }
            }
        },
    );
}
