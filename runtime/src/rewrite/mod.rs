//! Load-time graph rewrites: what dafc's runtime changes in a model before tract or onnxruntime
//! sees it. Nothing here is ever written to an `.onnx` file by `dafc export`: exported models
//! stay standard ONNX plus the seven `ai.dafstereo` ops; `dafc optimize` writes a rewritten copy
//! on request, and every rewrite can be turned off ([`crate::SessionOptions::rewrite`]).
//!
//! Two rewrites, each into an op of the runtime-internal domain [`RUNTIME_DOMAIN`]
//! (described by [`ops::RuntimeOp`], run by [`crate::kernels`]):
//! - [`conv`]: every 3-D convolution with a 3×3×3 kernel, stride 1, padding 1, dilation 1 and
//!   one group (the cost-volume convolutions of every backbone, 60–75% of their run time)
//!   becomes `WinogradConv3d`, with 3.4× fewer multiplications than a direct convolution; every
//!   2-D one with a 3×3 kernel and the same geometry (the feature extractors) becomes
//!   `WinogradConv2d`, with 2.25× fewer;
//! - [`deconv`]: every 3-D transposed convolution (dilation 1, one group) becomes
//!   `ConvTranspose3d`, a polyphase kernel that tract in particular lacks.
//!
//! A `Relu` that is the rewritten node's only reader is folded into it, as both runtimes fold
//! it into their own convolutions. A `Concat` of two tensors along the channels whose only
//! reader is a rewritten Winograd convolution is folded into it too: the convolution reads both
//! tensors in place (GANet-deep's `Conv2x` blocks: 31 concatenations, up to 281 MB each).
//! The model's numbers do not change: the kernel computes the same sums either way.

mod conv;
mod deconv;
pub mod ops;

use std::collections::{HashMap, HashSet};
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::{AttributeProto, GraphProto, ModelProto, NodeProto, OperatorSetIdProto};

/// The domain of ops that only dafc's runtime creates (at load, or by `dafc optimize`).
pub const RUNTIME_DOMAIN: &str = "ai.dafstereo.runtime";

/// The Winograd convolution: inputs `X`, `W` `[cout, cin, 3, 3, 3]`, optional `B`; INT
/// attribute `relu` (0 or 1).
pub const WINOGRAD_CONV3D: &str = "WinogradConv3d";

/// The 2-D Winograd convolution: inputs `X`, `W` `[cout, cin, 3, 3]`, optional `B`; INT
/// attribute `relu` (0 or 1).
pub const WINOGRAD_CONV2D: &str = "WinogradConv2d";

/// [`WINOGRAD_CONV3D`] of the channel concatenation of its inputs `X0`, `X1` (each
/// `[n, c_k, d, h, w]`), read in place: inputs `X0`, `X1`, `W` `[cout, c_0 + c_1, 3, 3, 3]`,
/// optional `B`; INT attribute `relu`. Replaces a `Concat` along axis 1 read only by the
/// convolution.
pub const CONCAT_WINOGRAD_CONV3D: &str = "ConcatWinogradConv3d";

/// [`WINOGRAD_CONV2D`] of the channel concatenation of `X0`, `X1`, as
/// [`CONCAT_WINOGRAD_CONV3D`].
pub const CONCAT_WINOGRAD_CONV2D: &str = "ConcatWinogradConv2d";

/// The polyphase transposed convolution: inputs `X`, `W` `[cin, cout, kd, kh, kw]`, optional
/// `B`; INTS `strides` (3), `pads` (6), `output_padding` (3), INT `relu`.
pub const CONV_TRANSPOSE3D: &str = "ConvTranspose3d";

/// What a rewrite changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RewriteReport {
    /// Convolutions now run as [`WINOGRAD_CONV3D`].
    pub winograd_convs: usize,
    /// 2-D convolutions now run as [`WINOGRAD_CONV2D`].
    pub winograd_convs_2d: usize,
    /// Transposed convolutions now run as [`CONV_TRANSPOSE3D`].
    pub conv_transposes: usize,
    /// Of those, how many absorbed the `Relu` after them.
    pub fused_relus: usize,
    /// Winograd convolutions that read the two inputs of the `Concat` before them in place
    /// ([`CONCAT_WINOGRAD_CONV3D`], [`CONCAT_WINOGRAD_CONV2D`]); the `Concat` is gone.
    pub fused_concats: usize,
}

impl RewriteReport {
    /// Nodes rewritten.
    pub fn nodes(&self) -> usize {
        self.winograd_convs + self.winograd_convs_2d + self.conv_transposes
    }
}

