//! PFM (portable float map) images, the format stereo benchmarks use for disparities.
//!
//! Layout: `Pf` (1 channel) or `PF` (3 channels, interleaved RGB), whitespace, width,
//! whitespace, height, whitespace, a scale whose sign gives the byte order (negative: little-
//! endian, positive: big-endian; its magnitude is not used here), exactly one whitespace
//! byte, then width × height × channels f32 values with the **bottom** row first.
//! We expose and accept rows top to bottom, as every other array in dafc is.

use crate::FormatError;
use std::path::Path;

/// A decoded image; `data` is row-major, top row first, channels interleaved.
#[derive(Debug, Clone, PartialEq)]
pub struct Pfm {
    pub height: usize,
    pub width: usize,
    /// 1 (`Pf`) or 3 (`PF`).
    pub channels: usize,
    pub data: Vec<f32>,
}

/// Read a `.pfm` file.
pub fn read(path: impl AsRef<Path>) -> Result<Pfm, FormatError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| FormatError::io(path, e))?;
    parse(&bytes, &path.display().to_string())
}

/// Read a grayscale `.pfm` (a disparity map) as (height, width, values top to bottom).
pub fn read_gray(path: impl AsRef<Path>) -> Result<(usize, usize, Vec<f32>), FormatError> {
    let path = path.as_ref();
    let p = read(path)?;
    if p.channels != 1 {
        return Err(FormatError::invalid(
            path.display().to_string(),
            "a colour (PF) image where a grayscale (Pf) one was expected",
        ));
    }
    Ok((p.height, p.width, p.data))
}

/// Reads whitespace-separated header tokens.
struct Header<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Header<'a> {
    /// The next token, after at least one whitespace byte (unless at the start). Tokens are
    /// short, so anything longer than 64 bytes is refused rather than scanned.
    fn token(&mut self, what: &str) -> Result<&'a str, String> {
        let start_ws = self.pos;
        while self
            .bytes
            .get(self.pos)
            .is_some_and(u8::is_ascii_whitespace)
        {
            self.pos += 1;
        }
        if self.pos >= self.bytes.len() {
            return Err(format!("truncated header: no {what}"));
        }
        if self.pos == start_ws && self.pos != 0 {
            return Err(format!("no whitespace before the {what}"));
        }
        let start = self.pos;
        while self
            .bytes
            .get(self.pos)
            .is_some_and(|b| !b.is_ascii_whitespace())
        {
            self.pos += 1;
            if self.pos - start > 64 {
                return Err(format!("the {what} is not a number"));
            }
        }
        if start == self.pos {
            return Err(format!("truncated header: no {what}"));
        }
        std::str::from_utf8(&self.bytes[start..self.pos])
            .map_err(|_| format!("the {what} is not ASCII"))
    }
}

/// Decode PFM bytes; `context` names the source in errors.
pub fn parse(bytes: &[u8], context: &str) -> Result<Pfm, FormatError> {
    let bad = |what: String| FormatError::invalid(context, what);
    let mut h = Header { bytes, pos: 0 };
    let channels = match h.token("magic").map_err(&bad)? {
        "Pf" => 1,
        "PF" => 3,
        other => {
            return Err(bad(format!(
                "not a PFM file: magic {:?}, expected \"Pf\" or \"PF\"",
                other.chars().take(8).collect::<String>()
            )))
        }
    };
    let dim = |h: &mut Header, what: &str| -> Result<usize, FormatError> {
        let t = h.token(what).map_err(&bad)?;
        match t.parse::<usize>() {
            Ok(v) if v > 0 => Ok(v),
            _ => Err(bad(format!("{what} {t:?} is not a positive integer"))),
        }
    };
    let width = dim(&mut h, "width")?;
    let height = dim(&mut h, "height")?;
    let scale_txt = h.token("scale").map_err(&bad)?;
    let scale: f64 = scale_txt
        .parse()
        .map_err(|_| bad(format!("scale {scale_txt:?} is not a number")))?;
    if scale == 0.0 || !scale.is_finite() {
        return Err(bad(format!(
            "scale {scale_txt:?} must be a non-zero finite number (its sign is the byte order)"
        )));
    }
    let little = scale < 0.0;
    // exactly one whitespace byte ends the header
    if !bytes.get(h.pos).is_some_and(u8::is_ascii_whitespace) {
        return Err(bad("truncated header: nothing after the scale".into()));
    }
    let data = &bytes[h.pos + 1..];
    let count = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels))
        .ok_or_else(|| bad(format!("size {width} x {height} x {channels} overflows")))?;
    let nbytes = count
        .checked_mul(4)
        .ok_or_else(|| bad(format!("size {width} x {height} x {channels} overflows")))?;
    if data.len() != nbytes {
        return Err(bad(format!(
            "{width} x {height} x {channels} floats need {nbytes} bytes, the file has {}",
            data.len()
        )));
    }
    let row = width * channels;
    let mut out = Vec::with_capacity(count);
    // stored bottom row first: walk the rows backwards
    for r in data.chunks_exact(row * 4).rev() {
        out.extend(r.chunks_exact(4).map(|c| {
            let b = [c[0], c[1], c[2], c[3]];
            if little {
                f32::from_le_bytes(b)
            } else {
                f32::from_be_bytes(b)
            }
        }));
    }
    Ok(Pfm {
        height,
        width,
        channels,
        data: out,
    })
}

