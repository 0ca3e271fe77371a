//! `SegAwareBilateralFilter`: the segmentation-aware bilateral filter of DAF (`spec/ops.md` §5).
//!
//! Inputs `X` [N,C,H,W] or [N,C,D,H,W] and `Embedding` [N,F,H,W]. Attributes `sigma_s` (0.5),
//! `sigma_r` (0.1), `dilation` (2). The window is `k = 2·int(3·sigma_s + 1) + 1`, `r = (k−1)/2`.
//! Output: the shape of `X`.
//!
//! ```text
//! sg[j]  = f32(exp(−½ (dy² + dx²) / sigma_s²))          dy, dx ∈ −r..r: UNdilated index offsets, in f64
//! S_j    = Σ_f (e_j[f] − e_i[f])²                        e_j = Embedding at tap j, 0 outside the image
//! w_j    = exp((−½ S_j) / sigma_r²) · sg[j]
//! out    = (Σ_j w_j · X_j) / (1e−20 + Σ_j w_j)             X = 0 outside the image
//! ```
//!
//! The zero-padded embedding gives out-of-image taps a non-zero weight that counts in the
//! denominator but adds nothing to the numerator (the reference's border darkening).

use crate::attrs::{AttrSource, Attrs, MAX_SIZE_ATTR};
use crate::op::check;
use crate::schema::{AttrKind, AttrSpec, InputSpec, OpSchema};
use crate::window::{inside, tap_offsets, tap_sq_distances};
use crate::{DimLike, OpError, TensorView};

pub static SCHEMA: OpSchema = OpSchema {
    op_type: "SegAwareBilateralFilter",
    inputs: &[
        InputSpec {
            name: "X",
            optional: false,
            shape: "[N,C,H,W] or [N,C,D,H,W]",
        },
        InputSpec {
            name: "Embedding",
            optional: false,
            shape: "[N,F,H,W]",
        },
    ],
    output: "same as X",
    attributes: &[
        AttrSpec {
            name: "sigma_s",
            kind: AttrKind::Float,
            default: Some(0.5),
            doc: "spatial sigma, in window-index units; sets the window k = 2*int(3*sigma_s+1)+1",
        },
        AttrSpec {
            name: "sigma_r",
            kind: AttrKind::Float,
            default: Some(0.1),
            doc: "range sigma on the squared embedding distance",
        },
        AttrSpec {
            name: "dilation",
            kind: AttrKind::Int,
            default: Some(2.0),
            doc: "spacing of the taps",
        },
    ],
    doc: "Normalised bilateral filter with range weights from a learned embedding: \
          w_j = exp(-0.5*||e_j-e_i||^2/sigma_r^2) * exp(-0.5*(dy^2+dx^2)/sigma_s^2), \
          out = sum_j w_j X_j / (1e-20 + sum_j w_j); embedding and X zero-padded.",
};

/// Added to the weight sum, as the reference does.
pub const WEIGHT_SUM_EPS: f32 = 1e-20;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegAwareBilateralFilter {
    pub sigma_s: f32,
    pub sigma_r: f32,
    pub dilation: usize,
}

impl SegAwareBilateralFilter {
    pub fn from_attributes(src: &dyn AttrSource) -> Result<Self, OpError> {
        let op = SCHEMA.op_type;
        let a = Attrs::new(&SCHEMA, src)?;
        let sigma_s = a.float("sigma_s")?;
        let sigma_r = a.float("sigma_r")?;
        // The window grows as 6σs: cap it where a kernel would stop making sense (k ≤ 61).
        if !(sigma_s > 0.0 && sigma_s <= 10.0) {
            return Err(OpError::attr(
                op,
                "sigma_s",
                format!("= {sigma_s} is invalid: must be > 0 and <= 10"),
            ));
        }
        if !(sigma_r > 0.0 && sigma_r.is_finite()) {
            return Err(OpError::attr(
                op,
                "sigma_r",
                format!("= {sigma_r} is invalid: must be > 0 and finite"),
            ));
        }
        Ok(SegAwareBilateralFilter {
            sigma_s,
            sigma_r,
            dilation: a.int_in("dilation", 1, MAX_SIZE_ATTR, "")?,
        })
    }

    /// The window radius `int(3·sigma_s + 1)` (Python truncation, in f64 as the reference).
    pub fn radius(&self) -> usize {
        (3.0 * self.sigma_s as f64 + 1.0) as usize
    }

    pub fn kernel_size(&self) -> usize {
        2 * self.radius() + 1
    }

    /// The spatial Gaussian over the k×k window, computed in f64 and rounded to f32.
    pub fn spatial_weights(&self) -> Vec<f32> {
        let r = self.radius() as i64;
        let s2 = (self.sigma_s as f64) * (self.sigma_s as f64);
        let mut sg = Vec::new();
        for dy in -r..=r {
            for dx in -r..=r {
                sg.push((-0.5 * ((dy * dy + dx * dx) as f64) / s2).exp() as f32);
            }
        }
        sg
    }

    /// σr² as the f32 divisor of the range term (PyTorch divides by the Python scalar in f32).
    pub fn sigma_r_squared(&self) -> f32 {
        (self.sigma_r as f64 * self.sigma_r as f64) as f32
    }

    pub fn infer_shape<D: DimLike>(&self, x: &[D], e: &[D]) -> Result<Vec<D>, OpError> {
        let op = SCHEMA.op_type;
        check::rank(op, "X", x, &[4, 5], "N,C,H,W or N,C,D,H,W")?;
        check::nonzero(op, "X", x)?;
        let r = x.len();
        check::rank(op, "Embedding", e, &[4], "N,F,H,W")?;
        check::shape(
            op,
            "Embedding",
            e,
            &[
                x[0].clone(),
                e[1].clone(),
                x[r - 2].clone(),
                x[r - 1].clone(),
            ],
        )?;
        check::nonzero(op, "Embedding", e)?;
        Ok(x.to_vec())
    }

    pub fn reference(&self, x: TensorView, e: TensorView, out: &mut [f32]) {
        let k = self.kernel_size();
        let r = x.shape.len();
        let (n, c) = (x.shape[0], x.shape[1]);
        let dd = if r == 5 { x.shape[2] } else { 1 };
        let (h, w) = (x.shape[r - 2], x.shape[r - 1]);
        let f = e.shape[1];
        let hw = h * w;
        let offs = tap_offsets(k, self.dilation);
        let sg = self.spatial_weights();
        let sr2 = self.sigma_r_squared();
        for ni in 0..n {
            for y in 0..h {
                for xx in 0..w {
                    let wts: Vec<f32> = tap_sq_distances(e.data, f, (h, w), ni, (y, xx), &offs)
                        .into_iter()
                        .zip(&sg)
                        .map(|(s, g)| ((-0.5 * s) / sr2).exp() * g)
                        .collect();
                    let z = WEIGHT_SUM_EPS + wts.iter().sum::<f32>();
                    for slice in 0..c * dd {
                        let base = (ni * c * dd + slice) * hw;
                        let mut acc = 0.0f32;
                        for (ky, &oy) in offs.iter().enumerate() {
                            for (kx, &ox) in offs.iter().enumerate() {
                                if let (Some(yy), Some(xc)) = (inside(y, oy, h), inside(xx, ox, w))
                                {
                                    acc += wts[ky * k + kx] * x.data[base + yy * w + xc];
                                }
                            }
                        }
                        out[base + y * w + xx] = acc / z;
                    }
                }
            }
        }
    }
}
