//! What the 3-D and 2-D kernels' tests share: an independent oracle (a direct convolution in
//! f64 with explicit zero padding, for any spatial rank), random cases, and the error bound.
//!
//! Error bound: `tol = 1e-5 · sqrt(cin) · max(1, max|ref|)`. Why: each output sums 3^r·cin
//! products; Winograd adds a few roundings per point in the transforms (coefficients ±1, ½;
//! values grow by ≤ 4^r in V and shrink back in the output transform), and f32 roundings of
//! random sign accumulate like sqrt(terms), so the error is ~ a few ulp(max|value|) ·
//! sqrt(3^r·cin), i.e. ~1e-6 · sqrt(cin) · |ref| — 10× below `tol`. A real bug is far above it:
//! one voxel's shift, a swapped axis, a missing edge tile or a missing (channel, tap) product
//! changes an output by ~|x|·|w| ≈ 0.1–1 while `tol` stays ≤ 1e-5 · 6 · 30 ≈ 2e-3 at cin = 32
//! (each kernel's `shifted_output_fails` test checks that a one-voxel shift is caught).

use super::{WinogradConv2d, WinogradConv3d};
use crate::kernels::Threads;
use dafc_ops::OpError;

/// A tiny deterministic LCG (no dependency): uniform in [-1, 1).
pub(super) struct Lcg(pub(super) u64);

impl Lcg {
    pub(super) fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    pub(super) fn below(&mut self, n: usize) -> usize {
        ((self.next() + 1.0) * 0.5 * n as f32) as usize % n
    }

    pub(super) fn vec(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.next()).collect()
    }
}

