//! Reading an `.onnx` file back, with errors that name the file, and a summary for `inspect`.
//!
//! [`parse`] decodes the protobuf and then checks what tract and onnxruntime would otherwise
//! trip over later, or not at all: the IR version, that every tensor a node or graph output
//! names exists, that every stored tensor's data has the size its dims claim (without
//! allocating anything from the dims), and that every `ai.dafstereo` node's attributes satisfy
//! the op contract. Each failure is a [`ReadError`] naming the file and the tensor, node or
//! attribute.

use dafc_ops::{AttrSource, AttrValue, DafOp};
use onnx_protobuf::{
    attribute_proto::AttributeType, tensor_proto::DataLocation, type_proto, AttributeProto,
    FunctionProto, GraphProto, Message, ModelProto, NodeProto, TensorProto, ValueInfoProto,
};
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;

/// The ONNX IR versions dafc reads: from 3 (ONNX 1.0, the first with opset imports) to 14 (what
/// onnx 1.23, the newest release known here, writes). dafc itself writes 8.
pub const MIN_IR_VERSION: i64 = 3;
pub const MAX_IR_VERSION: i64 = 14;

/// Why bytes are not an ONNX model dafc reads. `label` is the file (or whatever the caller
/// named the bytes).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// Not protobuf, or truncated.
    #[error("{label}: not a valid ONNX model (protobuf: {detail}){hint}")]
    NotOnnx {
        label: String,
        detail: String,
        hint: &'static str,
    },
    #[error("{label}: the ONNX model has no graph")]
    NoGraph { label: String },
    #[error("{label}: ONNX IR version {version} is not supported (dafc reads IR versions {MIN_IR_VERSION} to {MAX_IR_VERSION})")]
    IrVersion { label: String, version: i64 },
    /// A node input or a graph output names a tensor nothing defines.
    #[error("{label}: {user} names tensor '{tensor}', which is neither a graph input, an initializer nor a node output{scope}")]
    MissingTensor {
        label: String,
        user: String,
        tensor: String,
        scope: String,
    },
    /// A stored tensor (initializer, tensor attribute) whose data disagrees with its dims.
    #[error("{label}: {what}: {problem}")]
    Tensor {
        label: String,
        what: String,
        problem: String,
    },
    /// An `ai.dafstereo` node the op contract refuses (unknown op, attribute of the wrong type,
    /// value out of range, unknown attribute).
    #[error("{label}: node {node}: {problem}")]
    CustomNode {
        label: String,
        node: String,
        problem: dafc_ops::OpError,
    },
}

/// Read and check an ONNX model; a file that is not one is an error naming it.
pub fn read(path: &Path) -> Result<ModelProto, ReadError> {
    parse(&read_bytes(path)?, &path.display().to_string())
}

/// The bytes of the file at `path` (for [`parse`] and a runtime session from one read).
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, ReadError> {
    std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Decode ONNX bytes and [`validate`] them; `label` names them in errors.
pub fn parse(bytes: &[u8], label: &str) -> Result<ModelProto, ReadError> {
    let m = ModelProto::parse_from_bytes(bytes).map_err(|e| {
        let detail = e.to_string();
        let hint = if detail.to_ascii_lowercase().contains("eof") {
            ": the file is truncated or not ONNX"
        } else {
            ""
        };
        ReadError::NotOnnx {
            label: label.to_string(),
            detail,
            hint,
        }
    })?;
    validate(&m, label)?;
    Ok(m)
}

/// The checks [`parse`] makes on a decoded model.
pub fn validate(m: &ModelProto, label: &str) -> Result<(), ReadError> {
    let Some(g) = m.graph.as_ref() else {
        return Err(ReadError::NoGraph {
            label: label.to_string(),
        });
    };
    if !(MIN_IR_VERSION..=MAX_IR_VERSION).contains(&m.ir_version) {
        return Err(ReadError::IrVersion {
            label: label.to_string(),
            version: m.ir_version,
        });
    }
    let mut cx = Checker { label, depth: 0 };
    cx.graph(g, &HashSet::new(), "the graph")?;
    for f in &m.functions {
        cx.function(f)?;
    }
    Ok(())
}

/// A name from the file as it appears in a message (control characters escaped).
fn esc(name: &str) -> String {
    name.escape_debug().to_string()
}

/// A node's name for messages: its name, else its first output, else its op type and index.
fn node_label(n: &NodeProto, index: usize) -> String {
    let what = if !n.name.is_empty() {
        esc(&n.name)
    } else if let Some(o) = n.output.iter().find(|o| !o.is_empty()) {
        format!("#{index} (output {})", esc(o))
    } else {
        format!("#{index}")
    };
    format!("{what} ({})", esc(&n.op_type))
}

struct Checker<'a> {
    label: &'a str,
    /// Subgraph nesting (protobuf decoding already bounds it; this keeps our recursion bounded
    /// whatever produced the ModelProto).
    depth: usize,
}

