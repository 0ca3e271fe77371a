//! Property tests: the optimized kernels against the reference kernels of `dafc-ops` on random
//! shapes and attributes, at 1 and 2 threads (AVX2 path where the CPU has it). SGA, LGA and the
//! cost volume must be bit-identical; the others within `1e-5 · max(1, max|ref|)`.

mod kernels_support;
use dafc_runtime::kernels::sga;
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
        // 128: its groups of 32 columns (see `sga::combine_group`)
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
    let mut seed = 1900;
    for d in [1, 7, 9, 17, 65] {
        for w in [7, 16, 17, 32, 128] {
            for h in [1, 7, 8, 9, 15, 16, 17, 24, 25, 33] {
                let mut rng = Rng::new(seed);
                let mut case = cases::sga_sized(&mut rng, seed, d, h, w);
                if seed % 5 == 0 {
                    let v = &mut case.inputs[0].as_mut().expect("SGA has all inputs").1;
                    let at = rng.range(0, v.len() - 1);
                    v[at] = [f32::NAN, f32::INFINITY][rng.range(0, 1)];
                    case.label += " poisoned";
                }
                check_both_plans(&case);
                seed += 1;
            }
        }
    }
}

/// An SGA case under both of the AVX2 path's plans for the down scan.
fn check_both_plans(case: &cases::Case) {
    for plan in [sga::Plan::Stored, sga::Plan::Recomputed] {
        case.check_with(|v, out, threads| {
            let g = [1, 2, 3, 4].map(|i| v[i].expect("SGA has all inputs").data);
            let x = v[0].expect("SGA has all inputs");
            sga::run_planned(x.shape, x.data, g, out, threads, plan);
            Ok(())
        });
    }
}

/// Signed zeros: the max term's first-index rule takes the sign of a zero maximum from the
/// first plane that has one, which the AVX2 path's three max chains must reproduce. With the
/// guidance (1, ±0, ±0, ±0, ±0) every element is its input plus signed zeros, so inputs of
/// negative values and zeros of both signs give pixels whose maxima are zeros of both signs
/// in any plane (the first plane included, or not).
#[test]
fn sga_signed_zeros_bit_exactly() {
    let mut seed = 2100;
    for d in [4, 7, 9, 17, 65] {
        for (h, w) in [(9, 16), (17, 9)] {
            let mut rng = Rng::new(seed);
            let mut case = cases::sga_sized(&mut rng, seed, d, h, w);
            let zero = |rng: &mut Rng| if rng.range(0, 1) == 0 { 0.0 } else { -0.0 };
            let x = &mut case.inputs[0].as_mut().expect("SGA has all inputs").1;
            for e in x.iter_mut() {
                *e = match rng.range(0, 3) {
                    0 => -0.25 - rng.range(0, 8) as f32,
                    _ => zero(&mut rng),
                };
            }
            for k in 1..=4 {
                let g = &mut case.inputs[k].as_mut().expect("SGA has all inputs").1;
                for (i, e) in g.iter_mut().enumerate() {
                    // [N, C, 5, H, W]: plane j of the five is (i / (H·W)) mod 5
                    *e = if (i / (h * w)) % 5 == 0 {
                        1.0
                    } else {
                        zero(&mut rng)
                    };
                }
            }
            case.label += " signed zeros";
            check_both_plans(&case);
            seed += 1;
        }
    }
}

/// SGA's NaN rules (the max term's first-index argmax, the combine's strict `<`): a few NaNs
/// and infinities in the input or the guidance spread along all four scans, so that the
/// combine meets every mix of NaN and finite directions.
#[test]
fn sga_nan_and_inf_bit_exactly() {
    let mut seed = 1700;
    for d in [1, 7, 16, 17] {
        for (h, w) in [(5, 9), (9, 16), (17, 32), (3, 40)] {
            for poison in 0..4 {
                let mut rng = Rng::new(seed);
                let mut case = cases::sga_sized(&mut rng, seed, d, h, w);
                // poison 0, 1: the input; 2: a guidance; 3: both
                let targets: &[usize] = match poison {
                    0 | 1 => &[0],
                    2 => &[1 + rng.range(0, 3)],
                    _ => &[0, 1 + rng.range(0, 3)],
                };
                for &t in targets {
                    let v = &mut case.inputs[t].as_mut().expect("SGA has all inputs").1;
                    for k in 0..1 + rng.range(0, 2) {
                        let at = rng.range(0, v.len() - 1);
                        v[at] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][(k + poison) % 3];
                    }
                }
                case.label += &format!(" poison {poison}");
                case.check();
                seed += 1;
            }
        }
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
