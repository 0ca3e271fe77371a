//! Criterion benchmarks of the optimized kernels (2 threads) against the reference kernels of
//! `dafc-ops`, at the shapes the DAF networks use for a 256×512 input (GANet-deep SGA at
//! 288×528), with a summary table against this machine's roofline.
//!
//! `cargo bench -p dafc-runtime` runs everything (a few minutes: sample size 10, short
//! measurement times). Without `--bench` (i.e. `cargo test --benches`) only tiny smoke shapes run.
//!
//! The reference kernels are slow, so most are measured on a slice of the shape (fewer channels,
//! rows or disparity planes) and scaled by the work ratio, which is exact for these ops (their
//! cost is linear in the reduced dimension); the table says so per row.
//!
//! Roofline: measured in the same run with `scripts/roofline` (STREAM triad on 2 threads, FMA peak,
//! and mul+add peak — the bound of the bit-exact SGA/LGA kernels, which cannot use FMA), once
//! before and once after the kernels; the table uses the better of the two. Override with
//! `DAFC_TRIAD_GBS`, `DAFC_WRITE_GBS`, `DAFC_PEAK_GFLOPS`, `DAFC_MULADD_GFLOPS`. The cost volume,
//! which only streams its output, is bounded by the streaming-write bandwidth. The kernel's median
//! sample is the main figure; its best sample is shown beside it, the like-for-like figure against
//! probes that keep their better run (on a VM whose neighbours take memory bandwidth and cache, the
//! median moves by a third between runs). A probe also runs just before each kernel, and a further
//! column sets each kernel against the better of the probes on either side of it: the same machine
//! state as the kernel's own samples, where the run's before and after probes can be an hour and a
//! neighbour's load apart. Then each kernel runs [`PAIRS`] more calls, each right after one round
//! of a bandwidth and a compute probe, and a table gives the median share of the roofline over
//! those pairs: like with like, a few milliseconds apart. A further table times the portable path
//! (`simd::force_scalar`: what aarch64 and x86 CPUs without AVX2 run) at the same shapes, against
//! the reference and the AVX2 path; the last compares SGA's two plans for its down scan
//! (`sga::Plan`), each forced.

#[path = "../tests/kernels_support/mod.rs"]
mod support;

mod bench_support;

#[path = "../../scripts/roofline/roofline.rs"]
#[allow(dead_code)]
mod roofline;

use bench_support::{best, measure, median};
use criterion::Criterion;
use dafc_ops::{DafOp, TensorView};
use dafc_runtime::kernels::{run_into, sga, simd::force_scalar, Threads};
use std::time::{Duration, Instant};
use support::{attrs, l1_normalise, op, random, segments, Input, Rng};

/// One benchmarked op at one shape.
struct Bench {
    name: &'static str,
    op: DafOp,
    /// inputs at the full shape, and at the shape the reference is measured on
    full: Vec<Option<Input>>,
    small: Vec<Option<Input>>,
    /// full work / small work
    scale: f64,
    /// compulsory memory traffic (bytes) and arithmetic (flops) at the full shape
    bytes: f64,
    flops: f64,
    /// true if the kernel is FMA-free by design (SGA/LGA keep the reference's mul+add order)
    muladd: bool,
    /// true if the kernel only streams a volume out (the cost volume): its memory bound is the
    /// streaming-write bandwidth, not the triad's mix of reads and writes
    write_bound: bool,
    note: &'static str,
}

fn views(v: &[Option<Input>]) -> Vec<Option<TensorView<'_>>> {
    v.iter().map(|i| i.as_ref().map(|i| i.view())).collect()
}

/// A copy of `data` starting on a 64-byte boundary: (buffer, offset of the copy).
fn aligned_copy(data: &[f32]) -> (Vec<f32>, usize) {
    let mut buf = vec![0.0f32; data.len() + 16];
    let off = buf.as_ptr().align_offset(64);
    buf[off..off + data.len()].copy_from_slice(data);
    (buf, off)
}

