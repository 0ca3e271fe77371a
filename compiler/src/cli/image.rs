//! Images in and out: reading a stereo image as RGB f64, writing a colour-mapped disparity.

use anyhow::{bail, Context, Result};
use std::io::{BufReader, Cursor};
use std::path::Path;

/// An RGB image, channel-planar (`[3][h][w]`), values 0..=255.
pub struct Rgb {
    pub height: usize,
    pub width: usize,
    pub planes: [Vec<f64>; 3],
}

/// Read a PNG (8- or 16-bit; gray, RGB, with or without alpha) as RGB.
pub fn read_rgb(path: &Path) -> Result<Rgb> {
    let bytes =
        std::fs::read(path).with_context(|| format!("cannot read image {}", path.display()))?;
    if !bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        bail!(
            "{}: not a PNG file (only PNG images are read)",
            path.display()
        );
    }
    check_claimed_size(&bytes, path)?;
    let mut dec = png::Decoder::new_with_limits(
        BufReader::new(Cursor::new(&bytes)),
        png::Limits { bytes: 1 << 30 },
    );
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = dec
        .read_info()
        .with_context(|| format!("{}: bad PNG header", path.display()))?;
    let size = reader
        .output_buffer_size()
        .with_context(|| format!("{}: PNG too large", path.display()))?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .with_context(|| format!("{}: bad PNG data", path.display()))?;
    let (w, h) = (info.width as usize, info.height as usize);
    let ch = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => bail!("{}: indexed PNG was not expanded", path.display()),
    };
    let mut planes = [vec![0.0; h * w], vec![0.0; h * w], vec![0.0; h * w]];
    for p in 0..h * w {
        let px = &buf[p * ch..p * ch + ch];
        for (c, plane) in planes.iter_mut().enumerate() {
            plane[p] = px[if ch >= 3 { c } else { 0 }] as f64;
        }
    }
    Ok(Rgb {
        height: h,
        width: w,
        planes,
    })
}

/// Deflate expands at most about 1032:1, so a file of `n` bytes holds at most ~1032·n bytes of
/// (filtered) pixel rows. A header claiming more is a corrupt or hostile file: refused before
/// anything is allocated for it. Headers the decoder would refuse anyway are left to it.
fn check_claimed_size(bytes: &[u8], path: &Path) -> Result<()> {
    if bytes.len() < 33 || &bytes[12..16] != b"IHDR" {
        return Ok(());
    }
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let (w, h) = (u64::from(be(16)), u64::from(be(20)));
    let samples: u64 = match bytes[25] {
        0 | 3 => 1,
        4 => 2,
        2 => 3,
        6 => 4,
        _ => return Ok(()),
    };
    let bits = u64::from(bytes[24]);
    // one filter byte per row; at most 2^31 · 4 · 16 bits per row, times 2^31 rows: u128
    let raw = u128::from(h) * u128::from(1 + (w * samples * bits).div_ceil(8));
    let most = 1032 * bytes.len() as u128 + 1024;
    if raw > most {
        bail!(
            "{}: the PNG header claims {w}x{h} pixels ({raw} bytes of pixel rows), more than a {}-byte file can hold: truncated or corrupt",
            path.display(),
            bytes.len()
        );
    }
    Ok(())
}

/// A perceptual colour map (a polynomial fit of "turbo"): blue (near) … red (far) reversed so
/// that large disparities — near objects — are warm.
fn turbo(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = 0.13572138
        + t * (4.61539260
            + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))));
    let g = 0.09140261
        + t * (2.19418839
            + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))));
    let b = 0.10667330
        + t * (12.64194608
            + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))));
    [r, g, b].map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// Write `disp` (`h×w`) as a colour PNG scaled to `0..=max` (max = the largest finite value).
pub fn write_color(path: &Path, h: usize, w: usize, disp: &[f32]) -> Result<()> {
    let max = disp
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f32, f32::max)
        .max(1e-6);
    let mut rgb = Vec::with_capacity(h * w * 3);
    for &d in disp {
        rgb.extend_from_slice(&if d.is_finite() {
            turbo((d / max) as f64)
        } else {
            [0, 0, 0]
        });
    }
    write_png(path, h, w, png::ColorType::Rgb, png::BitDepth::Eight, &rgb)
}

/// Write a `h×w` PNG of the given colour type and depth from its raw samples (16-bit samples
/// big-endian, as PNG stores them).
pub fn write_png(
    path: &Path,
    h: usize,
    w: usize,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(color);
    enc.set_depth(depth);
    let mut wr = enc
        .write_header()
        .with_context(|| format!("cannot write {}", path.display()))?;
    wr.write_image_data(data)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
