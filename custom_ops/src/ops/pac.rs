//! `PixelAdaptiveConv`: pixel-adaptive convolution, `PacConv2d` as DAF builds it (`spec/ops.md` §3).
//!
//! Inputs `X` [N,Cin,H,W] or [N,Cin,D,H,W], `Guide` [N,F,H,W], `W` [Cout,Cin,k,k], optional `B`
//! [Cout]. Attributes `kernel_size` k (5, odd), `dilation` (2), `padding` (dilation·(k−1)/2; version
//! 1 supports only this "same" padding). Output [N,Cout,H,W] or [N,Cout,D,H,W]:
//!
//! ```text
//! K[n,j,y,x]   = exp(−½ Σ_f (g_j[f] − Guide[n,f,y,x])²)      g_j = Guide at tap j, 0 outside the image
//! out[n,o,y,x] = B[o] + Σ_c Σ_j W[o,c,ky,kx] · K[n,j,y,x] · X[n,c,y+(ky−r)·dil, x+(kx−r)·dil]   (X = 0 outside)
//! ```
//!
//! The Gaussian is unnormalised with a fixed bandwidth; the centre tap is exactly 1. A 5-D `X`
//! gets the same per-pixel kernel on every disparity slice.

use crate::attrs::{check_range, AttrSource, Attrs, MAX_SIZE_ATTR};
use crate::op::check;
use crate::schema::{AttrKind, AttrSpec, InputSpec, OpSchema};
use crate::window::{inside, tap_offsets, tap_sq_distances};
use crate::{DimLike, OpError, TensorView};

pub static SCHEMA: OpSchema = OpSchema {
    op_type: "PixelAdaptiveConv",
    inputs: &[
        InputSpec { name: "X", optional: false, shape: "[N,Cin,H,W] or [N,Cin,D,H,W]" },
        InputSpec { name: "Guide", optional: false, shape: "[N,F,H,W]" },
        InputSpec { name: "W", optional: false, shape: "[Cout,Cin,k,k]" },
        InputSpec { name: "B", optional: true, shape: "[Cout]" },
    ],
    output: "[N,Cout,H,W] or [N,Cout,D,H,W]",
    attributes: &[
        AttrSpec { name: "kernel_size", kind: AttrKind::Int, default: Some(5.0), doc: "k, odd" },
        AttrSpec { name: "dilation", kind: AttrKind::Int, default: Some(2.0), doc: "spacing of the taps" },
        AttrSpec { name: "padding", kind: AttrKind::Int, default: None, doc: "zero padding; must be dilation*(k-1)/2 (the default)" },
    ],
    doc: "Pixel-adaptive convolution: out = B[o] + sum_c sum_j W[o,c,j] * K_j * X_j with \
          K_j = exp(-0.5*||Guide_j - Guide_centre||^2), Guide and X zero-padded. 5-D X: same K per slice.",
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelAdaptiveConv {
    pub kernel_size: usize,
    pub dilation: usize,
    pub padding: usize,
}

impl PixelAdaptiveConv {
    pub fn from_attributes(src: &dyn AttrSource) -> Result<Self, OpError> {
        let op = SCHEMA.op_type;
        let a = Attrs::new(&SCHEMA, src)?;
        let k = a.int_in("kernel_size", 1, 255, "")?;
        if k % 2 == 0 {
            return Err(OpError::attr(op, "kernel_size", format!("= {k} is invalid: must be odd (the reference PacConv2d accepts only odd kernels)")));
        }
        let dilation = a.int_in("dilation", 1, MAX_SIZE_ATTR, "")?;
        let same = dilation * (k - 1) / 2;
        let padding = match a.int_opt("padding")? {
            None => same,
            Some(p) => check_range(op, "padding", p, 0, MAX_SIZE_ATTR, "")?,
        };
        if padding != same {
            return Err(OpError::attr(
                op,
                "padding",
                format!("= {padding} is not supported: version 1 requires 'same' padding dilation*(kernel_size-1)/2 = {same}"),
            ));
        }
        Ok(PixelAdaptiveConv {
            kernel_size: k,
            dilation,
            padding,
        })
    }

    pub fn infer_shape<D: DimLike>(
        &self,
        x: &[D],
        guide: &[D],
        w: &[D],
        b: Option<&[D]>,
    ) -> Result<Vec<D>, OpError> {
        let op = SCHEMA.op_type;
        check::rank(op, "X", x, &[4, 5], "N,Cin,H,W or N,Cin,D,H,W")?;
        check::nonzero(op, "X", x)?;
        let r = x.len();
        let (hh, ww) = (x[r - 2].clone(), x[r - 1].clone());
        check::rank(op, "Guide", guide, &[4], "N,F,H,W")?;
        check::shape(
            op,
            "Guide",
            guide,
            &[x[0].clone(), guide[1].clone(), hh, ww],
        )?;
        check::nonzero(op, "Guide", guide)?;
        check::rank(op, "W", w, &[4], "Cout,Cin,k,k")?;
        let k = D::known(self.kernel_size);
        check::shape(op, "W", w, &[w[0].clone(), x[1].clone(), k.clone(), k])?;
        if let Some(b) = b {
            check::shape(op, "B", b, &[w[0].clone()])?;
        }
        let mut out = x.to_vec();
        out[1] = w[0].clone();
        Ok(out)
    }

    pub fn reference(
        &self,
        x: TensorView,
        guide: TensorView,
        wt: TensorView,
        b: Option<TensorView>,
        out: &mut [f32],
    ) {
        let k = self.kernel_size;
        let r = x.shape.len();
        let (n, cin) = (x.shape[0], x.shape[1]);
        let dd = if r == 5 { x.shape[2] } else { 1 };
        let (h, w) = (x.shape[r - 2], x.shape[r - 1]);
        let (f, cout) = (guide.shape[1], wt.shape[0]);
        let offs = tap_offsets(k, self.dilation);
        let hw = h * w;
        for ni in 0..n {
            for y in 0..h {
                for xx in 0..w {
                    // the adaptive kernel of this pixel
                    let kern: Vec<f32> =
                        tap_sq_distances(guide.data, f, (h, w), ni, (y, xx), &offs)
                            .into_iter()
                            .map(|s| (-0.5 * s).exp())
                            .collect();
                    for di in 0..dd {
                        for o in 0..cout {
                            let mut acc = 0.0f32;
                            for c in 0..cin {
                                for (ky, &oy) in offs.iter().enumerate() {
                                    for (kx, &ox) in offs.iter().enumerate() {
                                        if let (Some(yy), Some(xc)) =
                                            (inside(y, oy, h), inside(xx, ox, w))
                                        {
                                            let xv = x.data
                                                [((ni * cin + c) * dd + di) * hw + yy * w + xc];
                                            acc += wt.data[((o * cin + c) * k + ky) * k + kx]
                                                * kern[ky * k + kx]
                                                * xv;
                                        }
                                    }
                                }
                            }
                            let bias = b.map_or(0.0, |b| b.data[o]);
                            out[((ni * cout + o) * dd + di) * hw + y * w + xx] = bias + acc;
                        }
                    }
                }
            }
        }
    }
}
