//! safetensors files: an 8-byte little-endian header length N, N bytes of UTF-8 JSON
//! `{"<name>": {"dtype", "shape", "data_offsets": [begin, end]}, ..., "__metadata__": {str: str}}`,
//! then the tensors' raw little-endian bytes, offsets relative to the end of the header.
//!
//! Written from the format description rather than with the `safetensors` crate so that every
//! error is ours to word and to fuzz. As the reference loader does, we require the tensors to
//! cover the data buffer exactly: no overlaps, no holes, nothing after the last tensor.
//! Tensors keep the order of the JSON header.

use crate::dtype::{decode_le, Dtype, TensorData};
use crate::state_dict::{Entry, StateDict};
use crate::FormatError;
use serde::de::{Deserializer, MapAccess, Visitor};
use serde::Deserialize;
use std::path::Path;

/// The key of the optional string→string map that is not a tensor.
pub const METADATA_KEY: &str = "__metadata__";

/// A decoded file: its tensors (header order) and its `__metadata__` (header order).
#[derive(Debug, Clone, PartialEq)]
pub struct Safetensors {
    pub tensors: StateDict,
    pub metadata: Vec<(String, String)>,
}

/// Read a `.safetensors` file.
pub fn read(path: impl AsRef<Path>) -> Result<Safetensors, FormatError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| FormatError::io(path, e))?;
    parse(&bytes, &path.display().to_string())
}

/// The fields of one tensor's header record; anything else there is an error.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TensorHeader {
    dtype: String,
    shape: Vec<u64>,
    data_offsets: (u64, u64),
}

/// The top-level JSON object as (key, value) pairs in document order. serde_json's own `Map`
/// would sort the keys (its order-preserving mode is a workspace-wide feature we leave alone).
struct OrderedObject(Vec<(String, serde_json::Value)>);

impl<'de> Deserialize<'de> for OrderedObject {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = OrderedObject;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a JSON object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<OrderedObject, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = m.next_entry::<String, serde_json::Value>()? {
                    out.push((k, v));
                }
                Ok(OrderedObject(out))
            }
        }
        d.deserialize_map(V)
    }
}

/// Decode safetensors bytes; `context` names the source in errors.
pub fn parse(bytes: &[u8], context: &str) -> Result<Safetensors, FormatError> {
    let bad = |what: String| FormatError::invalid(context, what);
    let Some(len_bytes) = bytes.get(..8) else {
        return Err(bad(format!(
            "truncated: {} bytes, too short for the 8-byte header length",
            bytes.len()
        )));
    };
    let mut n = [0u8; 8];
    n.copy_from_slice(len_bytes);
    let header_len = u64::from_le_bytes(n);
    let available = (bytes.len() - 8) as u64;
    if header_len > available {
        return Err(bad(format!(
            "header length {header_len} is larger than the file ({} bytes): truncated or not safetensors",
            bytes.len()
        )));
    }
    if header_len == 0 {
        return Err(bad("header length is 0".into()));
    }
    // header_len <= bytes.len() - 8, so it fits in usize and the slices below are in range.
    let data_start = 8 + header_len as usize;
    let header = &bytes[8..data_start];
    let data = &bytes[data_start..];
    let OrderedObject(fields) = serde_json::from_slice(header)
        .map_err(|e| bad(format!("header is not a valid JSON object: {e}")))?;

    let mut metadata = Vec::new();
    let mut seen_metadata = false;
    // (name, dtype, shape, begin, end) in header order
    let mut records = Vec::with_capacity(fields.len());
    for (name, value) in fields {
        if name == METADATA_KEY {
            if seen_metadata {
                return Err(bad(format!("'{METADATA_KEY}' appears twice")));
            }
            seen_metadata = true;
            metadata = parse_metadata(value).map_err(|w| bad(format!("'{METADATA_KEY}': {w}")))?;
            continue;
        }
        let h: TensorHeader = serde_json::from_value(value)
            .map_err(|e| bad(format!("tensor '{name}': bad header record: {e}")))?;
        let dtype = Dtype::from_safetensors_tag(&h.dtype).ok_or_else(|| {
            bad(format!(
                "tensor '{name}': unsupported dtype '{}' (supported: F64 F32 F16 BF16 I64 I32 I16 I8 U8 BOOL)",
                h.dtype
            ))
        })?;
        let shape = h
            .shape
            .iter()
            .map(|&d| usize::try_from(d).ok())
            .collect::<Option<Vec<usize>>>()
            .ok_or_else(|| bad(format!("tensor '{name}': shape {:?} overflows", h.shape)))?;
        let nbytes = shape
            .iter()
            .try_fold(dtype.size(), |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| bad(format!("tensor '{name}': shape {shape:?} overflows")))?;
        let (begin, end) = h.data_offsets;
        if begin > end {
            return Err(bad(format!(
                "tensor '{name}': data_offsets [{begin}, {end}] run backwards"
            )));
        }
        if end > data.len() as u64 {
            return Err(bad(format!(
                "tensor '{name}': data_offsets [{begin}, {end}] are out of range: the data buffer has {} bytes (truncated file?)",
                data.len()
            )));
        }
        // end <= data.len(), so both fit in usize.
        let (begin, end) = (begin as usize, end as usize);
        if end - begin != nbytes {
            return Err(bad(format!(
                "tensor '{name}': shape {shape:?} of {dtype} needs {nbytes} bytes, data_offsets [{begin}, {end}] hold {}",
                end - begin
            )));
        }
        records.push((name, dtype, shape, begin, end));
    }
    check_coverage(&records, data.len()).map_err(bad)?;

    let mut tensors = StateDict::new();
    for (name, dtype, shape, begin, end) in records {
        let ctx = format!("{context}: tensor '{name}'");
        let values = decode_le(dtype, &data[begin..end], &ctx)?;
        tensors.insert(
            name,
            Entry {
                dtype,
                shape,
                data: values,
            },
            context,
        )?;
    }
    Ok(Safetensors { tensors, metadata })
}

