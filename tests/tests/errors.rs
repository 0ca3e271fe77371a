//! Errors name what is wrong, on every runtime, and never crash: a bad input shape at run
//! time (op + input), a bad attribute at load (the attribute), a wrong graph input (model file,
//! input, expected and actual shape), a node of another domain.

use dafc_conformance::rewrite::{
    all_symbolic, read_model, set_input_dim, set_int_attribute, to_bytes,
};
use dafc_conformance::runner::{options, pseudo_random};
use dafc_conformance::{op_cases, OpCase};
use dafc_runtime::{Backend, Session};

fn case(name: &str) -> OpCase {
    op_cases()
        .into_iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no case {name}"))
}

fn assert_mentions(err: &anyhow::Error, words: &[&str]) {
    let msg = format!("{err:#}");
    for w in words {
        assert!(msg.contains(w), "error does not mention {w:?}: {msg}");
    }
    eprintln!("ok: {msg}");
}

/// SGA with every dim symbolic, fed a `G_up` one row short: only the op can see the problem.
fn run_time_shape_error(backend: Backend) {
    let c = case("sga_n1c2d5_13x21");
    let model = to_bytes(&all_symbolic(&read_model(&c.model_path()).unwrap()));
    let mut s = Session::from_bytes(&model, "sga_all_symbolic.onnx", options(backend)).unwrap();
    let inputs: Vec<_> = c
        .inputs
        .iter()
        .map(|(n, shape, data)| {
            if n == "G_up" {
                let mut sh = shape.clone();
                sh[3] -= 1;
                let len = sh.iter().product();
                (n.clone(), sh, pseudo_random(len, 7))
            } else {
                (n.clone(), shape.clone(), data.clone())
            }
        })
        .collect();
    let err = s
        .run(inputs)
        .expect_err("a G_up of the wrong height must be refused");
    assert_mentions(&err, &["SemiGlobalAggregation", "G_up", "[1,2,5,12,21]"]);
    // The session stays usable after the error.
    let out = s.run(c.inputs.clone()).unwrap();
    assert_eq!(out[0].1, c.output.shape);
}

#[test]
fn run_time_shape_error_names_op_and_input_on_tract() {
    run_time_shape_error(Backend::Tract);
}

#[test]
fn run_time_shape_error_names_op_and_input_on_ort() {
    run_time_shape_error(Backend::Ort);
}

fn bad_attribute(backend: Backend) {
    for (case_name, attr, value) in [
        ("lga_r2_it1_n1d7_13x21", "iterations", 0),
        ("pac_4d_k5d2_n2_13x21", "kernel_size", 4),
    ] {
        let c = case(case_name);
        let model = to_bytes(
            &set_int_attribute(&read_model(&c.model_path()).unwrap(), attr, value).unwrap(),
        );
        let err = match Session::from_bytes(
            &model,
            &format!("{case_name}_bad_{attr}.onnx"),
            options(backend),
        ) {
            Ok(_) => panic!("{case_name}: {attr} = {value} must fail at load on {backend:?}"),
            Err(e) => e,
        };
        assert_mentions(
            &err,
            &[
                &format!("{case_name}_bad_{attr}.onnx"),
                &c.op_type,
                attr,
                &format!("= {value}"),
            ],
        );
    }
}

#[test]
fn bad_attribute_fails_at_load_naming_it_on_tract() {
    bad_attribute(Backend::Tract);
}

#[test]
fn bad_attribute_fails_at_load_naming_it_on_ort() {
    bad_attribute(Backend::Ort);
}

/// A graph whose declared shapes do not fit the op (G_left one column short) fails at load,
/// naming the node and the input, before any data is seen.
fn static_shape_error(backend: Backend) {
    let c = case("sga_n2c3d7_9x11_relu");
    let model =
        to_bytes(&set_input_dim(&read_model(&c.model_path()).unwrap(), "G_left", 4, 10).unwrap());
    let err = match Session::from_bytes(&model, "sga_bad_g_left.onnx", options(backend)) {
        Ok(_) => panic!("a G_left of the wrong width must fail at load on {backend:?}"),
        Err(e) => e,
    };
    assert_mentions(
        &err,
        &[
            "sga_bad_g_left.onnx",
            "SemiGlobalAggregation_0",
            "G_left",
            "[2,3,5,9,10]",
        ],
    );
}

#[test]
fn static_shape_error_fails_at_load_on_tract() {
    static_shape_error(Backend::Tract);
}

#[test]
fn static_shape_error_fails_at_load_on_ort() {
    static_shape_error(Backend::Ort);
}

fn wrong_graph_input(backend: Backend) {
    let c = case("corr1d_n2c8_13x21_d12");
    let mut s = Session::load(c.model_path(), options(backend)).unwrap();
    let mut inputs = c.inputs.clone();
    inputs[1].1 = vec![2, 8, 13, 20];
    inputs[1].2.truncate(2 * 8 * 13 * 20);
    let err = s.run(inputs).expect_err("wrong shape");
    assert_mentions(
        &err,
        &[
            "model.onnx",
            "input Right",
            "[2,8,13,20]",
            "expected [2,8,13,21]",
        ],
    );
    let err = s.run(vec![c.inputs[0].clone()]).expect_err("missing input");
    assert_mentions(&err, &["model.onnx", "input Right is missing"]);
}

#[test]
fn wrong_graph_input_names_model_input_and_shapes_on_tract() {
    wrong_graph_input(Backend::Tract);
}

#[test]
fn wrong_graph_input_names_model_input_and_shapes_on_ort() {
    wrong_graph_input(Backend::Ort);
}

#[test]
fn a_node_of_another_domain_is_refused_by_tract() {
    let c = case("ccv_mask0_n2c3_13x21_d8");
    let mut m = read_model(&c.model_path()).unwrap();
    m.graph.as_mut().unwrap().node[0].domain = "com.example".into();
    m.opset_import.push(tract_onnx::pb::OperatorSetIdProto {
        domain: "com.example".into(),
        version: 1,
    });
    let err = match Session::from_bytes(&to_bytes(&m), "other_domain.onnx", options(Backend::Tract))
    {
        Ok(_) => panic!("a ConcatCostVolume of domain com.example must not run our kernel"),
        Err(e) => e,
    };
    assert_mentions(
        &err,
        &["other_domain.onnx", "ConcatCostVolume", "com.example"],
    );
}
