//! The portable scalar path (what aarch64 runs) against the reference, by forcing it on an
//! AVX2 machine. A separate test binary, because the switch is process-wide.

mod kernels_support;
use dafc_runtime::kernels::simd::force_scalar;
use kernels_support::cases::{self, run_many, ALL};

#[test]
fn scalar_paths_match_reference() {
    force_scalar(true);
    for (i, (_, gen)) in ALL.iter().enumerate() {
        run_many(*gen, 10_000 + 100 * i as u64, 25);
    }
    // the max term's and the combine's NaN and signed-zero rules, which the portable lanes
    // take in a compare-and-select of their own (`Lanes::max` on `[f32; 8]`)
    for case in cases::sga_signed_zero_cases()
        .into_iter()
        .chain(cases::sga_poison_cases())
    {
        case.check();
    }
}

/// SGA's portable lanes run the AVX2 path's algorithm: the same band and block edges, both
/// plans for the down scan, NaNs and infinities, as `kernels_properties` checks for AVX2.
#[test]
fn sga_portable_lanes_at_the_edges_under_both_plans() {
    force_scalar(true);
    let (ds, ws, hs) = (
        [1, 7, 8, 9, 17],
        [7, 8, 9, 16, 17, 32, 128],
        [1, 7, 8, 9, 16, 17],
    );
    for case in cases::sga_edge_cases(3100, &ds, &ws, &hs, 4) {
        case.check_sga_plans();
    }
}
