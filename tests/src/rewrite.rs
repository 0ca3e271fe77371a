//! Rewriting fixture models (with tract's prost types): symbolic dims, bad attributes,
//! dropped optional inputs. Each returns new model bytes.

use anyhow::{anyhow, bail, Context, Result};
use prost::Message;
use std::path::Path;
use tract_onnx::pb::tensor_shape_proto::dimension::Value as DimValue;
use tract_onnx::pb::type_proto::Value as TypeValue;
use tract_onnx::pb::{ModelProto, ValueInfoProto};

pub fn read_model(path: &Path) -> Result<ModelProto> {
    let bytes = std::fs::read(path).with_context(|| format!("{}", path.display()))?;
    ModelProto::decode(&*bytes).with_context(|| format!("{}: not an ONNX model", path.display()))
}

pub fn to_bytes(m: &ModelProto) -> Vec<u8> {
    m.encode_to_vec()
}

/// Rewrite the dims of one graph input or output: `f(index, old value) -> Some(symbol)`.
fn rewrite_dims(v: &mut ValueInfoProto, f: &mut dyn FnMut(usize, i64, usize) -> Option<String>) {
    let Some(TypeValue::TensorType(t)) = v.r#type.as_mut().and_then(|t| t.value.as_mut()) else {
        return;
    };
    let Some(shape) = t.shape.as_mut() else {
        return;
    };
    let rank = shape.dim.len();
    for (k, d) in shape.dim.iter_mut().enumerate() {
        if let Some(DimValue::DimValue(old)) = d.value {
            if let Some(sym) = f(k, old, rank) {
                d.value = Some(DimValue::DimParam(sym));
            }
        }
    }
}

/// The spatial inputs and the output get symbolic `H`, `W` as their last two dims (every
/// input of rank >= 4 except the PAC weight `W`, whose last dims are the kernel size).
pub fn symbolic_hw(m: &ModelProto) -> ModelProto {
    let mut m = m.clone();
    let g = m.graph.as_mut().expect("model has a graph");
    let hw = |k: usize, _old: i64, rank: usize| -> Option<String> {
        if rank >= 4 && k == rank - 2 {
            Some("H".into())
        } else if rank >= 4 && k == rank - 1 {
            Some("W".into())
        } else {
            None
        }
    };
    for v in g.input.iter_mut().filter(|v| v.name != "W") {
        rewrite_dims(v, &mut |k, o, r| hw(k, o, r));
    }
    for v in g.output.iter_mut() {
        rewrite_dims(v, &mut |k, o, r| hw(k, o, r));
    }
    m
}

/// Every dim of every input (and the output) becomes its own symbol, so that the runtime
/// cannot reject mismatched inputs before the op sees them.
pub fn all_symbolic(m: &ModelProto) -> ModelProto {
    let mut m = m.clone();
    let g = m.graph.as_mut().expect("model has a graph");
    for v in g.input.iter_mut().chain(g.output.iter_mut()) {
        let name = v.name.clone();
        rewrite_dims(v, &mut |k, _, _| Some(format!("{name}_{k}")));
    }
    m
}

/// Set the INT attribute `name` of the (single) custom node to `value`.
pub fn set_int_attribute(m: &ModelProto, name: &str, value: i64) -> Result<ModelProto> {
    let mut m = m.clone();
    let node = m
        .graph
        .as_mut()
        .and_then(|g| g.node.first_mut())
        .ok_or_else(|| anyhow!("model has no node"))?;
    let a = node
        .attribute
        .iter_mut()
        .find(|a| a.name == name)
        .ok_or_else(|| anyhow!("node has no attribute {name}"))?;
    a.i = value;
    Ok(m)
}

/// Remove the optional input `name` from the node and the graph (as an exporter leaves it off).
pub fn drop_input(m: &ModelProto, name: &str) -> Result<ModelProto> {
    let mut m = m.clone();
    let g = m
        .graph
        .as_mut()
        .ok_or_else(|| anyhow!("model has no graph"))?;
    let node = g
        .node
        .first_mut()
        .ok_or_else(|| anyhow!("model has no node"))?;
    let Some(pos) = node.input.iter().position(|i| i == name) else {
        bail!("node has no input {name}")
    };
    if pos + 1 == node.input.len() {
        node.input.pop();
    } else {
        node.input[pos].clear();
    }
    g.input.retain(|v| v.name != name);
    Ok(m)
}

/// Set dim `k` of graph input `input` to the fixed value `value`.
pub fn set_input_dim(m: &ModelProto, input: &str, k: usize, value: i64) -> Result<ModelProto> {
    let mut m = m.clone();
    let g = m
        .graph
        .as_mut()
        .ok_or_else(|| anyhow!("model has no graph"))?;
    let v = g
        .input
        .iter_mut()
        .find(|v| v.name == input)
        .ok_or_else(|| anyhow!("graph has no input {input}"))?;
    let mut found = false;
    rewrite_dims(v, &mut |i, _, _| {
        found |= i == k;
        None
    });
    if !found {
        bail!("input {input} has no fixed dim {k}");
    }
    let Some(TypeValue::TensorType(t)) = v.r#type.as_mut().and_then(|t| t.value.as_mut()) else {
        bail!("input {input} is not a tensor")
    };
    t.shape.as_mut().unwrap().dim[k].value = Some(DimValue::DimValue(value));
    Ok(m)
}

/// Remove the shapes (not the types) of every graph input and output: the rank is unknown
/// until the model runs.
pub fn without_shapes(m: &ModelProto) -> ModelProto {
    let mut m = m.clone();
    let g = m.graph.as_mut().expect("model has a graph");
    for v in g.input.iter_mut().chain(g.output.iter_mut()) {
        if let Some(TypeValue::TensorType(t)) = v.r#type.as_mut().and_then(|t| t.value.as_mut()) {
            t.shape = None;
        }
    }
    m
}
