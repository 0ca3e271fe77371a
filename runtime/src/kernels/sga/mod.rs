//! `SemiGlobalAggregation` (spec §1): four directional recurrences combined by a running max.
//!
//! **Order of operations.** Every output element is computed exactly as the reference kernel
//! does it: `t = c·w0; t += A[d]·w1; t += A[d−1]·w2; t += A[d+1]·w3; t += M·w4` with
//! separate multiplies and adds (no FMA), the max term `M` with the reference's NaN rule, and
//! the combine `out = down; out = where(out < up, up, out); … right; … left` with a strict `<`.
//! The result is bit-identical to `dafc_ops` (the tests compare with `==` on the bits).
//!
//! **One algorithm, two kinds of lanes.** [`blocked`] vectorises every scan over 8 independent
//! scan lines and keeps a slice's `down` scan in one of two [`Plan`]s. It is written once over
//! 8 lanes: an AVX2 register on x86-64 CPUs with AVX2 and FMA (detected at run time), and
//! `[f32; 8]` elsewhere (x86 without AVX2, aarch64, or forced: two SSE2 or NEON registers).
//! The portable lanes replaced a row-at-a-time path that took 1.2–2.2× as long (see
//! `runtime/SPEED.md`).
//!
//! **Threads.** Work items are the N·C slices (independent scan lines grouped by slice).

mod blocked;

use super::cache;
use super::pool;
use super::simd;
use super::Threads;

/// Where the blocked path keeps the `down` scan until the combine (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// [`Plan::Stored`] while every working thread's packed slice and down scan fit in half
    /// the last-level cache together, else [`Plan::Recomputed`].
    Auto,
    /// The down scan and the packed input rows of the whole slice, each in a buffer as large
    /// as the slice.
    Stored,
    /// Only every band's last down row, each band's down rows recomputed from the one above.
    Recomputed,
}

/// `shape` = [N,C,D,H,W] of `x` and `out`; `g` = down, up, right, left, each [N,C,5,H,W].
pub fn run(shape: &[usize], x: &[f32], g: [&[f32]; 4], out: &mut [f32], threads: Threads) {
    run_planned(shape, x, g, out, threads, Plan::Auto);
}

/// [`run`] with the [`Plan`] chosen by the caller.
pub fn run_planned(
    shape: &[usize],
    x: &[f32],
    g: [&[f32]; 4],
    out: &mut [f32],
    threads: Threads,
    plan: Plan,
) {
    let (d, h, w) = (shape[2], shape[3], shape[4]);
    let vol = d * h * w;
    let plane = 5 * h * w;
    let avx = simd::avx2_fma();
    let stored = match plan {
        Plan::Stored => true,
        Plan::Recomputed => false,
        Plan::Auto => {
            // Measured on Zen 1 (8 MB L3, 2 threads): recomputing costs a third vertical scan,
            // 9–15% on slices whose working sets fit ([1,32,48,64,128]: 1.5 MB slices), and
            // saves 5% on GANet-deep's 4.4 MB slices and 12% on 13.8 MB ones (KITTI size),
            // where the stored scan and the slice's second read spill to DRAM. On an
            // AVX-512 Xeon VM (its L3 shown as 480 MB, believed as 32 MB: `cache`) stored
            // was 3% faster on GANet-deep's slices and recomputed ~8% on KITTI-size ones; on a
            // Zen 3 VM (32 MB L3) recomputed was 9% faster on GANet-deep's slices at 2 threads
            // (17.6 MB of working sets; calls interleaved, median of 20 pairs, twice) and 2%
            // at 1 thread; since the stored plan reads `x` once, recomputing is level with it
            // there (0.98–1.00, three times 20–24 pairs), 1.15× as long at 1 thread, and
            // the smaller working set. A VM's L3 is shared with its neighbours and with the
            // rest of the slice's traffic (the other slices' `x` and `out` stream through it),
            // so the working sets must fit in half of it.
            let working = pool::count(threads).min(shape[0] * shape[1]).max(1);
            working * 2 * vol * 4 <= cache::last_level_bytes() / 2
        }
    };
    pool::for_each_chunk(
        threads,
        out,
        vol,
        || Box::new(blocked::Lease::new(d, h, w, stored)),
        |b, i, o| {
            let gs = g.map(|gk| &gk[i * plane..(i + 1) * plane]);
            let xs = &x[i * vol..(i + 1) * vol];
            #[cfg(target_arch = "x86_64")]
            if avx {
                // SAFETY: AVX2 and FMA were detected.
                return unsafe { blocked::slice_avx2(xs, gs, h, b.bufs(), o) };
            }
            blocked::slice_portable(xs, gs, h, b.bufs(), o)
        },
    );
}

/// `where(o < a, a, o)`: the reference's strict-`<` combine (NaN-sticky in `o`).
#[inline(always)]
fn keep_max(o: f32, a: f32) -> f32 {
    if o < a {
        a
    } else {
        o
    }
}
