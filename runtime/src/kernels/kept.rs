//! One large scratch volume kept between kernel calls ([`take`]).
//!
//! LGA ping-pongs its passes through a scratch volume as large as its output (117 MB at
//! GANet-deep's 288×528). Allocated per call, that memory is fresh from the system every
//! time, and the kernel zero-fills each of its pages at the first touch inside the pass:
//! on a 2-core Zen 3 VM `perf` put 29% of an LGA ×2 run's samples ([1,193,96,528], one
//! thread) on `clear_page` under the kernel's first writes. The network runs the same shapes
//! on every image, so the buffer is kept for the next call instead: one buffer, the largest
//! asked for, held until the process ends (at most the size of one LGA output; a caller
//! that runs several LGAs at once gets fresh buffers for all but one).

use std::ops::{Deref, DerefMut};
use std::sync::Mutex;

/// Where a buffer waits between calls.
struct Slot(Mutex<Vec<f32>>);

/// The process's slot (the kernels').
static KEPT: Slot = Slot(Mutex::new(Vec::new()));

/// A scratch buffer of `n` floats on loan until dropped. Its contents are unspecified (the
/// last user's values, or zeros): callers write every element before they read it.
pub(crate) struct Kept {
    buf: Vec<f32>,
    n: usize,
    home: &'static Slot,
}

/// `n` floats: the kept buffer if it is large enough, else a new one (marked for huge pages).
/// It is left where the allocator puts it (16 bytes off a cache line with glibc): on a 2-core
/// Zen 3 VM, with 64-byte-aligned tensors, LGA ×2 with it 64-byte aligned too took 142–202 ms
/// against 139–147 (likely 4 KiB aliasing: at the tensors' offset modulo 4 KiB, its loads
/// would alias the stores before them).
pub(crate) fn take(n: usize) -> Kept {
    KEPT.take(n)
}

impl Slot {
    fn take(&'static self, n: usize) -> Kept {
        if n == 0 {
            // nothing to lend (LGA with one pass): the kept buffer stays for a caller that
            // needs it, possibly running at the same time
            return Kept {
                buf: Vec::new(),
                n,
                home: self,
            };
        }
        let kept = std::mem::take(&mut *self.0.lock().unwrap_or_else(|e| e.into_inner()));
        let buf = if kept.len() >= n {
            kept
        } else {
            // the smaller one is given back to the system
            drop(kept);
            crate::alloc::zeroed_f32(n)
        };
        Kept { buf, n, home: self }
    }
}

impl Deref for Kept {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.buf[..self.n]
    }
}

impl DerefMut for Kept {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.buf[..self.n]
    }
}

impl Drop for Kept {
    fn drop(&mut self) {
        let mut kept = self.home.0.lock().unwrap_or_else(|e| e.into_inner());
        // the larger of the two stays (a concurrent caller may have returned one meanwhile)
        if self.buf.len() > kept.len() {
            *kept = std::mem::take(&mut self.buf);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Slot;
    use std::sync::Mutex;

    /// A buffer comes back for the next call of the same or a smaller size; a larger call gets
    /// a new one, which is then the one kept.
    #[test]
    fn the_largest_buffer_is_kept_and_lent_again() {
        // a slot of the test's own (the kernels' is shared with the tests running beside it)
        static SLOT: Slot = Slot(Mutex::new(Vec::new()));
        let p = {
            let mut a = SLOT.take(1000);
            a[999] = 7.0;
            a.as_ptr()
        };
        let b = SLOT.take(600);
        assert_eq!((b.len(), b.as_ptr()), (600, p));
        drop(b);
        let q = {
            let c = SLOT.take(2000);
            assert_eq!(c.len(), 2000);
            c.as_ptr()
        };
        let d = SLOT.take(1500);
        assert_eq!((d.len(), d.as_ptr()), (1500, q));
        // two at once: the second is a new buffer, and the larger stays
        let e = SLOT.take(100);
        assert_eq!(e.len(), 100);
        assert_ne!(e.as_ptr(), q);
        drop(d);
        drop(e);
        assert_eq!(SLOT.0.lock().unwrap().len(), 2000);
        // an empty loan leaves the kept buffer in its slot meanwhile
        let z = SLOT.take(0);
        assert_eq!((z.len(), SLOT.0.lock().unwrap().len()), (0, 2000));
        drop(z);
        assert_eq!(SLOT.0.lock().unwrap().len(), 2000);
    }
}