const MAX_GRAPH_DEPTH: usize = 64;

impl Checker<'_> {
    fn missing(&self, user: String, tensor: &str, scope: &str) -> ReadError {
        ReadError::MissingTensor {
            label: self.label.to_string(),
            user,
            tensor: esc(tensor),
            scope: if scope == "the graph" {
                String::new()
            } else {
                format!(" in {scope}")
            },
        }
    }

    fn graph(
        &mut self,
        g: &GraphProto,
        outer: &HashSet<&str>,
        scope: &str,
    ) -> Result<(), ReadError> {
        if self.depth > MAX_GRAPH_DEPTH {
            return Err(ReadError::Tensor {
                label: self.label.to_string(),
                what: scope.to_string(),
                problem: format!("subgraphs nested deeper than {MAX_GRAPH_DEPTH}"),
            });
        }
        for t in &g.initializer {
            check_tensor(t).map_err(|problem| ReadError::Tensor {
                label: self.label.to_string(),
                what: format!("initializer '{}'", esc(&t.name)),
                problem,
            })?;
        }
        let mut known: HashSet<&str> = outer.clone();
        known.extend(g.input.iter().map(|v| v.name.as_str()));
        known.extend(g.initializer.iter().map(|t| t.name.as_str()));
        for n in &g.node {
            known.extend(n.output.iter().map(String::as_str));
        }
        for (i, n) in g.node.iter().enumerate() {
            for (k, input) in n.input.iter().enumerate() {
                // An empty name is an absent optional input.
                if !input.is_empty() && !known.contains(input.as_str()) {
                    return Err(self.missing(
                        format!("node {} input {k}", node_label(n, i)),
                        input,
                        scope,
                    ));
                }
            }
            self.attributes(n, i, &known)?;
            if n.domain == dafc_ops::DOMAIN {
                DafOp::from_attributes(&n.op_type, &ProtoAttrs(n)).map_err(|problem| {
                    ReadError::CustomNode {
                        label: self.label.to_string(),
                        node: node_label(n, i),
                        problem,
                    }
                })?;
            }
        }
        for o in &g.output {
            if !known.contains(o.name.as_str()) {
                return Err(self.missing(
                    format!("graph output '{}'", esc(&o.name)),
                    &o.name,
                    scope,
                ));
            }
        }
        Ok(())
    }

    /// Tensor attributes (Constant's value, ...) and subgraphs (If, Loop, Scan) of one node.
    fn attributes(
        &mut self,
        n: &NodeProto,
        index: usize,
        known: &HashSet<&str>,
    ) -> Result<(), ReadError> {
        for a in &n.attribute {
            let tensors = a.t.as_ref().into_iter().chain(&a.tensors);
            for t in tensors {
                check_tensor(t).map_err(|problem| ReadError::Tensor {
                    label: self.label.to_string(),
                    what: format!(
                        "node {} attribute {} (tensor '{}')",
                        node_label(n, index),
                        esc(&a.name),
                        esc(&t.name)
                    ),
                    problem,
                })?;
            }
            for sub in a.g.as_ref().into_iter().chain(&a.graphs) {
                let inner = format!("subgraph {} of node {}", esc(&a.name), node_label(n, index));
                self.depth += 1;
                let r = self.graph(sub, known, &inner);
                self.depth -= 1;
                r?;
            }
        }
        Ok(())
    }

    fn function(&mut self, f: &FunctionProto) -> Result<(), ReadError> {
        let scope = format!("function {}::{}", esc(&f.domain), esc(&f.name));
        let mut known: HashSet<&str> = f.input.iter().map(String::as_str).collect();
        for n in &f.node {
            known.extend(n.output.iter().map(String::as_str));
        }
        for (i, n) in f.node.iter().enumerate() {
            for (k, input) in n.input.iter().enumerate() {
                if !input.is_empty() && !known.contains(input.as_str()) {
                    return Err(self.missing(
                        format!("node {} input {k}", node_label(n, i)),
                        input,
                        &scope,
                    ));
                }
            }
            self.attributes(n, i, &known)?;
        }
        for o in &f.output {
            if !known.contains(o.as_str()) {
                return Err(self.missing(format!("function output '{}'", esc(o)), o, &scope));
            }
        }
        Ok(())
    }
}

