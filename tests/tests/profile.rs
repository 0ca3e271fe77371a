//! Time by op type (`Session::run_profiled`, `dafc bench --profile --json`): the profiled run
//! gives the same outputs as a plain run, and every node is accounted to its op type, on tract
//! and on onnxruntime.

use dafc_conformance::op_cases;
use dafc_runtime::{Backend, Session, SessionOptions, Threads};
use std::process::Command;

fn case(name: &str) -> dafc_conformance::OpCase {
    op_cases()
        .into_iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no case {name}"))
}

fn profiled_equals_plain(backend: Backend) {
    let c = case("sga_n1c2d5_13x21");
    let opts = SessionOptions {
        backend,
        threads: Threads(2),
        profile: true,
        ..Default::default()
    };
    let mut s = Session::load(c.model_path(), opts).unwrap();
    let plain = s.run(c.inputs.clone()).unwrap();
    let (outs, p) = s.run_profiled(c.inputs.clone()).unwrap();
    assert_eq!(outs, plain, "{backend:?}: a profiled run changes nothing");
    let sga = p
        .ops
        .iter()
        .find(|o| o.op_type == "SemiGlobalAggregation")
        .unwrap_or_else(|| panic!("{backend:?}: no SGA in {:?}", p.ops));
    assert_eq!(sga.nodes, 1, "{backend:?}");
    assert!(sga.seconds > 0.0, "{backend:?}");
    assert!(p.total_seconds() >= sga.seconds);
}

#[test]
fn profiled_run_on_tract() {
    profiled_equals_plain(Backend::Tract);
}

#[test]
fn profiled_run_on_ort() {
    profiled_equals_plain(Backend::Ort);
}

#[test]
fn an_ort_session_without_profiling_says_so() {
    let c = case("sga_n1c2d5_13x21");
    let opts = SessionOptions {
        backend: Backend::Ort,
        ..Default::default()
    };
    let mut s = Session::load(c.model_path(), opts).unwrap();
    let e = s.run_profiled(c.inputs.clone()).unwrap_err();
    assert!(format!("{e:#}").contains("profiling"), "{e:#}");
}

#[test]
fn bench_writes_json_with_the_breakdown() {
    let bin = dafc_conformance::dafc_binary();
    let c = case("sga_n1c2d5_13x21");
    let json = std::env::temp_dir().join(format!("dafc-bench-{}.json", std::process::id()));
    for runtime in ["tract", "ort"] {
        let o = Command::new(&bin)
            .args([
                "bench",
                c.model_path().to_str().unwrap(),
                "--runtime",
                runtime,
            ])
            .args([
                "--iters",
                "2",
                "--profile",
                "--json",
                json.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{runtime}: {out}{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.contains("SemiGlobalAggregation"), "{runtime}: {out}");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(v["runs"], 2, "{runtime}");
        assert!(v["median_seconds"].as_f64().unwrap() > 0.0);
        assert!(v["profile"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["op_type"] == "SemiGlobalAggregation"));
    }
    let _ = std::fs::remove_file(&json);
}
