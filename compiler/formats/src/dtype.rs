//! Element types of stored tensors and their exact conversion to the two types dafc computes
//! with: floats become `f32`, integers (and booleans) become `i64`.

use crate::FormatError;

/// The element type a tensor was stored with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dtype {
    F64,
    F32,
    F16,
    BF16,
    I64,
    I32,
    I16,
    I8,
    U8,
    Bool,
}

impl Dtype {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Dtype::F64 | Dtype::I64 => 8,
            Dtype::F32 | Dtype::I32 => 4,
            Dtype::F16 | Dtype::BF16 | Dtype::I16 => 2,
            Dtype::I8 | Dtype::U8 | Dtype::Bool => 1,
        }
    }

    /// Whether values of this type are read as f32 (else as i64).
    pub fn is_float(self) -> bool {
        matches!(self, Dtype::F64 | Dtype::F32 | Dtype::F16 | Dtype::BF16)
    }

    /// The safetensors tag (`"F32"`, `"BF16"`, `"BOOL"`, ...).
    pub fn safetensors_tag(self) -> &'static str {
        match self {
            Dtype::F64 => "F64",
            Dtype::F32 => "F32",
            Dtype::F16 => "F16",
            Dtype::BF16 => "BF16",
            Dtype::I64 => "I64",
            Dtype::I32 => "I32",
            Dtype::I16 => "I16",
            Dtype::I8 => "I8",
            Dtype::U8 => "U8",
            Dtype::Bool => "BOOL",
        }
    }

    /// The inverse of [`Dtype::safetensors_tag`].
    pub fn from_safetensors_tag(tag: &str) -> Option<Self> {
        ALL.iter().copied().find(|d| d.safetensors_tag() == tag)
    }
}

const ALL: [Dtype; 10] = [
    Dtype::F64,
    Dtype::F32,
    Dtype::F16,
    Dtype::BF16,
    Dtype::I64,
    Dtype::I32,
    Dtype::I16,
    Dtype::I8,
    Dtype::U8,
    Dtype::Bool,
];

impl std::fmt::Display for Dtype {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.safetensors_tag())
    }
}

/// Decoded values: floats widened/narrowed to f32, integers widened to i64.
#[derive(Debug, Clone, PartialEq)]
pub enum TensorData {
    F32(Vec<f32>),
    I64(Vec<i64>),
}

