//! [`dafc_ops::AttrSource`] over onnxruntime's kernel info (read once per node, in
//! `create_kernel`).

use dafc_ops::{AttrSource, AttrValue};
use ort::operator::KernelContext;

/// The attributes of the node a kernel is being created for.
pub struct KernelAttrs<'a, 'k>(pub &'a KernelContext<'k>);

impl AttrSource for KernelAttrs<'_, '_> {
    fn get(&self, name: &str) -> Option<AttrValue> {
        // ORT refuses a typed read of an attribute of another type, so trying INT then FLOAT
        // tells the types apart; the contract then reports "must be a FLOAT, found INT 3".
        if let Some(v) = self.0.get::<i64>(name) {
            return Some(AttrValue::Int(v));
        }
        if let Some(v) = self.0.get::<f32>(name) {
            return Some(AttrValue::Float(v));
        }
        if self.0.get::<String>(name).is_some() {
            return Some(AttrValue::Other("STRING"));
        }
        if self.0.get::<Vec<i64>>(name).is_some() {
            return Some(AttrValue::Other("INTS"));
        }
        if self.0.get::<Vec<f32>>(name).is_some() {
            return Some(AttrValue::Other("FLOATS"));
        }
        None
    }

    /// ORT's kernel info cannot list a node's attributes, so unknown names go unnoticed here.
    fn names(&self) -> Option<Vec<String>> {
        None
    }
}
