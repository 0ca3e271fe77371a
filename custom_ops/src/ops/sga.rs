//! `SemiGlobalAggregation`: GANet's learned semi-global aggregation (`spec/ops.md` §1).
//!
//! Inputs `X` [N,C,D,H,W] and four weight tensors `G_down`, `G_up`, `G_right`, `G_left`, each
//! [N,C,5,H,W] and already L1-normalised over axis 2 by the graph. No attributes.
//! Output [N,C,D,H,W].
//!
//! For one direction, one (n, c), with `q` the previous pixel of `p` along the scan:
//!
//! ```text
//! first pixel of a line:  A[d,p] = C[d,p]·w0 + C[d,p]·w1 + C[d,p]·w2 + C[d,p]·w3 + C[d,p]·w4
//! otherwise:              M      = max_i A[i,q]
//!                         A[d,p] = C[d,p]·w0 + A[d,q]·w1 + A[d−1,q]·w2 + A[d+1,q]·w3 + M·w4
//!                         where A[−1,q] and A[D,q] are replaced by the current input C[d,p]
//! ```
//!
//! summed in exactly that order (w0 … w4, separate multiply and add, as the CUDA kernel without
//! FMA contraction). The sum starts from the first product, not from `0 +` it: the two differ only
//! in the sign of a zero result, and the reference fixtures carry `−0.0` where all five products
//! are `−0.0` (the CUDA source's `temp = 0; temp += …` would give `+0.0`; the fixtures are the
//! truth we match). The four directions (down: rows top→bottom, up: bottom→top, right: columns
//! left→right, left: right→left) are combined by `out = down; out = where(out < a, a, out)` for
//! `a` = up, right, left in that order.

use crate::attrs::{AttrSource, Attrs};
use crate::op::check;
use crate::schema::{InputSpec, OpSchema};
use crate::{DimLike, OpError, TensorView};

pub static SCHEMA: OpSchema = OpSchema {
    op_type: "SemiGlobalAggregation",
    inputs: &[
        InputSpec { name: "X", optional: false, shape: "[N,C,D,H,W]" },
        InputSpec { name: "G_down", optional: false, shape: "[N,C,5,H,W]" },
        InputSpec { name: "G_up", optional: false, shape: "[N,C,5,H,W]" },
        InputSpec { name: "G_right", optional: false, shape: "[N,C,5,H,W]" },
        InputSpec { name: "G_left", optional: false, shape: "[N,C,5,H,W]" },
    ],
    output: "[N,C,D,H,W]",
    attributes: &[],
    doc: "Semi-global guided aggregation over 4 scan directions (down, up, right, left), \
          combined by element-wise max. Per direction: A[d,p] = C[d,p]*w0 + A[d,q]*w1 + A[d-1,q]*w2 \
          + A[d+1,q]*w3 + max_i A[i,q]*w4 with q the previous pixel on the scan line, the d-1/d+1 \
          terms falling back to C[d,p] at the disparity ends, and A = C*(w0+..+w4) on the first pixel \
          of every line. Weights are per (n, c, pixel), shared over D, L1-normalised by the graph.",
};

/// The number of weights per direction; the CUDA kernel always reads exactly five.
pub const TAPS: usize = 5;

/// The four scan directions, in the order of the op's inputs and of the max-combine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// rows top to bottom; previous pixel (y−1, x)
    Down,
    /// rows bottom to top; previous pixel (y+1, x)
    Up,
    /// columns left to right; previous pixel (y, x−1)
    Right,
    /// columns right to left; previous pixel (y, x+1)
    Left,
}

