//! Lowering a bound [`Graph`] to an ONNX `ModelProto`.
//!
//! Standard ops go to the default domain at opset 17; ours to `ai.dafstereo` version 1 with every
//! attribute written explicitly. Parameters and constants become initializers; with
//! [`Precision::Fp16`] the parameters are stored as float16 and cast to float32 on load, so that
//! every runtime computes in float32 (the compute policy: fp16 storage, fp32 arithmetic).

use super::functions;
use super::proto::{self, DimProto};
use crate::weights::Weights;
use anyhow::{anyhow, bail, Result};
use dafc_models::ir::{Attr, ConstData, DType, Dim, Graph, ParamRole};
use onnx_protobuf::tensor_proto::DataType;
use onnx_protobuf::{GraphProto, ModelProto};
use std::collections::HashSet;

/// How parameters are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    #[default]
    Fp32,
    /// float16 storage, float32 compute (a `Cast` after each parameter).
    Fp16,
}

#[derive(Debug, Clone, Default)]
pub struct EmitOptions {
    pub precision: Precision,
    /// Write the model-local function bodies of the custom ops used (so stock onnxruntime runs
    /// the model without dafc's kernels).
    pub functions: bool,
    /// Extra `metadata_props`.
    pub metadata: Vec<(String, String)>,
    /// With [`Precision::Fp16`]: parameters whose name starts with one of these prefixes (module
    /// paths) stay float32.
    pub keep_fp32: Vec<String>,
}

/// The opset of the default domain we emit.
pub const OPSET: i64 = 17;
/// IR version 8: the first with model-local functions.
pub const IR_VERSION: i64 = 8;

fn dim_proto(d: &Dim) -> DimProto {
    match d {
        Dim::Known(n) => DimProto::Value(*n as i64),
        other => DimProto::Param(other.to_string()),
    }
}

fn elem(dt: DType) -> DataType {
    match dt {
        DType::F32 => DataType::FLOAT,
        DType::I64 => DataType::INT64,
    }
}

