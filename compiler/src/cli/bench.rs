//! `dafc bench`: whole-model timing on one runtime, optionally by op type.

use super::args::BenchArgs;
use super::run::session_options;
use super::synthetic::fixed_shape_inputs;
use anyhow::{bail, Context, Result};
use dafc_runtime::{Profile, Session};
use serde_json::json;
use std::time::Instant;

/// Peak resident set size of this process, from /proc (Linux), in MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The `q`-quantile of sorted `times` (nearest rank).
fn quantile(times: &[f64], q: f64) -> f64 {
    let k = ((times.len() as f64 * q).ceil() as usize).saturating_sub(1);
    times[k.min(times.len() - 1)]
}

fn print_profile(p: &Profile, run_seconds: f64) {
    println!(
        "  by op type (one run, {:.3} s inside nodes):",
        p.total_seconds()
    );
    for o in &p.ops {
        if o.seconds < 0.001 * run_seconds.max(1e-9) {
            continue;
        }
        println!(
            "    {:<28} {:>4} node(s) {:>9.4} s  {:>5.1}%",
            o.op_type,
            o.nodes,
            o.seconds,
            100.0 * o.seconds / p.total_seconds().max(1e-12)
        );
    }
}

pub fn run(a: BenchArgs) -> Result<i32> {
    if a.iters == 0 {
        bail!("--iters must be at least 1");
    }
    let mut opts = session_options(&a.session);
    opts.profile = a.profile;
    let t0 = Instant::now();
    let mut s = Session::load(&a.model, opts)?;
    let load = t0.elapsed().as_secs_f64();
    let inputs = fixed_shape_inputs(&s, "bench a fixed-size export")?;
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
    let (median, p90) = (quantile(&times, 0.5), quantile(&times, 0.9));
    let rss = peak_rss_mib();
    println!(
        "{} on {:?}, {} thread(s)",
        a.model.display(),
        s.backend(),
        opts.threads.0
    );
    let rw = s.rewrites();
    println!(
        "  rewrites: {} Winograd 3×3×3 convolutions, {} Winograd 3×3 convolutions, {} polyphase transposed convolutions ({} with the Relu fused, {} with the Concat before them){}",
        rw.winograd_convs,
        rw.winograd_convs_2d,
        rw.conv_transposes,
        rw.fused_relus,
        rw.fused_concats,
        if opts.rewrite { "" } else { " (--no-rewrite)" }
    );
    println!("  load {load:.3} s   warm-up {warm:.3} s");
    println!(
        "  median {median:.3} s   p90 {p90:.3} s   ({} runs)",
        times.len()
    );
    if let Some(rss) = rss {
        println!("  peak RSS {rss:.0} MiB");
    }
    let profile = if a.profile {
        let (_, p) = s.run_profiled(inputs)?;
        print_profile(&p, median);
        Some(p)
    } else {
        None
    };
    if let Some(path) = &a.json {
        let ops: Vec<_> = profile
            .iter()
            .flat_map(|p| &p.ops)
            .map(|o| json!({"op_type": o.op_type, "nodes": o.nodes, "seconds": o.seconds}))
            .collect();
        let doc = json!({
            "model": a.model.display().to_string(),
            "runtime": format!("{:?}", s.backend()),
            "threads": opts.threads.0,
            "winograd_convs": rw.winograd_convs,
            "winograd_convs_2d": rw.winograd_convs_2d,
            "conv_transposes": rw.conv_transposes,
            "load_seconds": load,
            "warmup_seconds": warm,
            "median_seconds": median,
            "p90_seconds": p90,
            "runs": times.len(),
            "peak_rss_mib": rss,
            "profile": ops,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)? + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(0)
}
