//! `SemiGlobalAggregation` (spec §1): four directional recurrences combined by a running max.
//!
//! **Order of operations.** Every output element is computed exactly as the reference kernel
//! does it: `t = c·w0; t += A[d]·w1; t += A[d−1]·w2; t += A[d+1]·w3; t += M·w4` with
//! separate multiplies and adds (no FMA), the max term `M` with the reference's NaN rule, and
//! the combine `out = down; out = where(out < up, up, out); … right; … left` with a strict `<`.
//! The result is bit-identical to `dafc_ops` (the tests compare with `==` on the bits).
//!
//! **Two paths.** [`avx2`] (x86-64 with AVX2 and FMA, detected at run time) vectorises every
//! scan over 8 independent scan lines and keeps a slice's `down` scan in one of two
//! [`Plan`]s; [`portable`] (no AVX2, or forced; what aarch64 runs) works a row at a time in
//! loops that LLVM vectorises. Each file's docs say how its path walks the slice and what
//! was measured.
//!
//! **Threads.** Work items are the N·C slices (independent scan lines grouped by slice).

#[cfg(target_arch = "x86_64")]
mod avx2;
mod portable;

use super::cache;
use super::pool;
use super::simd;
use super::Threads;
use portable::Scalar;

enum Scratch {
    Scalar(Scalar),
    #[cfg(target_arch = "x86_64")]
    Avx2(Box<avx2::Lease>),
}

/// Where the AVX2 path keeps the `down` scan until the combine (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plan {
    /// [`Plan::Stored`] while every working thread's slice and down scan fit in half the
    /// last-level cache together, else [`Plan::Recomputed`].
    Auto,
    /// The down scan of the whole slice, in a buffer as large as the slice.
    Stored,
    /// Only every band's last down row, each band's down rows recomputed from the one above.
    Recomputed,
}

/// `shape` = [N,C,D,H,W] of `x` and `out`; `g` = down, up, right, left, each [N,C,5,H,W].
pub fn run(shape: &[usize], x: &[f32], g: [&[f32]; 4], out: &mut [f32], threads: Threads) {
    run_planned(shape, x, g, out, threads, Plan::Auto);
}

/// [`run`] with the AVX2 path's [`Plan`] chosen by the caller (the scalar path has one way).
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
            // at 1 thread. A VM's L3 is shared with its neighbours and with the rest of the
            // slice's traffic (the other slices' `x` and `out` stream through it), so the
            // working sets must fit in half of it.
            let working = pool::count(threads).min(shape[0] * shape[1]).max(1);
            working * 2 * vol * 4 <= cache::last_level_bytes() / 2
        }
    };
    pool::for_each_chunk(
        threads,
        out,
        vol,
        || {
            #[cfg(target_arch = "x86_64")]
            if avx {
                return Scratch::Avx2(Box::new(avx2::Lease::new(d, h, w, stored)));
            }
            let _ = (avx, stored);
            Scratch::Scalar(Scalar::new(d, w))
        },
        |s, i, o| {
            let gs = g.map(|gk| &gk[i * plane..(i + 1) * plane]);
            let xs = &x[i * vol..(i + 1) * vol];
            match s {
                Scratch::Scalar(s) => portable::slice(xs, gs, d, h, w, s, o),
                // SAFETY: these buffers are only made when AVX2 and FMA are present.
                #[cfg(target_arch = "x86_64")]
                Scratch::Avx2(b) => unsafe { avx2::slice(xs, gs, h, b.bufs(), o) },
            }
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
