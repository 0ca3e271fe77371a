//! `LocalGuidedAggregation`: GANet's local guided aggregation, LGA / LGA2 (`spec/ops.md` §2).
//!
//! Inputs `X` [N,D,H,W] and `F` [N,3·(2r+1)²,H,W] (already L1-normalised over axis 1 by the
//! graph). Attributes `radius` r (default 2) and `iterations` (default 1; GANet's LGA2 is 2).
//! Output [N,D,H,W]. One iteration:
//!
//! ```text
//! out[n,d,y,x] = Σ_{od∈−1..1} Σ_{dy∈−r..r} Σ_{dx∈−r..r}  v · F[n, (od+1)(2r+1)² + (dy+r)(2r+1) + (dx+r), y, x]
//! v = X[n, d+od, y+dy, x+dx]  if all three indices are inside the volume,
//!     X[n, d, y, x]           otherwise (the CENTRE value, not zero, not the edge)
//! ```
//!
//! summed sequentially in that loop order. Each further iteration applies the same filters to
//! the previous iteration's output.

use crate::attrs::{AttrSource, Attrs};
use crate::op::check;
use crate::schema::{AttrKind, AttrSpec, InputSpec, OpSchema};
use crate::{DimLike, OpError, TensorView};

pub static SCHEMA: OpSchema = OpSchema {
    op_type: "LocalGuidedAggregation",
    inputs: &[
        InputSpec { name: "X", optional: false, shape: "[N,D,H,W]" },
        InputSpec { name: "F", optional: false, shape: "[N,3*(2*radius+1)^2,H,W]" },
    ],
    output: "[N,D,H,W]",
    attributes: &[
        AttrSpec { name: "radius", kind: AttrKind::Int, default: Some(2.0), doc: "window radius r: a (2r+1)×(2r+1) spatial window, 3 disparity taps" },
        AttrSpec { name: "iterations", kind: AttrKind::Int, default: Some(1.0), doc: "how many times the same filters are applied (LGA = 1, LGA2 = 2)" },
    ],
    doc: "Local guided aggregation: a per-pixel 3×(2r+1)×(2r+1) filter over (disparity, row, col), \
          shared over D; out-of-range taps read the centre value X[n,d,y,x]. Applied `iterations` times.",
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LocalGuidedAggregation {
    pub radius: usize,
    pub iterations: usize,
}

impl LocalGuidedAggregation {
    pub fn from_attributes(src: &dyn AttrSource) -> Result<Self, OpError> {
        let a = Attrs::new(&SCHEMA, src)?;
        Ok(LocalGuidedAggregation {
            radius: a.int_in("radius", 0, 64, "")?,
            iterations: a.int_in("iterations", 1, 16, "")?,
        })
    }

    /// Taps per pixel: 3 disparity offsets × (2r+1)².
    pub fn taps(&self) -> usize {
        let s = 2 * self.radius + 1;
        3 * s * s
    }

    pub fn infer_shape<D: DimLike>(&self, x: &[D], f: &[D]) -> Result<Vec<D>, OpError> {
        let op = SCHEMA.op_type;
        check::rank(op, "X", x, &[4], "N,D,H,W")?;
        check::nonzero(op, "X", x)?;
        check::shape(
            op,
            "F",
            f,
            &[
                x[0].clone(),
                D::known(self.taps()),
                x[2].clone(),
                x[3].clone(),
            ],
        )?;
        Ok(x.to_vec())
    }

    pub fn reference(&self, x: TensorView, f: TensorView, out: &mut [f32]) {
        let (n, d, h, w) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3]);
        let mut cur = x.data.to_vec();
        for _ in 0..self.iterations {
            for ni in 0..n {
                let vol = &cur[ni * d * h * w..(ni + 1) * d * h * w];
                let filt = &f.data[ni * self.taps() * h * w..(ni + 1) * self.taps() * h * w];
                let o = &mut out[ni * d * h * w..(ni + 1) * d * h * w];
                self.one_pass(vol, filt, d, h, w, o);
            }
            cur.copy_from_slice(out);
        }
    }

    fn one_pass(&self, x: &[f32], f: &[f32], d: usize, h: usize, w: usize, out: &mut [f32]) {
        let r = self.radius as isize;
        let s = 2 * self.radius + 1;
        let hw = h * w;
        for di in 0..d {
            for y in 0..h {
                for xx in 0..w {
                    let centre = x[di * hw + y * w + xx];
                    let mut acc = 0.0f32;
                    for od in -1isize..=1 {
                        for dy in -r..=r {
                            for dx in -r..=r {
                                let j = ((od + 1) as usize * s + (dy + r) as usize) * s
                                    + (dx + r) as usize;
                                let (dd, yy, xc) =
                                    (di as isize + od, y as isize + dy, xx as isize + dx);
                                let v = if dd >= 0
                                    && (dd as usize) < d
                                    && yy >= 0
                                    && (yy as usize) < h
                                    && xc >= 0
                                    && (xc as usize) < w
                                {
                                    x[dd as usize * hw + yy as usize * w + xc as usize]
                                } else {
                                    centre
                                };
                                acc += v * f[j * hw + y * w + xx];
                            }
                        }
                    }
                    out[di * hw + y * w + xx] = acc;
                }
            }
        }
    }
}
