//! [`WinogradConv2d`] against an independent oracle, a direct 2-D convolution in f64
//! (`test_case.rs`, which also explains the error bound).

use super::test_case::{self, check_case, Lcg};
use super::WinogradConv2d;
use crate::kernels::Threads;
use dafc_ops::OpError;

type K = WinogradConv2d;
type Case = test_case::Case<K>;

#[test]
fn spatial_sizes_against_oracle() {
    let mut rng = Lcg(11);
    let sizes = [1, 2, 3, 5, 8, 9, 16, 17, 33];
    let mut worst = 0.0f64;
    for (i, &h) in sizes.iter().enumerate() {
        for (j, &w) in sizes.iter().enumerate() {
            let case = Case::new(&mut rng, [2, 3, h, w], 5, (i + j) % 2 == 0, j % 2 == 1);
            worst = worst.max(check_case(&case));
        }
    }
    eprintln!("2-D spatial sizes: worst error {worst:.3}·tol");
}

#[test]
fn channel_counts_against_oracle() {
    let mut rng = Lcg(12);
    let chans = [1, 3, 8, 17, 32, 128];
    let mut worst = 0.0f64;
    for (i, &cin) in chans.iter().enumerate() {
        for (j, &cout) in chans.iter().enumerate() {
            let s = [2, cin, [3, 9, 6][(i + j) % 3], [9, 5, 8][i % 3]];
            let case = Case::new(&mut rng, s, cout, (i + j) % 2 == 1, (i * j) % 2 == 0);
            worst = worst.max(check_case(&case));
        }
    }
    eprintln!("2-D channel counts: worst error {worst:.3}·tol");
}

/// Several blocks per image (long rows split into chunks, short rows grouped).
#[test]
fn multi_block_grid_against_oracle() {
    let mut rng = Lcg(13);
    let mut worst = 0.0f64;
    for (s, cout, chunks, rows) in [
        ([1, 128, 4, 300], 128, true, false), // tw 150 > block width: x chunks
        ([1, 8, 90, 24], 8, false, true),     // short rows: several tile rows per block
        ([2, 17, 61, 101], 19, false, true),  // odd everything
    ] {
        worst = worst.max(check_case(&Case::new(&mut rng, s, cout, true, true)));
        let g = super::Grid::new(
            1,
            s[2],
            s[3],
            s[1],
            cout.next_multiple_of(super::gemm::MR),
            16,
        );
        assert!(g.chunks * g.groups > 1, "{s:?}: several blocks per image");
        assert_eq!((g.chunks > 1, g.rows > 1), (chunks, rows), "{s:?}: {g:?}");
    }
    eprintln!("2-D multi-block: worst error {worst:.3}·tol");
}

#[test]
fn random_shapes_against_oracle() {
    let mut rng = Lcg(14);
    let mut worst = 0.0f64;
    for _ in 0..60 {
        let s = [
            1 + rng.below(2),
            1 + rng.below(12),
            1 + rng.below(20),
            1 + rng.below(40),
        ];
        let cout = 1 + rng.below(14);
        let (b, r) = (rng.below(2) == 1, rng.below(2) == 1);
        worst = worst.max(check_case(&Case::new(&mut rng, s, cout, b, r)));
    }
    eprintln!("2-D random shapes: worst error {worst:.3}·tol");
}

/// The bound must catch a plausible bug: the result shifted by one pixel along x or y fails.
#[test]
fn shifted_output_fails() {
    let mut rng = Lcg(15);
    let c = Case::new(&mut rng, [1, 8, 7, 9], 8, true, false);
    let good = c.run(1, true);
    assert!(c.rel_err(&good) < 1.0);
    for step in [1, 9] {
        let mut bad = good.clone();
        bad.rotate_right(step);
        assert!(c.rel_err(&bad) > 100.0, "a shift by {step} went unnoticed");
    }
    let mut bad = good.clone();
    let last = bad.len() - 1;
    bad[last] = 0.0;
    assert!(c.rel_err(&bad) > 10.0);
}

#[test]
fn big_values_relative_bound() {
    let mut rng = Lcg(16);
    let mut c = Case::new(&mut rng, [1, 32, 9, 13], 16, true, false);
    c.x.iter_mut().for_each(|v| *v *= 1e3);
    c.wt.iter_mut().for_each(|v| *v *= 1e-2);
    c.recompute();
    check_case(&c);
}

#[test]
fn accessors_and_public_run() {
    let mut rng = Lcg(17);
    let c = Case::new(&mut rng, [1, 3, 3, 4], 2, false, true);
    let conv = c.conv();
    assert_eq!((conv.cin(), conv.cout()), (3, 2));
    let mut out = vec![f32::NAN; 2 * 3 * 4];
    conv.run(c.s, &c.x, &mut out, Threads::default()).unwrap();
    c.check(&out, "run");
}

fn input_of(e: OpError) -> &'static str {
    test_case::input_of(e, "WinogradConv2d")
}

#[test]
fn errors_name_the_input() {
    let w = vec![0.5f32; 4 * 3 * 9];
    let new = |w: &[f32], b: Option<&[f32]>| WinogradConv2d::new(w, 4, 3, b, false);
    assert_eq!(input_of(new(&w[1..], None).unwrap_err()), "W");
    // a 3-D weight count is not a 2-D one
    assert_eq!(input_of(new(&[0.5; 4 * 3 * 27], None).unwrap_err()), "W");
    assert_eq!(input_of(new(&w, Some(&[1.0; 3])).unwrap_err()), "B");
    assert_eq!(
        input_of(WinogradConv2d::new(&[], 0, 3, None, false).unwrap_err()),
        "W"
    );
    assert_eq!(
        input_of(WinogradConv2d::new(&w, usize::MAX, 3, None, false).unwrap_err()),
        "W"
    );
    let conv = new(&w, Some(&[1.0; 4])).unwrap();
    let x = vec![1.0f32; 2 * 3 * 3 * 5];
    let mut out = vec![0.0f32; 2 * 4 * 3 * 5];
    let t = Threads(2);
    let run = |s: [usize; 4], x: &[f32], out: &mut [f32]| conv.run(s, x, out, t).unwrap_err();
    assert_eq!(input_of(run([2, 4, 3, 5], &x, &mut out)), "X");
    assert_eq!(input_of(run([2, 3, 3, 5], &x[1..], &mut out)), "X");
    assert_eq!(input_of(run([2, 3, 3, usize::MAX], &x, &mut out)), "X");
    assert_eq!(input_of(run([2, 3, 3, 5], &x, &mut out[1..])), "(output)");
    let mut longer = vec![0.0f32; out.len() + 1];
    assert_eq!(input_of(run([2, 3, 3, 5], &x, &mut longer)), "(output)");
    conv.run([2, 3, 3, 5], &x, &mut out, t).unwrap();
    conv.run([0, 3, 3, 5], &[], &mut [], t).unwrap();
    conv.run([1, 3, 0, 5], &[], &mut [], t).unwrap();
}

/// A channel concatenation read in place ([`test_case::check_parts`]).
#[test]
fn concatenated_parts_read_in_place() {
    test_case::check_parts::<K>(&mut Lcg(31), &[[2, 5, 9, 17], [1, 7, 16, 33], [2, 2, 1, 3]]);
}

/// Parts that disagree with the shape ([`test_case::check_part_errors`]).
#[test]
fn mismatched_parts_are_errors() {
    test_case::check_part_errors::<K>(&mut Lcg(32), [2, 5, 9, 17]);
}