/// How the values of an ONNX data type are stored: bits per value in `raw_data`, and which
/// typed field holds them otherwise.
type Field = &'static str;
const FLOAT: Field = "float_data";
const INT32: Field = "int32_data";
const INT64: Field = "int64_data";
const DOUBLE: Field = "double_data";
const UINT64: Field = "uint64_data";
const STRING: Field = "string_data";

fn storage(data_type: i32) -> Option<(&'static str, u64, Field, u64)> {
    // (name, bits per value in raw_data, typed field, typed entries per value; 0 = two 4-bit
    // values per entry)
    Some(match data_type {
        1 => ("FLOAT", 32, FLOAT, 1),
        2 => ("UINT8", 8, INT32, 1),
        3 => ("INT8", 8, INT32, 1),
        4 => ("UINT16", 16, INT32, 1),
        5 => ("INT16", 16, INT32, 1),
        6 => ("INT32", 32, INT32, 1),
        7 => ("INT64", 64, INT64, 1),
        8 => ("STRING", 0, STRING, 1),
        9 => ("BOOL", 8, INT32, 1),
        10 => ("FLOAT16", 16, INT32, 1),
        11 => ("DOUBLE", 64, DOUBLE, 1),
        12 => ("UINT32", 32, UINT64, 1),
        13 => ("UINT64", 64, UINT64, 1),
        14 => ("COMPLEX64", 64, FLOAT, 2),
        15 => ("COMPLEX128", 128, DOUBLE, 2),
        16 => ("BFLOAT16", 16, INT32, 1),
        17 => ("FLOAT8E4M3FN", 8, INT32, 1),
        18 => ("FLOAT8E4M3FNUZ", 8, INT32, 1),
        19 => ("FLOAT8E5M2", 8, INT32, 1),
        20 => ("FLOAT8E5M2FNUZ", 8, INT32, 1),
        21 => ("UINT4", 4, INT32, 0),
        22 => ("INT4", 4, INT32, 0),
        23 => ("FLOAT4E2M1", 4, INT32, 0),
        24 => ("FLOAT8E8M0", 8, INT32, 1),
        _ => return None,
    })
}

/// The number of values `dims` describe: every dim >= 0, the product without overflow.
fn element_count(dims: &[i64]) -> Result<u64, String> {
    dims.iter().try_fold(1u64, |acc, &d| {
        let d = u64::try_from(d).map_err(|_| format!("dims {dims:?} have a negative dim {d}"))?;
        acc.checked_mul(d)
            .ok_or_else(|| format!("dims {dims:?} describe more values than fit in 64 bits"))
    })
}

/// The stored data agrees with the dims and the data type (no allocation from the dims).
fn check_tensor(t: &TensorProto) -> Result<(), String> {
    let (ty, bits, field, per) = storage(t.data_type)
        .ok_or_else(|| format!("unknown or undefined data type {}", t.data_type))?;
    let n = element_count(&t.dims)?;
    if t.data_location.enum_value() == Ok(DataLocation::EXTERNAL) {
        // Its bytes live in another file, which dafc does not open (tract and onnxruntime
        // refuse or resolve it themselves).
        return Ok(());
    }
    let shape = format!("dims {:?} ({n} {ty} values)", t.dims);
    let typed: [(Field, u64); 6] = [
        (FLOAT, t.float_data.len() as u64),
        (INT32, t.int32_data.len() as u64),
        (INT64, t.int64_data.len() as u64),
        (DOUBLE, t.double_data.len() as u64),
        (UINT64, t.uint64_data.len() as u64),
        (STRING, t.string_data.len() as u64),
    ];
    if !t.raw_data.is_empty() {
        if field == STRING {
            return Err(format!("{ty} values cannot be stored in raw_data"));
        }
        let want = n
            .checked_mul(bits)
            .map(|b| b.div_ceil(8))
            .ok_or_else(|| format!("{shape} describe more bytes than fit in 64 bits"))?;
        if t.raw_data.len() as u64 != want {
            return Err(format!(
                "{shape} need {want} bytes of raw_data, the file stores {}",
                t.raw_data.len()
            ));
        }
        if let Some((f, _)) = typed.iter().find(|(_, len)| *len > 0) {
            return Err(format!("both raw_data and {f} are set"));
        }
        return Ok(());
    }
    let want = if per == 0 {
        n.div_ceil(2)
    } else {
        n.checked_mul(per)
            .ok_or_else(|| format!("{shape} describe more values than fit in 64 bits"))?
    };
    for (f, len) in typed {
        let expected = if f == field { want } else { 0 };
        if len != expected {
            return Err(if f == field {
                format!("{shape} need {want} entries of {f}, the file stores {len}")
            } else {
                format!("a {ty} tensor stores {len} entries of {f}")
            });
        }
    }
    Ok(())
}

