//! Softmax over the disparity axis, and the soft-argmax regression that follows it, lowered to
//! ops both runtimes run fast.
//!
//! **Why not one `Softmax(axis=1)` node.** The networks take the softmax of a full-resolution
//! [N,D,H,W] cost volume over D, the axis of stride H·W. Measured on this machine for
//! [1,192,256,512] (2 threads, same run): a `Softmax(axis=1)` node takes 5.6–7.2 s on tract and
//! 1.9–3.1 s on onnxruntime — neither vectorises a softmax over a strided axis (tract's
//! `Softmax` was as slow on the last axis). Moving D last with one `Transpose` and writing the
//! softmax as `exp(x − max) / Σ exp(x − max)` with reductions over the contiguous last axis
//! takes 0.86 s on tract and 1.17 s on onnxruntime including the transposes back; fused with the
//! regression (Σ_d d·p_d, no transpose back) 0.52 / 0.53 s, against 4.9 / 2.2 s for
//! `Softmax` + `Mul` + `ReduceSum(axis=1)`. The arithmetic is the one `torch.softmax` does
//! (subtract the max, exponentiate, divide by the sum), so only float rounding differs.
//!
//! **Why the max is a tree of `Max` nodes.** tract runs `ReduceMax` over the transposed volume
//! through a generic per-output-element loop (the transpose is folded into the reduction's
//! input, so the rows are strided): 0.31 s of GCNet's 1.96 s. Taken before the transpose, as
//! elementwise `Max` of the two halves of the disparity axis, halved again until one plane is
//! left (⌈log₂ D⌉ levels; an odd length's halves share one element, which a max ignores), it
//! is exact — the same value — and costs tract 0.04 s; on [1,192,256,512] the whole soft-argmax
//! went 0.38 → 0.12 s inside tract's nodes, onnxruntime unchanged (0.21 s; its own `ReduceMax`
//! took 0.14 s there, the halving 0.07 s).

use super::{BuildResult, Builder};
use crate::ir::ValueId;

fn join(a: &str, b: &str) -> String {
    format!("{a}.{b}")
}

/// `perm` moving `axis` of a rank-`rank` tensor to the end, and its inverse.
fn axis_last(rank: usize, axis: usize) -> (Vec<usize>, Vec<usize>) {
    let mut to_last: Vec<usize> = (0..rank).filter(|&k| k != axis).collect();
    to_last.push(axis);
    let mut back = vec![0; rank];
    for (k, &p) in to_last.iter().enumerate() {
        back[p] = k;
    }
    (to_last, back)
}

impl Builder {
    /// `max(x)` over `axis`, kept as size 1, as a tree of elementwise `Max` (module doc);
    /// `ReduceMax` when the axis length is not known.
    fn max_by_halving(&mut self, name: &str, x: ValueId, axis: usize) -> BuildResult<ValueId> {
        let Some(mut n) = self.shape(x)[axis].known() else {
            return Ok(self.reduce_max(name, x, axis, true));
        };
        let mut cur = x;
        let mut level = 0;
        while n > 1 {
            let half = n.div_ceil(2);
            let lo = self.slice(&join(name, &format!("lo{level}")), cur, axis, 0, half)?;
            let hi = self.slice(&join(name, &format!("hi{level}")), cur, axis, n - half, n)?;
            cur = self.max(&join(name, &format!("{level}")), lo, hi)?;
            n = half;
            level += 1;
        }
        Ok(cur)
    }

    /// `x` with `axis` moved last, `e = exp(x − max(x))` and `Σ e` over that axis (kept as size
    /// 1), in that layout. The max is taken before the transpose (module doc).
    fn exp_and_sum_last(
        &mut self,
        name: &str,
        x: ValueId,
        axis: usize,
    ) -> BuildResult<(ValueId, ValueId)> {
        let rank = self.shape(x).len();
        let (to_last, _) = axis_last(rank, axis);
        let m = self.max_by_halving(&join(name, "max"), x, axis)?;
        let m = self.transpose(&join(name, "max.to_last"), m, &to_last);
        let t = self.transpose(&join(name, "to_last"), x, &to_last);
        let z = self.sub(&join(name, "shift"), t, m)?;
        let e = self.exp(&join(name, "exp"), z);
        let s = self.reduce_sum(&join(name, "sum"), e, rank - 1, true);
        Ok((e, s))
    }

    /// `torch.softmax(x, dim=axis)` (see the module doc for the lowering).
    pub fn softmax(&mut self, name: &str, x: ValueId, axis: usize) -> BuildResult<ValueId> {
        let rank = self.shape(x).len();
        if axis + 1 == rank {
            return Ok(self.softmax_node(name, x, axis));
        }
        let (_, back) = axis_last(rank, axis);
        let (e, s) = self.exp_and_sum_last(name, x, axis)?;
        let p = self.div(&join(name, "div"), e, s)?;
        Ok(self.transpose(name, p, &back))
    }

    /// `Σ_d d · softmax(cost, dim=1)_d` for `cost` [N,D,H,W] → [N,H,W]: the softmax named
    /// `softmax_name` and the regression `regression_name` of the reference, fused (module doc).
    pub fn soft_argmax(
        &mut self,
        softmax_name: &str,
        regression_name: &str,
        cost: ValueId,
    ) -> BuildResult<ValueId> {
        let d = self.shape(cost)[1].known().ok_or_else(|| {
            super::BuildError::new(regression_name, "needs a known number of disparity levels")
        })?;
        let (e, s) = self.exp_and_sum_last(softmax_name, cost, 1)?;
        let ramp = self.const_f32(
            &join(regression_name, "disparities"),
            &[d],
            (0..d).map(|i| i as f32).collect(),
        );
        let weighted = self.mul(&join(regression_name, "weighted"), e, ramp)?;
        let num = self.reduce_sum(&join(regression_name, "sum"), weighted, 3, false);
        let s = self.squeeze(&join(softmax_name, "sum.squeeze"), s, 3)?;
        self.div(regression_name, num, s)
    }
}

#[cfg(test)]
mod tests {
    use super::axis_last;

    #[test]
    fn axis_last_and_back_are_inverse() {
        let (t, b) = axis_last(4, 1);
        assert_eq!(t, vec![0, 2, 3, 1]);
        assert_eq!(b, vec![0, 3, 1, 2]);
        let (t, b) = axis_last(5, 2);
        assert_eq!(t, vec![0, 1, 3, 4, 2]);
        for k in 0..5 {
            assert_eq!(t[b[k]], k);
        }
    }
}
