//! Every op-level fixture of `/work/shared/reference/ops/*/` (outputs of the real PyTorch/CUDA
//! reference) through the optimized kernels directly, at 1 and 2 threads, on the SIMD path and
//! on the forced scalar path. Tolerance `1e-5 · max(1, max|ref|)` (README §6); SGA, LGA and the
//! cost volume must match the fixture bit for bit.

use dafc_ops::{AttrKind, AttrMap, DafOp, TensorView};
use dafc_runtime::kernels::{run_into, simd::force_scalar, Threads};
use std::path::{Path, PathBuf};

const OPS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/reference/ops");

fn cases() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(OPS_DIR)
        .unwrap_or_else(|e| panic!("{OPS_DIR}: {e}"))
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("meta.json").is_file())
        .collect();
    v.sort();
    v
}

struct Fixture {
    name: String,
    op: DafOp,
    inputs: Vec<Option<(Vec<usize>, Vec<f32>)>>,
    output: (Vec<usize>, Vec<f32>),
}

fn load(dir: &Path) -> Fixture {
    let name = dir.file_name().unwrap().to_string_lossy().to_string();
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("meta.json")).unwrap()).unwrap();
    let op_type = meta["op"].as_str().unwrap();
    let schema =
        dafc_ops::schema(op_type).unwrap_or_else(|| panic!("{name}: unknown op {op_type}"));
    let mut attrs = AttrMap::new();
    for (k, v) in meta["attributes"].as_object().unwrap() {
        let spec = schema
            .attribute(k)
            .unwrap_or_else(|| panic!("{name}: attribute {k}"));
        attrs = match spec.kind {
            AttrKind::Int => attrs.int(k, v.as_i64().unwrap()),
            AttrKind::Float => attrs.float(k, v.as_f64().unwrap() as f32),
        };
    }
    let op = DafOp::from_attributes(op_type, &attrs).unwrap_or_else(|e| panic!("{name}: {e}"));
    let given = meta["inputs"].as_object().unwrap();
    let read = |file: &str| {
        dafc_formats::npy::read_f32(dir.join(file)).unwrap_or_else(|e| panic!("{name}/{file}: {e}"))
    };
    let inputs = schema
        .inputs
        .iter()
        .map(|spec| {
            given
                .contains_key(spec.name)
                .then(|| read(&format!("input_{}.npy", spec.name)))
        })
        .collect();
    let output = read("output.npy");
    Fixture {
        name,
        op,
        inputs,
        output,
    }
}

fn exact_op(op: &DafOp) -> bool {
    matches!(
        op,
        DafOp::SemiGlobalAggregation(_)
            | DafOp::LocalGuidedAggregation(_)
            | DafOp::ConcatCostVolume(_)
    )
}

fn check_all(label: &str) {
    let all = cases();
    assert!(
        all.len() >= 14,
        "expected the 14 op fixtures in {OPS_DIR}, found {}",
        all.len()
    );
    for dir in all {
        let fx = load(&dir);
        let views: Vec<Option<TensorView>> = fx
            .inputs
            .iter()
            .map(|i| i.as_ref().map(|(s, d)| TensorView::new(s, d)))
            .collect();
        let (shape, want) = &fx.output;
        let max_ref = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let tol = 1e-5 * max_ref.max(1.0);
        for threads in [1, 2] {
            let mut got = vec![f32::NAN; want.len()];
            run_into(&fx.op, &views, &mut got, Threads(threads))
                .unwrap_or_else(|e| panic!("{}: {e}", fx.name));
            let mut worst = 0.0f32;
            for (i, (g, w)) in got.iter().zip(want).enumerate() {
                if exact_op(&fx.op) {
                    assert_eq!(g.to_bits(), w.to_bits(), "{} ({label}, threads {threads}): element {i} of {shape:?}: {g} vs fixture {w}", fx.name);
                }
                let diff = (g - w).abs();
                assert!(diff <= tol, "{} ({label}, threads {threads}): element {i} of {shape:?}: {g} vs fixture {w} (tolerance {tol:e})", fx.name);
                worst = worst.max(diff);
            }
            if threads == 1 {
                println!(
                    "{:<28} {label:<6} max |Δ| = {worst:.2e}  (tolerance {tol:.1e})",
                    fx.name
                );
            }
        }
    }
}

#[test]
fn fixtures_simd_then_scalar() {
    // One test, so the process-wide scalar switch cannot race another test of this binary.
    check_all("simd");
    force_scalar(true);
    check_all("scalar");
    force_scalar(false);
}
