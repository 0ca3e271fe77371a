//! Against an independent oracle: a direct 3-D convolution in f64 (seven nested loops, explicit
//! zero padding).
//!
//! Error bound: `tol = 1e-5 · sqrt(cin) · max(1, max|ref|)`. Why: each output sums 27·cin
//! products; Winograd adds a few roundings per point in the transforms (coefficients ±1, ½;
//! values grow by ≤ 4³ in V and shrink back in the output transform), and f32 roundings of
//! random sign accumulate like sqrt(terms), so the error is ~ a few ulp(max|value|) · sqrt(27·cin),
//! i.e. ~1e-6 · sqrt(cin) · |ref| — 10× below `tol`. A real bug is far above it: one voxel's
//! shift, a swapped axis, a missing edge tile or a missing (channel, tap) product changes an
//! output by ~|x|·|w| ≈ 0.1–1 while `tol` stays ≤ 1e-5 · 6 · 30 ≈ 2e-3 at cin = 32 (the
//! `shifted_output_fails` test checks that a one-voxel shift is caught).

use super::WinogradConv3d;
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

/// Direct convolution in f64, explicit zero padding.
fn oracle(
    s: [usize; 5],
    x: &[f32],
    wt: &[f32],
    cout: usize,
    bias: Option<&[f32]>,
    relu: bool,
) -> Vec<f64> {
    let [n, cin, d, h, w] = s;
    let at = |ni: usize, c: usize, z: isize, y: isize, xx: isize| -> f64 {
        if z < 0 || y < 0 || xx < 0 || z >= d as isize || y >= h as isize || xx >= w as isize {
            return 0.0;
        }
        let (z, y, xx) = (z as usize, y as usize, xx as usize);
        f64::from(x[(((ni * cin + c) * d + z) * h + y) * w + xx])
    };
    let mut out = vec![0.0f64; n * cout * d * h * w];
    for ni in 0..n {
        for o in 0..cout {
            for z in 0..d {
                for y in 0..h {
                    for xx in 0..w {
                        let mut acc = bias.map_or(0.0, |b| f64::from(b[o]));
                        for c in 0..cin {
                            for kz in 0..3 {
                                for ky in 0..3 {
                                    for kx in 0..3 {
                                        let wv = wt[(((o * cin + c) * 3 + kz) * 3 + ky) * 3 + kx];
                                        acc += f64::from(wv)
                                            * at(
                                                ni,
                                                c,
                                                z as isize + kz as isize - 1,
                                                y as isize + ky as isize - 1,
                                                xx as isize + kx as isize - 1,
                                            );
                                    }
                                }
                            }
                        }
                        if relu {
                            acc = acc.max(0.0);
                        }
                        out[(((ni * cout + o) * d + z) * h + y) * w + xx] = acc;
                    }
                }
            }
        }
    }
    out
}

/// One case, with its inputs and the oracle's output.
struct Case {
    s: [usize; 5],
    cout: usize,
    x: Vec<f32>,
    wt: Vec<f32>,
    bias: Option<Vec<f32>>,
    relu: bool,
    want: Vec<f64>,
}

impl Case {
    fn new(rng: &mut Lcg, s: [usize; 5], cout: usize, with_bias: bool, relu: bool) -> Case {
        let x = rng.vec(s.iter().product());
        let wt = rng.vec(cout * s[1] * 27);
        let bias = with_bias.then(|| rng.vec(cout));
        let want = oracle(s, &x, &wt, cout, bias.as_deref(), relu);
        Case {
            s,
            cout,
            x,
            wt,
            bias,
            relu,
            want,
        }
    }

    fn conv(&self) -> WinogradConv3d {
        WinogradConv3d::new(
            &self.wt,
            self.cout,
            self.s[1],
            self.bias.as_deref(),
            self.relu,
        )
        .unwrap()
    }

    fn run(&self, threads: usize, avx: bool) -> Vec<f32> {
        let [n, _, d, h, w] = self.s;
        // NaN-filled: every element must be written.
        let mut out = vec![f32::NAN; n * self.cout * d * h * w];
        self.conv()
            .run_with(self.s, &self.x, &mut out, Threads(threads), avx)
            .unwrap();
        out
    }