/// Views of `v` over its aligned copies `al` (see [`aligned_copy`]).
fn aligned_views<'a>(
    v: &'a [Option<Input>],
    al: &'a [Option<(Vec<f32>, usize)>],
) -> Vec<Option<TensorView<'a>>> {
    v.iter()
        .zip(al)
        .map(|(i, a)| {
            let (i, (buf, off)) = i.as_ref().zip(a.as_ref())?;
            Some(TensorView::new(&i.0, &buf[*off..*off + i.1.len()]))
        })
        .collect()
}

fn out_len(op: &DafOp, v: &[Option<TensorView>]) -> usize {
    let shapes: Vec<Option<&[usize]>> = v.iter().map(|t| t.map(|t| t.shape)).collect();
    op.infer_shape(&shapes).unwrap().iter().product()
}

fn bytes_of(v: &[Option<Input>], out: usize) -> f64 {
    4.0 * (v.iter().flatten().map(|i| i.1.len()).sum::<usize>() + out) as f64
}

fn sga(
    rng: &mut Rng,
    name: &'static str,
    c: usize,
    d: usize,
    h: usize,
    w: usize,
    c_small: usize,
) -> Bench {
    let mk = |rng: &mut Rng, c: usize| {
        let mut v = vec![Some(random(rng, &[1, c, d, h, w]))];
        for _ in 0..4 {
            let mut g = random(rng, &[1, c, 5, h, w]);
            l1_normalise(&mut g.1, c, 5, h * w);
            v.push(Some(g));
        }
        v
    };
    let full = mk(rng, c);
    let small = mk(rng, c_small);
    let n = (c * d * h * w) as f64;
    Bench {
        name,
        op: op("SemiGlobalAggregation", &attrs(&[], &[])),
        bytes: bytes_of(&full, c * d * h * w),
        // per element and direction 4 mul + 4 add + 1 max (M·w4 is one product per pixel, not
        // per disparity: + 4·H·W), plus 3 maxes to combine. These are FP-pipe ops whichever way
        // they are counted: on Zen 1 mul and max share two pipes, add the other two, so the
        // mul+add peak (one 8-wide mul and one 8-wide add per cycle) bounds them.
        flops: n * (4.0 * 9.0 + 3.0) + (c * h * w) as f64 * 4.0,
        full,
        small,
        scale: c as f64 / c_small as f64,
        muladd: true,
        write_bound: false,
        note: "ref on fewer channels",
    }
}

