//! PyTorch zip checkpoints (`torch.save` since 1.6, whatever the file is called): a zip
//! archive with `<stem>/data.pkl` (the pickled object) and one entry `<stem>/data/<key>` per
//! storage, holding its raw little-endian bytes. torch writes every entry STORED.

use super::checkpoint::named_tensors;
use super::pickle::unpickle;
use super::tensor::{materialize, OutputBudget};
use crate::state_dict::StateDict;
use crate::FormatError;
use std::collections::HashMap;
use std::io::{Cursor, Read};
use std::path::Path;
use zip::read::HasZipMetadata;
use zip::{CompressionMethod, ZipArchive};

/// Read a zip checkpoint's state_dict (keys as stored, `module.` not stripped).
pub fn read(path: impl AsRef<Path>) -> Result<StateDict, FormatError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| FormatError::io(path, e))?;
    parse(&bytes, &path.display().to_string())
}

/// Decode a zip checkpoint from memory; `context` names it in errors.
pub fn parse(bytes: &[u8], context: &str) -> Result<StateDict, FormatError> {
    let mut output = OutputBudget::for_file(bytes.len());
    let bad = |what: String| FormatError::invalid(context, what);
    let mut zip = ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| bad(format!("not a readable zip archive (truncated?): {e}")))?;
    let pickles: Vec<String> = zip
        .file_names_raw()
        .map(|n| String::from_utf8_lossy(n).into_owned())
        .filter(|n| n.ends_with("/data.pkl") && n.matches('/').count() == 1)
        .collect();
    let pkl_name = match pickles.as_slice() {
        [one] => one.clone(),
        [] => {
            return Err(bad(
                "no '<name>/data.pkl' entry: a zip file, but not a PyTorch checkpoint".into(),
            ))
        }
        many => return Err(bad(format!("several pickles in one archive: {many:?}"))),
    };
    let mut budget = bytes.len();
    let stem = &pkl_name[..pkl_name.len() - "data.pkl".len()];
    if let Some(order) =
        read_entry_if_present(&mut zip, &format!("{stem}byteorder"), &mut budget, context)?
    {
        if order.trim_ascii() != b"little" {
            return Err(bad(format!(
                "byteorder is '{}'; only little-endian checkpoints are supported",
                String::from_utf8_lossy(&order)
            )));
        }
    }
    let pkl = read_entry_if_present(&mut zip, &pkl_name, &mut budget, context)?
        .ok_or_else(|| bad(format!("entry '{pkl_name}' cannot be opened")))?;
    let pkl_ctx = format!("{context}: {pkl_name}");
    let (pickle, used) = unpickle(&pkl, 0, &pkl_ctx)?;
    if used != pkl.len() {
        return Err(FormatError::invalid(
            &pkl_ctx,
            format!("{} bytes after the pickle's STOP", pkl.len() - used),
        ));
    }
    let tensors = named_tensors(&pickle, &mut output, &pkl_ctx)?;

    let mut storages: HashMap<String, Vec<u8>> = HashMap::new();
    let mut sd = StateDict::new();
    for (name, t) in tensors {
        if !storages.contains_key(&t.storage.key) {
            let entry = format!("{stem}data/{}", t.storage.key);
            let data = read_entry_if_present(&mut zip, &entry, &mut budget, context)?.ok_or_else(
                || {
                    bad(format!(
                        "storage '{}' of tensor '{name}' is missing: no entry '{entry}'",
                        t.storage.key
                    ))
                },
            )?;
            storages.insert(t.storage.key.clone(), data);
        }
        let storage = storages
            .get(&t.storage.key)
            .map(Vec::as_slice)
            .unwrap_or(&[]);
        let entry = materialize(&name, &t, storage, &mut output, context)?;
        sd.insert(name, entry, context)?;
    }
    Ok(sd)
}

/// The bytes of entry `name`, or `None` if the archive has no such entry. The entry's CRC is
/// checked by the reader. `budget` is what may still be read: stored entries cannot hold more
/// than the file, all together, so entries that overlap to multiply the file are refused
/// before anything is allocated for them.
fn read_entry_if_present(
    zip: &mut ZipArchive<Cursor<&[u8]>>,
    name: &str,
    budget: &mut usize,
    context: &str,
) -> Result<Option<Vec<u8>>, FormatError> {
    let bad = |what: String| FormatError::invalid(context, format!("entry '{name}': {what}"));
    let mut f = match zip.by_name(name) {
        Ok(f) => f,
        Err(zip::result::ZipError::FileNotFound) => return Ok(None),
        Err(e) => return Err(bad(format!("cannot be read: {e}"))),
    };
    if f.get_metadata().compression_method != CompressionMethod::Stored {
        return Err(bad(format!(
            "compressed with {:?}; torch writes STORED entries and only those are supported",
            f.get_metadata().compression_method
        )));
    }
    let size = f.size();
    if size > *budget as u64 {
        return Err(bad(format!(
            "claims {size} bytes, more than the file has left to hold ({} bytes): corrupt or overlapping entries",
            *budget
        )));
    }
    *budget -= size as usize;
    let mut out = Vec::with_capacity(size as usize);
    // One byte past the claimed size, so that the reader reaches the entry's end, where it
    // checks the CRC (and so that an entry longer than it claims is noticed).
    (&mut f)
        .take(size + 1)
        .read_to_end(&mut out)
        .map_err(|e| bad(format!("cannot be read (truncated or corrupt): {e}")))?;
    if out.len() as u64 != size {
        return Err(bad(format!(
            "{} bytes where the archive claims {size} (truncated or corrupt)",
            out.len()
        )));
    }
    Ok(Some(out))
}
