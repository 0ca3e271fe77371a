//! The model-local function bodies (`dafc::onnx::functions`) under STOCK onnxruntime: no dafc
//! kernel is registered, so every `ai.dafstereo` node runs through its body.
//!
//! - Every op fixture of `reference/ops/*/`: its `model.onnx` (which has no bodies) gets the
//!   body attached, passes `onnx.checker.check_model(full_check=True)`, and its output matches
//!   `output.npy` within `1e-5·max(1, max|ref|)`.
//! - The same models with symbolic input shapes, run on other sizes (other H/W, 5-D X for a 4-D
//!   fixture and back, D = 1, H or W = 1, D > W) and without the optional inputs, against the
//!   `dafc_ops` reference kernel.
//!
//! Python runs `tests/python/run_with_bodies.py` with the project venv (`scripts/setup.sh`).
//! Without the venv the tests print `SKIPPED` and check nothing.

use anyhow::{anyhow, bail, Context, Result};
use dafc::onnx::functions;
use dafc_formats::npy;
use dafc_ops::{AttrSource, AttrValue, DafOp, TensorView};
use onnx_protobuf::attribute_proto::AttributeType;
use onnx_protobuf::tensor_shape_proto::{dimension, Dimension};
use onnx_protobuf::{type_proto, FunctionProto, ModelProto, NodeProto, TensorShapeProto};
use protobuf::Message;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The tolerance of every comparison: `1e-5·max(1, max|ref|)`.
const REL_TOL: f32 = 1e-5;

fn reference_ops_dir() -> PathBuf {
    std::env::var_os("DAFC_REFERENCE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../shared/reference"
            ))
        })
        .join("ops")
}

fn python() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    p.exists().then_some(p)
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/run_with_bodies.py")
}

fn work_dir(sub: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("function_bodies")
        .join(sub);
    std::fs::create_dir_all(&d).unwrap();
    d
}

macro_rules! require_python {
    () => {
        match python() {
            Some(p) => p,
            None => {
                eprintln!("SKIPPED: no project venv at .venv (run scripts/setup.sh); the function bodies were NOT tested under onnxruntime");
                return;
            }
        }
    };
}

/// A NodeProto's attributes as the op contract reads them.
struct NodeAttrs<'a>(&'a NodeProto);

impl AttrSource for NodeAttrs<'_> {
    fn get(&self, name: &str) -> Option<AttrValue> {
        self.0
            .attribute
            .iter()
            .find(|a| a.name == name)
            .map(|a| match a.type_.enum_value() {
                Ok(AttributeType::INT) => AttrValue::Int(a.i),
                Ok(AttributeType::FLOAT) => AttrValue::Float(a.f),
                _ => AttrValue::Other("non-scalar"),
            })
    }
    fn names(&self) -> Option<Vec<String>> {
        Some(self.0.attribute.iter().map(|a| a.name.clone()).collect())
    }
}

/// A fixture: its model (without bodies), its inputs in node order, its expected output.
struct Case {
    name: String,
    model: ModelProto,
    inputs: Vec<(String, Vec<usize>, Vec<f32>)>,
    output: (Vec<usize>, Vec<f32>),
}

fn load_case(dir: &Path) -> Result<Case> {
    let bytes = std::fs::read(dir.join("model.onnx"))?;
    let model = ModelProto::parse_from_bytes(&bytes)?;
    let node = &model.graph.node[0];
    let mut inputs = Vec::new();
    for name in node.input.iter().filter(|s| !s.is_empty()) {
        let (s, d) = npy::read_f32(dir.join(format!("input_{name}.npy")))
            .with_context(|| format!("input {name}"))?;
        inputs.push((name.clone(), s, d));
    }
    let output = npy::read_f32(dir.join("output.npy"))?;
    Ok(Case {
        name: dir.file_name().unwrap().to_string_lossy().into_owned(),
        model,
        inputs,
        output,
    })
}