/// Lower `graph` with `weights` bound.
pub fn emit(graph: &Graph, weights: &Weights, opts: &EmitOptions) -> Result<Emitted> {
    let mut g = GraphProto {
        name: graph.name.clone(),
        ..Default::default()
    };
    let mut used_ops: Vec<(String, dafc_ops::DafOp)> = Vec::new();
    let mut warnings: Vec<String> = Vec::new();

    for p in &graph.params {
        let Some(v) = p.value else { continue };
        if p.role == ParamRole::BnCount {
            continue;
        }
        let data = weights
            .values
            .get(&p.name)
            .ok_or_else(|| anyhow!("parameter {} has no bound value", p.name))?;
        if data.len() != p.shape.iter().product::<usize>() {
            bail!(
                "parameter {}: {} values for shape {:?}",
                p.name,
                data.len(),
                p.shape
            );
        }
        let name = &graph.value(v).name;
        let keep = opts
            .keep_fp32
            .iter()
            .any(|k| p.name.starts_with(k.as_str()));
        match opts.precision {
            Precision::Fp16 if !keep => {
                let stored = format!("{name}.f16");
                g.initializer
                    .push(proto::tensor_f16(&stored, &p.shape, data));
                g.node.push(proto::node(
                    &format!("{name}.cast"),
                    "Cast",
                    "",
                    &[&stored],
                    &[name],
                    vec![proto::attr_int("to", DataType::FLOAT as i64)],
                ));
            }
            _ => g.initializer.push(proto::tensor_f32(name, &p.shape, data)),
        }
    }
    for (v, data) in &graph.constants {
        let val = graph.value(*v);
        let dims: Vec<usize> = val
            .shape
            .iter()
            .map(|d| {
                d.known()
                    .ok_or_else(|| anyhow!("constant {} has a symbolic shape", val.name))
            })
            .collect::<Result<_>>()?;
        g.initializer.push(match data {
            ConstData::F32(x) => proto::tensor_f32(&val.name, &dims, x),
            ConstData::I64(x) => proto::tensor_i64(&val.name, &dims, x),
        });
    }

    let mut node_names = HashSet::new();
    for n in &graph.nodes {
        if !node_names.insert(n.name.clone()) {
            bail!("duplicate node name {}", n.name);
        }
        let inputs: Vec<String> = n
            .inputs
            .iter()
            .map(|i| i.map_or(String::new(), |v| graph.value(v).name.clone()))
            .collect();
        let outputs: Vec<String> = n
            .outputs
            .iter()
            .map(|&v| graph.value(v).name.clone())
            .collect();
        let attrs = n
            .attrs
            .iter()
            .map(|(k, a)| match a {
                Attr::Int(i) => proto::attr_int(k, *i),
                Attr::Ints(v) => proto::attr_ints(k, v),
                Attr::Float(f) => proto::attr_float(k, *f),
                Attr::Floats(v) => proto::attr_floats(k, v),
                Attr::String(s) => proto::attr_string(k, s),
            })
            .collect();
        let ins: Vec<&str> = inputs.iter().map(String::as_str).collect();
        let outs: Vec<&str> = outputs.iter().map(String::as_str).collect();
        let mut node = proto::node(&n.name, &n.op_type, &n.domain, &ins, &outs, attrs);
        node.doc_string = if n.domain.is_empty() {
            String::new()
        } else {
            format!("dafc custom op {}", n.op_type)
        };
        if n.domain == dafc_ops::DOMAIN {
            let op = dafc_ops::DafOp::from_attributes(&n.op_type, &IrAttrs(&n.attrs))
                .map_err(|e| anyhow!("node {}: {e}", n.name))?;
            match used_ops.iter().find(|(t, _)| *t == n.op_type) {
                None => used_ops.push((n.op_type.clone(), op)),
                Some((_, first)) if *first != op && opts.functions => {
                    bail!("node {}: {} is used with two attribute sets ({first:?} and {op:?}); one function body cannot serve both: export with --no-functions", n.name, n.op_type)
                }
                Some(_) => {}
            }
        }
        g.node.push(node);
    }
    // Shapes of custom-op outputs: onnxruntime cannot infer them, and the next node needs at
    // least their rank. Inner symbolic sizes (H/4...) are left unstated: a runtime that binds
    // the input sizes (tract) would otherwise have to unify its own symbols with ours.
    for n in graph.nodes.iter().filter(|n| n.domain == dafc_ops::DOMAIN) {
        for &o in &n.outputs {
            let v = graph.value(o);
            let dims = v
                .shape
                .iter()
                .map(|d| {
                    d.known()
                        .map_or(DimProto::Unknown, |k| DimProto::Value(k as i64))
                })
                .collect();
            g.value_info
                .push(proto::value_info(&v.name, elem(v.dtype), Some(dims)));
        }
    }
    for &i in &graph.inputs {
        let v = graph.value(i);
        g.input.push(proto::value_info(
            &v.name,
            elem(v.dtype),
            Some(v.shape.iter().map(dim_proto).collect()),
        ));
    }
    for &o in &graph.outputs {
        let v = graph.value(o);
        g.output.push(proto::value_info(
            &v.name,
            elem(v.dtype),
            Some(v.shape.iter().map(dim_proto).collect()),
        ));
    }

    let mut m = ModelProto {
        ir_version: IR_VERSION,
        producer_name: "dafc".into(),
        producer_version: crate::VERSION.into(),
        doc_string: format!("{} compiled by dafc {}", graph.name, crate::VERSION),
        opset_import: vec![
            proto::opset("", OPSET),
            proto::opset(dafc_ops::DOMAIN, dafc_ops::VERSION),
        ],
        graph: protobuf::MessageField::some(g),
        ..Default::default()
    };
    if opts.functions {
        for (op_type, op) in &used_ops {
            match functions::body(op, &functions::present_inputs(&m.graph.node, op_type)?)? {
                Some(f) => m.functions.push(f),
                None => warnings.push(format!("no function body for {op_type} yet: stock onnxruntime cannot run this model without libdafc_ort.so")),
            }
        }
    }
    m.metadata_props
        .push(proto::meta("dafc.weights", &weights.source));
    m.metadata_props.push(proto::meta(
        "dafc.precision",
        match opts.precision {
            Precision::Fp32 => "fp32",
            Precision::Fp16 => "fp16 storage, fp32 compute",
        },
    ));
    for (k, v) in graph.metadata.iter().chain(&opts.metadata) {
        m.metadata_props.push(proto::meta(k, v));
    }
    Ok(Emitted {
        model: m,
        custom_ops: used_ops.into_iter().map(|(t, _)| t).collect(),
        warnings,
    })
}

/// The lowered model and what the caller should report.
#[derive(Debug, Clone)]
pub struct Emitted {
    pub model: ModelProto,
    /// The `ai.dafstereo` op types used, in first-use order.
    pub custom_ops: Vec<String>,
    pub warnings: Vec<String>,
}

/// IR attributes as the op contract reads them.
struct IrAttrs<'a>(&'a [(String, Attr)]);

impl dafc_ops::AttrSource for IrAttrs<'_> {
    fn get(&self, name: &str) -> Option<dafc_ops::AttrValue> {
        self.0
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, a)| match a {
                Attr::Int(i) => dafc_ops::AttrValue::Int(*i),
                Attr::Float(f) => dafc_ops::AttrValue::Float(*f),
                Attr::Ints(_) => dafc_ops::AttrValue::Other("INTS"),
                Attr::Floats(_) => dafc_ops::AttrValue::Other("FLOATS"),
                Attr::String(_) => dafc_ops::AttrValue::Other("STRING"),
            })
    }
    fn names(&self) -> Option<Vec<String>> {
        Some(self.0.iter().map(|(n, _)| n.clone()).collect())
    }
}
