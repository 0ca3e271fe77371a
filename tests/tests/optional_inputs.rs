//! Absent optional inputs (PAC `B`, DFN `Bias`): the node leaves them off, both runtimes
//! still run, and the result equals the contract's reference kernel without them.

use dafc_conformance::rewrite::{drop_input, read_model, to_bytes};
use dafc_conformance::runner::run_model;
use dafc_conformance::{check_close, op_cases, Tolerance};
use dafc_runtime::Backend;

fn check(backend: Backend) {
    let mut checked = 0;
    for case in op_cases() {
        let optional = match case.op_type.as_str() {
            "PixelAdaptiveConv" => "B",
            "DynamicLocalFilter" => "Bias",
            _ => continue,
        };
        let model = drop_input(&read_model(&case.model_path()).unwrap(), optional).unwrap();
        let inputs: Vec<_> = case
            .inputs
            .iter()
            .filter(|(n, _, _)| n != optional)
            .cloned()
            .collect();
        let (_, shape, data) = run_model(
            backend,
            &format!("{} without {optional}", case.name),
            &to_bytes(&model),
            inputs,
        )
        .unwrap_or_else(|e| panic!("{}: {e:#}", case.name));
        let mut slots = case.slots();
        let last = slots.len() - 1;
        slots[last] = None;
        let want = case.op().unwrap().reference(&slots).unwrap();
        let err = check_close(
            &case.name,
            &shape,
            &data,
            &want.shape,
            &want.data,
            Tolerance::Op,
        )
        .unwrap();
        eprintln!(
            "{backend:?} {} without {optional}: max|Δ| {err:.3e}",
            case.name
        );
        checked += 1;
    }
    assert_eq!(checked, 4, "expected 2 PAC and 2 DFN cases");
}

#[test]
fn absent_optional_inputs_on_tract() {
    check(Backend::Tract);
}

#[test]
fn absent_optional_inputs_on_ort() {
    check(Backend::Ort);
}
