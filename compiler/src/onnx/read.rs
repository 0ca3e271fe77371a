//! Reading an `.onnx` file back, with errors that name the file, and a summary for `inspect`.

use anyhow::{bail, Context, Result};
use onnx_protobuf::{
    attribute_proto::AttributeType, type_proto, Message, ModelProto, ValueInfoProto,
};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Parse an ONNX model; a file that is not one is an error naming it.
pub fn read(path: &Path) -> Result<ModelProto> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse(&bytes, &path.display().to_string())
}

pub fn parse(bytes: &[u8], label: &str) -> Result<ModelProto> {
    let m = ModelProto::parse_from_bytes(bytes)
        .map_err(|e| anyhow::anyhow!("{label}: not a valid ONNX model (protobuf: {e})"))?;
    if m.graph.is_none() {
        bail!("{label}: the ONNX model has no graph");
    }
    if m.ir_version < 3 {
        bail!(
            "{label}: ONNX IR version {} is not supported (need >= 3)",
            m.ir_version
        );
    }
    Ok(m)
}

fn shape_text(v: &ValueInfoProto) -> String {
    match v.type_.as_ref().and_then(|t| t.value.as_ref()) {
        Some(type_proto::Value::TensorType(t)) => {
            let dims: Vec<String> = t
                .shape
                .as_ref()
                .map(|s| {
                    s.dim
                        .iter()
                        .map(|d| match &d.value {
                            Some(
                                onnx_protobuf::tensor_shape_proto::dimension::Value::DimValue(n),
                            ) => n.to_string(),
                            Some(
                                onnx_protobuf::tensor_shape_proto::dimension::Value::DimParam(p),
                            ) => p.clone(),
                            _ => "?".into(),
                        })
                        .collect()
                })
                .unwrap_or_default();
            format!("[{}] elem_type {}", dims.join(","), t.elem_type)
        }
        _ => "(not a tensor)".into(),
    }
}

/// The human-readable summary `dafc inspect` prints.
pub fn summary(m: &ModelProto) -> String {
    let g = m.graph.as_ref().expect("parse() checks the graph");
    let mut s = String::new();
    let _ = writeln!(
        s,
        "producer: {} {}   ir_version {}",
        m.producer_name, m.producer_version, m.ir_version
    );
    let ops: Vec<String> = m
        .opset_import
        .iter()
        .map(|o| {
            format!(
                "{}:{}",
                if o.domain.is_empty() {
                    "ai.onnx"
                } else {
                    &o.domain
                },
                o.version
            )
        })
        .collect();
    let _ = writeln!(s, "opsets: {}", ops.join(", "));
    let inits: std::collections::HashSet<&str> =
        g.initializer.iter().map(|t| t.name.as_str()).collect();
    let _ = writeln!(s, "inputs:");
    for i in g.input.iter().filter(|i| !inits.contains(i.name.as_str())) {
        let _ = writeln!(s, "  {:12} {}", i.name, shape_text(i));
    }
    let _ = writeln!(s, "outputs:");
    for o in &g.output {
        let _ = writeln!(s, "  {:12} {}", o.name, shape_text(o));
    }
    let params: i64 = g
        .initializer
        .iter()
        .map(|t| t.dims.iter().product::<i64>())
        .sum();
    let _ = writeln!(
        s,
        "nodes: {}   initializers: {} ({} values)",
        g.node.len(),
        g.initializer.len(),
        params
    );
    let mut hist: BTreeMap<String, usize> = BTreeMap::new();
    for n in &g.node {
        let key = if n.domain.is_empty() {
            n.op_type.clone()
        } else {
            format!("{}::{}", n.domain, n.op_type)
        };
        *hist.entry(key).or_default() += 1;
    }
    let _ = writeln!(s, "op histogram:");
    for (k, v) in &hist {
        let _ = writeln!(s, "  {v:6}  {k}");
    }
    let custom: Vec<_> = g
        .node
        .iter()
        .filter(|n| n.domain == dafc_ops::DOMAIN)
        .collect();
    if !custom.is_empty() {
        let _ = writeln!(s, "custom ops ({}):", custom.len());
        for n in custom {
            let attrs: Vec<String> = n
                .attribute
                .iter()
                .map(|a| match a.type_.enum_value() {
                    Ok(AttributeType::INT) => format!("{}={}", a.name, a.i),
                    Ok(AttributeType::FLOAT) => format!("{}={}", a.name, a.f),
                    _ => format!("{}=?", a.name),
                })
                .collect();
            let _ = writeln!(s, "  {:40} {} {}", n.name, n.op_type, attrs.join(" "));
        }
    }
    if !m.functions.is_empty() {
        let f: Vec<String> = m
            .functions
            .iter()
            .map(|f| format!("{}::{} ({} nodes)", f.domain, f.name, f.node.len()))
            .collect();
        let _ = writeln!(s, "function bodies: {}", f.join(", "));
    }
    if !m.metadata_props.is_empty() {
        let _ = writeln!(s, "metadata:");
        for p in &m.metadata_props {
            let _ = writeln!(s, "  {} = {}", p.key, p.value);
        }
    }
    s
}
