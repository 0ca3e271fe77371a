//! [`dafc_ops::AttrSource`] over tract's ONNX `NodeProto`: the contract parses and validates.

use dafc_ops::{AttrSource, AttrValue};
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::NodeProto;

/// The attributes of one ONNX node.
pub struct NodeAttrs<'a>(pub &'a NodeProto);

impl AttrSource for NodeAttrs<'_> {
    fn get(&self, name: &str) -> Option<AttrValue> {
        let a = self.0.attribute.iter().find(|a| a.name == name)?;
        Some(match a.r#type() {
            AttributeType::Int => AttrValue::Int(a.i),
            AttributeType::Float => AttrValue::Float(a.f),
            // The contract reports these by name ("must be an INT, found STRING").
            AttributeType::String => AttrValue::Other("STRING"),
            AttributeType::Tensor => AttrValue::Other("TENSOR"),
            AttributeType::Graph => AttrValue::Other("GRAPH"),
            AttributeType::Floats => AttrValue::Other("FLOATS"),
            AttributeType::Ints => AttrValue::Other("INTS"),
            AttributeType::Strings => AttrValue::Other("STRINGS"),
            AttributeType::Undefined => AttrValue::Other("an attribute without a type"),
            _ => AttrValue::Other("a list or sparse attribute"),
        })
    }

    fn names(&self) -> Option<Vec<String>> {
        Some(self.0.attribute.iter().map(|a| a.name.clone()).collect())
    }
}