fn fixture_cases() -> Vec<Case> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(reference_ops_dir())
        .expect("reference/ops fixtures")
        .map(|e| e.unwrap().path())
        .filter(|p| p.join("model.onnx").exists())
        .collect();
    dirs.sort();
    assert!(
        dirs.len() >= 14,
        "expected the 14 op fixtures, found {}",
        dirs.len()
    );
    dirs.iter()
        .map(|d| load_case(d).unwrap_or_else(|e| panic!("{}: {e:#}", d.display())))
        .collect()
}

fn op_of(model: &ModelProto) -> Result<DafOp> {
    let node = &model.graph.node[0];
    DafOp::from_attributes(&node.op_type, &NodeAttrs(node)).map_err(|e| anyhow!("{e}"))
}

/// The model with the body of its (single) custom op attached, built as the exporter does.
fn with_body(model: &ModelProto) -> Result<(ModelProto, FunctionProto)> {
    let op = op_of(model)?;
    let present = functions::present_inputs(&model.graph.node, op.op_type())?;
    let f = functions::body(&op, &present)?.ok_or_else(|| anyhow!("{}: no body", op.op_type()))?;
    let mut m = model.clone();
    m.functions.push(f.clone());
    Ok((m, f))
}

/// Nodes of a body, counting those of nested graphs (the Scan bodies) too.
fn count_nodes(nodes: &[NodeProto]) -> usize {
    nodes
        .iter()
        .map(|n| {
            1 + n
                .attribute
                .iter()
                .filter_map(|a| a.g.as_ref())
                .map(|g| count_nodes(&g.node))
                .sum::<usize>()
        })
        .sum()
}