fn benches(full_size: bool) -> Vec<Bench> {
    let mut rng = Rng::new(42);
    let s = |a: usize, tiny: usize| if full_size { a } else { tiny };
    let mut v = vec![
        sga(
            &mut rng,
            "sga_1x32x48x64x128",
            s(32, 2),
            s(48, 9),
            s(64, 8),
            s(128, 19),
            s(2, 1),
        ),
        sga(
            &mut rng,
            "sga_1x48x24x32x64",
            s(48, 2),
            s(24, 5),
            s(32, 6),
            s(64, 17),
            s(4, 1),
        ),
        sga(
            &mut rng,
            "sga_ganet_1x32x65x96x176",
            s(32, 2),
            s(65, 9),
            s(96, 7),
            s(176, 13),
            s(1, 1),
        ),
    ];
    // LGA2 on GANet's full-resolution volume.
    {
        let (d, h, w, hs) = (s(193, 5), s(288, 9), s(528, 21), s(16, 3));
        let mk = |rng: &mut Rng, h: usize| {
            let mut f = random(rng, &[1, 75, h, w]);
            l1_normalise(&mut f.1, 1, 75, h * w);
            vec![Some(random(rng, &[1, d, h, w])), Some(f)]
        };
        let full = mk(&mut rng, h);
        let small = mk(&mut rng, hs);
        let n = (d * h * w) as f64;
        v.push(Bench {
            name: "lga2_1x193x288x528",
            op: op(
                "LocalGuidedAggregation",
                &attrs(&[("radius", 2), ("iterations", 2)], &[]),
            ),
            // per pass: read X and F, write the output
            bytes: 2.0 * bytes_of(&full, d * h * w),
            flops: n * 75.0 * 2.0 * 2.0,
            full,
            small,
            scale: h as f64 / hs as f64,
            muladd: true,
            write_bound: false,
            note: "ref on fewer rows",
        });
    }
    let (c, d, h, w) = (s(64, 3), s(48, 3), s(64, 9), s(128, 30));
    let (ds, hs) = (s(2, 1), s(16, 4));
    // PAC on the 5-D cost volume with a 32-channel guide.
    {
        let f = s(32, 4);
        let mk = |rng: &mut Rng, d: usize, h: usize| {
            vec![
                Some(random(rng, &[1, c, d, h, w])),
                Some(Input(vec![1, f, h, w], segments(rng, 1, f, h, w, 0.3, 0.1))),
                Some(random(rng, &[c, c, 5, 5])),
                Some(random(rng, &[c])),
            ]
        };
        let full = mk(&mut rng, d, h);
        let small = mk(&mut rng, ds, hs);
        v.push(Bench {
            name: "pac_5d_1x64x48x64x128_k5d2",
            op: op(
                "PixelAdaptiveConv",
                &attrs(&[("kernel_size", 5), ("dilation", 2)], &[]),
            ),
            bytes: bytes_of(&full, c * d * h * w),
            flops: (c * d * h * w) as f64 * (c * 25) as f64 * 2.0,
            full,
            small,
            scale: (d * h) as f64 / (ds * hs) as f64,
            muladd: false,
            write_bound: false,
            note: "ref on 2 slices x 16 rows",
        });
    }
    // DFN and SABF on the same volume.
    {
        let mk = |rng: &mut Rng, h: usize| {
            let mut fl = random(rng, &[1, 25, h, w]);
            fl.1.iter_mut().for_each(|x| *x = x.abs());
            l1_normalise(&mut fl.1, 1, 25, h * w);
            vec![
                Some(random(rng, &[1, c, d, h, w])),
                Some(fl),
                Some(random(rng, &[1, 1, h, w])),
            ]
        };
        let full = mk(&mut rng, h);
        let small = mk(&mut rng, hs);
        v.push(Bench {
            name: "dfn_5d_1x64x48x64x128_k5d2",
            op: op(
                "DynamicLocalFilter",
                &attrs(&[("kernel_size", 5), ("dilation", 2)], &[]),
            ),
            bytes: bytes_of(&full, c * d * h * w),
            flops: (c * d * h * w) as f64 * 25.0 * 2.0,
            full,
            small,
            scale: h as f64 / hs as f64,
            muladd: false,
            write_bound: false,
            note: "ref on fewer rows",
        });
        let f = s(64, 4);
        let mk = |rng: &mut Rng, h: usize| {
            vec![
                Some(random(rng, &[1, c, d, h, w])),
                Some(Input(
                    vec![1, f, h, w],
                    segments(rng, 1, f, h, w, 0.05, 0.02),
                )),
            ]
        };
        // The reference SABF is the slowest: measure it on 8 rows.
        let hs8 = s(8, 4);
        let full = mk(&mut rng, h);
        let small = mk(&mut rng, hs8);
        v.push(Bench {
            name: "sabf_5d_1x64x48x64x128_s05d2",
            op: op(
                "SegAwareBilateralFilter",
                &attrs(&[("dilation", 2)], &[("sigma_s", 0.5), ("sigma_r", 0.1)]),
            ),
            bytes: bytes_of(&full, c * d * h * w),
            // filter + the weights (25 taps × F channels × 3 flops per pixel)
            flops: (c * d * h * w) as f64 * 25.0 * 2.0 + (h * w * 25 * f * 3) as f64,
            full,
            small,
            scale: h as f64 / hs8 as f64,
            muladd: false,
            write_bound: false,
            note: "ref on fewer rows",
        });
    }
    // DispNetC correlation and the PSMNet/GCNet concat volume at H/4.
    {
        let (c, dm) = (s(128, 5), s(48, 11));
        let full = vec![
            Some(random(&mut rng, &[1, c, h, w])),
            Some(random(&mut rng, &[1, c, h, w])),
        ];
        let small = vec![
            Some(random(&mut rng, &[1, c, h, w])),
            Some(random(&mut rng, &[1, c, h, w])),
        ];
        let pairs: usize = (0..dm).map(|d| w.saturating_sub(d)).sum::<usize>() * h;
        v.push(Bench {
            name: "corr1d_1x128x64x128_d48",
            op: op(
                "Correlation1D",
                &attrs(&[("max_disparity", dm as i64)], &[]),
            ),
            bytes: bytes_of(&full, dm * h * w),
            flops: (pairs * c * 2) as f64,
            full,
            small,
            scale: 1.0,
            muladd: false,
            write_bound: false,
            note: "ref at the full shape",
        });
        let c = s(32, 3);
        let full = vec![
            Some(random(&mut rng, &[1, c, h, w])),
            Some(random(&mut rng, &[1, c, h, w])),
        ];
        let small = vec![
            Some(random(&mut rng, &[1, c, h, w])),
            Some(random(&mut rng, &[1, c, h, w])),
        ];
        v.push(Bench {
            name: "ccv_1x32x64x128_d48",
            op: op(
                "ConcatCostVolume",
                &attrs(&[("max_disparity", dm as i64), ("mask_left", 0)], &[]),
            ),
            bytes: bytes_of(&full, 2 * c * dm * h * w),
            flops: 0.0,
            full,
            small,
            scale: 1.0,
            muladd: false,
            write_bound: true,
            note: "ref at the full shape",
        });
    }
    v
}

