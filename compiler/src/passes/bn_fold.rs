//! Fold an eval BatchNormalization into the convolution that feeds it:
//! `W' = W·s`, `b' = (b − μ)·s + β` with `s = γ / sqrt(σ² + ε)` per output channel.
//!
//! Numeric effect: the folded model computes `conv(x, W·s)` instead of `conv(x, W)·s`, which
//! differs by float32 rounding only (relative ~1e-7 per layer); the model-level bounds of the
//! reference README (4× the reference's own float32 noise) absorb it, and the conformance tests
//! run with folding on.

use crate::weights::Weights;
use dafc_models::ir::{Attr, DType, Graph, Param, ParamRole, Value, ValueId};
use std::collections::HashMap;

/// Fold every BatchNorm whose input is a Conv/ConvTranspose output read by nothing else.
/// Returns how many were folded.
pub fn run(g: &mut Graph, w: &mut Weights) -> usize {
    let mut folded = 0;
    let mut i = 0;
    // Siamese feature extractors apply one conv+BN to both images: fold each pair once.
    let mut done: HashMap<(String, String), (ValueId, ValueId)> = HashMap::new();
    while i < g.nodes.len() {
        if g.nodes[i].op_type == "BatchNormalization" && try_fold(g, w, i, &mut done) {
            g.nodes.remove(i);
            folded += 1;
        } else {
            i += 1;
        }
    }
    folded
}

fn param_name(g: &Graph, v: Option<ValueId>) -> Option<String> {
    let v = v?;
    g.params
        .iter()
        .find(|p| p.value == Some(v))
        .map(|p| p.name.clone())
}

/// Folds BN node `bn` into its producer; on success the caller removes the BN node.
fn try_fold(
    g: &mut Graph,
    w: &mut Weights,
    bn: usize,
    done: &mut HashMap<(String, String), (ValueId, ValueId)>,
) -> bool {
    let node = &g.nodes[bn];
    let Some(x) = node.inputs[0] else {
        return false;
    };
    let Some(conv) = g.producer(x) else {
        return false;
    };
    let transposed = match g.nodes[conv].op_type.as_str() {
        "Conv" => false,
        "ConvTranspose" => true,
        _ => return false,
    };
    if g.use_count(x) != 1 || g.outputs.contains(&x) {
        return false;
    }
    let names: Option<Vec<String>> = (1..5).map(|k| param_name(g, node.inputs[k])).collect();
    let Some(names) = names else { return false };
    let eps = match node.attr("epsilon") {
        Some(Attr::Float(e)) => *e,
        _ => 1e-5,
    };
    let Some(wname) = param_name(g, g.nodes[conv].inputs[1]) else {
        return false;
    };
    let key = (wname.clone(), names[0].clone());
    if let Some(&(wv, bv)) = done.get(&key) {
        rewire(g, conv, bn, wv, bv);
        return true;
    }
    let get = |n: &str| w.values.get(n).cloned();
    let (Some(gamma), Some(beta), Some(mean), Some(var), Some(mut weight)) = (
        get(&names[0]),
        get(&names[1]),
        get(&names[2]),
        get(&names[3]),
        get(&wname),
    ) else {
        return false;
    };
    let wshape = g.param(&wname).map(|p| p.shape.clone()).unwrap_or_default();
    let cout = if transposed { wshape[1] } else { wshape[0] };
    let scale: Vec<f32> = (0..cout)
        .map(|c| gamma[c] / (var[c] + eps).sqrt())
        .collect();
    // weight layout: Conv [cout, cin, k...]; ConvTranspose [cin, cout, k...]
    let per_k: usize = wshape[2..].iter().product();
    for (idx, v) in weight.iter_mut().enumerate() {
        let c = if transposed {
            (idx / per_k) % cout
        } else {
            idx / (per_k * wshape[1])
        };
        *v *= scale[c];
    }
    let old_bias =
        param_name(g, g.nodes[conv].inputs.get(2).copied().flatten()).and_then(|n| get(&n));
    let bias: Vec<f32> = (0..cout)
        .map(|c| (old_bias.as_ref().map_or(0.0, |b| b[c]) - mean[c]) * scale[c] + beta[c])
        .collect();

    // The folded tensors are new parameters of the eval graph (no longer the state_dict's).
    let conv_name = g.nodes[conv].name.clone();
    let wv = new_param(
        g,
        w,
        &format!("{conv_name}.weight_folded"),
        wshape.clone(),
        weight,
        ParamRole::Weight,
    );
    let bv = new_param(
        g,
        w,
        &format!("{conv_name}.bias_folded"),
        vec![cout],
        bias,
        ParamRole::Bias,
    );
    done.insert(key, (wv, bv));
    rewire(g, conv, bn, wv, bv);
    true
}

/// Make `conv` read the folded weight and bias and write the BN node's output.
fn rewire(g: &mut Graph, conv: usize, bn: usize, wv: ValueId, bv: ValueId) {
    let bn_out = g.nodes[bn].outputs[0];
    let cn = &mut g.nodes[conv];
    cn.inputs.truncate(2);
    cn.inputs[1] = Some(wv);
    cn.inputs.push(Some(bv));
    cn.outputs[0] = bn_out;
}

fn new_param(
    g: &mut Graph,
    w: &mut Weights,
    name: &str,
    shape: Vec<usize>,
    data: Vec<f32>,
    role: ParamRole,
) -> ValueId {
    g.values.push(Value {
        name: name.to_string(),
        dtype: DType::F32,
        shape: shape.iter().map(|&d| d.into()).collect(),
    });
    let v = ValueId(g.values.len() - 1);
    g.params.push(Param {
        name: name.to_string(),
        shape,
        dtype: DType::F32,
        role,
        value: Some(v),
        bn_formula: None,
    });
    w.values.insert(name.to_string(), data);
    v
}