/// Encode an image (rows top to bottom) as little-endian PFM with scale -1.
pub fn encode(
    height: usize,
    width: usize,
    channels: usize,
    data: &[f32],
) -> Result<Vec<u8>, FormatError> {
    let ctx = "PFM writer";
    let magic = match channels {
        1 => "Pf",
        3 => "PF",
        c => {
            return Err(FormatError::invalid(
                ctx,
                format!("{c} channels; PFM holds 1 or 3"),
            ))
        }
    };
    let want = height
        .checked_mul(width)
        .and_then(|n| n.checked_mul(channels));
    if want != Some(data.len()) || height == 0 || width == 0 {
        return Err(FormatError::invalid(
            ctx,
            format!(
                "{} values for a {height} x {width} x {channels} image",
                data.len()
            ),
        ));
    }
    let mut out = format!("{magic}\n{width} {height}\n-1.0\n").into_bytes();
    out.reserve(data.len() * 4);
    for r in data.chunks_exact(width * channels).rev() {
        for v in r {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Ok(out)
}

/// Write an image (rows top to bottom) as a `.pfm` file.
pub fn write(
    path: impl AsRef<Path>,
    height: usize,
    width: usize,
    channels: usize,
    data: &[f32],
) -> Result<(), FormatError> {
    let path = path.as_ref();
    let bytes = encode(height, width, channels, data)
        .map_err(|e| FormatError::invalid(path.display().to_string(), e.to_string()))?;
    std::fs::write(path, bytes).map_err(|e| FormatError::io(path, e))
}

/// Write a grayscale image (a disparity map), rows top to bottom.
pub fn write_gray(
    path: impl AsRef<Path>,
    height: usize,
    width: usize,
    data: &[f32],
) -> Result<(), FormatError> {
    write(path, height, width, 1, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_row_order() {
        let v = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
        let b = encode(2, 3, 1, &v).unwrap();
        assert!(b.starts_with(b"Pf\n3 2\n-1.0\n"));
        // bottom row (4, 5, 6) is stored first
        let first = &b[b.len() - 24..b.len() - 20];
        assert_eq!(f32::from_le_bytes(first.try_into().unwrap()), 4.0);
        let p = parse(&b, "mem").unwrap();
        assert_eq!((p.height, p.width, p.channels), (2, 3, 1));
        assert_eq!(p.data, v);
        let c = parse(&encode(1, 2, 3, &v).unwrap(), "mem").unwrap();
        assert_eq!((c.channels, c.data.as_slice()), (3, &v[..]));
    }

    #[test]
    fn big_endian_and_loose_whitespace() {
        let mut b = b"PF 1  1\n\t2.5\n".to_vec();
        for v in [1.0f32, -2.0, 0.5] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        let p = parse(&b, "mem").unwrap();
        assert_eq!(p.data, [1.0, -2.0, 0.5]);
    }
}
