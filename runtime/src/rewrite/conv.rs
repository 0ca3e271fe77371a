//! The Winograd rules: which `Conv` nodes become `WinogradConv3d` or `WinogradConv2d`.

use super::{conv_like, Replacement, WINOGRAD_CONV2D, WINOGRAD_CONV3D};
use std::collections::HashMap;
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::{AttributeProto, NodeProto};

/// A 3×3×3 (or 3×3), stride 1, pad 1, dilation 1, one-group convolution with constant weights:
/// the Winograd kernels compute it exactly up to rounding. Dilated convolutions stay.
/// The most output channels a 2-D convolution may have to be rewritten.
const MAX_COUT_2D: i64 = 128;

pub(super) fn winograd(n: &NodeProto, weights: &HashMap<&str, &[i64]>) -> Option<Replacement> {
    if n.op_type != "Conv" {
        return None;
    }
    let w = conv_like(n, weights, &[4, 5])?;
    let (axes, op_type) = match w.len() {
        5 => (3, WINOGRAD_CONV3D),
        _ => (2, WINOGRAD_CONV2D),
    };
    if w[2..].iter().any(|&k| k != 3) {
        return None;
    }
    // 2-D layers with many output channels (DispNetC's 256–1024-channel convolutions at 1/8 to
    // 1/64 resolution) have few tiles per weight: the per-run weight transform and the thin
    // GEMMs lose to tract's own convolution there (DispNetC on tract 0.49 s → 0.82 s with
    // them). PSMNet's feature extraction, where the rule pays, stays at ≤ 128.
    if axes == 2 && w[0] > MAX_COUT_2D {
        return None;
    }
    let ints = |a: &AttributeProto, v: i64, len: usize| {
        a.r#type() == AttributeType::Ints && a.ints.len() == len && a.ints.iter().all(|&i| i == v)
    };
    let understood = n.attribute.iter().all(|a| match a.name.as_str() {
        "kernel_shape" => ints(a, 3, axes),
        "strides" | "dilations" => ints(a, 1, axes),
        "pads" => ints(a, 1, 2 * axes),
        "group" => a.r#type() == AttributeType::Int && a.i == 1,
        // SAME_* with an odd kernel at stride 1 is padding 1 on both sides.
        "auto_pad" => {
            a.r#type() == AttributeType::String
                && matches!(a.s.as_slice(), b"NOTSET" | b"SAME_UPPER" | b"SAME_LOWER")
        }
        _ => false,
    });
    // ONNX's default padding is 0: without `pads` the convolution qualifies only under SAME_*.
    let padded = n
        .attribute
        .iter()
        .any(|a| a.name == "pads" || (a.name == "auto_pad" && a.s.as_slice() != b"NOTSET"));
    (understood && padded).then(|| Replacement {
        op_type,
        attributes: vec![],
    })
}
