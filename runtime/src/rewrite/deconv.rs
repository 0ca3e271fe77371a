//! The polyphase rule: which `ConvTranspose` nodes become `ConvTranspose3d`.

use super::{conv_like, ints_attr, Replacement, CONV_TRANSPOSE3D};
use std::collections::HashMap;
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::NodeProto;

/// The smallest output channel count worth the polyphase kernel.
const MIN_COUT: i64 = 8;

/// A 3-D transposed convolution with constant weights, explicit (or no) padding, dilation 1 and
/// one group; the new node carries strides, pads and output padding with ONNX's defaults filled.
pub(super) fn polyphase(n: &NodeProto, weights: &HashMap<&str, &[i64]>) -> Option<Replacement> {
    if n.op_type != "ConvTranspose" {
        return None;
    }
    let w = conv_like(n, weights, &[5])?;
    // Fewer output channels than a GEMM micro-tile has rows (GCNet's final 32→1 layer): the
    // polyphase GEMM degenerates to matrix-vector products bound by copying the patch matrix,
    // and both runtimes' own kernels do better (measured on GCNet under onnxruntime: the five
    // deconvolutions 0.39 s native vs 0.70 s rewritten with the 1-channel one included).
    if w[1] < MIN_COUT {
        return None;
    }
    let kernel = &w[2..];
    let mut strides = vec![1; 3];
    let mut pads = vec![0; 6];
    let mut output_padding = vec![0; 3];
    for a in &n.attribute {
        let ints = a.r#type() == AttributeType::Ints;
        match a.name.as_str() {
            "kernel_shape" if ints && a.ints == kernel => {}
            "strides" if ints && a.ints.len() == 3 && a.ints.iter().all(|&s| s >= 1) => {
                strides = a.ints.clone()
            }
            "pads" if ints && a.ints.len() == 6 && a.ints.iter().all(|&p| p >= 0) => {
                pads = a.ints.clone()
            }
            "output_padding" if ints && a.ints.len() == 3 && a.ints.iter().all(|&p| p >= 0) => {
                output_padding = a.ints.clone()
            }
            "dilations" if ints && a.ints == [1, 1, 1] => {}
            "group" if a.r#type() == AttributeType::Int && a.i == 1 => {}
            "auto_pad" if a.r#type() == AttributeType::String && a.s.as_slice() == b"NOTSET" => {}
            // output_shape, SAME_* padding, groups, dilation: left to the runtime.
            _ => return None,
        }
    }
    // ONNX requires output_padding < stride; a file that breaks it is the runtime's to refuse.
    if output_padding.iter().zip(&strides).any(|(p, s)| p >= s) {
        return None;
    }
    Some(Replacement {
        op_type: CONV_TRANSPOSE3D,
        attributes: vec![
            ints_attr("strides", strides),
            ints_attr("pads", pads),
            ints_attr("output_padding", output_padding),
        ],
    })
}
