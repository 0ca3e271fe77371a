//! A tiny node-list builder for the function bodies: fresh value names, constants and the few
//! patterns every body needs (slices of a zero-padded tensor, reductions, Shape pieces).
//!
//! Only standard ops of opset 17 are emitted. Constants are `Constant` nodes inside the body (a
//! `FunctionProto` has no initializers), so every body is self-contained.

use crate::onnx::proto;
use dafc_ops::DafOp;
use onnx_protobuf::attribute_proto::AttributeType;
use onnx_protobuf::tensor_proto::DataType;
use onnx_protobuf::{
    AttributeProto, FunctionProto, GraphProto, NodeProto, TensorProto, ValueInfoProto,
};
use std::cell::Cell;
use std::collections::HashMap;
use std::rc::Rc;

/// The opset of the default domain the bodies are written against (the exporter's opset).
/// The bodies use opset-17 forms (Split without `num_outputs`, ReduceMax `axes` as an
/// attribute), so a change of the exporter's opset must revisit them: this fails to compile then.
pub const BODY_OPSET: i64 = 17;
const _: () = assert!(BODY_OPSET == crate::onnx::emit::OPSET);

/// "To the end" for a Slice `ends` entry.
pub const END: i64 = i64::MAX;

/// Collects nodes; value names are `<prefix><hint>_<n>` with one counter shared by a body and
/// its subgraphs, so no subgraph name shadows an outer one.
pub struct Builder {
    pub nodes: Vec<NodeProto>,
    prefix: String,
    counter: Rc<Cell<usize>>,
    /// Constants already emitted in this scope, by value: the window bodies reuse the same few
    /// Slice arguments hundreds of times.
    ints: HashMap<Vec<i64>, String>,
    floats: HashMap<u32, String>,
}

impl Builder {
    pub fn new() -> Self {
        Builder {
            nodes: Vec::new(),
            prefix: String::new(),
            counter: Rc::new(Cell::new(0)),
            ints: HashMap::new(),
            floats: HashMap::new(),
        }
    }

    /// A builder for a subgraph (a Scan body): its own node list, the same name counter.
    pub fn sub(&self, prefix: &str) -> Self {
        Builder {
            nodes: Vec::new(),
            prefix: format!("{}{prefix}", self.prefix),
            counter: Rc::clone(&self.counter),
            ints: HashMap::new(),
            floats: HashMap::new(),
        }
    }

    pub fn fresh(&self, hint: &str) -> String {
        let n = self.counter.get();
        self.counter.set(n + 1);
        format!("{}{hint}_{n}", self.prefix)
    }

    /// Append a node with one fresh output; returns the output's name.
    pub fn op(&mut self, op_type: &str, inputs: &[&str], attrs: Vec<AttributeProto>) -> String {
        let out = self.fresh(&op_type.to_ascii_lowercase());
        self.op_to(op_type, inputs, &out, attrs);
        out
    }

    /// Append a node writing the given output name.
    pub fn op_to(
        &mut self,
        op_type: &str,
        inputs: &[&str],
        output: &str,
        attrs: Vec<AttributeProto>,
    ) {
        let name = format!("{}n{}_{op_type}", self.prefix, self.nodes.len());
        self.nodes
            .push(proto::node(&name, op_type, "", inputs, &[output], attrs));
    }

    /// A 1-D int64 constant.
    pub fn const_i64s(&mut self, v: &[i64]) -> String {
        if let Some(n) = self.ints.get(v) {
            return n.clone();
        }
        let n = self.op("Constant", &[], vec![proto::attr_ints("value_ints", v)]);
        self.ints.insert(v.to_vec(), n.clone());
        n
    }

    /// A 0-D float32 constant.
    pub fn const_f32(&mut self, v: f32) -> String {
        if let Some(n) = self.floats.get(&v.to_bits()) {
            return n.clone();
        }
        // A tensor, not `value_float`: protobuf 3 drops a 0.0 scalar field, which leaves the
        // attribute without a value.
        let n = self.op(
            "Constant",
            &[],
            vec![proto::attr_tensor(
                "value",
                proto::tensor_f32("", &[], &[v]),
            )],
        );
        self.floats.insert(v.to_bits(), n.clone());
        n
    }

    /// A 0-D bool constant.
    pub fn const_bool(&mut self, v: bool) -> String {
        let t = TensorProto {
            data_type: DataType::BOOL as i32,
            int32_data: vec![v as i32],
            ..Default::default()
        };
        self.op("Constant", &[], vec![proto::attr_tensor("value", t)])
    }

    /// `Slice` with constant starts/ends/axes (step 1).
    pub fn slice(&mut self, x: &str, starts: &[i64], ends: &[i64], axes: &[i64]) -> String {
        let s = self.const_i64s(starts);
        let e = self.const_i64s(ends);
        let a = self.const_i64s(axes);
        self.op("Slice", &[x, &s, &e, &a], vec![])
    }

    /// Along each of `axes` (padded by `pad[i]` on both sides), the window of the original
    /// length that starts at `offset[i]` ∈ [0, 2·pad[i]]. The end is written relative to the
    /// padded length (negative, or "to the end"), so no run-time size is needed.
    pub fn window(&mut self, x: &str, offset: &[i64], pad: &[i64], axes: &[i64]) -> String {
        let ends: Vec<i64> = offset
            .iter()
            .zip(pad)
            .map(|(&o, &p)| if o < 2 * p { o - 2 * p } else { END })
            .collect();
        self.slice(x, offset, &ends, axes)
    }

