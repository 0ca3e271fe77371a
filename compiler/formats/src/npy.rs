//! NumPy `.npy` files (format versions 1.0, 2.0 and 3.0), little-endian, C order.
//!
//! Supported element types: `<f4` (read as f32), `<f2` (widened to f32), `<f8` (narrowed to
//! f32, reported), `<i8` and `<i4` (as i64). That covers every array dafc reads or writes.

use crate::dtype::f16_to_f32;
use crate::FormatError;
use std::path::Path;

/// The element type stored in a `.npy` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NpyDtype {
    F16,
    F32,
    F64,
    I32,
    I64,
}

impl NpyDtype {
    fn from_descr(descr: &str) -> Option<Self> {
        match descr {
            "<f2" => Some(NpyDtype::F16),
            "<f4" => Some(NpyDtype::F32),
            "<f8" => Some(NpyDtype::F64),
            "<i4" => Some(NpyDtype::I32),
            "<i8" => Some(NpyDtype::I64),
            _ => None,
        }
    }

    pub fn size(self) -> usize {
        match self {
            NpyDtype::F16 => 2,
            NpyDtype::F32 | NpyDtype::I32 => 4,
            NpyDtype::F64 | NpyDtype::I64 => 8,
        }
    }
}

/// A decoded array: its shape, its stored element type and its raw little-endian bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub dtype: NpyDtype,
    pub bytes: Vec<u8>,
}

impl NpyArray {
    /// The values as f32 (f16 widened, f64 rounded to nearest).
    pub fn to_f32(&self, context: &str) -> Result<Vec<f32>, FormatError> {
        let b = &self.bytes;
        Ok(match self.dtype {
            NpyDtype::F32 => b
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            NpyDtype::F64 => b
                .chunks_exact(8)
                .map(|c| {
                    f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32
                })
                .collect(),
            NpyDtype::F16 => b
                .chunks_exact(2)
                .map(|c| f16_to_f32(u16::from_le_bytes([c[0], c[1]])))
                .collect(),
            NpyDtype::I32 | NpyDtype::I64 => {
                return Err(FormatError::invalid(
                    context,
                    format!("holds integers ({:?}), expected a float array", self.dtype),
                ))
            }
        })
    }
}

/// Read a `.npy` file.
pub fn read(path: impl AsRef<Path>) -> Result<NpyArray, FormatError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| FormatError::io(path, e))?;
    parse(&bytes, &path.display().to_string())
}

/// Read a `.npy` file of floats as (shape, f32 values).
pub fn read_f32(path: impl AsRef<Path>) -> Result<(Vec<usize>, Vec<f32>), FormatError> {
    let path = path.as_ref();
    let ctx = path.display().to_string();
    let a = read(path)?;
    let v = a.to_f32(&ctx)?;
    Ok((a.shape, v))
}

/// Decode `.npy` bytes; `context` names the source in errors.
pub fn parse(bytes: &[u8], context: &str) -> Result<NpyArray, FormatError> {
    let bad = |what: String| FormatError::invalid(context, what);
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not an .npy file (missing the \\x93NUMPY magic)".into()));
    }
    let major = bytes[6];
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err(bad("truncated header length".into()));
            }
            (
                u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
                12,
            )
        }
        v => return Err(bad(format!("unsupported .npy format version {v}"))),
    };
    let end = start
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or_else(|| {
            bad(format!(
                "header claims {header_len} bytes, the file has {}",
                bytes.len()
            ))
        })?;
    let header = std::str::from_utf8(&bytes[start..end])
        .map_err(|_| bad("header is not UTF-8/ASCII".into()))?;
    let descr =
        dict_str(header, "descr").ok_or_else(|| bad(format!("no 'descr' in header {header:?}")))?;
    let dtype = NpyDtype::from_descr(&descr).ok_or_else(|| {
        bad(format!(
            "unsupported dtype '{descr}' (supported: <f2 <f4 <f8 <i4 <i8)"
        ))
    })?;
    match dict_raw(header, "fortran_order") {
        Some(v) if v.starts_with("False") => {}
        Some(v) if v.starts_with("True") => {
            return Err(bad("Fortran-ordered arrays are not supported".into()))
        }
        _ => return Err(bad("no valid 'fortran_order' in header".into())),
    }
    let shape =
        dict_shape(header).ok_or_else(|| bad(format!("no valid 'shape' in header {header:?}")))?;
    let count = shape
        .iter()
        .try_fold(1usize, |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| bad(format!("shape {shape:?} overflows")))?;
    let nbytes = count
        .checked_mul(dtype.size())
        .ok_or_else(|| bad(format!("shape {shape:?} overflows")))?;
    let data = &bytes[end..];
    if data.len() != nbytes {
        return Err(bad(format!(
            "shape {shape:?} of {descr} needs {nbytes} data bytes, the file has {}",
            data.len()
        )));
    }
    Ok(NpyArray {
        shape,
        dtype,
        bytes: data.to_vec(),
    })
}

