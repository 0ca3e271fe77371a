//! Named tolerances (reference/README.md §6) and the comparison that reports the worst element.

/// How close a result must be to the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// Bit-exact: pure data movement (ConcatCostVolume).
    Exact,
    /// `abs <= 1e-5 · max(1, max|ref|)`: float32 kernels with their own summation order.
    Op,
}

impl Tolerance {
    /// The tolerance §6 recommends for `op_type`.
    pub fn for_op(op_type: &str) -> Tolerance {
        if op_type == "ConcatCostVolume" {
            Tolerance::Exact
        } else {
            Tolerance::Op
        }
    }

    /// The largest allowed absolute difference given `max|ref|`.
    pub fn bound(self, max_abs_ref: f32) -> f32 {
        match self {
            Tolerance::Exact => 0.0,
            Tolerance::Op => 1e-5 * max_abs_ref.max(1.0),
        }
    }
}

/// `max |a - b|`, with NaN counted as infinitely wrong.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            if x.is_nan() || y.is_nan() {
                if x.is_nan() && y.is_nan() {
                    0.0
                } else {
                    f32::INFINITY
                }
            } else {
                (x - y).abs()
            }
        })
        .fold(0.0, f32::max)
}

/// Compare `got` with `want`; `Err` names the case, the worst index and both values.
pub fn check_close(
    what: &str,
    got_shape: &[usize],
    got: &[f32],
    want_shape: &[usize],
    want: &[f32],
    tol: Tolerance,
) -> Result<f32, String> {
    if got_shape != want_shape {
        return Err(format!(
            "{what}: shape {got_shape:?}, expected {want_shape:?}"
        ));
    }
    let max_ref = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let bound = tol.bound(max_ref);
    let mut worst = (0usize, 0.0f32);
    for (i, (x, y)) in got.iter().zip(want).enumerate() {
        let d = max_abs_diff(&[*x], &[*y]);
        if d > worst.1 {
            worst = (i, d);
        }
    }
    // Exact means equal values (|diff| = 0; +0 and -0 are equal, as in numpy).
    if worst.1 > bound {
        return Err(format!(
            "{what}: max |diff| = {:e} at flat index {} (got {}, expected {}), allowed {:e} ({tol:?})",
            worst.1, worst.0, got[worst.0], want[worst.0], bound
        ));
    }
    Ok(worst.1)
}
