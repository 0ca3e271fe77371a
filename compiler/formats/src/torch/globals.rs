//! The allow-list of Python names a checkpoint may refer to, and the inert value each one
//! "builds" when the pickle calls it. Nothing here runs code: `call` only checks arguments
//! and records what the call describes. A name not listed here is refused by the unpickler
//! with `global '<module>.<name>' is not allowed`.

use super::pickle::{Id, Obj, StorageRef, TensorObj, MAX_RANK};
use crate::dtype::Dtype;

/// An allowed global.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Global {
    /// `collections.OrderedDict`: what `Module.state_dict()` returns.
    OrderedDict,
    /// `torch._utils._rebuild_tensor_v2(storage, offset, size, stride, requires_grad, hooks[, metadata])`.
    RebuildTensorV2,
    /// `torch._utils._rebuild_parameter(data, requires_grad, hooks)` (and `_with_state`).
    RebuildParameter,
    /// `torch.FloatStorage` and friends: only ever the type inside a persistent id.
    StorageType(Dtype),
    /// `builtins.set` / `builtins.frozenset`, which optimizer state may hold (never looked into).
    Set,
    /// `torch.device`, which `map_location`-style metadata may hold.
    Device,
    /// Names that only ever rebuild plain data next to the state_dict, such as the numpy
    /// scalars training scripts save as `best_epe` (`numpy.core.multiarray.scalar`,
    /// `numpy.dtype`, and `_codecs.encode` for their bytes). Accepted so those checkpoints
    /// load; the values are never looked into, and nothing is called.
    InertData(&'static str),
}

/// Look a GLOBAL / STACK_GLOBAL name up in the allow-list.
pub fn resolve(module: &str, name: &str) -> Option<Global> {
    Some(match (module, name) {
        ("collections", "OrderedDict") => Global::OrderedDict,
        ("torch._utils", "_rebuild_tensor_v2") => Global::RebuildTensorV2,
        ("torch._utils", "_rebuild_parameter") => Global::RebuildParameter,
        ("torch._utils", "_rebuild_parameter_with_state") => Global::RebuildParameter,
        ("builtins" | "__builtin__", "set" | "frozenset") => Global::Set,
        ("torch", "device") => Global::Device,
        ("numpy.core.multiarray" | "numpy._core.multiarray", "scalar") => {
            Global::InertData("numpy scalar")
        }
        ("numpy", "dtype") => Global::InertData("numpy dtype"),
        ("_codecs", "encode") => Global::InertData("encoded bytes"),
        ("torch", storage) => Global::StorageType(storage_dtype(storage)?),
        _ => return None,
    })
}

/// The element type of a typed-storage class name.
fn storage_dtype(name: &str) -> Option<Dtype> {
    Some(match name {
        "FloatStorage" => Dtype::F32,
        "DoubleStorage" => Dtype::F64,
        "HalfStorage" => Dtype::F16,
        "BFloat16Storage" => Dtype::BF16,
        "LongStorage" => Dtype::I64,
        "IntStorage" => Dtype::I32,
        "ShortStorage" => Dtype::I16,
        "CharStorage" => Dtype::I8,
        "ByteStorage" => Dtype::U8,
        "BoolStorage" => Dtype::Bool,
        _ => return None,
    })
}

/// What a call produced: a new object, or one of its arguments passed through.
pub enum Built {
    New(Obj),
    Same(Id),
}

fn get(objects: &[Obj], id: Id) -> &Obj {
    objects.get(id).unwrap_or(&Obj::None)
}

fn non_negative(objects: &[Obj], id: Id, what: &str) -> Result<usize, String> {
    match get(objects, id) {
        Obj::Int(v) => usize::try_from(*v).map_err(|_| format!("{what} is {v}, not a size")),
        other => Err(format!("{what} is a {}, not an int", other.kind())),
    }
}

/// The ints of a tuple of at most [`MAX_RANK`] non-negative ints.
pub fn int_tuple(objects: &[Obj], id: Id, what: &str) -> Result<Vec<usize>, String> {
    match get(objects, id) {
        Obj::Tuple(items) if items.len() > MAX_RANK => Err(format!(
            "{what} has {} dimensions, more than {MAX_RANK}",
            items.len()
        )),
        Obj::Tuple(items) => items
            .iter()
            .map(|&i| non_negative(objects, i, what))
            .collect(),
        other => Err(format!("{what} is a {}, not a tuple", other.kind())),
    }
}

