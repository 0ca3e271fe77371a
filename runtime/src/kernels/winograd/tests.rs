//! [`WinogradConv3d`] against an independent oracle, a direct 3-D convolution in f64
//! (`test_case.rs`, which also explains the error bound).

use super::test_case::{self, check_case, Lcg};
use super::WinogradConv3d;
use crate::kernels::Threads;
use dafc_ops::OpError;

type K = WinogradConv3d;
type Case = test_case::Case<K>;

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
    c.recompute();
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
    test_case::input_of(e, "WinogradConv3d")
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

/// A channel concatenation read in place ([`test_case::check_parts`]).
#[test]
fn concatenated_parts_read_in_place() {
    test_case::check_parts::<K>(
        &mut Lcg(31),
        &[[2, 5, 3, 4, 9], [1, 7, 5, 5, 17], [2, 2, 1, 3, 2]],
    );
}

/// Parts that disagree with the shape ([`test_case::check_part_errors`]).
#[test]
fn mismatched_parts_are_errors() {
    test_case::check_part_errors::<K>(&mut Lcg(32), [2, 5, 3, 4, 9]);
}