/// Run `model` on `inputs` under stock onnxruntime; returns the first output.
fn run_ort(
    py: &Path,
    model: &ModelProto,
    inputs: &[(String, Vec<usize>, Vec<f32>)],
    tag: &str,
) -> Result<(Vec<usize>, Vec<f32>)> {
    let dir = work_dir(tag);
    let model_path = dir.join("model.onnx");
    std::fs::write(&model_path, model.write_to_bytes()?)?;
    let mut cmd = Command::new(py);
    cmd.arg(script()).arg(&model_path).arg(dir.join("out.npy"));
    for (name, shape, data) in inputs {
        let p = dir.join(format!("in_{name}.npy"));
        npy::write_f32(&p, shape, data)?;
        cmd.arg(format!("{name}={}", p.display()));
    }
    let out = cmd.output()?;
    if !out.status.success() {
        bail!(
            "run_with_bodies.py failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(npy::read_f32(dir.join("out.npy"))?)
}

/// Max abs error and the allowed bound, or an error on a shape mismatch / non-finite value.
fn compare(got: &(Vec<usize>, Vec<f32>), want: &(Vec<usize>, Vec<f32>)) -> Result<(f32, f32)> {
    if got.0 != want.0 {
        bail!("shape {:?}, expected {:?}", got.0, want.0);
    }
    let max_ref = want.1.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let mut err = 0.0f32;
    for (i, (g, w)) in got.1.iter().zip(&want.1).enumerate() {
        let e = (g - w).abs();
        if !e.is_finite() && g != w {
            bail!("element {i}: {g} vs {w}");
        }
        err = err.max(e);
    }
    Ok((err, REL_TOL * max_ref.max(1.0)))
}

#[test]
fn fixtures_run_through_their_bodies_under_stock_onnxruntime() {
    let py = require_python!();
    let mut failures = Vec::new();
    eprintln!(
        "{:<28} {:<24} {:>6} {:>11} {:>11}",
        "case", "op", "nodes", "max |err|", "bound"
    );
    for case in fixture_cases() {
        let result = (|| -> Result<(usize, f32, f32)> {
            let (m, f) = with_body(&case.model)?;
            let got = run_ort(&py, &m, &case.inputs, &format!("fixture_{}", case.name))?;
            let (err, bound) = compare(&got, &case.output)?;
            Ok((count_nodes(&f.node), err, bound))
        })();
        let op = &case.model.graph.node[0].op_type;
        match result {
            Ok((nodes, err, bound)) => {
                eprintln!(
                    "{:<28} {:<24} {nodes:>6} {err:>11.3e} {bound:>11.3e}",
                    case.name, op
                );
                if err > bound {
                    failures.push(format!("{}: max |err| {err:e} > {bound:e}", case.name));
                }
            }
            Err(e) => failures.push(format!("{}: {e:#}", case.name)),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A deterministic generator (no crate needed): xorshift64*, uniform in [-1, 1).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f32 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40;
        (v as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
    fn fill(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.uniform() * scale).collect()
    }
}

/// L1-normalise `data` (shape `shape`) over `axis`, as the graphs do before SGA and LGA.
fn l1_normalise(shape: &[usize], data: &mut [f32], axis: usize) {
    let inner: usize = shape[axis + 1..].iter().product();
    let len = shape[axis];
    let outer: usize = shape[..axis].iter().product();
    for o in 0..outer {
        for i in 0..inner {
            let idx = |k: usize| (o * len + k) * inner + i;
            let s: f32 = (0..len).map(|k| data[idx(k)].abs()).sum::<f32>().max(1e-12);
            for k in 0..len {
                data[idx(k)] /= s;
            }
        }
    }
}

/// The same model with symbolic input and output shapes of the given ranks (so it takes other
/// sizes, and X of another rank), keeping only the node inputs in `inputs`.
fn generalise(
    model: &ModelProto,
    inputs: &[(String, Vec<usize>, Vec<f32>)],
    out_rank: usize,
) -> ModelProto {
    let mut m = model.clone();
    let g = m.graph.as_mut().unwrap();
    let rank_of = |name: &str| {
        inputs
            .iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, s, _)| s.len())
    };
    g.input.retain(|i| rank_of(&i.name).is_some());
    let node = &mut g.node[0];
    let kept = node
        .input
        .iter()
        .take_while(|n| rank_of(n).is_some())
        .count();
    node.input.truncate(kept);
    let symbolic = |prefix: &str, rank: usize| TensorShapeProto {
        dim: (0..rank)
            .map(|i| Dimension {
                value: Some(dimension::Value::DimParam(format!("{prefix}_{i}"))),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    for vi in g.input.iter_mut().chain(g.output.iter_mut()) {
        let rank = rank_of(&vi.name).unwrap_or(out_rank);
        if let Some(type_proto::Value::TensorType(t)) = vi.type_.as_mut().unwrap().value.as_mut() {
            t.shape = protobuf::MessageField::some(symbolic(&vi.name, rank));
        }
    }
    m
}

/// Inputs for `op` with X of shape `x_shape` (schema order; `with_optional` adds PAC B / DFN Bias).
fn make_inputs(
    op: &DafOp,
    x_shape: &[usize],
    with_optional: bool,
    rng: &mut Rng,
) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let r = x_shape.len();
    let (n, h, w) = (x_shape[0], x_shape[r - 2], x_shape[r - 1]);
    let n_of = |s: &[usize]| s.iter().product::<usize>();
    let mut v: Vec<(String, Vec<usize>, Vec<f32>)> = Vec::new();
    let mut push =
        |name: &str, shape: Vec<usize>, data: Vec<f32>| v.push((name.to_string(), shape, data));
    match op {
        DafOp::SemiGlobalAggregation(_) => {
            push("X", x_shape.to_vec(), rng.fill(n_of(x_shape), 1.0));
            let gs = vec![x_shape[0], x_shape[1], 5, h, w];
            for g in ["G_down", "G_up", "G_right", "G_left"] {
                let mut d = rng.fill(n_of(&gs), 1.0);
                l1_normalise(&gs, &mut d, 2);
                push(g, gs.clone(), d);
            }
        }
        DafOp::LocalGuidedAggregation(o) => {
            push("X", x_shape.to_vec(), rng.fill(n_of(x_shape), 1.0));
            let fs = vec![n, o.taps(), h, w];
            let mut d = rng.fill(n_of(&fs), 1.0);
            l1_normalise(&fs, &mut d, 1);
            push("F", fs, d);
        }
        DafOp::PixelAdaptiveConv(o) => {
            let (cin, cout, k) = (x_shape[1], 3, o.kernel_size);
            push("X", x_shape.to_vec(), rng.fill(n_of(x_shape), 1.0));
            push("Guide", vec![n, 4, h, w], rng.fill(n * 4 * h * w, 0.6));
            push(
                "W",
                vec![cout, cin, k, k],
                rng.fill(cout * cin * k * k, 0.5),
            );
            if with_optional {
                push("B", vec![cout], rng.fill(cout, 0.3));
            }
        }
        DafOp::DynamicLocalFilter(o) => {
            let kk = o.kernel_size * o.kernel_size;
            push("X", x_shape.to_vec(), rng.fill(n_of(x_shape), 1.0));
            push("Filters", vec![n, kk, h, w], rng.fill(n * kk * h * w, 0.5));
            if with_optional {
                push("Bias", vec![n, 1, h, w], rng.fill(n * h * w, 0.3));
            }
        }
        DafOp::SegAwareBilateralFilter(_) => {
            push("X", x_shape.to_vec(), rng.fill(n_of(x_shape), 1.0));
            push("Embedding", vec![n, 5, h, w], rng.fill(n * 5 * h * w, 0.08));
        }
        DafOp::Correlation1D(_) | DafOp::ConcatCostVolume(_) => {
            push("Left", x_shape.to_vec(), rng.fill(n_of(x_shape), 1.0));
            push("Right", x_shape.to_vec(), rng.fill(n_of(x_shape), 1.0));
        }
    }
    v
}

fn reference(op: &DafOp, inputs: &[(String, Vec<usize>, Vec<f32>)]) -> (Vec<usize>, Vec<f32>) {
    let slots: Vec<Option<TensorView>> = op
        .schema()
        .inputs
        .iter()
        .map(|spec| {
            inputs
                .iter()
                .find(|(n, _, _)| n == spec.name)
                .map(|(_, s, d)| TensorView::new(s, d))
        })
        .collect();
    let t = op.reference(&slots).expect("reference kernel");
    (t.shape, t.data)
}

/// Other shapes of X per fixture op: (label, X shape, with the optional input).
fn variants(op: &DafOp, fixture_x: &[usize]) -> Vec<(String, Vec<usize>, bool)> {
    let r = fixture_x.len();
    let (n, c) = (fixture_x[0], fixture_x[1]);
    let (h, w) = (fixture_x[r - 2], fixture_x[r - 1]);
    let mut v = vec![(
        "other_hw".to_string(),
        {
            let mut s = fixture_x.to_vec();
            s[r - 2] = h + 3;
            s[r - 1] = w - 4;
            s
        },
        true,
    )];
    match op {
        DafOp::PixelAdaptiveConv(_)
        | DafOp::DynamicLocalFilter(_)
        | DafOp::SegAwareBilateralFilter(_) => {
            v.push(if r == 4 {
                ("5d_x".into(), vec![n, c, 3, h - 2, w + 1], true)
            } else {
                ("4d_x".into(), vec![n, c, h + 1, w - 3], true)
            });
            if matches!(
                op,
                DafOp::PixelAdaptiveConv(_) | DafOp::DynamicLocalFilter(_)
            ) {
                v.push(("no_optional".into(), vec![n, c, 2, h, w], false));
            }
            v.push(("tiny_hw".into(), vec![n, c, 1, 2], true));
        }
        DafOp::SemiGlobalAggregation(_) => {
            v.push(("d1".into(), vec![n, c, 1, h, w], true));
            v.push(("h1".into(), vec![n, c, fixture_x[2], 1, w], true));
            v.push(("w1".into(), vec![n, c, fixture_x[2], h, 1], true));
        }
        DafOp::LocalGuidedAggregation(_) => {
            v.push(("d1".into(), vec![n, 1, h, w], true));
            v.push(("tiny_hw".into(), vec![n, 3, 1, 2], true));
        }
        DafOp::Correlation1D(o) => {
            v.push(("w_below_d".into(), vec![n, c, h, o.max_disparity / 2], true))
        }
        DafOp::ConcatCostVolume(o) => {
            v.push(("w_below_d".into(), vec![n, c, h, o.max_disparity / 2], true))
        }
    }
    v
}

#[test]
fn bodies_take_other_sizes_ranks_and_arities() {
    let py = require_python!();
    let mut failures = Vec::new();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    for case in fixture_cases() {
        let op = op_of(&case.model).unwrap();
        let fixture_x = &case.inputs[0].1;
        for (label, x_shape, with_optional) in variants(&op, fixture_x) {
            let tag = format!("{}_{label}", case.name);
            let result = (|| -> Result<(f32, f32)> {
                let inputs = make_inputs(&op, &x_shape, with_optional, &mut rng);
                let want = reference(&op, &inputs);
                let (m, _) = with_body(&generalise(&case.model, &inputs, want.0.len()))?;
                let got = run_ort(&py, &m, &inputs, &format!("variant_{tag}"))?;
                compare(&got, &want)
            })();
            match result {
                Ok((err, bound)) => {
                    eprintln!("{tag:<40} X {x_shape:?}: max |err| {err:.3e} (bound {bound:.3e})");
                    if err > bound {
                        failures.push(format!("{tag}: max |err| {err:e} > {bound:e}"));
                    }
                }
                Err(e) => failures.push(format!("{tag}: {e:#}")),
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The exporter's contract for bodies, checked without Python: names, domain, inputs, output,
/// declared attributes, opset, and no baked sizes (no Constant holds a fixture dimension as a
/// shape).
#[test]
fn every_body_declares_the_op_interface() {
    for case in fixture_cases() {
        let op = op_of(&case.model).unwrap();
        let (_, f) = with_body(&case.model).unwrap();
        let s = op.schema();
        assert_eq!(f.name, s.op_type);
        assert_eq!(f.domain, dafc_ops::DOMAIN);
        assert_eq!(f.input, s.inputs.iter().map(|i| i.name).collect::<Vec<_>>());
        assert_eq!(f.output, vec!["Y"]);
        assert_eq!(
            f.attribute,
            s.attributes.iter().map(|a| a.name).collect::<Vec<_>>(),
            "{}",
            case.name
        );
        assert!(f
            .opset_import
            .iter()
            .any(|o| o.domain.is_empty() && o.version == 17));
        assert!(
            f.node.iter().all(|n| n.domain.is_empty()),
            "{}: only standard ops",
            case.name
        );
        assert!(
            f.node.iter().any(|n| n.output.iter().any(|o| o == "Y")),
            "{}: nothing writes Y",
            case.name
        );
    }
}

#[test]
fn present_inputs_follow_the_nodes_and_reject_mixed_arity() {
    let case = fixture_cases()
        .into_iter()
        .find(|c| c.model.graph.node[0].op_type == "PixelAdaptiveConv")
        .unwrap();
    let nodes = &case.model.graph.node;
    assert_eq!(
        functions::present_inputs(nodes, "PixelAdaptiveConv").unwrap(),
        vec![true; 4]
    );
    let mut short = nodes[0].clone();
    short.name = "pac_without_b".into();
    short.input.truncate(3);
    assert_eq!(
        functions::present_inputs(std::slice::from_ref(&short), "PixelAdaptiveConv").unwrap(),
        vec![true, true, true, false]
    );
    let mut empty = nodes[0].clone();
    empty.input[3].clear();
    assert_eq!(
        functions::present_inputs(std::slice::from_ref(&empty), "PixelAdaptiveConv").unwrap(),
        vec![true, true, true, false]
    );
    let mixed = vec![nodes[0].clone(), short];
    let err = functions::present_inputs(&mixed, "PixelAdaptiveConv")
        .unwrap_err()
        .to_string();
    assert!(err.contains("pac_without_b"), "{err}");
    let op = op_of(&case.model).unwrap();
    assert!(
        functions::body(&op, &[true, false, true, true]).is_err(),
        "a required input cannot be absent"
    );
    assert!(
        functions::body(&op, &[true, true]).is_err(),
        "one flag per schema input"
    );
}

/// `dafc export` (the library call behind the CLI) embeds one body per custom op used, equal to
/// the body built from that op's node attributes; and a whole network (GANet-SABF, which uses
/// ConcatCostVolume, SegAwareBilateralFilter, SemiGlobalAggregation, LocalGuidedAggregation)
/// runs through its bodies under stock onnxruntime, matching the run with dafc's kernels within
/// the spec's end-to-end target of 1e-3 px (`spec/ops.md` §9.2) when libdafc_ort.so is built.
#[test]
fn exported_models_embed_the_bodies_and_run_on_stock_onnxruntime() {
    use dafc::export::{export, ExportRequest};
    use dafc_models::ir::Dim;
    use dafc_models::zoo::{Settings, Variant};
    let small = |variant: &str, h: usize, w: usize| -> ModelProto {
        let settings = Settings {
            max_disp: 48,
            height: Dim::Known(h),
            width: Dim::Known(w),
            ..Default::default()
        };
        let req = ExportRequest::new(Variant::parse(variant).unwrap(), settings);
        let report =
            export(&req, &mut |_| {}).unwrap_or_else(|e| panic!("export {variant}: {e:#}"));
        ModelProto::parse_from_bytes(&report.bytes).unwrap()
    };
    let cases = [
        ("dispnetc-sga", 64, 128),
        ("dispnetc-dfn", 64, 128),
        ("psmnet-pac", 256, 256),
        ("ganet-sabf", 96, 96),
    ];
    let mut ganet = None;
    for (variant, h, w) in cases {
        let m = small(variant, h, w);
        let mut used: Vec<&str> = Vec::new();
        for n in m.graph.node.iter().filter(|n| n.domain == dafc_ops::DOMAIN) {
            if !used.contains(&n.op_type.as_str()) {
                used.push(&n.op_type);
            }
        }
        assert!(!used.is_empty(), "{variant} uses no custom op");
        let names: Vec<&str> = m.functions.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(
            names, used,
            "{variant}: one body per custom op, in first-use order"
        );
        for f in &m.functions {
            let node = m.graph.node.iter().find(|n| n.op_type == f.name).unwrap();
            let op = DafOp::from_attributes(&node.op_type, &NodeAttrs(node)).unwrap();
            let present = functions::present_inputs(&m.graph.node, &f.name).unwrap();
            assert_eq!(
                Some(f),
                functions::body(&op, &present).unwrap().as_ref(),
                "{variant}: body of {}",
                f.name
            );
        }
        if variant == "ganet-sabf" {
            ganet = Some(m);
        }
    }
    let py = require_python!();
    let m = ganet.unwrap();
    let mut rng = Rng(7);
    let inputs: Vec<(String, Vec<usize>, Vec<f32>)> = ["left", "right"]
        .iter()
        .map(|n| {
            (
                n.to_string(),
                vec![1, 3, 96, 96],
                rng.fill(3 * 96 * 96, 1.5),
            )
        })
        .collect();
    let bodies = run_ort(&py, &m, &inputs, "export_ganet_sabf").unwrap();
    assert_eq!(bodies.0, vec![1, 96, 96]);
    assert!(
        bodies.1.iter().all(|v| v.is_finite()),
        "non-finite disparity through the bodies"
    );
    let lib = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/release/libdafc_ort.so");
    if !lib.exists() {
        eprintln!("SKIPPED (kernel comparison only): {} is not built; the bodies ran but were not compared", lib.display());
        return;
    }
    let dir = work_dir("export_ganet_sabf");
    let mut cmd = Command::new(&py);
    cmd.arg(script())
        .arg("--kernels")
        .arg(&lib)
        .arg(dir.join("model.onnx"))
        .arg(dir.join("kernels.npy"));
    for (name, _, _) in &inputs {
        cmd.arg(format!(
            "{name}={}",
            dir.join(format!("in_{name}.npy")).display()
        ));
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let kernels = npy::read_f32(dir.join("kernels.npy")).unwrap();
    let err = bodies
        .1
        .iter()
        .zip(&kernels.1)
        .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
    eprintln!("ganet-sabf 96x96, max_disp 48: bodies vs kernels max |err| {err:.3e} px");
    assert!(err <= 1e-3, "bodies vs kernels: {err} px");
}
