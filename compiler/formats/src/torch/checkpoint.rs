//! Find the state_dict in an unpickled checkpoint. Training scripts save either the
//! state_dict itself or a dict holding it under `state_dict` (or `model_state_dict`, or
//! `model`) next to `epoch`, `optimizer`, losses..., which are ignored.

use super::globals::int_tuple;
use super::pickle::{Obj, Pickle, TensorObj, TensorRef};
use super::tensor::OutputBudget;
use crate::FormatError;

/// The keys under which checkpoints commonly keep the model's state_dict, in the order we try.
pub const STATE_DICT_KEYS: [&str; 3] = ["state_dict", "model_state_dict", "model"];

/// The named tensors of the checkpoint's state_dict, in file order. Resolving each one is
/// charged to `budget`, since one memoized tensor may be listed under many names.
pub fn named_tensors(
    p: &Pickle,
    budget: &mut OutputBudget,
    context: &str,
) -> Result<Vec<(String, TensorRef)>, FormatError> {
    let bad = |what: String| FormatError::invalid(context, what);
    let root = p.root;
    let Obj::Dict(_) = p.get(root) else {
        return Err(bad(format!(
            "the checkpoint holds a {}, not a dict of tensors",
            p.get(root).kind()
        )));
    };
    let (dict, label) = match STATE_DICT_KEYS
        .iter()
        .find_map(|k| p.dict_get(root, k).map(|id| (id, *k)))
    {
        Some((id, key)) => (id, format!("'{key}'")),
        None => (root, "the checkpoint".to_string()),
    };
    let Obj::Dict(items) = p.get(dict) else {
        return Err(bad(format!(
            "{label} is a {}, not a dict of tensors (a pickled nn.Module needs Python; save its state_dict())",
            p.get(dict).kind()
        )));
    };
    let mut out: Vec<(String, TensorRef)> = Vec::with_capacity(items.len());
    let mut seen: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    for &(k, v) in items {
        let Some(name) = p.str_of(k) else {
            return Err(bad(format!(
                "{label} has a {} key, expected tensor names",
                p.get(k).kind()
            )));
        };
        let Obj::Tensor(obj) = p.get(v) else {
            return Err(bad(format!(
                "entry '{name}' of {label} is a {}, not a tensor",
                p.get(v).kind()
            )));
        };
        let tensor = resolve(p, obj, name, budget).map_err(&bad)?;
        // A repeated key replaces the earlier value in Python; keep its first position.
        match seen.get(name) {
            Some(&i) => out[i].1 = tensor,
            None => {
                seen.insert(name.to_string(), out.len());
                out.push((name.to_string(), tensor));
            }
        }
    }
    Ok(out)
}

/// The arena's tensor with its storage and shape copied out.
fn resolve(
    p: &Pickle,
    t: &TensorObj,
    name: &str,
    budget: &mut OutputBudget,
) -> Result<TensorRef, String> {
    let Obj::Storage(storage) = p.get(t.storage) else {
        return Err(format!("tensor '{name}' has no storage"));
    };
    let rank = match p.get(t.size) {
        Obj::Tuple(v) => v.len(),
        _ => 0,
    };
    budget.charge(
        64 + name.len() + storage.key.len() + 16 * rank,
        &format!("tensor '{name}'"),
    )?;
    let what = format!("tensor '{name}'");
    Ok(TensorRef {
        storage: storage.clone(),
        offset: t.offset,
        size: int_tuple(&p.objects, t.size, &format!("{what} size"))?,
        stride: int_tuple(&p.objects, t.stride, &format!("{what} stride"))?,
    })
}