/// Per-iteration times recorded by the benchmark closures: (id, seconds).
/// SGA's plans, measured against each other and against the one `sga::run` picks.
const PLANS: [(&str, sga::Plan); 2] = [
    ("stored_2t", sga::Plan::Stored),
    ("recomputed_2t", sga::Plan::Recomputed),
];

impl Bench {
    /// The roofline bound (s) with bandwidth `band` (GB/s, the one that bounds this kernel's
    /// traffic) and compute peak `peak` (GFLOP/s, FMA or mul+add as the kernel computes), and
    /// which of the four binds it.
    fn bound(&self, band: f64, peak: f64) -> (f64, &'static str) {
        let (mem, compute) = (self.bytes / (band * 1e9), self.flops / (peak * 1e9));
        let by = match (mem >= compute, self.write_bound, self.muladd) {
            (true, true, _) => "streaming write",
            (true, false, _) => "triad",
            (false, _, true) => "mul+add",
            (false, _, false) => "FMA",
        };
        (mem.max(compute), by)
    }
}

/// Kernel calls each paired with probes of the machine just before it ([`paired_shares`]).
const PAIRS: usize = 9;

/// The probes' arrays, kept for the paired rounds.
struct Probes {
    triad: roofline::Triad,
    write: roofline::StreamWrite,
}

