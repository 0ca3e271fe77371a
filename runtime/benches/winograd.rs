//! Criterion benchmark of [`WinogradConv3d`] and [`WinogradConv2d`] (2 threads) against tract's
//! own ONNX `Conv` on the same shape (a one-node model, weights and bias as initializers,
//! `into_optimized()`, run on a 2-thread tract executor exactly as `runtime/src/tract/session.rs`
//! does), at the 3-D convolutions of PSMNet and GANet (n = 1, 3×3×3, stride 1, pad 1) and the
//! 2-D 3×3 ones of PSMNet's feature extraction at a 256×512 input (H/2 and H/4).
//!
//! `cargo bench -p dafc-runtime --bench winograd` runs the network shapes and prints a summary:
//! milliseconds, the ratio, and the *effective* GFLOP/s — the direct convolution's count,
//! 2·27·cin·cout (2-D: 2·9·cin·cout) flops per output voxel, over the measured time (Winograd does 3.375× fewer
//! multiplications, 2.25× in 2-D, so it can exceed the FMA peak) — also as % of the machine's FMA peak
//! (`DAFC_PEAK_GFLOPS`, default 94: the `kernels` bench's probe at 2 threads, quiet machine).
//! `DAFC_WINO_BIG=1` adds the 32→32 96×128×256 volume.
//! Without `--bench` (`cargo test --benches`) only a tiny smoke shape runs.
//!
//! Each shape also prints the largest difference between the two outputs (a sanity check on
//! real sizes; the kernel's tests compare with an f64 oracle), and the kernel's portable path
//! (forced: what aarch64 and x86 CPUs without AVX2 run) against tract's convolution.

mod bench_support;

use bench_support::{initializer, ints, measure, median, one_node_model, values};
use criterion::Criterion;
use dafc_runtime::kernels::winograd::{WinogradConv2d, WinogradConv3d};
use dafc_runtime::kernels::{simd::force_scalar, Threads};
use std::sync::Arc;
use std::time::Duration;
use tract_linalg::multithread::{multithread_tract_scope, Executor};
use tract_onnx::pb;
use tract_onnx::prelude::*;

const THREADS: usize = 2;

struct Shape {
    name: &'static str,
    cin: usize,
    cout: usize,
    /// 0: a 2-D convolution over h × w
    d: usize,
    h: usize,
    w: usize,
}

impl Shape {
    fn spatial(&self) -> Vec<usize> {
        if self.d == 0 {
            vec![self.h, self.w]
        } else {
            vec![self.d, self.h, self.w]
        }
    }

    fn taps(&self) -> usize {
        3usize.pow(self.spatial().len() as u32)
    }

    /// `[1, c, spatial…]`
    fn dims(&self, c: usize) -> Vec<usize> {
        [1, c].into_iter().chain(self.spatial()).collect()
    }
}

/// Either kernel.
enum Kernel {
    D2(WinogradConv2d),
    D3(WinogradConv3d),
}

impl Kernel {
    fn new(s: &Shape, wt: &[f32], b: &[f32]) -> Kernel {
        if s.d == 0 {
            Kernel::D2(WinogradConv2d::new(wt, s.cout, s.cin, Some(b), false).unwrap())
        } else {
            Kernel::D3(WinogradConv3d::new(wt, s.cout, s.cin, Some(b), false).unwrap())
        }
    }

    fn run(&self, xs: &[usize], x: &[f32], out: &mut [f32]) {
        let t = Threads(THREADS);
        match self {
            Kernel::D2(k) => k.run(xs.try_into().unwrap(), x, out, t).unwrap(),
            Kernel::D3(k) => k.run(xs.try_into().unwrap(), x, out, t).unwrap(),
        }
    }
}

/// tract's optimized plan of `Y = Conv(X, W, B)` with a concrete input shape.
fn tract_conv(s: &Shape, wt: &[f32], b: &[f32]) -> TractResult<Arc<TypedRunnableModel>> {
    let node = pb::NodeProto {
        input: vec!["X".into(), "W".into(), "B".into()],
        output: vec!["Y".into()],
        name: "conv".into(),
        op_type: "Conv".into(),
        attribute: {
            let k = s.spatial().len();
            vec![
                ints("kernel_shape", &vec![3; k]),
                ints("pads", &vec![1; 2 * k]),
                ints("strides", &vec![1; k]),
                ints("dilations", &vec![1; k]),
            ]
        },
        ..Default::default()
    };
    let w_dims: Vec<usize> = [s.cout, s.cin]
        .into_iter()
        .chain(vec![3; s.spatial().len()])
        .collect();
    let proto = one_node_model(
        node,
        vec![
            initializer("W", &w_dims, wt.to_vec()),
            initializer("B", &[s.cout], b.to_vec()),
        ],
        &s.dims(s.cin),
        &s.dims(s.cout),
    );
    tract_onnx::onnx()
        .model_for_proto_model(&proto)?
        .into_optimized()?
        .into_runnable()
}

fn executor() -> Executor {
    rayon::ThreadPoolBuilder::new()
        .num_threads(THREADS)
        .build()
        .map_or(Executor::SingleThread, |p| {
            Executor::MultiThread(Arc::new(p))
        })
}

