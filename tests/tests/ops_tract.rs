//! Every op fixture under tract, through `Session`, against `output.npy` and the contract's
//! reference kernel.

use dafc_conformance::op_cases;
use dafc_conformance::runner::check_all;
use dafc_runtime::Backend;

#[test]
fn every_op_case_matches_the_references_on_tract() {
    let results = check_all(&op_cases(), Backend::Tract);
    assert_eq!(results.len(), op_cases().len());
}

/// The contract's reference output of every case, for the Python test to compare with
/// (target/conformance/contract_ref/<case>.npy).
#[test]
fn dump_contract_references_for_python() {
    let dir =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/conformance/contract_ref");
    std::fs::create_dir_all(&dir).unwrap();
    for case in op_cases() {
        let y = case.op().unwrap().reference(&case.slots()).unwrap();
        dafc_formats::npy::write_f32(dir.join(format!("{}.npy", case.name)), &y.shape, &y.data)
            .unwrap();
    }
}

/// The ndarray face of `Session` gives the same result as the Vec one.
#[test]
fn run_arrays_matches_run() {
    use dafc_runtime::ndarray::{ArrayD, IxDyn};
    use dafc_runtime::{Session, SessionOptions};
    let case = &op_cases()[0];
    let mut s = Session::load(case.model_path(), SessionOptions::default()).unwrap();
    let arrays = case
        .inputs
        .iter()
        .map(|(n, sh, d)| {
            (
                n.clone(),
                ArrayD::from_shape_vec(IxDyn(sh), d.clone()).unwrap(),
            )
        })
        .collect();
    let out = s.run_arrays(arrays).unwrap();
    let want = s.run(case.inputs.clone()).unwrap();
    assert_eq!(out[0].0, want[0].0);
    assert_eq!(out[0].1.shape(), &want[0].1[..]);
    assert_eq!(out[0].1.iter().copied().collect::<Vec<_>>(), want[0].2);
}
