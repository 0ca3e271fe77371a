//! Static descriptions of the ops: names, inputs, attributes, documentation.

/// The type of an attribute value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttrKind {
    Int,
    Float,
}

/// One attribute of an op.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttrSpec {
    pub name: &'static str,
    pub kind: AttrKind,
    /// The default for hand-written nodes and function bodies. `None` means the default is
    /// derived from other attributes (PAC `padding` = dilation·(k−1)/2).
    pub default: Option<f64>,
    pub doc: &'static str,
}

/// One input of an op.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputSpec {
    pub name: &'static str,
    pub optional: bool,
    /// Expected shape, in the notation of `spec/ops.md` Part 1.
    pub shape: &'static str,
}

/// The interface of one op of domain `ai.dafstereo`, version 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpSchema {
    pub op_type: &'static str,
    pub inputs: &'static [InputSpec],
    pub output: &'static str,
    pub attributes: &'static [AttrSpec],
    pub doc: &'static str,
}

impl OpSchema {
    /// The number of required inputs.
    pub fn required_inputs(&self) -> usize {
        self.inputs.iter().filter(|i| !i.optional).count()
    }

    pub fn attribute(&self, name: &str) -> Option<&AttrSpec> {
        self.attributes.iter().find(|a| a.name == name)
    }
}
