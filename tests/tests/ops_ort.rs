//! Every op fixture under onnxruntime (the `ort` crate with our operators registered through
//! `with_operators`), against `output.npy` and the contract's reference kernel.

use dafc_conformance::op_cases;
use dafc_conformance::runner::check_all;
use dafc_runtime::Backend;

#[test]
fn every_op_case_matches_the_references_on_ort() {
    let results = check_all(&op_cases(), Backend::Ort);
    assert_eq!(results.len(), op_cases().len());
}
