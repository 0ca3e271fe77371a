//! Criterion benchmark of the polyphase transposed convolution (`kernels::deconv`, reached
//! through the load-time rewrite) against each runtime's own `ConvTranspose`, in the same run:
//! a one-node model (weights and bias as initializers) loaded by [`Session`] with
//! `rewrite` on and off, on tract and (when `ORT_DYLIB_PATH` or `.venv/ort_dylib_path` gives an
//! onnxruntime) on onnxruntime, 2 threads.
//!
//! Shapes: the networks' 3-D upsampling layers at a 256×512 input (GANet 288×528):
//! GANet 64→32 k (3,4,4) on [1,64,33,48,88], PSMNet 64→64 k 3 (output padding 1) on
//! [1,64,12,16,32], GCNet 128→64 k 3 on [1,128,12,16,32].
//!
//! `cargo bench -p dafc-runtime --bench deconv` prints a summary: the fastest iteration of each
//! variant in milliseconds, the
//! rewrite's speed-up on each runtime, effective GFLOP/s (2·cin·cout·k³ per input voxel, the
//! direct scatter's count) and the largest difference between the rewritten and native outputs.
//! Without `--bench` (`cargo test --benches`) only a tiny smoke shape runs.

mod bench_support;

use bench_support::{initializer, ints, one_node_model, values};
use criterion::{Criterion, SamplingMode};
use dafc_runtime::{Backend, NamedTensor, Session, SessionOptions, Threads};
use prost::Message;
use std::time::{Duration, Instant};
use tract_onnx::pb;

struct Shape {
    name: &'static str,
    x: [usize; 5],
    cout: usize,
    kernel: [usize; 3],
    output_padding: usize,
}

impl Shape {
    fn output(&self) -> [usize; 5] {
        let o = |i: usize| (self.x[2 + i] - 1) * 2 + self.kernel[i] + self.output_padding - 2;
        [self.x[0], self.cout, o(0), o(1), o(2)]
    }

    fn flops(&self) -> f64 {
        let k: usize = self.kernel.iter().product();
        2.0 * (self.x.iter().product::<usize>() * self.cout * k) as f64
    }
}

/// `Y = ConvTranspose(X, W, B)`, strides 2, pads 1.
fn model(s: &Shape) -> Vec<u8> {
    let [k0, k1, k2] = s.kernel;
    let cin = s.x[1];
    let w = values(cin * s.cout * k0 * k1 * k2, 7, 0.05);
    let node = pb::NodeProto {
        name: "deconv".into(),
        op_type: "ConvTranspose".into(),
        input: vec!["X".into(), "W".into(), "B".into()],
        output: vec!["Y".into()],
        attribute: vec![
            ints("kernel_shape", &s.kernel.map(|k| k as i64)),
            ints("strides", &[2; 3]),
            ints("pads", &[1; 6]),
            ints("output_padding", &[s.output_padding as i64; 3]),
        ],
        ..Default::default()
    };
    one_node_model(
        node,
        vec![
            initializer("W", &[cin, s.cout, k0, k1, k2], w),
            initializer("B", &[s.cout], values(s.cout, 9, 0.1)),
        ],
        &s.x,
        &s.output(),
    )
    .encode_to_vec()
}

fn session(bytes: &[u8], backend: Backend, rewrite: bool) -> Option<Session> {
    let opts = SessionOptions {
        backend,
        threads: Threads(2),
        rewrite,
        ..Default::default()
    };
    match Session::from_bytes(bytes, "deconv.onnx", opts) {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("skipping {backend:?} (rewrite {rewrite}): {e:#}");
            None
        }
    }
}

fn main() {
    let full = std::env::args().any(|a| a == "--bench");
    let shapes = if full {
        vec![
            Shape {
                name: "ganet_64to32_k344_33x48x88",
                x: [1, 64, 33, 48, 88],
                cout: 32,
                kernel: [3, 4, 4],
                output_padding: 0,
            },
            Shape {
                name: "psmnet_64to64_k3_12x16x32",
                x: [1, 64, 12, 16, 32],
                cout: 64,
                kernel: [3, 3, 3],
                output_padding: 1,
            },
            Shape {
                name: "gcnet_128to64_k3_12x16x32",
                x: [1, 128, 12, 16, 32],
                cout: 64,
                kernel: [3, 3, 3],
                output_padding: 1,
            },
        ]
    } else {
        vec![Shape {
            name: "smoke_4to3_k344_3x4x5",
            x: [1, 4, 3, 4, 5],
            cout: 3,
            kernel: [3, 4, 4],
            output_padding: 0,
        }]
    };
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(if full { 8 } else { 1 }))
        .configure_from_args();
    let mut summary = Vec::new();
    for s in &shapes {
        let bytes = model(s);
        let x: NamedTensor = (
            "X".into(),
            s.x.to_vec(),
            values(s.x.iter().product(), 3, 1.0),
        );
        let mut group = c.benchmark_group(format!("deconv/{}", s.name));
        group.sampling_mode(SamplingMode::Flat);
        let mut row = vec![];
        for backend in [Backend::Tract, Backend::Ort] {
            let mut outs = vec![];
            for rewrite in [true, false] {
                let Some(mut sess) = session(&bytes, backend, rewrite) else {
                    continue;
                };
                let id = format!("{backend:?}_{}", if rewrite { "dafc" } else { "native" });
                let mut best = f64::INFINITY;
                group.bench_function(&id, |b| {
                    b.iter(|| {
                        let t = Instant::now();
                        let out = sess.run(vec![x.clone()]).expect("run");
                        best = best.min(t.elapsed().as_secs_f64());
                        out
                    })
                });
                outs.push(sess.run(vec![x.clone()]).expect("run").remove(0).2);
                row.push((backend, rewrite, best));
            }
            if let [a, b] = &outs[..] {
                let d = a.iter().zip(b).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
                println!("{} {backend:?}: max |dafc - native| = {d:.2e}", s.name);
            }
        }
        group.finish();
        summary.push((s, row));
    }
    println!("\n| shape | runtime | dafc ms | native ms | speed-up | dafc eff. GFLOP/s |");
    println!("|---|---|---:|---:|---:|---:|");
    for (s, row) in &summary {
        for backend in [Backend::Tract, Backend::Ort] {
            let t = |rw: bool| {
                row.iter()
                    .find(|(b, r, _)| *b == backend && *r == rw)
                    .map(|x| x.2)
            };
            if let (Some(d), Some(n)) = (t(true), t(false)) {
                println!(
                    "| {} | {backend:?} | {:.1} | {:.1} | {:.2}× | {:.1} |",
                    s.name,
                    d * 1e3,
                    n * 1e3,
                    n / d,
                    s.flops() / d / 1e9
                );
            }
        }
    }
}
