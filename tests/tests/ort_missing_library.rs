//! A missing onnxruntime library is a clear error, not a panic. (Its own test binary: it sets
//! ORT_DYLIB_PATH for the whole process, and ORT can be loaded only once per process.)

use dafc_conformance::op_cases;
use dafc_conformance::runner::options;
use dafc_runtime::{Backend, Session};

#[test]
fn missing_onnxruntime_is_an_error() {
    std::env::set_var("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so.1.31.1");
    let c = &op_cases()[0];
    let err = match Session::load(c.model_path(), options(Backend::Ort)) {
        Ok(_) => panic!("loading must fail without onnxruntime"),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        err.contains("/nonexistent/libonnxruntime.so.1.31.1") && err.contains("does not exist"),
        "{err}"
    );
    // tract needs no library and still works in the same process.
    assert!(Session::load(c.model_path(), options(Backend::Tract)).is_ok());
}
