//! Threading: a cached rayon pool per thread count, and the two work-splitting shapes the kernels
//! use (disjoint output chunks, or indexed work items that write disjoint parts of one buffer).
//!
//! `Threads(1)` never touches rayon: the work runs on the calling thread. For `n > 1` the work
//! runs inside a pool of exactly `n` threads (the caller blocks), so there is no oversubscription
//! however many kernels are called one after the other.

use super::Threads;
use rayon::prelude::*;
use std::sync::{Arc, Mutex, OnceLock};

/// The effective thread count (`Threads(0)` means "all cores").
pub(crate) fn count(t: Threads) -> usize {
    if t.0 == 0 {
        Threads::default().0
    } else {
        t.0
    }
}

/// One pool per distinct thread count, built on first use and kept for the process lifetime.
fn pool(n: usize) -> Option<Arc<rayon::ThreadPool>> {
    type Pools = Mutex<Vec<(usize, Arc<rayon::ThreadPool>)>>;
    static POOLS: OnceLock<Pools> = OnceLock::new();
    let mut pools = POOLS
        .get_or_init(|| Mutex::new(Vec::new()))
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(k, _)| *k == n) {
        return Some(p.clone());
    }
    // A pool that cannot be built (resource limits) degrades to running on the calling thread.
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .ok()?,
    );
    pools.push((n, p.clone()));
    Some(p)
}

/// Run `f(scratch, chunk_index, chunk)` over `out.chunks_mut(len)`. `init` makes the per-worker
/// scratch state (called at most once per rayon job split, once in total when single-threaded).
pub(crate) fn for_each_chunk<S, I, F>(threads: Threads, out: &mut [f32], len: usize, init: I, f: F)
where
    I: Fn() -> S + Sync + Send,
    F: Fn(&mut S, usize, &mut [f32]) + Sync + Send,
{
    let len = len.max(1);
    let n = count(threads);
    let pool = if n > 1 && out.len() > len {
        pool(n)
    } else {
        None
    };
    match pool {
        Some(p) => p.install(|| {
            out.par_chunks_mut(len)
                .enumerate()
                .for_each_init(&init, |s, (i, c)| f(s, i, c))
        }),
        None => {
            let mut s = init();
            for (i, c) in out.chunks_mut(len).enumerate() {
                f(&mut s, i, c);
            }
        }
    }
}

/// Run `f(scratch, i)` for `i in 0..items`.
pub(crate) fn for_each_index<S, I, F>(threads: Threads, items: usize, init: I, f: F)
where
    I: Fn() -> S + Sync + Send,
    F: Fn(&mut S, usize) + Sync + Send,
{
    let n = count(threads);
    let pool = if n > 1 && items > 1 { pool(n) } else { None };
    match pool {
        Some(p) => p.install(|| {
            (0..items)
                .into_par_iter()
                .for_each_init(&init, |s, i| f(s, i))
        }),
        None => {
            let mut s = init();
            for i in 0..items {
                f(&mut s, i);
            }
        }
    }
}

/// A mutable output buffer shared by work items that each write a disjoint set of elements
/// (e.g. one image row of every disparity plane). Rust cannot express "disjoint strided
/// sub-slices" safely, so the items get short-lived `&mut` windows through [`SharedOut::slice`].
#[derive(Clone, Copy)]
pub(crate) struct SharedOut {
    ptr: *mut f32,
    len: usize,
}

// SAFETY: the pointer comes from a `&mut [f32]` that outlives every use (the parallel call
// returns before `SharedOut::new`'s borrow ends), and callers uphold the disjointness contract
// of `slice`.
unsafe impl Send for SharedOut {}
unsafe impl Sync for SharedOut {}

impl SharedOut {
    pub(crate) fn new(out: &mut [f32]) -> Self {
        SharedOut {
            ptr: out.as_mut_ptr(),
            len: out.len(),
        }
    }

    /// A window `[start, start + len)` of the buffer.
    ///
    /// # Safety
    /// No two windows that are alive at the same time (on any thread) may overlap, and no window
    /// may outlive the `&mut [f32]` given to [`SharedOut::new`].
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn slice(&self, start: usize, len: usize) -> &mut [f32] {
        assert!(
            start <= self.len && len <= self.len - start,
            "SharedOut window out of bounds"
        );
        std::slice::from_raw_parts_mut(self.ptr.add(start), len)
    }
}
