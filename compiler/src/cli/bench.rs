//! `dafc bench`: whole-model timing on one runtime.

use super::args::BenchArgs;
use super::run::session_options;
use anyhow::{bail, Result};
use dafc_ops::Dim;
use dafc_runtime::Session;
use std::time::Instant;

/// Peak resident set size of this process, from /proc (Linux), in MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

pub fn run(a: BenchArgs) -> Result<i32> {
    if a.iters == 0 {
        bail!("--iters must be at least 1");
    }
    let t0 = Instant::now();
    let mut s = Session::load(&a.model, session_options(a.runtime, a.threads))?;
    let load = t0.elapsed().as_secs_f64();
    let mut inputs = Vec::new();
    for i in s.inputs() {
        let Some(shape) = &i.shape else {
            bail!("input {} has no shape", i.name)
        };
        let dims: Option<Vec<usize>> = shape
            .iter()
            .map(|d| {
                if let Dim::Known(n) = d {
                    Some(*n)
                } else {
                    None
                }
            })
            .collect();
        let Some(dims) = dims else {
            bail!(
                "input {} has a symbolic shape {:?}: bench a fixed-size export",
                i.name,
                shape
            )
        };
        let n: usize = dims.iter().product();
        inputs.push((
            i.name.clone(),
            dims,
            (0..n)
                .map(|k| ((k % 97) as f32 / 48.5) - 1.0)
                .collect::<Vec<f32>>(),
        ));
    }
    let tw = Instant::now();
    s.run(inputs.clone())?;
    let warm = tw.elapsed().as_secs_f64();
    let mut times = Vec::with_capacity(a.iters);
    for _ in 0..a.iters {
        let t = Instant::now();
        s.run(inputs.clone())?;
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let p90 = times[((times.len() as f64 * 0.9).ceil() as usize)
        .saturating_sub(1)
        .min(times.len() - 1)];
    println!(
        "{} on {:?}, {} thread(s)",
        a.model.display(),
        s.backend(),
        session_options(a.runtime, a.threads).threads.0
    );
    println!("  load {load:.3} s   warm-up {warm:.3} s");
    println!(
        "  median {median:.3} s   p90 {p90:.3} s   ({} runs)",
        times.len()
    );
    if let Some(rss) = peak_rss_mib() {
        println!("  peak RSS {rss:.0} MiB");
    }
    Ok(0)
}
