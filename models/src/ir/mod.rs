//! The graph IR: ONNX-shaped on purpose (nodes are ONNX ops of the default domain or of
//! `ai.dafstereo`, with ONNX attribute names), so that lowering is a direct mapping, while
//! knowing nothing of protobuf.
//!
//! Parameters are declared with the reference's state_dict names and carry no data: weights are
//! bound at export time, by name.

pub mod dim;

pub use dim::{Dim, Symbol};

/// Element types the networks use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DType {
    F32,
    I64,
}

impl DType {
    /// The spelling in the reference `keys/*.tsv` files.
    pub fn torch_name(self) -> &'static str {
        match self {
            DType::F32 => "float32",
            DType::I64 => "int64",
        }
    }
}

/// Index of a value in [`Graph::values`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ValueId(pub usize);

/// A tensor flowing in the graph: a graph input, a node output, a parameter or a constant.
#[derive(Debug, Clone, PartialEq)]
pub struct Value {
    pub name: String,
    pub dtype: DType,
    pub shape: Vec<Dim>,
}

/// Constant data baked into the graph (shape tensors, the disparity ramp, epsilons...).
#[derive(Debug, Clone, PartialEq)]
pub enum ConstData {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

/// A node attribute, with the ONNX attribute types the networks use.
#[derive(Debug, Clone, PartialEq)]
pub enum Attr {
    Int(i64),
    Ints(Vec<i64>),
    Float(f32),
    Floats(Vec<f32>),
    String(String),
}

/// An op application.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    /// Unique node name, from the reference module path (`feature_extraction.firstconv.0.0`).
    pub name: String,
    pub op_type: String,
    /// `""` for the default ONNX domain, [`dafc_ops::DOMAIN`] for ours.
    pub domain: String,
    /// `None` marks an absent optional input (written as `""` in ONNX).
    pub inputs: Vec<Option<ValueId>>,
    pub outputs: Vec<ValueId>,
    pub attrs: Vec<(String, Attr)>,
}

impl Node {
    pub fn attr(&self, name: &str) -> Option<&Attr> {
        self.attrs.iter().find(|(n, _)| n == name).map(|(_, a)| a)
    }
}

/// What a parameter is, so that passes (BN folding, fp16) and import know how to treat it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamRole {
    Weight,
    Bias,
    BnWeight,
    BnBias,
    BnMean,
    BnVar,
    /// `num_batches_tracked`: in every state_dict, never used in eval.
    BnCount,
}

/// How an eval BatchNorm computes its denominator (`spec/ops.md` §0.3, Q14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BnFormula {
    /// `(x−μ)/sqrt(σ²+ε)`: torch BN and the vacancy SynchronizedBatchNorm.
    Standard,
    /// GANet-lib SyncBatchNorm: `sqrt((σ²+μ²)−μ²+ε)` in f32. The importer rewrites σ² to
    /// `(σ²+μ²)−μ²` (rounded in f32), which a standard BN node then reproduces exactly.
    GanetSync,
}

/// A learned tensor, named as in the reference state_dict.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub name: String,
    pub shape: Vec<usize>,
    pub dtype: DType,
    pub role: ParamRole,
    /// The value that carries it, or `None` if the eval graph does not read it
    /// (training heads, unused guidance branches, `num_batches_tracked`).
    pub value: Option<ValueId>,
    /// For BN statistics: the formula of the owning layer.
    pub bn_formula: Option<BnFormula>,
}

/// A whole network, ready for passes and lowering.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Graph {
    pub name: String,
    pub values: Vec<Value>,
    pub nodes: Vec<Node>,
    pub inputs: Vec<ValueId>,
    pub outputs: Vec<ValueId>,
    /// In state_dict (registration) order.
    pub params: Vec<Param>,
    pub constants: Vec<(ValueId, ConstData)>,
    /// Free-form facts for the model's metadata (variant, settings).
    pub metadata: Vec<(String, String)>,
}

impl Graph {
    pub fn value(&self, id: ValueId) -> &Value {
        &self.values[id.0]
    }

    pub fn param(&self, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| p.name == name)
    }

    /// Scalars in learnable parameters (weights, biases, BN affine), as `sum(p.numel() for p in model.parameters())`.
    pub fn learnable_count(&self) -> usize {
        self.params
            .iter()
            .filter(|p| {
                matches!(
                    p.role,
                    ParamRole::Weight | ParamRole::Bias | ParamRole::BnWeight | ParamRole::BnBias
                )
            })
            .map(|p| p.shape.iter().product::<usize>())
            .sum()
    }

    /// The node that produces `v`, if any.
    pub fn producer(&self, v: ValueId) -> Option<usize> {
        self.nodes.iter().position(|n| n.outputs.contains(&v))
    }

    /// How many node inputs and graph outputs read `v`.
    pub fn use_count(&self, v: ValueId) -> usize {
        self.nodes
            .iter()
            .flat_map(|n| &n.inputs)
            .filter(|i| **i == Some(v))
            .count()
            + self.outputs.iter().filter(|o| **o == v).count()
    }
}