/// "Call" an allowed global with these arguments (ids into `objects`).
pub fn call(g: Global, args: &[Id], objects: &[Obj]) -> Result<Built, String> {
    match g {
        Global::OrderedDict => match args {
            [] => Ok(Built::New(Obj::Dict(Vec::new()))),
            _ => Err("OrderedDict called with arguments (only OrderedDict() is expected)".into()),
        },
        // Not copied: a memoized list could otherwise be turned into sets over and over.
        Global::Set => match args {
            [] => Ok(Built::New(Obj::Opaque("set"))),
            [items] => match get(objects, *items) {
                Obj::List(_) | Obj::Tuple(_) | Obj::Set(_) => Ok(Built::New(Obj::Opaque("set"))),
                other => Err(format!("set() of a {}", other.kind())),
            },
            _ => Err("set() with more than one argument".into()),
        },
        Global::Device => Ok(Built::New(Obj::Opaque("torch.device"))),
        Global::InertData(what) => Ok(Built::New(Obj::Opaque(what))),
        Global::RebuildParameter => match args.first().map(|&id| (id, get(objects, id))) {
            Some((id, Obj::Tensor(_))) => Ok(Built::Same(id)),
            Some((_, other)) => Err(format!(
                "_rebuild_parameter of a {}, not a tensor",
                other.kind()
            )),
            None => Err("_rebuild_parameter without arguments".into()),
        },
        Global::RebuildTensorV2 => {
            let &[storage, offset, size, stride, ..] = args else {
                return Err(format!(
                    "_rebuild_tensor_v2 with {} arguments, expected at least 4",
                    args.len()
                ));
            };
            let Obj::Storage(_) = get(objects, storage) else {
                return Err(format!(
                    "_rebuild_tensor_v2 of a {}, not a storage",
                    get(objects, storage).kind()
                ));
            };
            let offset = non_negative(objects, offset, "tensor storage offset")?;
            // checked here, converted again (under a memory budget) when the tensor is used
            let size_v = int_tuple(objects, size, "tensor size")?;
            let stride_v = int_tuple(objects, stride, "tensor stride")?;
            if size_v.len() != stride_v.len() {
                return Err(format!(
                    "tensor size {size_v:?} and stride {stride_v:?} have different ranks"
                ));
            }
            Ok(Built::New(Obj::Tensor(TensorObj {
                storage,
                offset,
                size,
                stride,
            })))
        }
        Global::StorageType(_) => Err("a storage type is called directly".into()),
    }
}

/// The longest storage key accepted (torch writes `0`, `1`, ... or memory addresses).
pub const MAX_KEY_LEN: usize = 64;

/// BINPERSID: torch's persistent ids are
/// `('storage', <StorageType>, key: str, location: str, numel: int[, view_metadata])`,
/// where legacy files set `view_metadata` to `None` or `(view_key, offset, size)`.
pub fn persistent_load(pid: Id, objects: &[Obj]) -> Result<StorageRef, String> {
    let Obj::Tuple(items) = get(objects, pid) else {
        return Err(format!(
            "persistent id is a {}, not a tuple",
            get(objects, pid).kind()
        ));
    };
    let [tag, ty, key, location, _numel, rest @ ..] = items.as_slice() else {
        return Err(format!(
            "persistent id has {} fields, expected ('storage', type, key, location, numel)",
            items.len()
        ));
    };
    if get(objects, *tag) != &Obj::Str("storage".into()) {
        return Err("persistent id does not start with 'storage'".into());
    }
    let Obj::Global(Global::StorageType(dtype)) = get(objects, *ty) else {
        return Err(format!(
            "persistent id's storage type is a {}, not a typed storage class",
            get(objects, *ty).kind()
        ));
    };
    // Keys are short decimal strings; a bound keeps each reference to one cheap.
    let key = match get(objects, *key) {
        Obj::Str(s) if s.len() <= MAX_KEY_LEN => s.clone(),
        Obj::Str(s) => {
            return Err(format!(
                "storage key of {} bytes (at most {MAX_KEY_LEN} expected)",
                s.len()
            ))
        }
        Obj::Int(v) => v.to_string(),
        other => return Err(format!("storage key is a {}", other.kind())),
    };
    if !matches!(get(objects, *location), Obj::Str(_)) {
        return Err("storage location is not a string".into());
    }
    let view = match rest {
        [] => None,
        [v] => match get(objects, *v) {
            Obj::None => None,
            Obj::Tuple(t) => match t.as_slice() {
                [_view_key, off, len] => Some((
                    non_negative(objects, *off, "storage view offset")?,
                    non_negative(objects, *len, "storage view size")?,
                )),
                _ => return Err("storage view metadata is not (key, offset, size)".into()),
            },
            other => return Err(format!("storage view metadata is a {}", other.kind())),
        },
        _ => {
            return Err(format!(
                "persistent id has {} fields, expected 5 or 6",
                items.len()
            ))
        }
    };
    Ok(StorageRef {
        key,
        dtype: *dtype,
        view,
    })
}
