//! Property tests: the optimized kernels against the reference kernels of `dafc-ops` on random
//! shapes and attributes, at 1 and 2 threads (AVX2 path where the CPU has it). SGA, LGA and the
//! cost volume must be bit-identical; the others within `1e-5 · max(1, max|ref|)`.

mod kernels_support;
use kernels_support::cases::{self, run_many};
use kernels_support::Rng;

const CASES: u64 = 80;

#[test]
fn sga_matches_reference_bit_exactly() {
    run_many(cases::sga, 1000, CASES);
}

/// The SIMD chunking boundaries of SGA: D around one and two vectors, W around one and two
/// vectors, every combination.
#[test]
fn sga_simd_boundaries_bit_exactly() {
    let mut seed = 1500;
    for d in [7, 8, 9, 15, 16, 17] {
        // 16 and 32: whole cache lines per row, the streaming-store combine on aligned outputs;
        // 128: its groups of 32 columns (see `sga::blocked::band::combine_group`)
        for w in [7, 8, 9, 16, 17, 32, 128] {
            // the AVX2 path works on bands of 8 rows: heights around the band edges
            for h in [1, 2, 3, 5, 7, 8, 9, 16, 17] {
                let mut rng = Rng::new(seed);
                cases::sga_sized(&mut rng, seed, d, h, w).check();
                seed += 1;
            }
        }
    }
}

/// Both of the AVX2 path's plans for the down scan (small cases take `Stored` by themselves),
/// on heights around the bands of 8 rows, whose boundaries `Recomputed` restarts at, and
/// with NaNs and infinities in the input.
#[test]
fn sga_plans_bit_exactly() {
    let (ds, ws, hs) = (
        [1, 7, 9, 17, 65],
        [7, 16, 17, 32, 128],
        [1, 7, 8, 9, 15, 16, 17, 24, 25, 33],
    );
    for case in cases::sga_edge_cases(1900, &ds, &ws, &hs, 5) {
        case.check_sga_plans();
    }
}

/// Signed zeros: the max term's first-index rule takes the sign of a zero maximum from the
/// first plane that has one, which the AVX2 path's three max chains must reproduce (see
/// [`cases::sga_signed_zero_cases`]).
#[test]
fn sga_signed_zeros_bit_exactly() {
    for case in cases::sga_signed_zero_cases() {
        case.check_sga_plans();
    }
}

/// SGA's NaN rules (the max term's first-index argmax, the combine's strict `<`), see
/// [`cases::sga_poison_cases`].
#[test]
fn sga_nan_and_inf_bit_exactly() {
    for case in cases::sga_poison_cases() {
        case.check();
    }
}

#[test]
fn lga_matches_reference_bit_exactly() {
    run_many(cases::lga, 2000, CASES);
}

/// The code paths of LGA's AVX2 kernel: disparities in and around full groups of six and the
/// two-row path (D ≥ 8), rows at the volume's top and bottom, widths around one vector, the
/// vectorised row ends (taps leaving the row masked to the centre value) and the 128-pixel
/// segments (a last segment narrower than a vector runs the scalar path).
#[test]
fn lga_paths_bit_exactly() {
    let mut seed = 2500;
    for radius in 0..=2 {
        for d in [7, 8, 13, 14] {
            for w in [5, 8, 9, 13, 17, 127, 128, 129, 131, 136, 137, 263] {
                for h in [1, 2, 6, 7] {
                    let mut rng = Rng::new(seed);
                    cases::lga_sized(&mut rng, seed, d, h, w, radius, 1).check();
                    seed += 1;
                }
            }
        }
    }
}

#[test]
fn pac_matches_reference() {
    run_many(cases::pac, 3000, CASES);
}

#[test]
fn pac_wide_matches_reference() {
    run_many(cases::pac_wide, 3500, 40);
}

#[test]
fn dfn_matches_reference() {
    run_many(cases::dfn, 4000, CASES);
}

#[test]
fn sabf_matches_reference() {
    run_many(cases::sabf, 5000, CASES);
}

#[test]
fn corr1d_matches_reference() {
    run_many(cases::corr1d, 6000, CASES);
}

#[test]
fn ccv_matches_reference_bit_exactly() {
    run_many(cases::ccv, 7000, CASES);
}