/// The kernel's share of its roofline bound with the machine as each call found it: [`PAIRS`]
/// rounds of one bandwidth probe, one compute probe and one call of `call`, each call set
/// against the bound from the probes just before it; sorted. On a VM whose neighbours move
/// the probes by a third within minutes, this pairs like with like where the run's probes
/// before and after can be far from the kernel's samples.
fn paired_shares(b: &Bench, probes: &mut Probes, mut call: impl FnMut()) -> Vec<f64> {
    let mut shares: Vec<f64> = (0..PAIRS)
        .map(|_| {
            let band = if b.write_bound {
                probes.write.once(2)
            } else {
                probes.triad.once(2)
            };
            // (a kernel without arithmetic, the cost volume, needs no compute probe)
            let peak = if b.flops > 0.0 {
                roofline::flops_once(2, b.muladd)
            } else {
                f64::INFINITY
            };
            let t = Instant::now();
            call();
            let dt = t.elapsed().as_secs_f64();
            b.bound(band, peak).0 / dt
        })
        .collect();
    shares.sort_by(f64::total_cmp);
    shares
}

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let full_size = std::env::args().any(|a| a == "--bench");
    let probe = || {
        if !full_size {
            return [f64::NAN; 4];
        }
        [
            roofline::triad(2),
            roofline::stream_write(2),
            roofline::flops(2, false),
            roofline::flops(2, true),
        ]
    };
    let before = probe();
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2))
        .configure_from_args();
    let all = benches(full_size);
    // a probe just before each kernel too: the kernel's own figures are set against the better
    // of the probes on either side of it (on a VM the probes move by half within an hour)
    let mut beside = Vec::with_capacity(all.len());
    let mut probes = full_size.then(|| Probes {
        triad: roofline::Triad::new(),
        write: roofline::StreamWrite::new(),
    });
    let mut paired = Vec::with_capacity(all.len());
    for b in &all {
        beside.push(if beside.is_empty() { before } else { probe() });
        // Inputs and output on 64-byte boundaries, as onnxruntime and dafc's tract adapter
        // allocate tensors (a `Vec`'s data is 16 bytes off one with glibc, and the kernels'
        // timings depend on it: LGA ×2 took 163–227 ms on such inputs, 139–147 aligned).
        let al: Vec<Option<(Vec<f32>, usize)>> = (b.full.iter())
            .map(|i| i.as_ref().map(|i| aligned_copy(&i.1)))
            .collect();
        let (fv, sv) = (aligned_views(&b.full, &al), views(&b.small));
        let n = out_len(&b.op, &fv);
        let mut buf = vec![0.0f32; n + 16];
        let off = buf.as_ptr().align_offset(64);
        let out = &mut buf[off..off + n];
        measure(&mut c, b.name, "optimized_2t", false, || {
            run_into(&b.op, &fv, out, Threads(2)).unwrap()
        });
        if let Some(p) = probes.as_mut() {
            paired.push(paired_shares(b, p, || {
                run_into(&b.op, &fv, out, Threads(2)).unwrap()
            }));
        }
        // the portable path (what aarch64 and x86 without AVX2 run), forced on this machine
        force_scalar(true);
        measure(&mut c, b.name, "portable_2t", true, || {
            run_into(&b.op, &fv, out, Threads(2)).unwrap()
        });
        force_scalar(false);
        if matches!(b.op, DafOp::SemiGlobalAggregation(_)) {
            // the AVX2 path's two plans for the down scan, forced (the row above lets it choose)
            let x = fv[0].expect("SGA has all inputs");
            let g = [1, 2, 3, 4].map(|i| fv[i].expect("SGA has all inputs").data);
            for (id, plan) in PLANS {
                measure(&mut c, b.name, id, false, || {
                    sga::run_planned(x.shape, x.data, g, out, Threads(2), plan)
                });
            }
        }
        drop(buf);
        measure(&mut c, b.name, "reference", false, || {
            std::hint::black_box(b.op.reference(&sv).unwrap());
        });
    }
    c.final_summary();
    if !full_size {
        return;
    }
    let after = probe();
    let show = |p: [f64; 4]| {
        format!(
            "{:.1} GB/s triad, {:.1} GB/s streaming write, {:.1} GFLOP/s FMA, {:.1} GFLOP/s mul+add (2 threads)",
            p[0], p[1], p[2], p[3]
        )
    };
    println!("\nroofline probe before: {}", show(before));
    println!("roofline probe after:  {}", show(after));
    beside.push(after);
    let better = |i: usize| before[i].max(after[i]);
    let (bw, wbw, fma, muladd) = (
        env_f64("DAFC_TRIAD_GBS", better(0)),
        env_f64("DAFC_WRITE_GBS", better(1)),
        env_f64("DAFC_PEAK_GFLOPS", better(2)),
        env_f64("DAFC_MULADD_GFLOPS", better(3)),
    );
    println!(
        "roofline used: {bw:.1} GB/s triad, {wbw:.1} GB/s streaming write, {fma:.1} GFLOP/s FMA, {muladd:.1} GFLOP/s mul+add"
    );
    // the roofline bound (s) of `b` and what binds it, with probe values `p`
    let bound_of = |b: &Bench, p: [f64; 4]| {
        let band = if b.write_bound { p[1] } else { p[0] };
        b.bound(band, if b.muladd { p[3] } else { p[2] })
    };
    println!("| kernel | optimized 2t (ms) | reference (ms, scaled) | speed-up | GB/s | GFLOP/s | roofline bound (ms) | bound by | % of roofline | best sample (ms) | best, % of roofline | % of roofline, probes beside it (best) | reference measured |");
    println!("|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---|");
    let used = [bw, wbw, fma, muladd];
    // the probes on either side of kernel i (the overrides above, where given, win)
    let near = |i: usize| -> [f64; 4] {
        let names = [
            "DAFC_TRIAD_GBS",
            "DAFC_WRITE_GBS",
            "DAFC_PEAK_GFLOPS",
            "DAFC_MULADD_GFLOPS",
        ];
        std::array::from_fn(|k| env_f64(names[k], beside[i][k].max(beside[i + 1][k])))
    };
    for (i, b) in all.iter().enumerate() {
        let t = median(&format!("{}/optimized_2t", b.name));
        let tb = best(&format!("{}/optimized_2t", b.name));
        let r = median(&format!("{}/reference", b.name)) * b.scale;
        let (bound, by) = bound_of(b, used);
        let (bound_near, _) = bound_of(b, near(i));
        println!(
            "| {} | {:.2} | {:.1} | {:.1}x | {:.1} | {:.1} | {:.2} | {by} | {:.0}% | {:.2} | {:.0}% | {:.0}% ({:.0}%) | {} |",
            b.name,
            t * 1e3,
            r * 1e3,
            r / t,
            b.bytes / t / 1e9,
            b.flops / t / 1e9,
            bound * 1e3,
            100.0 * bound / t,
            tb * 1e3,
            100.0 * bound / tb,
            100.0 * bound_near / t,
            100.0 * bound_near / tb,
            b.note
        );
    }
    println!("\nprobes beside each kernel (triad GB/s, write GB/s, FMA GFLOP/s, mul+add GFLOP/s: better of the two on either side)");
    for (i, b) in all.iter().enumerate() {
        let p = near(i);
        println!(
            "- {}: {:.1} / {:.1} / {:.1} / {:.1}",
            b.name, p[0], p[1], p[2], p[3]
        );
    }
    println!(
        "\n| kernel, 2 threads | % of roofline, each call paired with probes just before it (median of {PAIRS}) | lowest – highest |"
    );
    println!("|---|---:|---:|");
    for (b, s) in all.iter().zip(&paired) {
        println!(
            "| {} | {:.0}% | {:.0}% – {:.0}% |",
            b.name,
            100.0 * s[PAIRS / 2],
            100.0 * s[0],
            100.0 * s[PAIRS - 1]
        );
    }
    println!("\n| kernel, 2 threads | portable path (ms) | × reference | AVX2 path × portable |");
    println!("|---|---:|---:|---:|");
    for b in &all {
        let p = median(&format!("{}/portable_2t", b.name));
        let t = median(&format!("{}/optimized_2t", b.name));
        let r = median(&format!("{}/reference", b.name)) * b.scale;
        println!(
            "| {} | {:.2} | {:.1}x | {:.1}x |",
            b.name,
            p * 1e3,
            r / p,
            p / t
        );
    }
    println!("\n| SGA kernel, 2 threads | as run (ms) | stored (ms) | recomputed (ms) | recomputed / stored |");
    println!("|---|---:|---:|---:|---:|");
    for b in all
        .iter()
        .filter(|b| matches!(b.op, DafOp::SemiGlobalAggregation(_)))
    {
        let t = |id: &str| median(&format!("{}/{id}", b.name)) * 1e3;
        let (auto, st, re) = (t("optimized_2t"), t(PLANS[0].0), t(PLANS[1].0));
        println!(
            "| {} | {auto:.2} | {st:.2} | {re:.2} | {:.3} |",
            b.name,
            re / st
        );
    }
}
