//! Inputs on which tract 0.23.10 itself panics, found by the `onnx_model` fuzz target (two
//! distinct panics in 2 × 600 s): loading them through `Session` (no dafc reader in front, as a
//! library user would) is an error naming the model, not a crash. `dafc run` refuses them
//! earlier, in its own reader.

use dafc_conformance::reference_dir;
use dafc_conformance::rewrite::{read_model, to_bytes};
use dafc_runtime::{Backend, Session, SessionOptions};

fn tract() -> SessionOptions {
    SessionOptions {
        backend: Backend::Tract,
        ..Default::default()
    }
}

fn assert_tract_panic_is_an_error(bytes: &[u8], label: &str, dafc_says: &str) {
    let err = match Session::from_bytes(bytes, label, tract()) {
        Ok(_) => panic!("{label}: tract accepted it"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        err.contains(&format!("tract failed on model {label} while loading it"))
            && err.contains("tract panicked"),
        "{err}"
    );
    // dafc's reader names the actual problem
    let e = dafc::onnx::read::parse(bytes, label)
        .unwrap_err()
        .to_string();
    assert!(e.contains(label) && e.contains(dafc_says), "{e}");
    eprintln!("ok: {err}\n    dafc: {e}");
}

/// tract-onnx's `outlets_by_name[&*output.name]` (model.rs:192) panics ("no entry found for
/// key") on a graph output that nothing produces.
#[test]
fn a_graph_output_nothing_produces() {
    let mut m = read_model(&reference_dir().join("ops/sga_n1c2d5_13x21/model.onnx")).unwrap();
    m.graph.as_mut().unwrap().output[0].name = "Z".into();
    assert_tract_panic_is_an_error(&to_bytes(&m), "output_z.onnx", "names tensor 'Z'");
}

/// tract-onnx's `create_tensor` (tensor.rs:191) has `unimplemented!("FIXME, raw tensor
/// loading")` for a STRING tensor stored in raw_data.
#[test]
fn a_string_initializer_in_raw_data() {
    let mut m = read_model(&reference_dir().join("ops/sga_n1c2d5_13x21/model.onnx")).unwrap();
    m.graph
        .as_mut()
        .unwrap()
        .initializer
        .push(tract_onnx::pb::TensorProto {
            name: "s".into(),
            dims: vec![2],
            data_type: tract_onnx::pb::tensor_proto::DataType::String as i32,
            raw_data: b"ab".to_vec(),
            ..Default::default()
        });
    assert_tract_panic_is_an_error(
        &to_bytes(&m),
        "string_raw.onnx",
        "initializer 's': STRING values cannot be stored in raw_data",
    );
}

/// The fuzzer's own finds (also seeds of fuzz/corpus/onnx_model/): the missing-tensor panic at
/// the top level and inside an `If` branch, and the raw STRING initializer.
#[test]
fn the_fuzzer_finds() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../fuzz/corpus/onnx_model");
    for (f, dafc_says) in [
        ("tract_panic_missing_output.onnx", "names tensor 'y'"),
        (
            "tract_panic_subgraph_missing_tensor.onnx",
            "in subgraph else_branch",
        ),
        (
            "tract_panic_string_raw_data.onnx",
            "STRING values cannot be stored in raw_data",
        ),
    ] {
        let bytes = std::fs::read(format!("{dir}/{f}")).unwrap();
        assert_tract_panic_is_an_error(&bytes, f, dafc_says);
    }
}
