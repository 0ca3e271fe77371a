//! Per-thread block buffers, kept between runs.
//!
//! `pool::for_each_index` builds a worker's state once per rayon job split — about 10 times per
//! run at 2 threads — and a block's V and M are 1–2 MB: fresh `vec![0.0; n]` buffers cost their
//! first-touch page faults (the kernel zeroes every page) on each of those, ~15 MB per run,
//! a measurable share of a 15 ms layer. So a [`Lease`] takes buffers from a small per-thread
//! cache and gives them back when the job ends. No buffer needs to be zero on entry: every
//! element a block reads was written by that block before (see the driver), except `zero`,
//! which is never written.

use crate::alloc::Aligned;
use std::cell::RefCell;

/// The buffers of one block, each on a cache line: the transforms and the GEMM load and store
/// them in vectors of 8 lanes, and a `Vec` of a block's size is 16 bytes past a line (glibc's
/// mmap'd blocks), so every other vector crossed one (PSMNet's 64→32 at 48×64×128 and GANet's
/// 32→32 at 65×96×176 on a Zen 2 VM, 1 and 2 threads, calls interleaved: 0.93–1.00 of the time,
/// median of six runs 0.94).
#[derive(Default)]
pub(super) struct Scratch {
    /// `V[p][c][lane]`
    pub v: Aligned,
    /// `M[p][o][lane]`
    pub m: Aligned,
    /// the 16 rows of one input patch
    pub patch: Aligned,
    /// a zero input row (z outside the volume; y in 2-D)
    pub zero: Aligned,
    /// the output transform's intermediate rows
    pub tmp: Aligned,
    pub q: Aligned,
}

/// Buffers a thread keeps (more than one when work stealing nests a job inside another).
const KEEP: usize = 2;

thread_local! {
    static CACHE: RefCell<Vec<Scratch>> = const { RefCell::new(Vec::new()) };
}

/// Scratch on loan from this thread's cache; returned on drop.
pub(super) struct Lease(Scratch);

impl Lease {
    /// Buffers of (at least) these lengths: `[v, m, patch, zero, tmp, q]`.
    pub(super) fn new(len: [usize; 6]) -> Lease {
        let mut s = CACHE
            .try_with(|c| c.borrow_mut().pop())
            .ok()
            .flatten()
            .unwrap_or_default();
        let bufs = [
            &mut s.v,
            &mut s.m,
            &mut s.patch,
            &mut s.zero,
            &mut s.tmp,
            &mut s.q,
        ];
        for (b, n) in bufs.into_iter().zip(len) {
            if b.len() < n {
                // A new zeroed buffer (`zero` stays all zero); a shorter request keeps the tail.
                *b = Aligned::zeroed(n);
            }
        }
        Lease(s)
    }
}

impl std::ops::Deref for Lease {
    type Target = Scratch;
    fn deref(&self) -> &Scratch {
        &self.0
    }
}

impl std::ops::DerefMut for Lease {
    fn deref_mut(&mut self) -> &mut Scratch {
        &mut self.0
    }
}

impl Drop for Lease {
    fn drop(&mut self) {
        let s = std::mem::take(&mut self.0);
        // During thread teardown the cache may be gone; the buffers are then just freed.
        let _ = CACHE.try_with(|c| {
            let mut c = c.borrow_mut();
            if c.len() < KEEP {
                c.push(s);
            }
        });
    }
}