fn parse_metadata(value: serde_json::Value) -> Result<Vec<(String, String)>, String> {
    let OrderedObject(fields) = serde_json::from_value(value).map_err(|e| e.to_string())?;
    fields
        .into_iter()
        .map(|(k, v)| match v {
            serde_json::Value::String(s) => Ok((k, s)),
            other => Err(format!("value of '{k}' is {other}, not a string")),
        })
        .collect()
}

/// The tensors must tile the data buffer: sorted by offset, each starts where the previous
/// one ended (empty tensors may share an offset), and the last ends at the buffer's end.
fn check_coverage(
    records: &[(String, Dtype, Vec<usize>, usize, usize)],
    data_len: usize,
) -> Result<(), String> {
    let mut order: Vec<usize> = (0..records.len()).collect();
    order.sort_by_key(|&i| (records[i].3, records[i].4));
    let mut prev: Option<usize> = None;
    let mut covered = 0usize;
    for i in order {
        let (name, _, _, begin, end) = &records[i];
        if *begin < covered {
            let other = prev.map(|p| records[p].0.as_str()).unwrap_or("?");
            return Err(format!(
                "tensor '{name}' (bytes {begin}..{end}) overlaps tensor '{other}' (which ends at byte {covered})"
            ));
        }
        if *begin > covered {
            return Err(format!(
                "bytes {covered}..{begin} of the data buffer belong to no tensor (a hole before '{name}')"
            ));
        }
        if end > begin {
            prev = Some(i);
        }
        covered = *end;
    }
    if covered != data_len {
        return Err(format!(
            "{} bytes after the last tensor (the data buffer has {data_len}, tensors cover {covered})",
            data_len - covered
        ));
    }
    Ok(())
}

/// One tensor to write, as raw little-endian bytes of its dtype.
#[derive(Debug, Clone, Copy)]
pub struct RawTensor<'a> {
    pub name: &'a str,
    pub dtype: Dtype,
    pub shape: &'a [usize],
    pub bytes: &'a [u8],
}