fn main() {
    let full_size = std::env::args().any(|a| a == "--bench");
    let big = std::env::var("DAFC_WINO_BIG").is_ok_and(|v| v == "1");
    let peak = std::env::var("DAFC_PEAK_GFLOPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(94.0f64);
    let sh = |name, cin, cout, d, h, w| Shape {
        name,
        cin,
        cout,
        d,
        h,
        w,
    };
    let mut shapes = if full_size {
        vec![
            sh("psmnet_64to32_48x64x128", 64, 32, 48, 64, 128),
            sh("psmnet_32to32_48x64x128", 32, 32, 48, 64, 128),
            sh("psmnet_64to64_24x32x64", 64, 64, 24, 32, 64),
            sh("psmnet_64to64_12x16x32", 64, 64, 12, 16, 32),
            sh("ganet_32to32_65x96x176", 32, 32, 65, 96, 176),
            // PSMNet feature extraction at 256×512: firstconv/layer1 at H/2, layer2/3 and
            // lastconv at H/4 (layer4 is dilated and stays on tract's Conv).
            sh("psmnet2d_32to32_128x256", 32, 32, 0, 128, 256),
            sh("psmnet2d_64to64_64x128", 64, 64, 0, 64, 128),
            sh("psmnet2d_64to128_64x128", 64, 128, 0, 64, 128),
            sh("psmnet2d_128to128_64x128", 128, 128, 0, 64, 128),
            sh("psmnet2d_320to128_64x128", 320, 128, 0, 64, 128),
        ]
    } else {
        vec![
            sh("smoke_5to3_3x5x9", 5, 3, 3, 5, 9),
            sh("smoke2d_5to3_5x9", 5, 3, 0, 5, 9),
        ]
    };
    if full_size && big {
        shapes.push(sh("big_32to32_96x128x256", 32, 32, 96, 128, 256));
    }
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(200))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    let exec = executor();

    let mut diffs = Vec::new();
    for s in &shapes {
        let vox: usize = s.spatial().iter().product();
        let x = values(s.cin * vox, 1, 1.0);
        let wt = values(s.cout * s.cin * s.taps(), 2, 0.1);
        let b = values(s.cout, 3, 0.1);
        let conv = Kernel::new(s, &wt, &b);
        let xs = s.dims(s.cin);
        let mut out = vec![0.0f32; s.cout * vox];
        let plan = tract_conv(s, &wt, &b).expect("tract's Conv plan");
        let input: TValue = tract_ndarray::Array::from_shape_vec(xs.clone(), x.clone())
            .unwrap()
            .into_tensor()
            .into();
        let run_tract =
            || multithread_tract_scope(exec.clone(), || plan.run(tvec![input.clone()])).unwrap();
        // Sanity: the two agree on the real shape.
        conv.run(&xs, &x, &mut out);
        let y = run_tract();
        let y = y[0].try_as_plain_ram().unwrap();
        let y = y.as_slice::<f32>().unwrap();
        let diff = y
            .iter()
            .zip(&out)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        let peak_y = y.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        diffs.push((diff, peak_y));
        measure(&mut c, s.name, "dafc_winograd_2t", true, || {
            conv.run(&xs, &x, &mut out)
        });
        measure(&mut c, s.name, "tract_conv_2t", true, || {
            std::hint::black_box(run_tract());
        });
        // the portable path (what aarch64 runs in place of tract's NEON convolution), forced
        force_scalar(true);
        measure(&mut c, s.name, "dafc_winograd_portable_2t", true, || {
            conv.run(&xs, &x, &mut out)
        });
        force_scalar(false);
    }
    c.final_summary();
    println!("\nFMA peak used for %: {peak:.0} GFLOP/s (DAFC_PEAK_GFLOPS); effective = 2·taps·cin·cout flops per output / time");
    println!("| shape (n=1) | dafc Winograd 2t (ms) | tract Conv 2t (ms) | tract / dafc | dafc eff. GFLOP/s | % of peak | tract GFLOP/s | max |dafc − tract| (max |y|) | dafc portable 2t (ms) | tract / portable |");
    println!("|---|---:|---:|---:|---:|---:|---:|---|---:|---:|");
    for (s, (diff, py)) in shapes.iter().zip(&diffs) {
        let t = median(&format!("{}/dafc_winograd_2t", s.name));
        let r = median(&format!("{}/tract_conv_2t", s.name));
        let p = median(&format!("{}/dafc_winograd_portable_2t", s.name));
        let vox: usize = s.spatial().iter().product();
        let flops = 2.0 * s.taps() as f64 * (s.cin * s.cout * vox) as f64;
        println!(
            "| {} | {:.1} | {:.1} | {:.2}x | {:.1} | {:.0}% | {:.1} | {:.1e} ({:.1}) | {:.1} | {:.2}x |",
            s.name,
            t * 1e3,
            r * 1e3,
            r / t,
            flops / t / 1e9,
            100.0 * flops / t / 1e9 / peak,
            flops / r / 1e9,
            diff,
            py,
            p * 1e3,
            r / p
        );
    }
}
