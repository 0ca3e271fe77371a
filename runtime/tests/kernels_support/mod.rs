//! Shared helpers of the kernel tests: a seeded generator, input builders, and the comparison
//! of an optimized kernel with the reference kernel of `dafc-ops`.
#![allow(dead_code)]

pub mod cases;

use dafc_ops::{AttrMap, DafOp, TensorView};
use dafc_runtime::kernels::{run_into, Threads};

/// xorshift64* — small, seeded, reproducible.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    /// Roughly N(0, 1) (Irwin–Hall of 4).
    pub fn normal(&mut self) -> f32 {
        (0..4).map(|_| self.unit()).sum::<f32>() * 1.732 - 3.464
    }
    /// Uniform integer in lo..=hi.
    pub fn range(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.next_u64() % (hi - lo + 1) as u64) as usize
    }
    pub fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.range(0, xs.len() - 1)]
    }
    pub fn normals(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.normal()).collect()
    }
}

/// `F.normalize(p=1)` of `v` viewed as [outer, taps, inner] over the taps axis.
pub fn l1_normalise(v: &mut [f32], outer: usize, taps: usize, inner: usize) {
    for o in 0..outer {
        for i in 0..inner {
            let idx = |t: usize| (o * taps + t) * inner + i;
            let s: f32 = (0..taps).map(|t| v[idx(t)].abs()).sum();
            for t in 0..taps {
                v[idx(t)] /= s.max(1e-12);
            }
        }
    }
}

/// A piecewise-constant feature field plus noise: [N,F,H,W] with a vertical and a diagonal
/// segment edge, so bilateral/adaptive weights are neither all ~0 nor all ~1.
pub fn segments(
    rng: &mut Rng,
    n: usize,
    f: usize,
    h: usize,
    w: usize,
    level: f32,
    noise: f32,
) -> Vec<f32> {
    let seg: Vec<f32> = (0..3 * f).map(|_| rng.normal() * level).collect();
    let mut v = Vec::with_capacity(n * f * h * w);
    for _ in 0..n {
        for fi in 0..f {
            for y in 0..h {
                for x in 0..w {
                    let s = if x < w / 2 {
                        0
                    } else if x + y < h + w / 2 {
                        1
                    } else {
                        2
                    };
                    v.push(seg[s * f + fi] + noise * rng.normal());
                }
            }
        }
    }
    v
}

/// An owned input: shape and data.
pub struct Input(pub Vec<usize>, pub Vec<f32>);

impl Input {
    pub fn view(&self) -> TensorView<'_> {
        TensorView::new(&self.0, &self.1)
    }
}

pub fn random(rng: &mut Rng, shape: &[usize]) -> Input {
    Input(shape.to_vec(), rng.normals(shape.iter().product()))
}

/// How the optimized result must agree with the reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Agreement {
    /// identical bits (NaN = NaN)
    Exact,
    /// `|opt − ref| ≤ 1e−5 · max(1, max|ref|)` (the contract tolerance)
    Close,
}

/// Run `op` through the reference kernel and through the optimized kernel at 1 and 2 threads
/// (into NaN-filled buffers, so every element must be written) and compare.
pub fn check(op: &DafOp, inputs: &[Option<&Input>], agreement: Agreement, label: &str) {
    let run = |views: &[Option<TensorView>], out: &mut [f32], threads| {
        run_into(op, views, out, threads).map_err(|e| e.to_string())
    };
    check_with(op, inputs, agreement, label, run);
}

/// [`check`] of an optimized kernel called by `run` (views of the inputs, the output, threads).
pub fn check_with(
    op: &DafOp,
    inputs: &[Option<&Input>],
    agreement: Agreement,
    label: &str,
    run: impl Fn(&[Option<TensorView>], &mut [f32], Threads) -> Result<(), String>,
) {
    let views: Vec<Option<TensorView>> = inputs.iter().map(|i| i.map(|i| i.view())).collect();
    let want = op
        .reference(&views)
        .unwrap_or_else(|e| panic!("{label}: reference rejected the case: {e}"));
    let max_ref = want.data.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let tol = 1e-5 * max_ref.max(1.0);
    let n = want.data.len();
    // Outputs on a 64-byte boundary (as onnxruntime and the tract adapter allocate them; kernels
    // may take streaming-store paths there) and 4 bytes past one.
    let mut buf = vec![f32::NAN; n + 32];
    let line = buf.as_ptr().align_offset(64);
    for threads in [1, 2] {
        for (align, off) in [("aligned", line), ("misaligned", line + 1)] {
            let got = &mut buf[off..off + n];
            got.fill(f32::NAN);
            run(&views, got, Threads(threads)).unwrap_or_else(|e| panic!("{label}: {e}"));
            for (i, (g, w)) in got.iter().zip(&want.data).enumerate() {
                let ok = match agreement {
                    Agreement::Exact => g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan()),
                    Agreement::Close => (g - w).abs() <= tol,
                };
                assert!(ok, "{label} (threads {threads}, {align} output): element {i} of {:?}: got {g}, reference {w} (tolerance {tol:e}, {agreement:?})", want.shape);
            }
        }
    }
}

pub fn attrs(ints: &[(&str, i64)], floats: &[(&str, f32)]) -> AttrMap {
    let mut a = AttrMap::new();
    for &(k, v) in ints {
        a = a.int(k, v);
    }
    for &(k, v) in floats {
        a = a.float(k, v);
    }
    a
}

pub fn op(op_type: &str, a: &AttrMap) -> DafOp {
    DafOp::from_attributes(op_type, a).unwrap_or_else(|e| panic!("{op_type}: {e}"))
}
