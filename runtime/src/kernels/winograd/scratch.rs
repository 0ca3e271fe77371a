//! Per-thread block buffers, kept between runs.
//!
//! `pool::for_each_index` builds a worker's state once per rayon job split — about 10 times per
//! run at 2 threads — and a block's V and M are 1–2 MB: fresh `vec![0.0; n]` buffers cost their
//! first-touch page faults (the kernel zeroes every page) on each of those, ~15 MB per run,
//! a measurable share of a 15 ms layer. So a [`Lease`] takes buffers from a small per-thread
//! cache and gives them back when the job ends. No buffer needs to be zero on entry: every
//! element a block reads was written by that block before (see the driver), except `zero`,
//! which is never written.

use std::cell::RefCell;

/// The buffers of one block.
#[derive(Default)]
pub(super) struct Scratch {
    /// `V[p][c][lane]`
    pub v: Vec<f32>,
    /// `M[p][o][lane]`
    pub m: Vec<f32>,
    /// the 16 rows of one input patch
    pub patch: Vec<f32>,
    /// a zero input row (z outside the volume; y in 2-D)
    pub zero: Vec<f32>,
    /// the output transform's intermediate rows
    pub tmp: Vec<f32>,
    pub q: Vec<f32>,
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
                // Grows with zeros (`zero` stays all zero); a shorter request keeps the tail.
                b.resize(n, 0.0);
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
