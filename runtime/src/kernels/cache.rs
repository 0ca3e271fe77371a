//! The size of this machine's last-level cache, which decides how some kernels lay out their
//! work (e.g. whether SGA keeps a whole slice's down scan or recomputes it per band).

use std::sync::OnceLock;

/// Assumed when the size cannot be read (off Linux, or no cache information in sysfs): a
/// common L3 of one core complex.
const FALLBACK: usize = 8 << 20;

/// The most that is believed of the figure read. Guests on current server parts are shown
/// their host's whole L3 (480 MB on one such VM), which the host's other cores and tenants share:
/// it says nothing about what a few threads can keep. Measured there (2 threads, GANet-deep's
/// SGA at KITTI size, 13.8 MB slices): SGA's plan for slices that fit took 53–58 ms, the one
/// for slices that do not 47–55 ms, and 8 MB-L3 machines had shown the same (−14.5%).
const BELIEVED_MAX: usize = 32 << 20;

/// The largest data or unified cache of CPU 0, in bytes (read once), at most [`BELIEVED_MAX`].
pub(crate) fn last_level_bytes() -> usize {
    static SIZE: OnceLock<usize> = OnceLock::new();
    *SIZE.get_or_init(|| detect().unwrap_or(FALLBACK).min(BELIEVED_MAX))
}

/// From Linux's `/sys/devices/system/cpu/cpu0/cache/index*/` (sysconf's L3 figure is the
/// host's in some VMs; sysfs gives what the guest sees).
fn detect() -> Option<usize> {
    let mut best = None;
    for i in 0..8 {
        let dir = format!("/sys/devices/system/cpu/cpu0/cache/index{i}");
        let read = |f: &str| std::fs::read_to_string(format!("{dir}/{f}")).ok();
        let Some(kind) = read("type") else { break };
        if kind.trim() == "Instruction" {
            continue;
        }
        if let Some(size) = read("size").and_then(|s| parse_size(s.trim())) {
            best = best.max(Some(size));
        }
    }
    best
}

/// "8192K", "32M", "512" (bytes) as sysfs writes them.
fn parse_size(s: &str) -> Option<usize> {
    let (num, unit) = match s.char_indices().find(|(_, c)| !c.is_ascii_digit()) {
        Some((i, _)) => s.split_at(i),
        None => (s, ""),
    };
    let n: usize = num.parse().ok()?;
    let scale = match unit {
        "" => 1,
        "K" => 1 << 10,
        "M" => 1 << 20,
        "G" => 1 << 30,
        _ => return None,
    };
    n.checked_mul(scale).filter(|&b| b > 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sysfs_sizes() {
        assert_eq!(parse_size("8192K"), Some(8 << 20));
        assert_eq!(parse_size("32M"), Some(32 << 20));
        assert_eq!(parse_size("512"), Some(512));
        assert_eq!(parse_size("0K"), None);
        assert_eq!(parse_size("12X"), None);
        assert_eq!(parse_size(""), None);
    }

    #[test]
    fn detected_size_is_plausible() {
        let b = last_level_bytes();
        assert!((64 << 10..=4 << 30).contains(&b), "{b} bytes");
    }
}