    fn tol(&self) -> f64 {
        let peak = self.want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        1e-5 * (self.s[1] as f64).sqrt() * peak
    }

    /// max |got − want| / tol (must be < 1).
    fn rel_err(&self, got: &[f32]) -> f64 {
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

    fn check(&self, got: &[f32], what: &str) -> f64 {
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
fn check_case(c: &Case) -> f64 {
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

#[test]
fn spatial_sizes_against_oracle() {
    let mut rng = Lcg(1);
    let sizes = [1, 2, 3, 5, 8, 9];
    let mut worst = 0.0f64;
    for (i, &d) in sizes.iter().enumerate() {
        for (j, &h) in sizes.iter().enumerate() {
            // every (d, h) pair, w cycling through the sizes (all-odd and all-even included)
            for &w in &[sizes[(i + j) % 6], sizes[(i + 2 * j + 3) % 6]] {
                let case = Case::new(&mut rng, [2, 3, d, h, w], 5, (i + j) % 2 == 0, j % 2 == 1);
                worst = worst.max(check_case(&case));
            }
        }
    }
    for s in [
        [2, 3, 9, 9, 9],
        [1, 3, 5, 3, 1],
        [2, 3, 1, 1, 1],
        [1, 3, 8, 8, 8],
    ] {
        worst = worst.max(check_case(&Case::new(&mut rng, s, 3, true, false)));
    }
    eprintln!("spatial sizes: worst error {worst:.3}·tol");
}

#[test]
fn channel_counts_against_oracle() {
    let mut rng = Lcg(2);
    let chans = [1, 3, 8, 17, 32];
    let mut worst = 0.0f64;
    for (i, &cin) in chans.iter().enumerate() {
        for (j, &cout) in chans.iter().enumerate() {
            let s = [
                2,
                cin,
                [3, 5, 9][(i + j) % 3],
                [9, 2, 5][j % 3],
                [5, 9, 8][i % 3],
            ];
            let case = Case::new(&mut rng, s, cout, (i + j) % 2 == 1, (i * j) % 2 == 0);
            worst = worst.max(check_case(&case));
        }
    }
    eprintln!("channel counts: worst error {worst:.3}·tol");
}

/// Several blocks per plane (long rows split into chunks, rows grouped): the block grid of a
/// network-sized layer, on a shape the oracle can still afford.
#[test]
fn multi_block_grid_against_oracle() {
    let mut rng = Lcg(3);
    let mut worst = 0.0f64;
    for (s, cout, chunks, rows) in [
        ([1, 32, 3, 5, 400], 32, true, false), // tw 200 > block width: x chunks
        ([1, 8, 4, 80, 24], 8, false, true),   // short rows: several tile rows per block
        ([2, 17, 3, 33, 101], 19, false, true), // odd everything
    ] {
        worst = worst.max(check_case(&Case::new(&mut rng, s, cout, true, true)));
        let g = super::Grid::new(
            s[2],
            s[3],
            s[4],
            s[1],
            cout.next_multiple_of(super::gemm::MR),
            64,
        );
        assert!(
            g.chunks * g.groups > 1,
            "{s:?} should make several blocks per plane"
        );
        assert_eq!((g.chunks > 1, g.rows > 1), (chunks, rows), "{s:?}: {g:?}");
    }
    eprintln!("multi-block: worst error {worst:.3}·tol");
}

/// Property-style: random small shapes and flags.
#[test]
fn random_shapes_against_oracle() {
    let mut rng = Lcg(4);
    let mut worst = 0.0f64;
    for _ in 0..40 {
        let s = [
            1 + rng.below(2),
            1 + rng.below(9),
            1 + rng.below(7),
            1 + rng.below(7),
            1 + rng.below(20),
        ];
        let cout = 1 + rng.below(11);
        let (b, r) = (rng.below(2) == 1, rng.below(2) == 1);
        worst = worst.max(check_case(&Case::new(&mut rng, s, cout, b, r)));
    }
    eprintln!("random shapes: worst error {worst:.3}·tol");
}

/// The bound must catch a plausible bug: the result shifted by one voxel along x (or z) fails.
#[test]
fn shifted_output_fails() {
    let mut rng = Lcg(5);
    let c = Case::new(&mut rng, [1, 8, 5, 6, 9], 8, true, false);
    let good = c.run(1, true);
    assert!(c.rel_err(&good) < 1.0);
    for step in [1, 6 * 9] {
        let mut bad = good.clone();
        bad.rotate_right(step);
        assert!(c.rel_err(&bad) > 100.0, "a shift by {step} went unnoticed");
    }
    // a single wrong corner voxel (a missed edge tile would look like this)
    let mut bad = good.clone();
    let last = bad.len() - 1;
    bad[last] = 0.0;
    assert!(c.rel_err(&bad) > 10.0);
}

#[test]
fn big_values_relative_bound() {
    // |x| ~ 1e3, |w| ~ 1e-2: the bound scales with max|ref|.
    let mut rng = Lcg(6);
    let mut c = Case::new(&mut rng, [1, 32, 4, 5, 7], 16, true, false);
    c.x.iter_mut().for_each(|v| *v *= 1e3);
    c.wt.iter_mut().for_each(|v| *v *= 1e-2);
    c.want = oracle(c.s, &c.x, &c.wt, c.cout, c.bias.as_deref(), c.relu);
    check_case(&c);
}

#[test]
fn accessors_and_public_run() {
    let mut rng = Lcg(7);
    let c = Case::new(&mut rng, [1, 3, 2, 3, 4], 2, false, true);
    let conv = c.conv();
    assert_eq!((conv.cin(), conv.cout()), (3, 2));
    let mut out = vec![f32::NAN; 2 * 2 * 3 * 4];
    conv.run(c.s, &c.x, &mut out, Threads::default()).unwrap();
    c.check(&out, "run");
}

fn input_of(e: OpError) -> &'static str {
    match e {
        OpError::Input { op, input, .. } => {
            assert_eq!(op, "WinogradConv3d");
            input
        }
        other => panic!("unexpected error {other:?}"),
    }
}

#[test]
fn errors_name_the_input() {
    let w = vec![0.5f32; 4 * 3 * 27];
    let new = |w: &[f32], b: Option<&[f32]>| WinogradConv3d::new(w, 4, 3, b, false);
    assert_eq!(input_of(new(&w[1..], None).unwrap_err()), "W");
    assert_eq!(input_of(new(&w, Some(&[1.0; 3])).unwrap_err()), "B");
    assert_eq!(
        input_of(WinogradConv3d::new(&[], 0, 3, None, false).unwrap_err()),
        "W"
    );
    assert_eq!(
        input_of(WinogradConv3d::new(&w, usize::MAX, 3, None, false).unwrap_err()),
        "W"
    );
    let conv = new(&w, Some(&[1.0; 4])).unwrap();
    let x = vec![1.0f32; 2 * 3 * 2 * 3 * 5];
    let mut out = vec![0.0f32; 2 * 4 * 2 * 3 * 5];
    let t = Threads(2);
    let run = |s: [usize; 5], x: &[f32], out: &mut [f32]| conv.run(s, x, out, t).unwrap_err();
    assert_eq!(input_of(run([2, 4, 2, 3, 5], &x, &mut out)), "X");
    assert_eq!(input_of(run([2, 3, 2, 3, 5], &x[1..], &mut out)), "X");
    assert_eq!(input_of(run([2, 3, 2, 3, usize::MAX], &x, &mut out)), "X");
    assert_eq!(
        input_of(run([2, 3, 2, 3, 5], &x, &mut out[1..])),
        "(output)"
    );
    let mut longer = vec![0.0f32; out.len() + 1];
    assert_eq!(input_of(run([2, 3, 2, 3, 5], &x, &mut longer)), "(output)");
    // and the good call works; empty shapes are fine too
    conv.run([2, 3, 2, 3, 5], &x, &mut out, t).unwrap();
    conv.run([0, 3, 2, 3, 5], &[], &mut [], t).unwrap();
    conv.run([1, 3, 0, 3, 5], &[], &mut [], t).unwrap();
}