/// Apply the rewrites to `model`'s main graph (see the module doc). The same rules serve both
/// runtimes: onnxruntime once seemed to do better with its own 2-D convolutions, but that was
/// its idle worker threads spinning on the cores dafc's kernels run on (see
/// `ort/session.rs`); with spinning off the 2-D rule gains there too (PSMNet 3.42 → 3.11 s).
pub fn rewrite(model: &mut ModelProto) -> RewriteReport {
    let Some(graph) = model.graph.as_mut() else {
        return RewriteReport::default();
    };
    let report = rewrite_graph(graph);
    if report.nodes() > 0
        && !model
            .opset_import
            .iter()
            .any(|o| o.domain == RUNTIME_DOMAIN)
    {
        model.opset_import.push(OperatorSetIdProto {
            domain: RUNTIME_DOMAIN.to_string(),
            version: 1,
        });
    }
    report
}

/// [`rewrite`] on an encoded model: the re-encoded model (`None` if nothing changed) and the
/// report. `label` names the model in errors.
pub fn rewrite_bytes(
    label: &str,
    bytes: &[u8],
) -> anyhow::Result<(Option<Vec<u8>>, RewriteReport)> {
    use prost::Message;
    let mut proto = ModelProto::decode(bytes)
        .map_err(|e| anyhow::anyhow!("model {label}: not an ONNX model: {e}"))?;
    let report = rewrite(&mut proto);
    if report.nodes() == 0 {
        return Ok((None, report));
    }
    Ok((Some(proto.encode_to_vec()), report))
}

/// The dims of every float32 initializer, and of every `Cast` output whose input is one (how an
/// fp16 export stores its weights), by tensor name: the weights a rewritten op may take.
fn constant_dims(graph: &GraphProto) -> HashMap<&str, &[i64]> {
    const FLOAT: i32 = 1;
    const FLOAT16: i32 = 10;
    let mut dims: HashMap<&str, &[i64]> = HashMap::new();
    let mut stored: HashMap<&str, (&[i64], i32)> = HashMap::new();
    for t in &graph.initializer {
        stored.insert(t.name.as_str(), (t.dims.as_slice(), t.data_type));
        if t.data_type == FLOAT {
            dims.insert(t.name.as_str(), t.dims.as_slice());
        }
    }
    for n in &graph.node {
        let to_float = n
            .attribute
            .iter()
            .any(|a| a.name == "to" && a.r#type() == AttributeType::Int && a.i == FLOAT as i64);
        if n.op_type == "Cast" && is_onnx(n) && to_float && n.input.len() == 1 {
            if let (Some((d, FLOAT16 | FLOAT)), Some(out)) =
                (stored.get(n.input[0].as_str()), n.output.first())
            {
                dims.insert(out.as_str(), d);
            }
        }
    }
    dims
}

fn is_onnx(n: &NodeProto) -> bool {
    n.domain.is_empty() || n.domain == "ai.onnx"
}

/// `X, W[, B]` with one output and the weight a known constant of one of the `ranks`: its dims.
fn conv_like<'a>(
    n: &NodeProto,
    weights: &HashMap<&str, &'a [i64]>,
    ranks: &[usize],
) -> Option<&'a [i64]> {
    if !is_onnx(n) || !(2..=3).contains(&n.input.len()) || n.output.len() != 1 {
        return None;
    }
    if n.input.iter().any(String::is_empty) {
        return None;
    }
    weights
        .get(n.input[1].as_str())
        .copied()
        .filter(|w| ranks.contains(&w.len()) && w.iter().all(|&d| d >= 1))
}

fn int_attr(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.to_string(),
        r#type: AttributeType::Int as i32,
        i,
        ..Default::default()
    }
}

fn ints_attr(name: &str, ints: Vec<i64>) -> AttributeProto {
    AttributeProto {
        name: name.to_string(),
        r#type: AttributeType::Ints as i32,
        ints,
        ..Default::default()
    }
}

/// How many times each tensor name is read, by nodes of this graph or of any graph nested in
/// their attributes (a subgraph may read an outer value), plus once per graph output.
fn readers(graph: &GraphProto) -> HashMap<String, usize> {
    fn walk(g: &GraphProto, count: &mut HashMap<String, usize>) {
        for n in &g.node {
            for i in &n.input {
                *count.entry(i.clone()).or_default() += 1;
            }
            for a in &n.attribute {
                a.g.iter().chain(&a.graphs).for_each(|sub| walk(sub, count));
            }
        }
        for o in &g.output {
            *count.entry(o.name.clone()).or_default() += 1;
        }
    }
    let mut count = HashMap::new();
    walk(graph, &mut count);
    count
}