    /// Equal `Split` of `x` along `axis` into `n` parts.
    pub fn split(&mut self, x: &str, axis: i64, n: usize) -> Vec<String> {
        let outs: Vec<String> = (0..n).map(|_| self.fresh("split")).collect();
        let refs: Vec<&str> = outs.iter().map(String::as_str).collect();
        let name = format!("{}n{}_Split", self.prefix, self.nodes.len());
        self.nodes.push(proto::node(
            &name,
            "Split",
            "",
            &[x],
            &refs,
            vec![proto::attr_int("axis", axis)],
        ));
        outs
    }

    pub fn unsqueeze(&mut self, x: &str, axes: &[i64]) -> String {
        let a = self.const_i64s(axes);
        self.op("Unsqueeze", &[x, &a], vec![])
    }

    pub fn squeeze(&mut self, x: &str, axes: &[i64]) -> String {
        let a = self.const_i64s(axes);
        self.op("Squeeze", &[x, &a], vec![])
    }

    /// `ReduceSum` keeping the reduced axes (axes as an input since opset 13; keepdims = 1 is
    /// the default, and a zero INT attribute would not be serialised anyway).
    pub fn reduce_sum(&mut self, x: &str, axes: &[i64]) -> String {
        let a = self.const_i64s(axes);
        self.op("ReduceSum", &[x, &a], vec![])
    }

    /// `Shape(x)[start..end]` (Shape-15 slicing; `end` None = to the end).
    pub fn shape(&mut self, x: &str, start: i64, end: Option<i64>) -> String {
        // start = 0 is the default and is left out (a zero INT attribute is not serialised).
        let mut attrs = if start != 0 {
            vec![proto::attr_int("start", start)]
        } else {
            vec![]
        };
        if let Some(e) = end {
            attrs.push(proto::attr_int("end", e));
        }
        self.op("Shape", &[x], attrs)
    }

    /// `Concat`; `axis` must not be 0 (a zero INT attribute is not serialised: use −1 on 1-D).
    pub fn concat(&mut self, xs: &[&str], axis: i64) -> String {
        debug_assert_ne!(axis, 0, "write axis 0 as a negative axis");
        self.op("Concat", xs, vec![proto::attr_int("axis", axis)])
    }

    pub fn mul(&mut self, a: &str, b: &str) -> String {
        self.op("Mul", &[a, b], vec![])
    }

    pub fn add(&mut self, a: &str, b: &str) -> String {
        self.op("Add", &[a, b], vec![])
    }

    /// Sequential sum `((t0 + t1) + t2) + …` in the given order (the reference kernels' order).
    pub fn sum_chain(&mut self, terms: &[String]) -> String {
        let mut acc = terms[0].clone();
        for t in &terms[1..] {
            acc = self.add(&acc, t);
        }
        acc
    }

    /// Zero-pad the last two axes by `p` on both sides; `x` must have rank `rank`.
    pub fn pad_hw(&mut self, x: &str, rank: usize, p: i64) -> String {
        let mut pads = vec![0i64; 2 * rank];
        pads[rank - 2] = p;
        pads[rank - 1] = p;
        pads[2 * rank - 2] = p;
        pads[2 * rank - 1] = p;
        let pads = self.const_i64s(&pads);
        self.op(
            "Pad",
            &[x, &pads],
            vec![proto::attr_string("mode", "constant")],
        )
    }

    /// `x` viewed as 5-D `[N, C, M, H, W]`: a 4-D `[N,C,H,W]` gets M = 1, a 5-D one keeps its D.
    /// Lets the window bodies serve both ranks with one node list.
    pub fn as_5d(&mut self, x: &str) -> String {
        let nc = self.shape(x, 0, Some(2));
        let hw = self.shape(x, -2, None);
        let m = self.const_i64s(&[-1]);
        let target = self.concat(&[&nc, &m, &hw], -1);
        self.op("Reshape", &[x, &target], vec![])
    }

    /// A subgraph for a control-flow attribute.
    pub fn graph(
        self,
        name: &str,
        inputs: Vec<ValueInfoProto>,
        outputs: Vec<ValueInfoProto>,
    ) -> GraphProto {
        GraphProto {
            name: name.into(),
            node: self.nodes,
            input: inputs,
            output: outputs,
            ..Default::default()
        }
    }

    /// The function of `op` with this node list (whose result must be the value `Y`).
    pub fn function(self, op: &DafOp, doc: &str) -> FunctionProto {
        let schema = op.schema();
        FunctionProto {
            name: schema.op_type.into(),
            domain: dafc_ops::DOMAIN.into(),
            input: schema.inputs.iter().map(|i| i.name.to_string()).collect(),
            output: vec!["Y".into()],
            // The calling node writes every attribute; the body is specialised to their values,
            // but declares the names so the call is valid.
            attribute: schema
                .attributes
                .iter()
                .map(|a| a.name.to_string())
                .collect(),
            node: self.nodes,
            opset_import: vec![proto::opset("", BODY_OPSET)],
            doc_string: doc.into(),
            ..Default::default()
        }
    }
}

impl Default for Builder {
    fn default() -> Self {
        Self::new()
    }
}

/// A graph attribute (Scan `body`).
pub fn attr_graph(name: &str, g: GraphProto) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        type_: AttributeType::GRAPH.into(),
        g: protobuf::MessageField::some(g),
        ..Default::default()
    }
}

/// A typed subgraph input/output of unknown shape.
pub fn vi(name: &str, elem: DataType) -> ValueInfoProto {
    proto::value_info(name, elem, None)
}