/// A kernel under test: its input shape [N, C, spatial…] and how the tests build and run it.
pub(super) trait Kernel: Sized {
    type Shape: Copy + AsRef<[usize]> + std::fmt::Debug;
    fn build(wt: &[f32], cout: usize, cin: usize, bias: Option<&[f32]>, relu: bool) -> Self;
    fn run_with(
        &self,
        s: Self::Shape,
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError>;
    fn run_parts_with(
        &self,
        s: Self::Shape,
        parts: &[(&[f32], usize)],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError>;
    /// The op name its errors carry.
    const OP: &'static str;
}

impl Kernel for WinogradConv3d {
    type Shape = [usize; 5];
    fn build(wt: &[f32], cout: usize, cin: usize, bias: Option<&[f32]>, relu: bool) -> Self {
        WinogradConv3d::new(wt, cout, cin, bias, relu).unwrap()
    }
    fn run_with(
        &self,
        s: [usize; 5],
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        WinogradConv3d::run_with(self, s, x, out, threads, avx)
    }
    fn run_parts_with(
        &self,
        s: [usize; 5],
        parts: &[(&[f32], usize)],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        WinogradConv3d::run_parts_with(self, s, parts, out, threads, avx)
    }
    const OP: &'static str = "WinogradConv3d";
}

impl Kernel for WinogradConv2d {
    type Shape = [usize; 4];
    fn build(wt: &[f32], cout: usize, cin: usize, bias: Option<&[f32]>, relu: bool) -> Self {
        WinogradConv2d::new(wt, cout, cin, bias, relu).unwrap()
    }
    fn run_with(
        &self,
        s: [usize; 4],
        x: &[f32],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        WinogradConv2d::run_with(self, s, x, out, threads, avx)
    }
    fn run_parts_with(
        &self,
        s: [usize; 4],
        parts: &[(&[f32], usize)],
        out: &mut [f32],
        threads: Threads,
        avx: bool,
    ) -> Result<(), OpError> {
        WinogradConv2d::run_parts_with(self, s, parts, out, threads, avx)
    }
    const OP: &'static str = "WinogradConv2d";
}

/// Direct 3×…×3 convolution (stride 1, padding 1) in f64 with explicit zero padding, for an
/// input [N, cin, spatial…] of up to 3 spatial axes; weights [cout, cin, 3, …].
pub(super) fn oracle(
    s: &[usize],
    x: &[f32],
    wt: &[f32],
    cout: usize,
    bias: Option<&[f32]>,
    relu: bool,
) -> Vec<f64> {
    let (n, cin, sp) = (s[0], s[1], &s[2..]);
    assert!(sp.len() <= 3);
    let vol: usize = sp.iter().product();
    let taps = 3usize.pow(sp.len() as u32);
    // the coordinates of flat index i over the extents `ext` (row-major)
    let unravel = |mut i: usize, ext: &[usize]| -> [usize; 3] {
        let mut c = [0; 3];
        for a in (0..ext.len()).rev() {
            c[a] = i % ext[a];
            i /= ext[a];
        }
        c
    };
    // flat input index of output point `p` moved by tap `k` (offsets −1, 0, 1), None in the padding
    let source = |p: &[usize; 3], k: &[usize; 3]| -> Option<usize> {
        let mut idx = 0;
        for a in 0..sp.len() {
            let q = (p[a] + k[a]).checked_sub(1).filter(|&q| q < sp[a])?;
            idx = idx * sp[a] + q;
        }
        Some(idx)
    };
    let three = [3; 3];
    let mut out = vec![0.0f64; n * cout * vol];
    for ni in 0..n {
        for o in 0..cout {
            for pi in 0..vol {
                let p = unravel(pi, sp);
                let mut acc = bias.map_or(0.0, |b| f64::from(b[o]));
                for c in 0..cin {
                    for t in 0..taps {
                        let k = unravel(t, &three[..sp.len()]);
                        if let Some(q) = source(&p, &k) {
                            acc += f64::from(wt[(o * cin + c) * taps + t])
                                * f64::from(x[(ni * cin + c) * vol + q]);
                        }
                    }
                }
                if relu {
                    acc = acc.max(0.0);
                }
                out[(ni * cout + o) * vol + pi] = acc;
            }
        }
    }
    out
}

/// One case, with its inputs and the oracle's output.
pub(super) struct Case<K: Kernel> {
    pub(super) s: K::Shape,
    pub(super) cout: usize,
    pub(super) x: Vec<f32>,
    pub(super) wt: Vec<f32>,
    pub(super) bias: Option<Vec<f32>>,
    pub(super) relu: bool,
    pub(super) want: Vec<f64>,
}

impl<K: Kernel> Case<K> {
    pub(super) fn new(
        rng: &mut Lcg,
        s: K::Shape,
        cout: usize,
        with_bias: bool,
        relu: bool,
    ) -> Self {
        let dims = s.as_ref();
        let x = rng.vec(dims.iter().product());
        let wt = rng.vec(cout * dims[1] * 3usize.pow(dims.len() as u32 - 2));
        let bias = with_bias.then(|| rng.vec(cout));
        let mut c = Case {
            s,
            cout,
            x,
            wt,
            bias,
            relu,
            want: Vec::new(),
        };
        c.recompute();
        c
    }

    /// The oracle's output again, after a test changed the inputs.
    pub(super) fn recompute(&mut self) {
        let (s, x, wt) = (self.s.as_ref(), &self.x, &self.wt);
        self.want = oracle(s, x, wt, self.cout, self.bias.as_deref(), self.relu);
    }

    pub(super) fn conv(&self) -> K {
        K::build(
            &self.wt,
            self.cout,
            self.s.as_ref()[1],
            self.bias.as_deref(),
            self.relu,
        )
    }

    pub(super) fn out_len(&self) -> usize {
        let s = self.s.as_ref();
        s[0] * self.cout * s[2..].iter().product::<usize>()
    }

    pub(super) fn run(&self, threads: usize, avx: bool) -> Vec<f32> {
        // NaN-filled: every element must be written.
        let mut out = vec![f32::NAN; self.out_len()];
        self.conv()
            .run_with(self.s, &self.x, &mut out, Threads(threads), avx)
            .unwrap();
        out
    }

    fn tol(&self) -> f64 {
        let peak = self.want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        1e-5 * (self.s.as_ref()[1] as f64).sqrt() * peak
    }

    /// max |got − want| / tol (must be < 1).
    pub(super) fn rel_err(&self, got: &[f32]) -> f64 {
        assert_eq!(got.len(), self.want.len());
        let e = got
            .iter()
            .zip(&self.want)
            .map(|(g, w)| {
                if g.is_finite() {
                    (f64::from(*g) - w).abs()
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0f64, f64::max);
        e / self.tol()
    }

    pub(super) fn check(&self, got: &[f32], what: &str) -> f64 {
        let r = self.rel_err(got);
        assert!(
            r < 1.0,
            "{what}: shape {:?} cout {} bias {} relu {}: max error {:.3}·tol (tol {:.2e})",
            self.s,
            self.cout,
            self.bias.is_some(),
            self.relu,
            r,
            self.tol()
        );
        r
    }
}

/// Both instruction-set paths (the AVX2 one only where the CPU has it) against the oracle, and
/// 1 vs 2 threads bit-equal on each. Returns the worst error / tol.
pub(super) fn check_case<K: Kernel>(c: &Case<K>) -> f64 {
    let mut worst = 0.0f64;
    for avx in [true, false] {
        let one = c.run(1, avx);
        worst = worst.max(c.check(&one, if avx { "simd" } else { "scalar" }));
        let two = c.run(2, avx);
        assert!(
            one.iter()
                .zip(&two)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "1 and 2 threads differ: shape {:?} cout {} avx {avx}",
            c.s,
            c.cout
        );
    }
    worst
}

/// The input an [`OpError::Input`] of `op` names.
pub(super) fn input_of(e: OpError, op: &str) -> &'static str {
    match e {
        OpError::Input { op: o, input, .. } => {
            assert_eq!(o, op);
            input
        }
        other => panic!("unexpected error {other:?}"),
    }
}

/// `x` ([n, c, spatial…]) split along the channels at `at`: the two parts of a concatenation.
pub(super) fn split_channels(x: &[f32], n: usize, c: usize, at: usize) -> [Vec<f32>; 2] {
    let plane = x.len() / (n * c);
    let mut parts = [Vec::new(), Vec::new()];
    for item in x.chunks_exact(c * plane) {
        parts[0].extend_from_slice(&item[..at * plane]);
        parts[1].extend_from_slice(&item[at * plane..]);
    }
    parts
}

/// The convolution of a channel concatenation read in place (`run_parts`, at every split
/// point of each shape): bit-identical to the convolution of the concatenated tensor, on both
/// instruction sets.
pub(super) fn check_parts<K: Kernel>(rng: &mut Lcg, shapes: &[K::Shape]) {
    for &s in shapes {
        let case = Case::<K>::new(rng, s, 6, true, true);
        let (n, c) = (s.as_ref()[0], s.as_ref()[1]);
        for at in 1..c {
            let [a, b] = split_channels(&case.x, n, c, at);
            for avx in [true, false] {
                let whole = case.run(2, avx);
                let mut out = vec![f32::NAN; case.out_len()];
                let parts = [(&a[..], at), (&b[..], c - at)];
                case.conv()
                    .run_parts_with(s, &parts, &mut out, Threads(2), avx)
                    .unwrap();
                assert!(
                    out.iter()
                        .zip(&whole)
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{} {s:?} split at {at}, avx {avx}: differs from the concatenated run",
                    K::OP
                );
            }
        }
    }
}

/// Parts whose sizes disagree with the shape `s` (≥ 5 channels) or with the channels they
/// claim are errors naming the input.
pub(super) fn check_part_errors<K: Kernel>(rng: &mut Lcg, s: K::Shape) {
    let case = Case::<K>::new(rng, s, 6, false, false);
    let (n, c) = (s.as_ref()[0], s.as_ref()[1]);
    let [a, b] = split_channels(&case.x, n, c, 2);
    let mut out = vec![0.0; case.out_len()];
    let k = case.conv();
    let run = |parts: &[(&[f32], usize)], out: &mut [f32]| {
        k.run_parts_with(s, parts, out, Threads(1), true)
    };
    // fewer elements than the concatenation's shape: the whole input is wrong
    let e = run(&[(&a, 2), (&b[..b.len() - 1], c - 2)], &mut out).unwrap_err();
    assert_eq!(input_of(e, K::OP), "X");
    // the right total, split at the wrong place: the first part has 2 channels, not 3
    let e = run(&[(&a, 3), (&b, c - 3)], &mut out).unwrap_err();
    assert_eq!(input_of(e, K::OP), "X0");
    assert!(run(&[(&a, 2), (&b, c - 2)], &mut out).is_ok());
}
