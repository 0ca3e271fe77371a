//! Disparity maps in the benchmarks' file formats, and their error against a ground truth:
//! KITTI's 16-bit PNG (value = disparity · 256, 0 = no value), Middlebury's PFM (∞ = no value)
//! and float32 `.npy` ([H,W], ∞ or NaN = no value).

use anyhow::{bail, Context, Result};
use std::io::{BufReader, Cursor};
use std::path::Path;

/// KITTI's fixed-point scale: a 16-bit PNG value is the disparity times 256.
const KITTI_SCALE: f32 = 256.0;

/// The KITTI 16-bit value of a disparity, as the KITTI devkit writes predictions: 0 ("no
/// value") for NaN and negative disparities, 1 for a disparity of 0 (so that it stays a
/// value), else `round(d · 256)`, capped at 65535 (255.996 px).
fn kitti_value(d: f32) -> u16 {
    if d.is_nan() || d < 0.0 {
        0
    } else if d == 0.0 {
        1
    } else {
        (d * KITTI_SCALE).round().min(65535.0) as u16
    }
}

/// Write `disp` (`h×w`, row-major) as a KITTI disparity PNG (16-bit grayscale).
pub fn write_kitti_png(path: &Path, h: usize, w: usize, disp: &[f32]) -> Result<()> {
    let mut bytes = Vec::with_capacity(2 * h * w);
    for &d in disp {
        bytes.extend_from_slice(&kitti_value(d).to_be_bytes());
    }
    let (gray, sixteen) = (png::ColorType::Grayscale, png::BitDepth::Sixteen);
    super::image::write_png(path, h, w, gray, sixteen, &bytes)
}

/// Read a KITTI disparity PNG (16-bit grayscale) as (h, w, disparities), 0 → NaN (no value).
pub fn read_kitti_png(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let dec = png::Decoder::new_with_limits(
        BufReader::new(Cursor::new(&bytes)),
        png::Limits { bytes: 1 << 30 },
    );
    let mut reader = dec
        .read_info()
        .with_context(|| format!("{}: not a PNG file", path.display()))?;
    let info = reader.info();
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != png::BitDepth::Sixteen {
        bail!(
            "{}: a KITTI disparity PNG is 16-bit grayscale, this one is {:?} {:?}",
            path.display(),
            info.bit_depth,
            info.color_type
        );
    }
    let size = reader
        .output_buffer_size()
        .with_context(|| format!("{}: PNG too large", path.display()))?;
    let mut buf = vec![0u8; size];
    let frame = reader
        .next_frame(&mut buf)
        .with_context(|| format!("{}: bad PNG data", path.display()))?;
    let (w, h) = (frame.width as usize, frame.height as usize);
    let disp = buf[..2 * h * w]
        .chunks_exact(2)
        .map(|b| match u16::from_be_bytes([b[0], b[1]]) {
            0 => f32::NAN,
            v => f32::from(v) / KITTI_SCALE,
        })
        .collect();
    Ok((h, w, disp))
}

/// A ground-truth disparity map by its extension: `.pfm`, `.npy` (float32 [H,W] or [1,H,W])
/// or a KITTI `.png`. Pixels without a value are NaN or ∞.
pub fn read_ground_truth(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(DispFormat::named)
    {
        Some(Ok(f)) => f.read(path),
        _ => bail!(
            "ground truth {}: use a .pfm, .npy or KITTI 16-bit .png file",
            path.display()
        ),
    }
}

/// The file formats of a disparity output, by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DispFormat {
    Pfm,
    Npy,
    Kitti,
}

impl DispFormat {
    /// The format of `path`'s extension (`flag`: the argument that named it, for the error).
    pub fn of(path: &Path, flag: &str) -> Result<Self> {
        match path.extension().and_then(|e| e.to_str()).map(Self::named) {
            Some(Ok(f)) => Ok(f),
            _ => bail!(
                "{flag} {}: use a .pfm, .npy or .png (KITTI 16-bit) file",
                path.display()
            ),
        }
    }

