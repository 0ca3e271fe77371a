//! Legacy PyTorch checkpoints (before 1.6, or `_use_new_zipfile_serialization=False`): five
//! pickles back to back — the magic number, the protocol version 1001, a sys-info dict, the
//! saved object, the list of storage keys — then every storage in that list's order as an
//! int64 element count followed by its raw little-endian bytes. Keys are decimal strings of
//! the storages' memory addresses at save time.

use super::checkpoint::named_tensors;
use super::globals::MAX_KEY_LEN;
use super::pickle::{unpickle, Obj, Pickle};
use super::tensor::{materialize, OutputBudget};
use crate::dtype::Dtype;
use crate::state_dict::StateDict;
use crate::FormatError;
use std::collections::HashMap;
use std::path::Path;

/// The first pickle of every legacy file.
pub const MAGIC: i128 = 0x1950a86a20f9469cfc6c;
/// The second one.
pub const PROTOCOL_VERSION: i128 = 1001;

/// Read a legacy checkpoint's state_dict (keys as stored, `module.` not stripped).
pub fn read(path: impl AsRef<Path>) -> Result<StateDict, FormatError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| FormatError::io(path, e))?;
    parse(&bytes, &path.display().to_string())
}

/// Decode a legacy checkpoint from memory; `context` names it in errors.
pub fn parse(bytes: &[u8], context: &str) -> Result<StateDict, FormatError> {
    let mut output = OutputBudget::for_file(bytes.len());
    let bad = |what: String| FormatError::invalid(context, what);
    let mut pos = 0usize;
    let mut next = |what: &str| -> Result<Pickle, FormatError> {
        let rest = bytes.get(pos..).unwrap_or(&[]);
        if rest.is_empty() {
            return Err(bad(format!("truncated: the file ends before the {what}")));
        }
        let (p, used) = unpickle(rest, pos, context)?;
        pos += used;
        Ok(p)
    };

    let magic = next("magic number")?;
    if magic.root() != &Obj::Int(MAGIC) {
        return Err(bad(
            "not a legacy PyTorch checkpoint: the first pickle is not the magic number".into(),
        ));
    }
    let version = next("protocol version")?;
    if version.root() != &Obj::Int(PROTOCOL_VERSION) {
        return Err(bad(format!(
            "unsupported legacy protocol version {:?} (expected 1001)",
            version.root()
        )));
    }
    let sys_info = next("sys-info dict")?;
    if let Some(le) = sys_info.dict_get(sys_info.root, "little_endian") {
        if sys_info.get(le) == &Obj::Bool(false) {
            return Err(bad("big-endian legacy checkpoints are not supported".into()));
        }
    }
    let object = next("checkpoint object")?;
    let keys_pickle = next("list of storage keys")?;
    let keys = storage_keys(&keys_pickle).map_err(&bad)?;

    // Every storage's element type, from all the objects in the file (optimizer tensors
    // included: their storages are in the list too and must be skipped by size).
    let mut dtypes: HashMap<&str, Dtype> = HashMap::new();
    for obj in &object.objects {
        let s = match obj {
            Obj::Storage(s) => s,
            _ => continue,
        };
        if let Some(&d) = dtypes.get(s.key.as_str()) {
            if d != s.dtype {
                return Err(bad(format!(
                    "storage '{}' is used as both {d} and {}",
                    s.key, s.dtype
                )));
            }
        }
        dtypes.insert(&s.key, s.dtype);
    }

    let mut storages: HashMap<&str, &[u8]> = HashMap::new();
    for key in &keys {
        let dtype = *dtypes.get(key).ok_or_else(|| {
            bad(format!(
                "storage '{key}' is listed but nothing refers to it, so its element size is unknown"
            ))
        })?;
        let count_bytes = bytes.get(pos..pos + 8).ok_or_else(|| {
            bad(format!(
                "truncated: the file ends before the element count of storage '{key}' at offset {pos}"
            ))
        })?;
        let mut c = [0u8; 8];
        c.copy_from_slice(count_bytes);
        let count = i64::from_le_bytes(c);
        pos += 8;
        let left = bytes.len() - pos;
        let nbytes = usize::try_from(count)
            .ok()
            .and_then(|n| n.checked_mul(dtype.size()))
            .filter(|&n| n <= left)
            .ok_or_else(|| {
                bad(format!(
                    "truncated: storage '{key}' claims {count} {dtype} elements, {left} bytes are left"
                ))
            })?;
        if storages.insert(key, &bytes[pos..pos + nbytes]).is_some() {
            return Err(bad(format!("storage '{key}' is listed twice")));
        }
        pos += nbytes;
    }
    if pos != bytes.len() {
        return Err(bad(format!(
            "{} bytes after the last storage",
            bytes.len() - pos
        )));
    }

    let mut sd = StateDict::new();
    for (name, t) in named_tensors(&object, &mut output, context)? {
        let storage = *storages.get(t.storage.key.as_str()).ok_or_else(|| {
            bad(format!(
                "storage '{}' of tensor '{name}' is not in the file's storage list",
                t.storage.key
            ))
        })?;
        let entry = materialize(&name, &t, storage, &mut output, context)?;
        sd.insert(name, entry, context)?;
    }
    Ok(sd)
}

/// The fifth pickle: a list of short key strings (borrowed: a memoized string may be listed
/// many times, and each listing must not cost a copy).
fn storage_keys(p: &Pickle) -> Result<Vec<&str>, String> {
    let Obj::List(items) = p.root() else {
        return Err(format!(
            "the storage key list is a {}, not a list",
            p.root().kind()
        ));
    };
    items
        .iter()
        .map(|&i| match p.get(i) {
            Obj::Str(s) if s.len() <= MAX_KEY_LEN => Ok(s.as_str()),
            Obj::Str(s) => Err(format!("a storage key of {} bytes", s.len())),
            other => Err(format!("a storage key is a {}, not a string", other.kind())),
        })
        .collect()
}
