//! The builder that networks are written in.
//!
//! Layer helpers take the reference module path as their name and declare their parameters as
//! `<path>.weight`, `<path>.bias`, `<path>.running_mean`... exactly as PyTorch names them, so the
//! declared parameter set of a network is its reference state_dict.

pub mod blocks;
mod layers;
mod order;
mod shapes;
mod softmax;

pub use layers::{BnSpec, ConvSpec};

use crate::ir::{
    Attr, ConstData, DType, Dim, Graph, Node, Param, ParamRole, Symbol, Value, ValueId,
};
use std::collections::{HashMap, HashSet};

/// A network definition went wrong (an option the network cannot take, a size rule broken).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{node}: {problem}")]
pub struct BuildError {
    pub node: String,
    pub problem: String,
}

impl BuildError {
    pub fn new(node: impl Into<String>, problem: impl Into<String>) -> Self {
        BuildError {
            node: node.into(),
            problem: problem.into(),
        }
    }
}

pub type BuildResult<T> = Result<T, BuildError>;

/// Builds a [`Graph`].
#[derive(Debug, Default)]
pub struct Builder {
    g: Graph,
    node_names: HashSet<String>,
    value_names: HashSet<String>,
    /// Where symbolic dims come from: (graph input, axis) per symbol.
    sym_source: HashMap<Symbol, (ValueId, usize)>,
    /// Cached `Shape` outputs per graph input, for dynamic shape tensors.
    shape_of: HashMap<ValueId, ValueId>,
}

impl Builder {
    pub fn new(name: &str) -> Self {
        Builder {
            g: Graph {
                name: name.to_string(),
                ..Graph::default()
            },
            ..Builder::default()
        }
    }

    pub fn finish(self) -> Graph {
        self.g
    }

    pub fn graph(&self) -> &Graph {
        &self.g
    }

    pub fn metadata(&mut self, key: &str, value: impl ToString) {
        self.g.metadata.push((key.to_string(), value.to_string()));
    }

    pub fn shape(&self, v: ValueId) -> &[Dim] {
        &self.g.values[v.0].shape
    }

    fn unique(set: &mut HashSet<String>, name: &str) -> String {
        if set.insert(name.to_string()) {
            return name.to_string();
        }
        (1..)
            .map(|i| format!("{name}#{i}"))
            .find(|n| set.insert(n.clone()))
            .expect("infinite")
    }

    fn new_value(&mut self, name: &str, dtype: DType, shape: Vec<Dim>) -> ValueId {
        let name = Self::unique(&mut self.value_names, name);
        self.g.values.push(Value { name, dtype, shape });
        ValueId(self.g.values.len() - 1)
    }

    /// A graph input. Symbolic dims in its shape become the sources of those symbols.
    pub fn input(&mut self, name: &str, shape: Vec<Dim>) -> ValueId {
        let v = self.new_value(name, DType::F32, shape.clone());
        for (axis, d) in shape.iter().enumerate() {
            if let Dim::Scaled {
                sym,
                num: 1,
                den: 1,
            } = d
            {
                self.sym_source.entry(*sym).or_insert((v, axis));
            }
        }
        self.g.inputs.push(v);
        v
    }

    /// Mark `v` as a graph output named `name`.
    pub fn output(&mut self, v: ValueId, name: &str) {
        self.value_names.remove(&self.g.values[v.0].name);
        self.g.values[v.0].name = Self::unique(&mut self.value_names, name);
        self.g.outputs.push(v);
    }

    /// Declare a parameter that the eval graph reads. Declaring the same name again returns the
    /// same value: that is how a module applied twice (the feature extractor on both images)
    /// shares its weights, as in the reference.
    pub fn param(&mut self, name: &str, shape: &[usize], role: ParamRole) -> ValueId {
        if let Some(i) = self.g.params.iter().position(|p| p.name == name) {
            assert_eq!(
                self.g.params[i].shape, shape,
                "parameter {name} declared twice with different shapes"
            );
            if let Some(v) = self.g.params[i].value {
                return v;
            }
            // declared unused first, read now
            let (dtype, shape) = (
                self.g.params[i].dtype,
                self.g.params[i]
                    .shape
                    .iter()
                    .map(|&d| Dim::Known(d))
                    .collect(),
            );
            let v = self.new_value(name, dtype, shape);
            self.g.params[i].value = Some(v);
            return v;
        }
        let dtype = if role == ParamRole::BnCount {
            DType::I64
        } else {
            DType::F32
        };
        let v = self.new_value(name, dtype, shape.iter().map(|&d| Dim::Known(d)).collect());
        self.g.params.push(Param {
            name: name.to_string(),
            shape: shape.to_vec(),
            dtype,
            role,
            value: Some(v),
            bn_formula: None,
        });
        v
    }

    /// Declare a parameter that is in the state_dict but not read in eval.
    pub fn unused_param(&mut self, name: &str, shape: &[usize], role: ParamRole) {
        if self.g.params.iter().any(|p| p.name == name) {
            return; // declared already (a shared module applied twice)
        }
        let dtype = if role == ParamRole::BnCount {
            DType::I64
        } else {
            DType::F32
        };
        self.g.params.push(Param {
            name: name.to_string(),
            shape: shape.to_vec(),
            dtype,
            role,
            value: None,
            bn_formula: None,
        });
    }

