//! `ConcatCostVolume`: the concatenation cost volume of PSMNet, GCNet and GANet (`spec/ops.md` §6.2).
//!
//! Inputs `Left`, `Right` [N,C,H,W]; attributes `max_disparity` D (48), `mask_left` (0).
//! Output [N,2C,D,H,W]:
//!
//! ```text
//! out[n, c,   d, y, x] = Left[n,c,y,x]       (mask_left = 1: 0 where x < d)
//! out[n, C+c, d, y, x] = Right[n,c,y,x−d]    if x ≥ d, else 0
//! ```
//!
//! Every DAF model uses `mask_left = 0` (`cost_volume_faster`: the left half is never zeroed);
//! `mask_left = 1` is the original PSMNet/GANet builder.

use crate::attrs::{AttrSource, Attrs, MAX_SIZE_ATTR};
use crate::op::check;
use crate::schema::{AttrKind, AttrSpec, InputSpec, OpSchema};
use crate::{DimLike, OpError, TensorView};

pub static SCHEMA: OpSchema = OpSchema {
    op_type: "ConcatCostVolume",
    inputs: &[
        InputSpec {
            name: "Left",
            optional: false,
            shape: "[N,C,H,W]",
        },
        InputSpec {
            name: "Right",
            optional: false,
            shape: "[N,C,H,W]",
        },
    ],
    output: "[N,2C,max_disparity,H,W]",
    attributes: &[
        AttrSpec {
            name: "max_disparity",
            kind: AttrKind::Int,
            default: Some(48.0),
            doc: "number of disparity planes D",
        },
        AttrSpec {
            name: "mask_left",
            kind: AttrKind::Int,
            default: Some(0.0),
            doc: "1: also zero the left half where x < d",
        },
    ],
    doc: "Concatenation cost volume: out[:, :C, d] = Left (zeroed for x<d only if mask_left=1), \
          out[:, C:, d, y, x] = Right[..., x-d] for x >= d, else 0.",
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConcatCostVolume {
    pub max_disparity: usize,
    pub mask_left: bool,
}

impl ConcatCostVolume {
    pub fn from_attributes(src: &dyn AttrSource) -> Result<Self, OpError> {
        let a = Attrs::new(&SCHEMA, src)?;
        Ok(ConcatCostVolume {
            max_disparity: a.int_in("max_disparity", 1, MAX_SIZE_ATTR, "")?,
            mask_left: a.int_in("mask_left", 0, 1, "")? == 1,
        })
    }

    pub fn infer_shape<D: DimLike>(&self, l: &[D], r: &[D]) -> Result<Vec<D>, OpError> {
        let op = SCHEMA.op_type;
        check::rank(op, "Left", l, &[4], "N,C,H,W")?;
        check::nonzero(op, "Left", l)?;
        check::shape(op, "Right", r, l)?;
        Ok(vec![
            l[0].clone(),
            l[1].times(2),
            D::known(self.max_disparity),
            l[2].clone(),
            l[3].clone(),
        ])
    }

    pub fn reference(&self, l: TensorView, r: TensorView, out: &mut [f32]) {
        let (n, c, h, w) = (l.shape[0], l.shape[1], l.shape[2], l.shape[3]);
        let hw = h * w;
        let dmax = self.max_disparity;
        for ni in 0..n {
            for ci in 0..c {
                let src = (ni * c + ci) * hw;
                for d in 0..dmax {
                    let lo = ((ni * 2 * c + ci) * dmax + d) * hw;
                    let ro = ((ni * 2 * c + c + ci) * dmax + d) * hw;
                    for y in 0..h {
                        for x in 0..w {
                            let shifted = x >= d;
                            if shifted || !self.mask_left {
                                out[lo + y * w + x] = l.data[src + y * w + x];
                            }
                            if shifted {
                                out[ro + y * w + x] = r.data[src + y * w + x - d];
                            }
                        }
                    }
                }
            }
        }
    }
}