/// A custom node's attributes as the op contract reads them.
struct ProtoAttrs<'a>(&'a NodeProto);

impl AttrSource for ProtoAttrs<'_> {
    fn get(&self, name: &str) -> Option<AttrValue> {
        let a: &AttributeProto = self.0.attribute.iter().find(|a| a.name == name)?;
        Some(match a.type_.enum_value() {
            Ok(AttributeType::INT) => AttrValue::Int(a.i),
            Ok(AttributeType::FLOAT) => AttrValue::Float(a.f),
            Ok(AttributeType::STRING) => AttrValue::Other("STRING"),
            Ok(AttributeType::TENSOR) => AttrValue::Other("TENSOR"),
            Ok(AttributeType::GRAPH) => AttrValue::Other("GRAPH"),
            Ok(AttributeType::FLOATS) => AttrValue::Other("FLOATS"),
            Ok(AttributeType::INTS) => AttrValue::Other("INTS"),
            Ok(AttributeType::STRINGS) => AttrValue::Other("STRINGS"),
            Ok(AttributeType::UNDEFINED) => AttrValue::Other("an attribute without a type"),
            Ok(_) => AttrValue::Other("a list or sparse attribute"),
            Err(_) => AttrValue::Other("an attribute of unknown type"),
        })
    }

    fn names(&self) -> Option<Vec<String>> {
        Some(self.0.attribute.iter().map(|a| a.name.clone()).collect())
    }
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
    let mut s = String::new();
    let Some(g) = m.graph.as_ref() else {
        s.push_str("no graph\n");
        return s;
    };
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
    // saturating: summary() also takes models parse() has not checked
    let params: u64 = g
        .initializer
        .iter()
        .map(|t| element_count(&t.dims).unwrap_or(0))
        .fold(0, u64::saturating_add);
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

/// ONNX's element type FLOAT (float32).
pub const ELEM_FLOAT: i32 = 1;

/// An ONNX element type's name (`FLOAT`, `INT64`, ...), or its number if unknown.
pub fn elem_type_name(t: i32) -> String {
    storage(t).map_or_else(|| format!("#{t}"), |s| s.0.to_string())
}

/// The graph inputs that are not initializers, with their element type if the model states it.
pub fn input_types(m: &ModelProto) -> BTreeMap<String, Option<i32>> {
    let Some(g) = m.graph.as_ref() else {
        return BTreeMap::new();
    };
    let inits: HashSet<&str> = g.initializer.iter().map(|t| t.name.as_str()).collect();
    g.input
        .iter()
        .filter(|i| !inits.contains(i.name.as_str()))
        .map(|i| {
            let t = match i.type_.as_ref().and_then(|t| t.value.as_ref()) {
                Some(type_proto::Value::TensorType(t)) if t.elem_type != 0 => Some(t.elem_type),
                _ => None,
            };
            (i.name.clone(), t)
        })
        .collect()
}

/// The declared dims of graph input `name` as text (a number, a symbol, or `?`), if it has a
/// shape.
pub fn input_dims(m: &ModelProto, name: &str) -> Option<Vec<String>> {
    use onnx_protobuf::tensor_shape_proto::dimension::Value as D;
    let i = m.graph.as_ref()?.input.iter().find(|i| i.name == name)?;
    let Some(type_proto::Value::TensorType(t)) = i.type_.as_ref()?.value.as_ref() else {
        return None;
    };
    Some(
        t.shape
            .as_ref()?
            .dim
            .iter()
            .map(|d| match &d.value {
                Some(D::DimValue(n)) => n.to_string(),
                Some(D::DimParam(p)) if !p.is_empty() => p.clone(),
                _ => "?".into(),
            })
            .collect(),
    )
}

/// The value of metadata entry `key`.
pub fn metadata<'m>(m: &'m ModelProto, key: &str) -> Option<&'m str> {
    m.metadata_props
        .iter()
        .find(|p| p.key == key)
        .map(|p| p.value.as_str())
}
