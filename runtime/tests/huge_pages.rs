//! `HugePageAlloc` against the kernel's own accounting: a large block it returns is backed by
//! transparent huge pages once touched (`AnonHugePages` of its mapping in /proc/self/smaps),
//! and with the marking off (under THP `madvise`) it is not.

#![cfg(target_os = "linux")]

use dafc_runtime::alloc::{set_huge_pages, MIN_BLOCK};
use dafc_runtime::HugePageAlloc;
use std::alloc::{GlobalAlloc, Layout};

/// The bracketed mode of /sys/kernel/mm/transparent_hugepage/enabled, if THP exists.
fn thp_mode() -> Option<String> {
    let s = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled").ok()?;
    let open = s.find('[')?;
    let close = s[open..].find(']')? + open;
    Some(s[open + 1..close].to_string())
}

/// `AnonHugePages` (kB) of the mapping of /proc/self/smaps that contains `addr`.
fn anon_huge_kb(addr: usize) -> u64 {
    let smaps = std::fs::read_to_string("/proc/self/smaps").expect("read /proc/self/smaps");
    let mut inside = false;
    for line in smaps.lines() {
        let head = line.split_whitespace().next().unwrap_or("");
        if let Some((a, b)) = head.split_once('-') {
            if let (Ok(a), Ok(b)) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16)) {
                inside = a <= addr && addr < b;
                continue;
            }
        }
        if inside {
            if let Some(v) = line.strip_prefix("AnonHugePages:") {
                return v.trim().trim_end_matches("kB").trim().parse().unwrap();
            }
        }
    }
    panic!("no mapping of /proc/self/smaps holds {addr:#x}");
}

/// Allocate `bytes` through `HugePageAlloc`, touch every page, return the `AnonHugePages` of
/// its mapping, free it.
fn touched_block_huge_kb(bytes: usize) -> u64 {
    let layout = Layout::from_size_align(bytes, 64).unwrap();
    // SAFETY: a non-zero layout; the block is written within its size, then freed once.
    unsafe {
        let p = HugePageAlloc.alloc(layout);
        assert!(!p.is_null(), "allocating {bytes} bytes failed");
        for off in (0..bytes).step_by(4096) {
            p.add(off).write_volatile(1);
        }
        let kb = anon_huge_kb(p as usize + bytes / 2);
        HugePageAlloc.dealloc(p, layout);
        kb
    }
}

// One test: the switch is process-wide, so its two halves must not run concurrently.
#[test]
fn large_blocks_get_huge_pages_and_the_switch_works() {
    let mode = thp_mode();
    let Some(mode) = mode.clone().filter(|m| m == "madvise" || m == "always") else {
        eprintln!("skipped: transparent huge pages are off on this machine ({mode:?})");
        return;
    };
    let bytes = 64 << 20;
    assert!(bytes >= MIN_BLOCK);
    let on = touched_block_huge_kb(bytes);
    assert!(
        on >= 2048,
        "a {bytes}-byte block from HugePageAlloc has {on} kB on huge pages (THP {mode})"
    );
    if mode == "madvise" {
        set_huge_pages(false);
        let off = touched_block_huge_kb(bytes);
        set_huge_pages(true);
        assert_eq!(
            off, 0,
            "with the marking off, a block still had {off} kB on huge pages"
        );
    }
}