impl TensorData {
    pub fn len(&self) -> usize {
        match self {
            TensorData::F32(v) => v.len(),
            TensorData::I64(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn as_f32(&self) -> Option<&[f32]> {
        match self {
            TensorData::F32(v) => Some(v),
            TensorData::I64(_) => None,
        }
    }

    pub fn as_i64(&self) -> Option<&[i64]> {
        match self {
            TensorData::I64(v) => Some(v),
            TensorData::F32(_) => None,
        }
    }
}

/// Decode little-endian `bytes` of `dtype`. The length must be a whole number of elements;
/// `context` names the tensor in the error otherwise.
pub fn decode_le(dtype: Dtype, bytes: &[u8], context: &str) -> Result<TensorData, FormatError> {
    let size = dtype.size();
    if !bytes.len().is_multiple_of(size) {
        return Err(FormatError::invalid(
            context,
            format!(
                "{} bytes is not a whole number of {dtype} elements ({size} bytes each)",
                bytes.len()
            ),
        ));
    }
    // chunks_exact(size) yields slices of exactly `size` bytes, so the fixed-size conversions
    // below cannot fail; `arr` still avoids any indexing that could panic.
    fn arr<const N: usize>(c: &[u8]) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&c[..N]);
        a
    }
    let c = bytes.chunks_exact(size);
    Ok(match dtype {
        Dtype::F32 => TensorData::F32(c.map(|c| f32::from_le_bytes(arr(c))).collect()),
        Dtype::F64 => TensorData::F32(c.map(|c| f64::from_le_bytes(arr(c)) as f32).collect()),
        Dtype::F16 => TensorData::F32(c.map(|c| f16_to_f32(u16::from_le_bytes(arr(c)))).collect()),
        Dtype::BF16 => {
            TensorData::F32(c.map(|c| bf16_to_f32(u16::from_le_bytes(arr(c)))).collect())
        }
        Dtype::I64 => TensorData::I64(c.map(|c| i64::from_le_bytes(arr(c))).collect()),
        Dtype::I32 => TensorData::I64(c.map(|c| i32::from_le_bytes(arr(c)) as i64).collect()),
        Dtype::I16 => TensorData::I64(c.map(|c| i16::from_le_bytes(arr(c)) as i64).collect()),
        Dtype::I8 => TensorData::I64(c.map(|c| c[0] as i8 as i64).collect()),
        Dtype::U8 => TensorData::I64(c.map(|c| c[0] as i64).collect()),
        Dtype::Bool => TensorData::I64(c.map(|c| (c[0] != 0) as i64).collect()),
    })
}

/// IEEE half to single, exact (kept here so this crate needs no dependency for it).
pub fn f16_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let mant = (h & 0x3ff) as u32;
    let bits = match (exp, mant) {
        (0, 0) => sign,
        (0, m) => {
            // subnormal: shift the mantissa up until its leading 1 is the implicit bit
            let mut e: u32 = 127 - 15 + 1;
            let mut m = m;
            while m & 0x400 == 0 {
                m <<= 1;
                e -= 1;
            }
            sign | (e << 23) | ((m & 0x3ff) << 13)
        }
        (0x1f, m) => sign | 0x7f80_0000 | (m << 13),
        (e, m) => sign | ((e + 127 - 15) << 23) | (m << 13),
    };
    f32::from_bits(bits)
}

/// bfloat16 is the top half of an f32, so widening is a shift.
pub fn bf16_to_f32(h: u16) -> f32 {
    f32::from_bits((h as u32) << 16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_conversion_is_exact() {
        assert_eq!(f16_to_f32(0x3c00), 1.0);
        assert_eq!(f16_to_f32(0xc000), -2.0);
        assert_eq!(f16_to_f32(0x0001), 5.960_464_5e-8);
        assert!(f16_to_f32(0x7e00).is_nan());
        assert_eq!(f16_to_f32(0x7bff), 65504.0);
        assert_eq!(f16_to_f32(0xfc00), f32::NEG_INFINITY);
        assert_eq!(bf16_to_f32(0x3f80), 1.0);
        assert_eq!(bf16_to_f32(0xc040), -3.0);
    }

    #[test]
    fn decodes_every_dtype() {
        let d = |t, b: &[u8]| decode_le(t, b, "t").unwrap();
        assert_eq!(
            d(Dtype::F64, &2.5f64.to_le_bytes()),
            TensorData::F32(vec![2.5])
        );
        assert_eq!(
            d(Dtype::I32, &(-7i32).to_le_bytes()),
            TensorData::I64(vec![-7])
        );
        assert_eq!(
            d(Dtype::I16, &(-3i16).to_le_bytes()),
            TensorData::I64(vec![-3])
        );
        assert_eq!(d(Dtype::I8, &[0xff]), TensorData::I64(vec![-1]));
        assert_eq!(d(Dtype::U8, &[0xff]), TensorData::I64(vec![255]));
        assert_eq!(d(Dtype::Bool, &[0, 2]), TensorData::I64(vec![0, 1]));
        let e = decode_le(Dtype::F32, &[0; 5], "w").unwrap_err().to_string();
        assert!(e.contains("w: 5 bytes is not a whole number of F32"), "{e}");
    }

    #[test]
    fn tags_round_trip() {
        for d in ALL {
            assert_eq!(Dtype::from_safetensors_tag(d.safetensors_tag()), Some(d));
        }
        assert_eq!(Dtype::from_safetensors_tag("F8_E4M3"), None);
    }
}
