//! Symbolic H and W: the fixture models with `H`, `W` as dim_params run at the fixture size
//! and at another size, and tract keeps the symbols through `into_optimized()`.

use dafc_conformance::rewrite::{read_model, symbolic_hw, to_bytes, without_shapes};
use dafc_conformance::runner::{options, pseudo_random};
use dafc_conformance::{check_close, op_cases, Tolerance};
use dafc_ops::{Dim, TensorView};
use dafc_runtime::{Backend, Session};
use tract_onnx::prelude::*;

/// Inputs of `case` resized to `h`×`w` (spatial inputs only; the PAC weight keeps its shape).
fn resized(
    case: &dafc_conformance::OpCase,
    h: usize,
    w: usize,
) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    case.inputs
        .iter()
        .enumerate()
        .map(|(i, (n, s, d))| {
            if s.len() >= 4 && n != "W" {
                let mut s = s.clone();
                let r = s.len();
                s[r - 2] = h;
                s[r - 1] = w;
                let len = s.iter().product();
                (n.clone(), s, pseudo_random(len, 100 + i as u64))
            } else {
                (n.clone(), s.clone(), d.clone())
            }
        })
        .collect()
}

fn check(backend: Backend) {
    for case in op_cases() {
        let model = to_bytes(&symbolic_hw(&read_model(&case.model_path()).unwrap()));
        let label = format!("{}_symbolic.onnx", case.name);
        let mut s = Session::from_bytes(&model, &label, options(backend))
            .unwrap_or_else(|e| panic!("{e:#}"));
        let x = s
            .inputs()
            .iter()
            .find(|i| i.name == case.inputs[0].0)
            .unwrap()
            .clone();
        let shape = x.shape.expect("rank known");
        assert_eq!(
            shape[shape.len() - 2..],
            [Dim::Symbol("H".into()), Dim::Symbol("W".into())],
            "{label}"
        );
        let tol = Tolerance::for_op(&case.op_type);
        // The fixture size, against output.npy.
        let out = s
            .run(case.inputs.clone())
            .unwrap_or_else(|e| panic!("{e:#}"));
        check_close(
            &label,
            &out[0].1,
            &out[0].2,
            &case.output.shape,
            &case.output.data,
            tol,
        )
        .unwrap();
        // Another size, against the contract's reference kernel.
        let (h, w) = (
            case.output.shape[case.output.shape.len() - 2] + 3,
            case.output.shape[case.output.shape.len() - 1] + 5,
        );
        let inputs = resized(&case, h, w);
        let out = s
            .run(inputs.clone())
            .unwrap_or_else(|e| panic!("{label} at {h}x{w}: {e:#}"));
        let slots: Vec<Option<TensorView>> = dafc_ops::schema(&case.op_type)
            .unwrap()
            .inputs
            .iter()
            .map(|spec| {
                inputs
                    .iter()
                    .find(|(n, _, _)| n == spec.name)
                    .map(|(_, s, d)| TensorView::new(s, d))
            })
            .collect();
        let want = case.op().unwrap().reference(&slots).unwrap();
        let err = check_close(
            &format!("{label} at {h}x{w}"),
            &out[0].1,
            &out[0].2,
            &want.shape,
            &want.data,
            tol,
        )
        .unwrap();
        eprintln!("{backend:?} {label}: ran at fixture size and at {h}x{w} (max|Δ| {err:.3e})");
    }
}

#[test]
fn symbolic_hw_runs_at_any_size_on_tract() {
    check(Backend::Tract);
}

#[test]
fn symbolic_hw_runs_at_any_size_on_ort() {
    check(Backend::Ort);
}

#[test]
fn tract_keeps_symbols_through_into_optimized() {
    for case in op_cases() {
        let model = to_bytes(&symbolic_hw(&read_model(&case.model_path()).unwrap()));
        let m = dafc_runtime::tract::onnx_with_dafc_ops()
            .with_ignore_output_shapes(true)
            .model_for_read(&mut &*model)
            .unwrap()
            .into_optimized()
            .unwrap_or_else(|e| panic!("{}: {e:#}", case.name));
        let out = m.outlet_fact(m.output_outlets().unwrap()[0]).unwrap();
        let dims: Vec<String> = out.shape.dims().iter().map(|d| d.to_string()).collect();
        assert_eq!(
            dims[dims.len() - 2..],
            ["H".to_string(), "W".to_string()],
            "{}: output fact {out:?}",
            case.name
        );
        assert!(
            m.nodes()
                .iter()
                .any(|n| n.op_as::<dafc_runtime::tract::DafTractOp>().is_some()),
            "{}: our op did not survive optimisation",
            case.name
        );
    }
}

/// Inputs without any declared shape: tract cannot optimize the model at load, so the session
/// plans it at first run from the actual inputs (and again for each new set of shapes).
fn shapeless(backend: Backend) {
    for case in op_cases() {
        let model = to_bytes(&without_shapes(&read_model(&case.model_path()).unwrap()));
        let label = format!("{}_shapeless.onnx", case.name);
        let mut s = Session::from_bytes(&model, &label, options(backend))
            .unwrap_or_else(|e| panic!("{e:#}"));
        assert!(
            s.inputs().iter().all(|i| i.shape.is_none()),
            "{label}: {:?}",
            s.inputs()
        );
        let tol = Tolerance::for_op(&case.op_type);
        for _ in 0..2 {
            let out = s
                .run(case.inputs.clone())
                .unwrap_or_else(|e| panic!("{label}: {e:#}"));
            check_close(
                &label,
                &out[0].1,
                &out[0].2,
                &case.output.shape,
                &case.output.data,
                tol,
            )
            .unwrap();
        }
        let r = case.output.shape.len();
        let (h, w) = (case.output.shape[r - 2] + 1, case.output.shape[r - 1] + 2);
        let out = s
            .run(resized(&case, h, w))
            .unwrap_or_else(|e| panic!("{label} at {h}x{w}: {e:#}"));
        assert_eq!(out[0].1[r - 2..], [h, w], "{label}");
    }
}

#[test]
fn shapeless_inputs_are_planned_at_first_run_on_tract() {
    shapeless(Backend::Tract);
}

#[test]
fn shapeless_inputs_run_on_ort() {
    shapeless(Backend::Ort);
}
