//! The argument checks shared by the 2-D and 3-D kernels: errors name the op and the input.

use dafc_ops::OpError;

pub(super) fn input_err(op: &'static str, input: &'static str, problem: String) -> OpError {
    OpError::Input { op, input, problem }
}

fn count(v: Option<usize>) -> String {
    v.map_or("more than usize::MAX".to_string(), |v| v.to_string())
}

/// Weights `[cout, cin, 3, …]` with `taps` = 3^rank elements per filter, and a bias of `cout`.
pub(super) fn weights(
    op: &'static str,
    weights: &[f32],
    cout: usize,
    cin: usize,
    taps: usize,
    bias: Option<&[f32]>,
) -> Result<(), OpError> {
    if cin == 0 || cout == 0 {
        return Err(input_err(
            op,
            "W",
            format!("needs cout ≥ 1 and cin ≥ 1, got cout {cout}, cin {cin}"),
        ));
    }
    let want = cout.checked_mul(cin).and_then(|v| v.checked_mul(taps));
    if want != Some(weights.len()) {
        let kernel = if taps == 27 { "3, 3, 3" } else { "3, 3" };
        return Err(input_err(
            op,
            "W",
            format!(
                "has {} elements, [cout {cout}, cin {cin}, {kernel}] needs {}",
                weights.len(),
                count(want)
            ),
        ));
    }
    if let Some(b) = bias {
        if b.len() != cout {
            return Err(input_err(
                op,
                "B",
                format!("has {} elements, cout is {cout}", b.len()),
            ));
        }
    }
    Ok(())
}

/// `x_shape` `[n, c, spatial…]` against the weights' `cin`, `x` and the output buffer's length
/// (`[n, cout, spatial…]`).
pub(super) fn run_args(
    op: &'static str,
    x_shape: &[usize],
    cin: usize,
    cout: usize,
    xlen: usize,
    olen: usize,
) -> Result<(), OpError> {
    let (n, c) = (x_shape[0], x_shape[1]);
    if c != cin {
        return Err(input_err(
            op,
            "X",
            format!("shape {x_shape:?} has {c} channels, the weights have cin {cin}"),
        ));
    }
    let spatial = x_shape[2..]
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d));
    let want_x = spatial.and_then(|s| s.checked_mul(n)?.checked_mul(c));
    if want_x != Some(xlen) {
        return Err(input_err(
            op,
            "X",
            format!("has {xlen} elements, its shape {x_shape:?} says otherwise"),
        ));
    }
    let want_o = spatial.and_then(|s| s.checked_mul(n)?.checked_mul(cout));
    if want_o != Some(olen) {
        let mut o = x_shape.to_vec();
        o[1] = cout;
        return Err(input_err(
            op,
            "(output)",
            format!("buffer has {olen} elements, {o:?} needs {}", count(want_o)),
        ));
    }
    Ok(())
}
