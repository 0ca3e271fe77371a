//! `DynamicLocalFilter`: the dynamic filter layer of DFN (`spec/ops.md` §4.3).
//!
//! Inputs `X` [N,C,H,W] or [N,C,D,H,W], `Filters` [N,k²,H,W], optional `Bias` [N,1,H,W].
//! Attributes `kernel_size` k (5, odd), `dilation` (2). Output: the shape of `X`.
//!
//! ```text
//! out[n,c,(d,)y,x] = Σ_{j=(ky,kx)} X[n,c,(d,)y+(ky−r)·dil, x+(kx−r)·dil] · Filters[n,j,y,x]  +  Bias[n,0,y,x]
//! ```
//!
//! Zero padding, no renormalisation at the borders; one filter and one bias per pixel, shared by
//! every channel and every disparity slice. (The softmax over the k² logits is done by the graph.)

use crate::attrs::{AttrSource, Attrs, MAX_SIZE_ATTR};
use crate::op::check;
use crate::schema::{AttrKind, AttrSpec, InputSpec, OpSchema};
use crate::window::{inside, tap_offsets};
use crate::{DimLike, OpError, TensorView};

pub static SCHEMA: OpSchema = OpSchema {
    op_type: "DynamicLocalFilter",
    inputs: &[
        InputSpec {
            name: "X",
            optional: false,
            shape: "[N,C,H,W] or [N,C,D,H,W]",
        },
        InputSpec {
            name: "Filters",
            optional: false,
            shape: "[N,k*k,H,W]",
        },
        InputSpec {
            name: "Bias",
            optional: true,
            shape: "[N,1,H,W]",
        },
    ],
    output: "same as X",
    attributes: &[
        AttrSpec {
            name: "kernel_size",
            kind: AttrKind::Int,
            default: Some(5.0),
            doc: "k, odd",
        },
        AttrSpec {
            name: "dilation",
            kind: AttrKind::Int,
            default: Some(2.0),
            doc: "spacing of the taps",
        },
    ],
    doc:
        "Dynamic local filter: out = sum_j X_j * Filters[j] + Bias, a per-pixel dilated k×k filter \
          with zero padding, shared by all channels and disparity slices.",
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DynamicLocalFilter {
    pub kernel_size: usize,
    pub dilation: usize,
}

impl DynamicLocalFilter {
    pub fn from_attributes(src: &dyn AttrSource) -> Result<Self, OpError> {
        let a = Attrs::new(&SCHEMA, src)?;
        let k = a.int_in("kernel_size", 1, 255, "")?;
        if k % 2 == 0 {
            // The reference runs some even sizes with a window that has no centre tap; no model
            // uses that, and version 1 does not define it.
            return Err(OpError::attr(
                SCHEMA.op_type,
                "kernel_size",
                format!("= {k} is invalid: must be odd"),
            ));
        }
        Ok(DynamicLocalFilter {
            kernel_size: k,
            dilation: a.int_in("dilation", 1, MAX_SIZE_ATTR, "")?,
        })
    }

    pub fn infer_shape<D: DimLike>(
        &self,
        x: &[D],
        filters: &[D],
        bias: Option<&[D]>,
    ) -> Result<Vec<D>, OpError> {
        let op = SCHEMA.op_type;
        check::rank(op, "X", x, &[4, 5], "N,C,H,W or N,C,D,H,W")?;
        check::nonzero(op, "X", x)?;
        let r = x.len();
        let (hh, ww) = (x[r - 2].clone(), x[r - 1].clone());
        let kk = D::known(self.kernel_size * self.kernel_size);
        check::shape(
            op,
            "Filters",
            filters,
            &[x[0].clone(), kk, hh.clone(), ww.clone()],
        )?;
        if let Some(b) = bias {
            check::shape(op, "Bias", b, &[x[0].clone(), D::known(1), hh, ww])?;
        }
        Ok(x.to_vec())
    }

    pub fn reference(
        &self,
        x: TensorView,
        filters: TensorView,
        bias: Option<TensorView>,
        out: &mut [f32],
    ) {
        let k = self.kernel_size;
        let r = x.shape.len();
        let (n, c) = (x.shape[0], x.shape[1]);
        let dd = if r == 5 { x.shape[2] } else { 1 };
        let (h, w) = (x.shape[r - 2], x.shape[r - 1]);
        let hw = h * w;
        let offs = tap_offsets(k, self.dilation);
        for ni in 0..n {
            for slice in 0..c * dd {
                let base = (ni * c * dd + slice) * hw;
                for y in 0..h {
                    for xx in 0..w {
                        let mut acc = 0.0f32;
                        for (ky, &oy) in offs.iter().enumerate() {
                            for (kx, &ox) in offs.iter().enumerate() {
                                if let (Some(yy), Some(xc)) = (inside(y, oy, h), inside(xx, ox, w))
                                {
                                    let j = ky * k + kx;
                                    acc += x.data[base + yy * w + xc]
                                        * filters.data[(ni * k * k + j) * hw + y * w + xx];
                                }
                            }
                        }
                        let b = bias.map_or(0.0, |b| b.data[ni * hw + y * w + xx]);
                        out[base + y * w + xx] = acc + b;
                    }
                }
            }
        }
    }
}