/// Encode tensors (written in the given order, back to back) and metadata as safetensors.
/// Fails if a tensor's byte count does not match its shape, or a name repeats or is reserved.
pub fn encode_raw(
    tensors: &[RawTensor<'_>],
    metadata: &[(String, String)],
) -> Result<Vec<u8>, FormatError> {
    let ctx = "safetensors writer";
    let mut json = String::from("{");
    let mut offset = 0usize;
    let mut names = std::collections::HashSet::new();
    for t in tensors {
        if t.name == METADATA_KEY || !names.insert(t.name) {
            return Err(FormatError::invalid(
                ctx,
                format!("tensor name '{}' is reserved or repeated", t.name),
            ));
        }
        let want = t
            .shape
            .iter()
            .try_fold(t.dtype.size(), |a, &d| a.checked_mul(d));
        if want != Some(t.bytes.len()) {
            return Err(FormatError::invalid(
                ctx,
                format!(
                    "tensor '{}': shape {:?} of {} does not match its {} bytes",
                    t.name,
                    t.shape,
                    t.dtype,
                    t.bytes.len()
                ),
            ));
        }
        if json.len() > 1 {
            json.push(',');
        }
        let shape: Vec<String> = t.shape.iter().map(|d| d.to_string()).collect();
        json.push_str(&format!(
            "{}:{{\"dtype\":\"{}\",\"shape\":[{}],\"data_offsets\":[{},{}]}}",
            json_string(t.name),
            t.dtype.safetensors_tag(),
            shape.join(","),
            offset,
            offset + t.bytes.len()
        ));
        offset += t.bytes.len();
    }
    if !metadata.is_empty() {
        if json.len() > 1 {
            json.push(',');
        }
        let kv: Vec<String> = metadata
            .iter()
            .map(|(k, v)| format!("{}:{}", json_string(k), json_string(v)))
            .collect();
        json.push_str(&format!("\"{METADATA_KEY}\":{{{}}}", kv.join(",")));
    }
    json.push('}');
    // Pad with spaces so the data starts 8-byte aligned, as the reference writer does.
    while json.len() % 8 != 0 {
        json.push(' ');
    }
    let mut out = Vec::with_capacity(8 + json.len() + offset);
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(json.as_bytes());
    for t in tensors {
        out.extend_from_slice(t.bytes);
    }
    Ok(out)
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

/// Encode a state dict: f32 data as `F32`, i64 data as `I64`, whatever dtype the entries were
/// read from (the values are what they hold now).
pub fn encode(sd: &StateDict, metadata: &[(String, String)]) -> Result<Vec<u8>, FormatError> {
    let raw: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = sd
        .iter()
        .map(|(name, e)| {
            let (dtype, bytes) = match &e.data {
                TensorData::F32(v) => {
                    (Dtype::F32, v.iter().flat_map(|x| x.to_le_bytes()).collect())
                }
                TensorData::I64(v) => {
                    (Dtype::I64, v.iter().flat_map(|x| x.to_le_bytes()).collect())
                }
            };
            (name.to_owned(), dtype, e.shape.clone(), bytes)
        })
        .collect();
    let views: Vec<RawTensor> = raw
        .iter()
        .map(|(name, dtype, shape, bytes)| RawTensor {
            name,
            dtype: *dtype,
            shape,
            bytes,
        })
        .collect();
    encode_raw(&views, metadata)
}

/// Write a state dict as a `.safetensors` file (see [`encode`]).
pub fn write(
    path: impl AsRef<Path>,
    sd: &StateDict,
    metadata: &[(String, String)],
) -> Result<(), FormatError> {
    let path = path.as_ref();
    let bytes = encode(sd, metadata)
        .map_err(|e| FormatError::invalid(path.display().to_string(), e.to_string()))?;
    std::fs::write(path, bytes).map_err(|e| FormatError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_tensors() -> Vec<u8> {
        let a: Vec<u8> = [1.0f32, 2.0, 3.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let b = 7i64.to_le_bytes();
        encode_raw(
            &[
                RawTensor {
                    name: "z.weight",
                    dtype: Dtype::F32,
                    shape: &[3],
                    bytes: &a,
                },
                RawTensor {
                    name: "a.count",
                    dtype: Dtype::I64,
                    shape: &[],
                    bytes: &b,
                },
            ],
            &[("format".into(), "pt".into())],
        )
        .unwrap()
    }

    #[test]
    fn round_trip_keeps_order_and_metadata() {
        let st = parse(&two_tensors(), "mem").unwrap();
        assert_eq!(
            st.tensors.names().collect::<Vec<_>>(),
            ["z.weight", "a.count"]
        );
        let z = st.tensors.get("z.weight").unwrap();
        assert_eq!(z.data, TensorData::F32(vec![1.0, 2.0, 3.0]));
        let c = st.tensors.get("a.count").unwrap();
        assert_eq!((c.dtype, c.shape.clone()), (Dtype::I64, vec![]));
        assert_eq!(c.data, TensorData::I64(vec![7]));
        assert_eq!(st.metadata, vec![("format".to_string(), "pt".to_string())]);
        let again = encode(&st.tensors, &st.metadata).unwrap();
        assert_eq!(parse(&again, "mem").unwrap(), st);
    }

    #[test]
    fn reads_half_bf16_double_and_int32() {
        let h = [0x00u8, 0x3c]; // f16 1.0
        let bf = [0x40u8, 0xc0]; // bf16 -3.0
        let d = 0.5f64.to_le_bytes();
        let i = (-9i32).to_le_bytes();
        let bytes = encode_raw(
            &[
                RawTensor {
                    name: "h",
                    dtype: Dtype::F16,
                    shape: &[1],
                    bytes: &h,
                },
                RawTensor {
                    name: "bf",
                    dtype: Dtype::BF16,
                    shape: &[1],
                    bytes: &bf,
                },
                RawTensor {
                    name: "d",
                    dtype: Dtype::F64,
                    shape: &[1, 1],
                    bytes: &d,
                },
                RawTensor {
                    name: "i",
                    dtype: Dtype::I32,
                    shape: &[1],
                    bytes: &i,
                },
            ],
            &[],
        )
        .unwrap();
        let st = parse(&bytes, "mem").unwrap();
        let v = |n| st.tensors.get(n).unwrap().data.clone();
        assert_eq!(v("h"), TensorData::F32(vec![1.0]));
        assert_eq!(v("bf"), TensorData::F32(vec![-3.0]));
        assert_eq!(v("d"), TensorData::F32(vec![0.5]));
        assert_eq!(v("i"), TensorData::I64(vec![-9]));
        assert_eq!(st.tensors.get("bf").unwrap().dtype, Dtype::BF16);
    }
}
