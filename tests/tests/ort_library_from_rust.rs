//! libdafc_ort.so loaded from Rust with `SessionBuilder::with_operator_library`: the same
//! library Python loads, and no operators of ours registered in-process. Needs
//! `cargo build --release` first (scripts/test.sh does it).

use dafc_conformance::{check_close, op_cases, Tolerance};
use ort::session::Session;
use ort::value::Tensor;
use std::path::PathBuf;

fn library() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/release/libdafc_ort.so");
    assert!(
        p.exists(),
        "{} is missing: run `cargo build --release` first",
        p.display()
    );
    p
}

#[test]
fn every_op_case_through_the_library() {
    let lib = library();
    let env = dafc_runtime::ort::environment().unwrap();
    for case in op_cases() {
        let run = || -> ort::Result<(Vec<usize>, Vec<f32>)> {
            let mut s = Session::builder(&env)?
                .with_operator_library(&lib)?
                .commit_from_file(case.model_path())?;
            let mut inputs = Vec::new();
            for (name, shape, data) in &case.inputs {
                inputs.push((
                    name.clone(),
                    Tensor::from_array((shape.clone(), data.clone()))?.into_dyn(),
                ));
            }
            let out = s.run(inputs)?;
            let (shape, data) = out["Y"].try_extract_tensor::<f32>()?;
            Ok((shape.iter().map(|&d| d as usize).collect(), data.to_vec()))
        };
        let (shape, data) = run().unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let err = check_close(
            &case.name,
            &shape,
            &data,
            &case.output.shape,
            &case.output.data,
            Tolerance::for_op(&case.op_type),
        )
        .unwrap();
        eprintln!("library {:<28} max|Δ| vs output.npy {err:.3e}", case.name);
    }
}