    /// The format of an extension (`pfm`, `npy`, `png`).
    pub fn named(ext: &str) -> Result<Self> {
        match ext {
            "pfm" => Ok(DispFormat::Pfm),
            "npy" => Ok(DispFormat::Npy),
            "png" => Ok(DispFormat::Kitti),
            _ => bail!("use a .pfm, .npy or .png (KITTI 16-bit) file, not .{ext}"),
        }
    }

    pub fn extension(self) -> &'static str {
        match self {
            DispFormat::Pfm => "pfm",
            DispFormat::Npy => "npy",
            DispFormat::Kitti => "png",
        }
    }

    /// Read a disparity map in this format as (h, w, values); NaN or ∞ = no value.
    pub fn read(self, path: &Path) -> Result<(usize, usize, Vec<f32>)> {
        match self {
            DispFormat::Pfm => Ok(dafc_formats::pfm::read_gray(path)?),
            DispFormat::Kitti => read_kitti_png(path),
            DispFormat::Npy => {
                let (shape, data) = dafc_formats::npy::read_f32(path)?;
                match shape.as_slice() {
                    [h, w] | [1, h, w] => Ok((*h, *w, data)),
                    other => bail!(
                        "{}: a disparity map is [H,W] or [1,H,W], this array is {other:?}",
                        path.display()
                    ),
                }
            }
        }
    }

    /// Write an `h×w` disparity map in this format.
    pub fn write(self, path: &Path, h: usize, w: usize, disp: &[f32]) -> Result<()> {
        match self {
            DispFormat::Pfm => dafc_formats::pfm::write_gray(path, h, w, disp)?,
            DispFormat::Npy => dafc_formats::npy::write_f32(path, &[h, w], disp)?,
            DispFormat::Kitti => write_kitti_png(path, h, w, disp)?,
        }
        Ok(())
    }
}

/// [`read_ground_truth`] of the left image `left` (`h×w`): the map must have its size.
pub fn read_ground_truth_for(gt: &Path, left: &Path, h: usize, w: usize) -> Result<Vec<f32>> {
    let (gh, gw, map) =
        read_ground_truth(gt).with_context(|| format!("ground truth {}", gt.display()))?;
    if (gh, gw) != (h, w) {
        bail!(
            "ground truth {} is {gh}x{gw}, the left image {} is {h}x{w}",
            gt.display(),
            left.display()
        );
    }
    Ok(map)
}

/// The error of a disparity map against the ground truth over the pixels that have a value
/// there (finite and > 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Errors {
    /// pixels with a ground-truth value
    pub valid: usize,
    /// end-point error: the mean |disp − gt| in pixels
    pub epe: f64,
    /// the fractions of pixels off by more than 1, 2 and 3 px
    pub bad: [f64; 3],
    /// KITTI's D1: off by more than 3 px and more than 5% of the true disparity
    pub d1: f64,
}

impl Errors {
    /// The errors of several maps together, over all their pixels with a value (as KITTI's
    /// devkit counts them: every pixel weighs the same, not every image).
    pub fn pooled(all: &[Errors]) -> Errors {
        let valid: usize = all.iter().map(|e| e.valid).sum();
        let n = valid.max(1) as f64;
        let sum = |f: &dyn Fn(&Errors) -> f64| {
            all.iter()
                .filter(|e| e.valid > 0)
                .map(|e| f(e) * e.valid as f64)
                .sum::<f64>()
                / n
        };
        Errors {
            valid,
            epe: if valid == 0 {
                f64::NAN
            } else {
                sum(&|e| e.epe)
            },
            bad: [0, 1, 2].map(|k| sum(&|e| e.bad[k])),
            d1: sum(&|e| e.d1),
        }
    }

    /// `(N pixels with a value): EPE … px, >1 px …%, >2 px …%, >3 px …%, D1 …%`
    pub fn summary(&self) -> String {
        format!(
            "({} pixels with a value): EPE {:.3} px, >1 px {:.2}%, >2 px {:.2}%, >3 px {:.2}%, D1 {:.2}%",
            self.valid,
            self.epe,
            100.0 * self.bad[0],
            100.0 * self.bad[1],
            100.0 * self.bad[2],
            100.0 * self.d1
        )
    }
}

