//! The portable scalar path (what aarch64 runs) against the reference, by forcing it on an
//! AVX2 machine. A separate test binary, because the switch is process-wide.

mod kernels_support;
use dafc_runtime::kernels::{sga, simd::force_scalar};
use kernels_support::cases::{self, run_many, ALL};
use kernels_support::Rng;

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
    let mut seed = 3100;
    for d in [1, 7, 8, 9, 17] {
        for w in [7, 8, 9, 16, 17, 32, 128] {
            for h in [1, 7, 8, 9, 16, 17] {
                let mut rng = Rng::new(seed);
                let mut case = cases::sga_sized(&mut rng, seed, d, h, w);
                if seed % 4 == 0 {
                    let v = &mut case.inputs[0].as_mut().expect("SGA has all inputs").1;
                    let at = rng.range(0, v.len() - 1);
                    v[at] = [f32::NAN, f32::INFINITY][rng.range(0, 1)];
                    case.label += " poisoned";
                }
                for plan in [sga::Plan::Stored, sga::Plan::Recomputed] {
                    case.check_with(|v, out, threads| {
                        let g = [1, 2, 3, 4].map(|i| v[i].expect("SGA has all inputs").data);
                        let x = v[0].expect("SGA has all inputs");
                        sga::run_planned(x.shape, x.data, g, out, threads, plan);
                        Ok(())
                    });
                }
                seed += 1;
            }
        }
    }
}
