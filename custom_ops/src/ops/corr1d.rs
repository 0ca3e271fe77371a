//! `Correlation1D`: DispNetC's 1-D correlation, `correlation1D_map_V1` (`spec/ops.md` §6.1).
//!
//! Inputs `Left`, `Right` [N,C,H,W]; attribute `max_disparity` D (48). Output [N,D,H,W]:
//!
//! ```text
//! out[n,d,y,x] = Σ_c Left[n,c,y,x] · Right[n,c,y,x−d]   if x ≥ d,   else 0
//! ```
//!
//! A plain sum over channels (not a mean). `D > W` is allowed: the planes d ≥ W are zero.

use crate::attrs::{AttrSource, Attrs, MAX_SIZE_ATTR};
use crate::op::check;
use crate::schema::{AttrKind, AttrSpec, InputSpec, OpSchema};
use crate::{DimLike, OpError, TensorView};

pub static SCHEMA: OpSchema = OpSchema {
    op_type: "Correlation1D",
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
    output: "[N,max_disparity,H,W]",
    attributes: &[AttrSpec {
        name: "max_disparity",
        kind: AttrKind::Int,
        default: Some(48.0),
        doc: "number of disparities D (0..D-1)",
    }],
    doc: "1-D correlation: out[n,d,y,x] = sum_c L[n,c,y,x]*R[n,c,y,x-d] for x >= d, else 0.",
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Correlation1D {
    pub max_disparity: usize,
}

impl Correlation1D {
    pub fn from_attributes(src: &dyn AttrSource) -> Result<Self, OpError> {
        let a = Attrs::new(&SCHEMA, src)?;
        Ok(Correlation1D {
            max_disparity: a.int_in("max_disparity", 1, MAX_SIZE_ATTR, "")?,
        })
    }

    pub fn infer_shape<D: DimLike>(&self, l: &[D], r: &[D]) -> Result<Vec<D>, OpError> {
        let op = SCHEMA.op_type;
        check::rank(op, "Left", l, &[4], "N,C,H,W")?;
        check::nonzero(op, "Left", l)?;
        check::shape(op, "Right", r, l)?;
        Ok(vec![
            l[0].clone(),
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
            for d in 0..dmax {
                for y in 0..h {
                    for x in d..w {
                        let mut acc = 0.0f32;
                        for ci in 0..c {
                            let base = (ni * c + ci) * hw + y * w;
                            acc += l.data[base + x] * r.data[base + x - d];
                        }
                        out[(ni * dmax + d) * hw + y * w + x] = acc;
                    }
                }
            }
        }
    }
}
