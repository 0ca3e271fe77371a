//! Every reference kernel against every op fixture of `shared/reference/ops/`: the node's
//! attributes are read from the fixture's `model.onnx`, its inputs from `input_<name>.npy`, and
//! the result is compared with `output.npy` (the real PyTorch/CUDA-port reference).
//!
//! Tolerances (`shared/reference/README.md` §6): the fixtures' own float32-vs-float64 error is at
//! most ~3e-7·max|ref| for every op, so `abs ≤ 1e-5·max(1, max|ref|)` keeps a wide margin while
//! staying far below any semantic bug (a wrong border rule moves outputs by O(0.1–1)).
//! SGA and LGA follow the CUDA summation order with separate multiply and add, and the cost
//! volume only moves data, so those three must match bit for bit.

use dafc_ops::{AttrSource, AttrValue, DafOp, TensorView};
use onnx_protobuf::{attribute_proto::AttributeType, Message, ModelProto, NodeProto};
use std::path::{Path, PathBuf};

fn ops_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/ops")
}

/// Attributes of an ONNX node, for the contract's parser.
struct NodeAttrs<'a>(&'a NodeProto);

impl AttrSource for NodeAttrs<'_> {
    fn get(&self, name: &str) -> Option<AttrValue> {
        let a = self.0.attribute.iter().find(|a| a.name == name)?;
        Some(match a.type_.enum_value() {
            Ok(AttributeType::INT) => AttrValue::Int(a.i),
            Ok(AttributeType::FLOAT) => AttrValue::Float(a.f),
            _ => AttrValue::Other("another type"),
        })
    }
    fn names(&self) -> Option<Vec<String>> {
        Some(self.0.attribute.iter().map(|a| a.name.clone()).collect())
    }
}

enum Tolerance {
    Exact,
    Relative(f32),
}

fn tolerance(op: &str) -> Tolerance {
    match op {
        "SemiGlobalAggregation" | "LocalGuidedAggregation" | "ConcatCostVolume" => Tolerance::Exact,
        _ => Tolerance::Relative(1e-5),
    }
}

/// Runs one case; returns (op, max abs error, max |ref|).
fn run_case(dir: &Path) -> (String, f32, f32) {
    let bytes = std::fs::read(dir.join("model.onnx")).unwrap();
    let model = ModelProto::parse_from_bytes(&bytes).unwrap();
    let graph = model.graph.as_ref().unwrap();
    assert_eq!(graph.node.len(), 1, "{}: one node", dir.display());
    let node = &graph.node[0];
    assert_eq!(node.domain, dafc_ops::DOMAIN);
    let op = DafOp::from_attributes(&node.op_type, &NodeAttrs(node))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let schema = op.schema();
    // Inputs by schema position; an absent optional input is left out of the node (README §3).
    let mut loaded: Vec<Option<(Vec<usize>, Vec<f32>)>> = vec![None; schema.inputs.len()];
    for name in &node.input {
        let pos = schema
            .inputs
            .iter()
            .position(|s| s.name == name.as_str())
            .unwrap_or_else(|| panic!("{}: input {name} not in the schema", dir.display()));
        loaded[pos] =
            Some(dafc_formats::npy::read_f32(dir.join(format!("input_{name}.npy"))).unwrap());
    }
    let views: Vec<Option<TensorView>> = loaded
        .iter()
        .map(|t| t.as_ref().map(|(s, d)| TensorView::new(s, d)))
        .collect();
    let got = op
        .reference(&views)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let (shape, want) = dafc_formats::npy::read_f32(dir.join("output.npy")).unwrap();
    assert_eq!(got.shape, shape, "{}: output shape", dir.display());
    let max_ref = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let err = got
        .data
        .iter()
        .zip(&want)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    match tolerance(&node.op_type) {
        Tolerance::Exact => {
            let first_diff = got
                .data
                .iter()
                .zip(&want)
                .position(|(a, b)| a.to_bits() != b.to_bits());
            assert!(
                first_diff.is_none(),
                "{}: not bit-exact at flat index {first_diff:?} (max abs err {err:e})",
                dir.display()
            );
        }
        Tolerance::Relative(rel) => {
            let bound = rel * max_ref.max(1.0);
            assert!(
                err <= bound,
                "{}: max abs err {err:e} > {bound:e}",
                dir.display()
            );
        }
    }
    (node.op_type.clone(), err, max_ref)
}

#[test]
fn every_op_fixture_matches_the_reference() {
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ops_dir().join("index.json")).unwrap())
            .unwrap();
    let cases = index.as_array().unwrap();
    assert_eq!(cases.len(), 14);
    let mut seen = std::collections::BTreeSet::new();
    for case in cases {
        let name = case["case"].as_str().unwrap();
        let (op, err, max_ref) = run_case(&ops_dir().join(name));
        println!("{name:32} {op:26} max abs err {err:.3e}  (max |ref| {max_ref:.3})");
        seen.insert(op);
    }
    assert_eq!(seen.len(), 7, "every op has fixtures");
}
