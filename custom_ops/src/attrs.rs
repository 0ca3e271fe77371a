//! Reading node attributes, whatever the runtime stores them in.

use crate::{AttrKind, OpError, OpSchema};
use std::collections::BTreeMap;

/// An attribute value as found on a node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AttrValue {
    Int(i64),
    Float(f32),
    /// Present, but of a type no dafc op uses (string, tensor, list, ...); the text names it.
    Other(&'static str),
}

/// Where attributes come from: an ONNX `NodeProto`, an onnxruntime kernel context, a map.
///
/// Adapters implement this for their node type; [`crate::DafOp::from_attributes`] does the rest.
pub trait AttrSource {
    /// The value of attribute `name`, or `None` if the node does not carry it.
    fn get(&self, name: &str) -> Option<AttrValue>;
    /// The names of all attributes the node carries (to reject unknown ones).
    /// Sources that cannot enumerate (onnxruntime) return `None`.
    fn names(&self) -> Option<Vec<String>>;
}

/// A plain attribute map, for tests, builders and the docs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AttrMap(pub BTreeMap<String, AttrValue>);

impl AttrMap {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn int(mut self, name: &str, v: i64) -> Self {
        self.0.insert(name.to_string(), AttrValue::Int(v));
        self
    }

    pub fn float(mut self, name: &str, v: f32) -> Self {
        self.0.insert(name.to_string(), AttrValue::Float(v));
        self
    }
}

impl AttrSource for AttrMap {
    fn get(&self, name: &str) -> Option<AttrValue> {
        self.0.get(name).copied()
    }

    fn names(&self) -> Option<Vec<String>> {
        Some(self.0.keys().cloned().collect())
    }
}

/// Typed attribute access against a schema: unknown names and wrong types are errors.
pub(crate) struct Attrs<'a> {
    schema: &'static OpSchema,
    src: &'a dyn AttrSource,
}

impl<'a> Attrs<'a> {
    pub(crate) fn new(schema: &'static OpSchema, src: &'a dyn AttrSource) -> Result<Self, OpError> {
        if let Some(names) = src.names() {
            for n in names {
                if schema.attribute(&n).is_none() {
                    let known: Vec<_> = schema.attributes.iter().map(|a| a.name).collect();
                    return Err(OpError::attr(
                        schema.op_type,
                        &n,
                        if known.is_empty() {
                            "is unknown (this op has no attributes)".to_string()
                        } else {
                            format!("is unknown (known: {})", known.join(", "))
                        },
                    ));
                }
            }
        }
        Ok(Attrs { schema, src })
    }

    fn spec(&self, name: &str, kind: AttrKind) -> &'static crate::AttrSpec {
        let spec = self
            .schema
            .attribute(name)
            .unwrap_or_else(|| panic!("{}: schema lacks attribute {name}", self.schema.op_type));
        debug_assert_eq!(spec.kind, kind);
        spec
    }

    /// An INT attribute, `None` when absent and without a static default.
    pub(crate) fn int_opt(&self, name: &str) -> Result<Option<i64>, OpError> {
        let spec = self.spec(name, AttrKind::Int);
        match self.src.get(name) {
            None => Ok(spec.default.map(|d| d as i64)),
            Some(AttrValue::Int(v)) => Ok(Some(v)),
            Some(AttrValue::Float(v)) => Err(OpError::attr(
                self.schema.op_type,
                name,
                format!("must be an INT, found FLOAT {v}"),
            )),
            Some(AttrValue::Other(t)) => Err(OpError::attr(
                self.schema.op_type,
                name,
                format!("must be an INT, found {t}"),
            )),
        }
    }

    pub(crate) fn int(&self, name: &str) -> Result<i64, OpError> {
        Ok(self
            .int_opt(name)?
            .expect("attribute with a static default"))
    }

    pub(crate) fn float(&self, name: &str) -> Result<f32, OpError> {
        let spec = self.spec(name, AttrKind::Float);
        match self.src.get(name) {
            None => Ok(spec.default.expect("float attributes have defaults") as f32),
            Some(AttrValue::Float(v)) => Ok(v),
            // An INT where a FLOAT is expected is refused too: ONNX does not coerce.
            Some(AttrValue::Int(v)) => Err(OpError::attr(
                self.schema.op_type,
                name,
                format!("must be a FLOAT, found INT {v}"),
            )),
            Some(AttrValue::Other(t)) => Err(OpError::attr(
                self.schema.op_type,
                name,
                format!("must be a FLOAT, found {t}"),
            )),
        }
    }

    /// An INT attribute that must lie in `lo..=hi`, returned as usize.
    pub(crate) fn int_in(&self, name: &str, lo: i64, hi: i64, why: &str) -> Result<usize, OpError> {
        let v = self.int(name)?;
        check_range(self.schema.op_type, name, v, lo, hi, why)
    }
}

pub(crate) fn check_range(
    op: &'static str,
    name: &str,
    v: i64,
    lo: i64,
    hi: i64,
    why: &str,
) -> Result<usize, OpError> {
    if v < lo || v > hi {
        let range = if hi == i64::MAX {
            format!(">= {lo}")
        } else {
            format!("in {lo}..={hi}")
        };
        return Err(OpError::attr(
            op,
            name,
            format!("= {v} is invalid: must be {range}{why}"),
        ));
    }
    Ok(v as usize)
}

/// Largest value a size attribute may take: keeps every derived index computation in range.
pub(crate) const MAX_SIZE_ATTR: i64 = 1 << 20;
