//! Sessions with our ops created at the same moment on many threads, in a process that has
//! not registered `ai.dafstereo` yet. onnxruntime's first registration of a custom domain is
//! not thread-safe; the ort backend serialises it (CI once failed here with "domain is
//! already exist"). This file is its own test binary so the process starts fresh.

use dafc_conformance::op_cases;
use dafc_conformance::runner::options;
use dafc_runtime::{Backend, Session};
use std::sync::{Arc, Barrier};

#[test]
fn first_sessions_created_concurrently_all_load() {
    const THREADS: usize = 8;
    let case = op_cases()
        .into_iter()
        .find(|c| c.name == "sga_n1c2d5_13x21")
        .expect("fixture case sga_n1c2d5_13x21");
    let model = std::fs::read(case.model_path()).unwrap();
    let barrier = Arc::new(Barrier::new(THREADS));
    let handles: Vec<_> = (0..THREADS)
        .map(|_| {
            let (barrier, model) = (barrier.clone(), model.clone());
            std::thread::spawn(move || {
                barrier.wait();
                Session::from_bytes(&model, "sga.onnx", options(Backend::Ort)).map(|_| ())
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap().unwrap();
    }
}