/// [`Errors`] of `disp` against `gt` (same size); a prediction that is not finite counts as
/// off by ∞ (bad everywhere, and an EPE of ∞).
pub fn errors(disp: &[f32], gt: &[f32]) -> Errors {
    assert_eq!(disp.len(), gt.len(), "the maps have one size");
    let (mut valid, mut sum) = (0usize, 0.0f64);
    let (mut bad, mut d1) = ([0usize; 3], 0usize);
    for (&d, &g) in disp.iter().zip(gt) {
        if !(g.is_finite() && g > 0.0) {
            continue;
        }
        valid += 1;
        let e = if d.is_finite() {
            (f64::from(d) - f64::from(g)).abs()
        } else {
            f64::INFINITY
        };
        sum += e;
        for (k, b) in bad.iter_mut().enumerate() {
            *b += usize::from(e > (k + 1) as f64);
        }
        d1 += usize::from(e > 3.0 && e > 0.05 * f64::from(g));
    }
    let n = valid.max(1) as f64;
    Errors {
        valid,
        epe: if valid == 0 { f64::NAN } else { sum / n },
        bad: bad.map(|b| b as f64 / n),
        d1: d1 as f64 / n,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kitti_values_follow_the_devkit() {
        assert_eq!(kitti_value(f32::NAN), 0);
        assert_eq!(kitti_value(-0.5), 0);
        assert_eq!(kitti_value(0.0), 1);
        assert_eq!(kitti_value(1.0), 256);
        assert_eq!(kitti_value(37.3), (37.3f32 * 256.0).round() as u16);
        assert_eq!(kitti_value(1e9), 65535);
        assert_eq!(kitti_value(f32::INFINITY), 65535);
    }

    #[test]
    fn kitti_png_round_trip() {
        let dir = std::env::temp_dir().join(format!("dafc_kitti_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("d.png");
        let disp = [0.5f32, 12.25, f32::NAN, 191.99, 3.0, 0.0];
        write_kitti_png(&p, 2, 3, &disp).unwrap();
        let (h, w, back) = read_kitti_png(&p).unwrap();
        assert_eq!((h, w), (2, 3));
        for (a, b) in disp.iter().zip(&back) {
            if a.is_nan() {
                assert!(b.is_nan());
            } else if *a == 0.0 {
                // kept a value: the smallest one
                assert_eq!(*b, 1.0 / 256.0);
            } else {
                assert!((a - b).abs() <= 0.5 / 256.0, "{a} → {b}");
            }
        }
        // an 8-bit PNG is not a disparity map
        crate::cli::image::write_color(&p, 2, 3, &disp).unwrap();
        let e = read_kitti_png(&p).unwrap_err().to_string();
        assert!(e.contains("16-bit grayscale"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn errors_count_only_pixels_with_a_true_value() {
        let gt = [10.0f32, 20.0, f32::INFINITY, 0.0, 100.0, f32::NAN];
        let disp = [10.5f32, 22.5, 5.0, 7.0, 104.0, 1.0];
        let e = errors(&disp, &gt);
        assert_eq!(e.valid, 3);
        assert!((e.epe - (0.5 + 2.5 + 4.0) / 3.0).abs() < 1e-12);
        assert_eq!(e.bad, [2.0 / 3.0, 2.0 / 3.0, 1.0 / 3.0]);
        // 4 px off at 100 is within 5%: not a D1 outlier; 2.5 px is under 3 px
        assert_eq!(e.d1, 0.0);
        let e = errors(&[f32::NAN, 20.0], &[10.0, 20.0]);
        assert_eq!(
            (e.valid, e.epe, e.bad[2], e.d1),
            (2, f64::INFINITY, 0.5, 0.5)
        );
        assert!(errors(&[1.0], &[f32::INFINITY]).epe.is_nan());
    }
}
