//! `StateDict`: the named tensors of a trained model, in the order the file lists them, and
//! `load`, which reads one from a safetensors file or a PyTorch checkpoint (zip or legacy),
//! telling them apart by their bytes, never by their file name.
//!
//! It knows nothing about any network: binding names to layers happens in `dafc`.

use crate::dtype::{Dtype, TensorData};
use crate::FormatError;
use std::collections::HashMap;
use std::path::Path;

/// One stored tensor: the type it was saved with, its shape and its decoded values.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub dtype: Dtype,
    pub shape: Vec<usize>,
    pub data: TensorData,
}

impl Entry {
    /// Number of elements (the product of the shape; 1 for a 0-d tensor).
    pub fn numel(&self) -> usize {
        self.data.len()
    }
}

/// Named tensors in file order, with unique names.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StateDict {
    entries: Vec<(String, Entry)>,
    index: HashMap<String, usize>,
}

/// What kind of file [`load`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    Safetensors,
    TorchZip,
    TorchLegacy,
}

impl StateDict {
    pub fn new() -> Self {
        Self::default()
    }

    /// Add an entry; a name that is already present is an error (files with duplicate names
    /// are ambiguous, and we refuse to pick one).
    pub fn insert(&mut self, name: String, entry: Entry, context: &str) -> Result<(), FormatError> {
        if self.index.contains_key(&name) {
            return Err(FormatError::invalid(
                context,
                format!("tensor '{name}' appears twice"),
            ));
        }
        self.index.insert(name.clone(), self.entries.len());
        self.entries.push((name, entry));
        Ok(())
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn get(&self, name: &str) -> Option<&Entry> {
        self.index
            .get(name)
            .and_then(|&i| self.entries.get(i))
            .map(|(_, e)| e)
    }

    /// Entries in file order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Entry)> {
        self.entries.iter().map(|(n, e)| (n.as_str(), e))
    }

    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    /// Remove `prefix` from every name, but only if every name has it (a partial strip would
    /// mix two naming schemes). Returns whether it stripped. Names stay unique: removing the
    /// same leading bytes from distinct names leaves them distinct.
    pub fn strip_prefix(&mut self, prefix: &str) -> bool {
        if self.entries.is_empty() || !self.entries.iter().all(|(n, _)| n.starts_with(prefix)) {
            return false;
        }
        for (n, _) in &mut self.entries {
            n.replace_range(..prefix.len(), "");
        }
        self.index = self
            .entries
            .iter()
            .enumerate()
            .map(|(i, (n, _))| (n.clone(), i))
            .collect();
        true
    }

    /// Strip the `module.` that `torch.nn.DataParallel` puts on every key, when every key has
    /// it. Returns whether it stripped.
    pub fn strip_data_parallel_prefix(&mut self) -> bool {
        self.strip_prefix("module.")
    }

    pub fn into_entries(self) -> Vec<(String, Entry)> {
        self.entries
    }
}

/// Which format these bytes are in, from their first bytes.
pub fn detect(bytes: &[u8]) -> Option<FileKind> {
    // safetensors: an 8-byte length, then the JSON header, which opens with '{'. Checked
    // first: the length's low byte may well be 0x80, the legacy format's first byte.
    if bytes.len() >= 9 && bytes[8] == b'{' {
        return Some(FileKind::Safetensors);
    }
    if bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(b"PK\x05\x06") {
        return Some(FileKind::TorchZip);
    }
    // Legacy torch files open with a pickle (PROTO 2) of the long magic number.
    if bytes.first() == Some(&0x80) {
        return Some(FileKind::TorchLegacy);
    }
    None
}

/// Read the tensors of a safetensors file or PyTorch checkpoint, detected by content, and
/// strip a `module.` prefix when every key has it. Errors name the file.
pub fn load(path: impl AsRef<Path>) -> Result<StateDict, FormatError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| FormatError::io(path, e))?;
    let mut sd = load_bytes(&bytes, &path.display().to_string())?.0;
    sd.strip_data_parallel_prefix();
    Ok(sd)
}

/// [`load`] from memory, without the prefix stripping; returns what kind of file it was.
pub fn load_bytes(bytes: &[u8], context: &str) -> Result<(StateDict, FileKind), FormatError> {
    match detect(bytes) {
        Some(FileKind::Safetensors) => Ok((
            crate::safetensors::parse(bytes, context)?.tensors,
            FileKind::Safetensors,
        )),
        Some(FileKind::TorchZip) => Ok((
            crate::torch::zip_format::parse(bytes, context)?,
            FileKind::TorchZip,
        )),
        Some(FileKind::TorchLegacy) => Ok((
            crate::torch::legacy_format::parse(bytes, context)?,
            FileKind::TorchLegacy,
        )),
        None => Err(FormatError::invalid(
            context,
            "neither a safetensors file nor a PyTorch checkpoint (zip or legacy pickle)",
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(v: f32) -> Entry {
        Entry {
            dtype: Dtype::F32,
            shape: vec![1],
            data: TensorData::F32(vec![v]),
        }
    }

    #[test]
    fn strips_only_a_common_prefix() {
        let mut sd = StateDict::new();
        sd.insert("module.a".into(), entry(1.0), "t").unwrap();
        sd.insert("module.b".into(), entry(2.0), "t").unwrap();
        assert!(sd.strip_data_parallel_prefix());
        assert_eq!(sd.names().collect::<Vec<_>>(), ["a", "b"]);
        assert_eq!(sd.get("b"), Some(&entry(2.0)));
        sd.insert("module.c".into(), entry(3.0), "t").unwrap();
        assert!(!sd.strip_data_parallel_prefix());
        assert!(sd.get("module.c").is_some());
    }

    #[test]
    fn a_safetensors_header_of_128_bytes_is_not_mistaken_for_a_pickle() {
        let bytes: Vec<u8> = (0..200)
            .map(|n| {
                let meta = [("pad".to_string(), "x".repeat(n))];
                crate::safetensors::encode(&StateDict::new(), &meta).unwrap()
            })
            .find(|b| b[0] == 0x80)
            .unwrap();
        assert_eq!(detect(&bytes), Some(FileKind::Safetensors));
        assert_eq!(load_bytes(&bytes, "m").unwrap().1, FileKind::Safetensors);
    }

    #[test]
    fn rejects_duplicates_and_unknown_bytes() {
        let mut sd = StateDict::new();
        sd.insert("a".into(), entry(1.0), "f.pt").unwrap();
        let e = sd
            .insert("a".into(), entry(1.0), "f.pt")
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.pt") && e.contains("'a' appears twice"), "{e}");
        let e = load_bytes(b"GIF89a....", "x.bin").unwrap_err().to_string();
        assert!(e.contains("x.bin") && e.contains("neither"), "{e}");
    }
}
