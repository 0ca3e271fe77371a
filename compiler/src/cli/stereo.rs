//! The reference test loader's preprocessing (`spec/ops.md` §9.6), and its inverse for the output.
//!
//! Each image is standardised per channel over the whole image (`(c − mean)/std`, population
//! std, in f64, stored as f32), zero-padded at the top and the left to the model's size (the
//! image sits bottom-right), and the disparity is cropped back to the image.

use super::image::Rgb;

/// `[1,3,H,W]` input of `img` padded to `h × w` (top/left), standardised per channel.
pub fn prepare(img: &Rgb, h: usize, w: usize) -> Vec<f32> {
    let (ih, iw) = (img.height, img.width);
    let (top, left) = (h - ih, w - iw);
    let mut out = vec![0.0f32; 3 * h * w];
    for (c, plane) in img.planes.iter().enumerate() {
        let n = plane.len() as f64;
        let mean = plane.iter().sum::<f64>() / n;
        let var = plane.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let std = var.sqrt().max(1e-12);
        for y in 0..ih {
            for x in 0..iw {
                out[c * h * w + (y + top) * w + x + left] =
                    ((plane[y * iw + x] - mean) / std) as f32;
            }
        }
    }
    out
}

/// The size to pad an `ih × iw` image to: the next multiple of `m`, at least `min`.
pub fn padded_size(ih: usize, iw: usize, m: usize, min: usize) -> (usize, usize) {
    let up = |v: usize| v.max(min).div_ceil(m) * m;
    (up(ih), up(iw))
}

/// Crop the bottom-right `ih × iw` of an `h × w` map.
pub fn crop(disp: &[f32], h: usize, w: usize, ih: usize, iw: usize) -> Vec<f32> {
    let (top, left) = (h - ih, w - iw);
    (0..ih)
        .flat_map(|y| {
            disp[(y + top) * w + left..(y + top) * w + left + iw]
                .iter()
                .copied()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pad_and_crop_round_trip() {
        let img = Rgb {
            height: 2,
            width: 3,
            planes: [
                vec![0., 1., 2., 3., 4., 5.],
                vec![1.; 6],
                vec![2., 2., 2., 4., 4., 4.],
            ],
        };
        let x = prepare(&img, 4, 4);
        // top-left padding is zero, the image sits bottom-right
        assert_eq!(&x[0..5], &[0.0; 5]);
        let plane0 = &x[0..16];
        let cropped = crop(plane0, 4, 4, 2, 3);
        let mean = 2.5f64;
        let std = (17.5f64 / 6.0).sqrt();
        for (i, v) in cropped.iter().enumerate() {
            assert!((*v as f64 - (i as f64 - mean) / std).abs() < 1e-6);
        }
        // a constant channel standardises to 0, not NaN
        assert!(x[16..32].iter().all(|v| *v == 0.0));
        assert_eq!(padded_size(500, 741, 64, 64), (512, 768));
        assert_eq!(padded_size(100, 100, 16, 256), (256, 256));
    }
}