pub const DIRECTIONS: [Direction; 4] = [
    Direction::Down,
    Direction::Up,
    Direction::Right,
    Direction::Left,
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SemiGlobalAggregation;

impl SemiGlobalAggregation {
    pub fn from_attributes(src: &dyn AttrSource) -> Result<Self, OpError> {
        Attrs::new(&SCHEMA, src)?;
        Ok(SemiGlobalAggregation)
    }

    pub fn infer_shape<D: DimLike>(&self, x: &[D], g: [&[D]; 4]) -> Result<Vec<D>, OpError> {
        let op = SCHEMA.op_type;
        check::rank(op, "X", x, &[5], "N,C,D,H,W")?;
        check::nonzero(op, "X", x)?;
        let expected = [
            x[0].clone(),
            x[1].clone(),
            D::known(TAPS),
            x[3].clone(),
            x[4].clone(),
        ];
        for (spec, gi) in SCHEMA.inputs[1..].iter().zip(g) {
            check::shape(op, spec.name, gi, &expected)?;
        }
        Ok(x.to_vec())
    }

    /// Reference kernel. `out` has the shape of `X`.
    pub fn reference(&self, x: TensorView, g: [TensorView; 4], out: &mut [f32]) {
        let (n, c, d, h, w) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3], x.shape[4]);
        let vol = d * h * w;
        let plane = TAPS * h * w;
        for nc in 0..n * c {
            let xs = &x.data[nc * vol..(nc + 1) * vol];
            let o = &mut out[nc * vol..(nc + 1) * vol];
            for (k, dir) in DIRECTIONS.into_iter().enumerate() {
                let ws = &g[k].data[nc * plane..(nc + 1) * plane];
                let a = aggregate_direction(xs, ws, d, h, w, dir);
                if k == 0 {
                    o.copy_from_slice(&a);
                } else {
                    for (oi, ai) in o.iter_mut().zip(&a) {
                        // strict `<`, NaN-sticky in `out`, as the CUDA `Max` kernel
                        if *oi < *ai {
                            *oi = *ai;
                        }
                    }
                }
            }
        }
    }
}

/// One direction for one (n, c) slice: `x` is [D,H,W], `wt` is [5,H,W]; returns A [D,H,W].
pub fn aggregate_direction(
    x: &[f32],
    wt: &[f32],
    d: usize,
    h: usize,
    w: usize,
    dir: Direction,
) -> Vec<f32> {
    let hw = h * w;
    let mut a = vec![0.0f32; d * hw];
    // Visit pixels so that the previous pixel of each is visited before it.
    let order: Vec<(usize, usize)> = match dir {
        Direction::Down => (0..h).flat_map(|y| (0..w).map(move |x| (y, x))).collect(),
        Direction::Up => (0..h)
            .rev()
            .flat_map(|y| (0..w).map(move |x| (y, x)))
            .collect(),
        Direction::Right => (0..w).flat_map(|x| (0..h).map(move |y| (y, x))).collect(),
        Direction::Left => (0..w)
            .rev()
            .flat_map(|x| (0..h).map(move |y| (y, x)))
            .collect(),
    };
    for (y, xx) in order {
        let p = y * w + xx;
        let q = match dir {
            Direction::Down => (y > 0).then(|| p - w),
            Direction::Up => (y + 1 < h).then(|| p + w),
            Direction::Right => (xx > 0).then(|| p - 1),
            Direction::Left => (xx + 1 < w).then(|| p + 1),
        };
        let wv: [f32; TAPS] = std::array::from_fn(|j| wt[j * hw + p]);
        match q {
            None => {
                for di in 0..d {
                    let c = x[di * hw + p];
                    let mut t = c * wv[0];
                    for wj in &wv[1..] {
                        t += c * wj;
                    }
                    a[di * hw + p] = t;
                }
            }
            Some(q) => {
                // argmax with first-index tie-break; a NaN candidate never replaces
                let mut k = 0;
                for i in 1..d {
                    if a[k * hw + q] < a[i * hw + q] {
                        k = i;
                    }
                }
                let m = a[k * hw + q];
                for di in 0..d {
                    let c = x[di * hw + p];
                    let t1 = a[di * hw + q];
                    let t2 = if di >= 1 { a[(di - 1) * hw + q] } else { c };
                    let t3 = if di + 1 < d { a[(di + 1) * hw + q] } else { c };
                    let mut t = c * wv[0];
                    t += t1 * wv[1];
                    t += t2 * wv[2];
                    t += t3 * wv[3];
                    t += m * wv[4];
                    a[di * hw + p] = t;
                }
            }
        }
    }
    a
}