/// An ONNX `Concat` of two tensors along axis 1 (the channels of NCDHW / NCHW).
fn is_channel_concat(n: &NodeProto) -> bool {
    let axis_1 = n
        .attribute
        .iter()
        .any(|a| a.name == "axis" && a.r#type() == AttributeType::Int && a.i == 1);
    n.op_type == "Concat"
        && is_onnx(n)
        && axis_1
        && n.input.len() == 2
        && n.input.iter().all(|i| !i.is_empty())
        && n.output.len() == 1
}

/// A node to rewrite: its new op type and attributes (without `relu`).
struct Replacement {
    op_type: &'static str,
    attributes: Vec<AttributeProto>,
}

fn rewrite_graph(graph: &mut GraphProto) -> RewriteReport {
    let weights = constant_dims(graph);
    let found: Vec<(usize, Replacement)> = graph
        .node
        .iter()
        .enumerate()
        .filter_map(|(i, n)| {
            conv::winograd(n, &weights)
                .or_else(|| deconv::polyphase(n, &weights))
                .map(|r| (i, r))
        })
        .collect();
    if found.is_empty() {
        return RewriteReport::default();
    }
    let readers = readers(graph);
    // The Relu node reading each tensor, if that tensor has exactly one reader.
    let relu_of: HashMap<&str, usize> = graph
        .node
        .iter()
        .enumerate()
        .filter(|(_, n)| n.op_type == "Relu" && is_onnx(n) && n.input.len() == 1)
        .filter(|(_, n)| n.output.len() == 1 && readers.get(&n.input[0]) == Some(&1))
        .map(|(k, n)| (n.input[0].as_str(), k))
        .collect();
    let relus: Vec<Option<usize>> = found
        .iter()
        .map(|(i, _)| relu_of.get(graph.node[*i].output[0].as_str()).copied())
        .collect();
    // The Concat along the channels writing each tensor that only one node reads.
    let concat_of: HashMap<&str, usize> = graph
        .node
        .iter()
        .enumerate()
        .filter(|(_, n)| is_channel_concat(n) && readers.get(&n.output[0]) == Some(&1))
        .map(|(k, n)| (n.output[0].as_str(), k))
        .collect();
    let concats: Vec<Option<usize>> = found
        .iter()
        .map(|(i, r)| {
            let winograd = matches!(r.op_type, WINOGRAD_CONV3D | WINOGRAD_CONV2D);
            winograd
                .then(|| concat_of.get(graph.node[*i].input[0].as_str()).copied())
                .flatten()
        })
        .collect();
    let mut report = RewriteReport::default();
    let mut removed = HashSet::new();
    for (((i, mut r), relu), concat) in found.into_iter().zip(relus).zip(concats) {
        if let Some(k) = concat {
            // The convolution reads the Concat's two inputs; the Concat, earlier in
            // topological order (so are its inputs), goes.
            let parts = graph.node[k].input.clone();
            graph.node[i].input.splice(0..1, parts);
            removed.insert(k);
            report.fused_concats += 1;
            r.op_type = if r.op_type == WINOGRAD_CONV3D {
                CONCAT_WINOGRAD_CONV3D
            } else {
                CONCAT_WINOGRAD_CONV2D
            };
        }
        if let Some(k) = relu {
            // The node takes over the Relu's output; the Relu, later in topological order, goes.
            graph.node[i].output = graph.node[k].output.clone();
            removed.insert(k);
            report.fused_relus += 1;
        }
        match r.op_type {
            WINOGRAD_CONV3D | CONCAT_WINOGRAD_CONV3D => report.winograd_convs += 1,
            WINOGRAD_CONV2D | CONCAT_WINOGRAD_CONV2D => report.winograd_convs_2d += 1,
            _ => report.conv_transposes += 1,
        }
        let n = &mut graph.node[i];
        n.op_type = r.op_type.to_string();
        n.domain = RUNTIME_DOMAIN.to_string();
        n.attribute = r.attributes;
        n.attribute
            .push(int_attr("relu", i64::from(relu.is_some())));
    }
    let mut k = 0;
    graph.node.retain(|_| {
        k += 1;
        !removed.contains(&(k - 1))
    });
    report
}

#[cfg(test)]
mod tests;
