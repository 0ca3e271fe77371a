//! [`HugePageAlloc`]: the system allocator, with large blocks on transparent huge pages.
//!
//! The networks' activations are tens of megabytes, and the kernels walk them in planes H·W
//! apart (a 3-D convolution, SGA's D planes of one row): with 4 KB pages nearly every plane
//! is a page of its own, its translation a TLB miss and, the page-table entries of pages
//! 32 KB apart lying on different cache lines, a page walk that misses the caches too. On
//! 2 MB pages the same tensors need a few dozen TLB entries. Measured on this project's
//! 2-core Zen 1 machine with `dafc bench` (tract, 2 threads, the same model file,
//! `DAFC_HUGE_PAGES=0` vs default, two rounds each): GANet-deep at 288×528 9.09 / 9.07 →
//! 8.61 / 8.72 s, PSMNet-SGA at 256×512 5.23 / 5.31 → 5.09 / 5.06 s; peak RSS 976–1007 →
//! 1005–1064 MiB and 400–426 → 424–438 MiB (a huge page is backed whole once touched).
//!
//! Linux gives anonymous memory huge pages at its first touch when the region is marked with
//! `madvise(MADV_HUGEPAGE)` (the default `transparent_hugepage=madvise` of most
//! distributions) or always (`=always`; then this changes nothing). This allocator marks the
//! whole 2 MB pages inside every block of at least [`MIN_BLOCK`] right after the system
//! allocator returns it, before anything touches it; it never moves or pads a block, so
//! memory use stays as it was. Elsewhere, or with THP off (`=never`), it is the system
//! allocator.
//!
//! The kernels' own large scratch is marked whatever the global allocator (`zeroed_f32`):
//! LGA's ping-pong volume (117 MB at GANet's size), whose first-touch page faults were ~6% of
//! a run, 256 → 241 ms for LGA ×2 on [1,193,288,528] (2 threads); it is now also kept between
//! calls (`kernels::kept`).
//!
//! A binary opts in with `#[global_allocator] static A: dafc_runtime::HugePageAlloc =
//! dafc_runtime::HugePageAlloc;` (the `dafc` CLI does). Only Rust allocations go through it:
//! onnxruntime allocates its own tensors (`GLIBC_TUNABLES=glibc.malloc.hugetlb=1` does the
//! same for every `malloc` of a process, Python's included).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, Ordering};

/// Blocks from this size on are marked (a 4 MB block holds at least one whole 2 MB page).
pub const MIN_BLOCK: usize = 4 << 20;

/// The huge-page size of x86-64 and of aarch64 with 4 KB base pages.
const HUGE_PAGE: usize = 2 << 20;

static ENABLED: AtomicBool = AtomicBool::new(true);

/// Turn the marking on or off for the blocks allocated from now on (on by default).
pub fn set_huge_pages(on: bool) {
    ENABLED.store(on, Ordering::Relaxed);
}

/// Whether blocks allocated now are marked.
pub fn huge_pages() -> bool {
    ENABLED.load(Ordering::Relaxed)
}

/// The system allocator; blocks of [`MIN_BLOCK`] or more are marked for transparent huge pages
/// (see the module docs).
pub struct HugePageAlloc;

// SAFETY: every method forwards to `System` with the same arguments and returns its result;
// `advise` only sets a paging hint on memory inside the block just returned, which changes
// neither its contents (untouched anonymous memory reads as zero either way) nor its layout.
unsafe impl GlobalAlloc for HugePageAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}

/// A zeroed `Vec<f32>` of `n` elements whose whole 2 MB pages are marked for transparent huge
/// pages (blocks of [`MIN_BLOCK`] or more), whichever global allocator the program uses: for
/// the kernels' own large scratch, so that onnxruntime and Python users get it too. Zeroed
/// memory fresh from the system is untouched until first written, so the marking takes
/// effect at the first touch; reused memory is already on small pages, where the mark is
/// harmless.
pub(crate) fn zeroed_f32(n: usize) -> Vec<f32> {
    let v = vec![0.0f32; n];
    advise(v.as_ptr() as *mut u8, n * 4);
    v
}

/// A zeroed buffer of f32 whose first element is on a 64-byte boundary (a cache line), for
/// scratch that vector loads read at fixed offsets: a 32-byte load that crosses a line costs
/// two. (`Vec`'s allocation is only as aligned as `f32` asks: 16 bytes from glibc.)
pub(crate) struct Aligned {
    buf: Vec<f32>,
    off: usize,
    len: usize,
}

impl Aligned {
    /// `len` zeros ([`zeroed_f32`] underneath: large blocks on huge pages).
    pub(crate) fn zeroed(len: usize) -> Aligned {
        let buf = zeroed_f32(len + 15);
        let off = buf.as_ptr().align_offset(64).min(15);
        Aligned { buf, off, len }
    }
}

impl Default for Aligned {
    /// No elements.
    fn default() -> Aligned {
        Aligned::zeroed(0)
    }
}

impl std::ops::Deref for Aligned {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.buf[self.off..self.off + self.len]
    }
}

impl std::ops::DerefMut for Aligned {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.buf[self.off..self.off + self.len]
    }
}

/// Mark the whole huge pages inside `[p, p + size)`. Errors (an old kernel, THP compiled out)
/// are ignored: the block is then simply on small pages. No allocation happens here.
#[inline]
fn advise(p: *mut u8, size: usize) {
    #[cfg(target_os = "linux")]
    if !p.is_null() && size >= MIN_BLOCK && ENABLED.load(Ordering::Relaxed) {
        let start = (p as usize).next_multiple_of(HUGE_PAGE);
        let end = (p as usize + size) / HUGE_PAGE * HUGE_PAGE;
        if end > start {
            // SAFETY: the range lies inside the block the caller owns; MADV_HUGEPAGE is a hint
            // that never changes the memory's contents.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (p, size);
}

#[cfg(test)]
mod tests {
    use super::Aligned;

    #[test]
    fn aligned_buffers_start_on_a_cache_line_and_hold_zeros() {
        for len in [0, 1, 15, 16, 17, 1000, (4 << 20) / 4 + 3] {
            let mut a = Aligned::zeroed(len);
            assert_eq!(a.len(), len);
            assert!(a.iter().all(|&v| v == 0.0));
            assert_eq!(a.as_ptr() as usize % 64, 0, "len {len}");
            if len > 0 {
                a[len - 1] = 1.0;
                assert_eq!(a[len - 1], 1.0);
            }
        }
    }
}
