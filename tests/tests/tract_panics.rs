//! Inputs on which tract 0.23.10 itself panics, found by the `onnx_model` fuzz target: loading
//! them through `Session` (no dafc reader in front, as a library user would) is an error naming
//! the model, not a crash. `dafc run` refuses them earlier, in its own reader.

use dafc_conformance::reference_dir;
use dafc_conformance::rewrite::{read_model, to_bytes};
use dafc_runtime::{Backend, Session, SessionOptions};

fn tract() -> SessionOptions {
    SessionOptions {
        backend: Backend::Tract,
        ..Default::default()
    }
}

fn assert_tract_panic_is_an_error(bytes: &[u8], label: &str) {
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
    assert!(e.contains(label) && e.contains("names tensor"), "{e}");
    eprintln!("ok: {err}\n    dafc: {e}");
}

/// tract-onnx's `outlets_by_name[&*output.name]` (model.rs:192) panics ("no entry found for
/// key") on a graph output that nothing produces.
#[test]
fn a_graph_output_nothing_produces() {
    let mut m = read_model(&reference_dir().join("ops/sga_n1c2d5_13x21/model.onnx")).unwrap();
    m.graph.as_mut().unwrap().output[0].name = "Z".into();
    assert_tract_panic_is_an_error(&to_bytes(&m), "output_z.onnx");
}

/// The fuzzer's own finds (also seeds of fuzz/corpus/onnx_model/): the same panic at the top
/// level and inside an `If` branch.
#[test]
fn the_fuzzer_finds() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../fuzz/corpus/onnx_model");
    for f in [
        "tract_panic_missing_output.onnx",
        "tract_panic_subgraph_missing_tensor.onnx",
    ] {
        let bytes = std::fs::read(format!("{dir}/{f}")).unwrap();
        assert_tract_panic_is_an_error(&bytes, f);
    }
}