    pub(crate) fn set_bn_formula(&mut self, from_param: usize, formula: crate::ir::BnFormula) {
        for p in &mut self.g.params[from_param..] {
            p.bn_formula = Some(formula);
        }
    }

    pub(crate) fn param_len(&self) -> usize {
        self.g.params.len()
    }

    pub fn const_f32(&mut self, name: &str, shape: &[usize], data: Vec<f32>) -> ValueId {
        let v = self.new_value(
            name,
            DType::F32,
            shape.iter().map(|&d| Dim::Known(d)).collect(),
        );
        self.g.constants.push((v, ConstData::F32(data)));
        v
    }

    pub fn const_i64(&mut self, name: &str, data: Vec<i64>) -> ValueId {
        let v = self.new_value(name, DType::I64, vec![Dim::Known(data.len())]);
        self.g.constants.push((v, ConstData::I64(data)));
        v
    }

    /// Append a node with explicit output shapes; returns its outputs.
    pub fn node(
        &mut self,
        name: &str,
        op_type: &str,
        domain: &str,
        inputs: &[Option<ValueId>],
        attrs: Vec<(String, Attr)>,
        outputs: Vec<(DType, Vec<Dim>)>,
    ) -> Vec<ValueId> {
        let name = Self::unique(&mut self.node_names, name);
        let outs: Vec<ValueId> = outputs
            .into_iter()
            .enumerate()
            .map(|(i, (dt, shape))| {
                let vname = if i == 0 {
                    name.clone()
                } else {
                    format!("{name}:{i}")
                };
                self.new_value(&vname, dt, shape)
            })
            .collect();
        self.g.nodes.push(Node {
            name,
            op_type: op_type.to_string(),
            domain: domain.to_string(),
            inputs: inputs.to_vec(),
            outputs: outs.clone(),
            attrs,
        });
        outs
    }

    /// A single-output f32 node of the default domain.
    pub fn op(
        &mut self,
        name: &str,
        op_type: &str,
        inputs: &[ValueId],
        attrs: Vec<(String, Attr)>,
        shape: Vec<Dim>,
    ) -> ValueId {
        let ins: Vec<Option<ValueId>> = inputs.iter().copied().map(Some).collect();
        self.node(name, op_type, "", &ins, attrs, vec![(DType::F32, shape)])[0]
    }

    /// A 1-D int64 tensor holding `dims`: a constant when all are known, otherwise computed
    /// from the `Shape` of the graph input that defines each symbol.
    pub fn shape_tensor(&mut self, name: &str, dims: &[Dim]) -> BuildResult<ValueId> {
        if let Some(known) = dims
            .iter()
            .map(|d| d.known().map(|n| n as i64))
            .collect::<Option<Vec<_>>>()
        {
            return Ok(self.const_i64(&format!("{name}.shape"), known));
        }
        let mut parts = Vec::new();
        for (i, d) in dims.iter().enumerate() {
            let part = match *d {
                Dim::Known(n) => self.const_i64(&format!("{name}.dim{i}"), vec![n as i64]),
                Dim::Scaled { sym, num, den } => {
                    let &(src, axis) = self.sym_source.get(&sym).ok_or_else(|| {
                        BuildError::new(
                            name,
                            format!("symbol {} has no graph input defining it", sym.name()),
                        )
                    })?;
                    let shp = match self.shape_of.get(&src) {
                        Some(&s) => s,
                        None => {
                            let rank = self.shape(src).len();
                            let s = self.node(
                                &format!("{}.shape", self.g.values[src.0].name.clone()),
                                "Shape",
                                "",
                                &[Some(src)],
                                vec![],
                                vec![(DType::I64, vec![Dim::Known(rank)])],
                            )[0];
                            self.shape_of.insert(src, s);
                            s
                        }
                    };
                    let idx = self.const_i64(&format!("{name}.dim{i}.axis"), vec![axis as i64]);
                    let mut v = self.node(
                        &format!("{name}.dim{i}"),
                        "Gather",
                        "",
                        &[Some(shp), Some(idx)],
                        vec![("axis".into(), Attr::Int(0))],
                        vec![(DType::I64, vec![Dim::Known(1)])],
                    )[0];
                    if num != 1 {
                        let k = self.const_i64(&format!("{name}.dim{i}.num"), vec![num as i64]);
                        v = self.node(
                            &format!("{name}.dim{i}.mul"),
                            "Mul",
                            "",
                            &[Some(v), Some(k)],
                            vec![],
                            vec![(DType::I64, vec![Dim::Known(1)])],
                        )[0];
                    }
                    if den != 1 {
                        let k = self.const_i64(&format!("{name}.dim{i}.den"), vec![den as i64]);
                        v = self.node(
                            &format!("{name}.dim{i}.div"),
                            "Div",
                            "",
                            &[Some(v), Some(k)],
                            vec![],
                            vec![(DType::I64, vec![Dim::Known(1)])],
                        )[0];
                    }
                    v
                }
            };
            parts.push(Some(part));
        }
        Ok(self.node(
            &format!("{name}.shape"),
            "Concat",
            "",
            &parts,
            vec![("axis".into(), Attr::Int(0))],
            vec![(DType::I64, vec![Dim::Known(dims.len())])],
        )[0])
    }
}

/// `"a.b"` + `"c"` → `"a.b.c"`; an empty prefix gives `"c"`.
pub fn join(prefix: &str, name: &str) -> String {
    if prefix.is_empty() {
        name.to_string()
    } else {
        format!("{prefix}.{name}")
    }
}