fn dict_raw<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let pat_sq = format!("'{key}'");
    let pat_dq = format!("\"{key}\"");
    let pos = header
        .find(&pat_sq)
        .map(|p| p + pat_sq.len())
        .or_else(|| header.find(&pat_dq).map(|p| p + pat_dq.len()))?;
    let rest = header[pos..].trim_start();
    let rest = rest.strip_prefix(':')?;
    Some(rest.trim_start())
}

fn dict_str(header: &str, key: &str) -> Option<String> {
    let v = dict_raw(header, key)?;
    let q = v.chars().next()?;
    if q != '\'' && q != '"' {
        return None;
    }
    let inner = &v[1..];
    let close = inner.find(q)?;
    Some(inner[..close].to_string())
}

fn dict_shape(header: &str) -> Option<Vec<usize>> {
    let v = dict_raw(header, "shape")?;
    let v = v.strip_prefix('(')?;
    let close = v.find(')')?;
    v[..close]
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().ok())
        .collect()
}

/// Encode f32 values as `.npy` (version 1.0, `<f4`, C order).
pub fn encode_f32(shape: &[usize], data: &[f32]) -> Vec<u8> {
    let shape_txt = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_txt}, }}");
    // pad so that the data starts on a 64-byte boundary, header ends with '\n'
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Write f32 values to a `.npy` file.
pub fn write_f32(path: impl AsRef<Path>, shape: &[usize], data: &[f32]) -> Result<(), FormatError> {
    let path = path.as_ref();
    std::fs::write(path, encode_f32(shape, data)).map_err(|e| FormatError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let v = [1.0f32, -2.5, 3.25, 0.0, f32::INFINITY, 7.0];
        let bytes = encode_f32(&[2, 3], &v);
        assert_eq!(bytes.len() % 64, 24, "data starts 64-byte aligned");
        let a = parse(&bytes, "mem").unwrap();
        assert_eq!(a.shape, vec![2, 3]);
        assert_eq!(a.to_f32("mem").unwrap(), v);
        let s = parse(&encode_f32(&[4], &v[..4]), "mem").unwrap();
        assert_eq!(s.shape, vec![4]);
        let z = parse(&encode_f32(&[], &v[..1]), "mem").unwrap();
        assert!(z.shape.is_empty());
    }

    #[test]
    fn rejects_bad_files() {
        let good = encode_f32(&[2, 3], &[0.0; 6]);
        let e = parse(&good[..good.len() - 1], "x.npy")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("x.npy") && e.contains("needs 24 data bytes"),
            "{e}"
        );
        let e = parse(b"hello world", "x.npy").unwrap_err().to_string();
        assert!(e.contains("magic"), "{e}");
        let header =
            "{'descr': '<f4', 'fortran_order': False, 'shape': (9999999999999, 9999999999), }\n";
        let mut huge = b"\x93NUMPY\x01\x00".to_vec();
        huge.extend_from_slice(&(header.len() as u16).to_le_bytes());
        huge.extend_from_slice(header.as_bytes());
        let e = parse(&huge, "x.npy").unwrap_err().to_string();
        assert!(e.contains("overflows"), "{e}");
    }
}
