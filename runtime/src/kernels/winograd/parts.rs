//! A convolution's input as one tensor or as the channel concatenation of several, read in
//! place: the convolution of `Concat(parts, axis = 1)` without the concatenated copy (GANet's
//! `Conv2x` blocks concatenate two volumes of up to 281 MB right before a convolution).

use super::checks::input_err;
use dafc_ops::OpError;

/// The parts of `X` in channel order: each `[n, channels, spatial…]` with the same n and
/// spatial size (checked by [`Parts::new`]).
#[derive(Clone, Copy)]
pub struct Parts<'a> {
    parts: &'a [(&'a [f32], usize)],
    /// elements of one channel of one batch item
    plane: usize,
}

/// The error names of the parts (the ONNX inputs of the fused op).
const NAMES: [&str; 4] = ["X0", "X1", "X2", "X3"];

impl<'a> Parts<'a> {
    /// `parts` = (data, channels) in channel order for a batch of `n` and `plane` elements per
    /// channel; their channels must add up to `cin`.
    pub(super) fn new(
        op: &'static str,
        parts: &'a [(&'a [f32], usize)],
        n: usize,
        plane: usize,
        cin: usize,
    ) -> Result<Self, OpError> {
        let name = |k: usize| {
            if parts.len() == 1 {
                "X"
            } else {
                NAMES[k.min(3)]
            }
        };
        if parts.is_empty() || parts.len() > NAMES.len() {
            return Err(input_err(
                op,
                "X",
                format!("takes 1 to {} parts, got {}", NAMES.len(), parts.len()),
            ));
        }
        for (k, &(data, c)) in parts.iter().enumerate() {
            let want = n.checked_mul(c).and_then(|v| v.checked_mul(plane));
            if want != Some(data.len()) {
                return Err(input_err(
                    op,
                    name(k),
                    format!(
                        "has {} elements, {n} × {c} channels × {plane} needs {want:?}",
                        data.len()
                    ),
                ));
            }
        }
        let total: usize = parts.iter().map(|p| p.1).sum();
        if total != cin {
            let each: Vec<usize> = parts.iter().map(|p| p.1).collect();
            return Err(input_err(
                op,
                name(0),
                format!(
                    "the parts' channels {each:?} add up to {total}, the weights have cin {cin}"
                ),
            ));
        }
        Ok(Parts { parts, plane })
    }

    /// Channel `c` (of the concatenation) of batch item `ni`.
    #[inline]
    pub(super) fn channel(&self, ni: usize, c: usize) -> &'a [f32] {
        let mut c = c;
        for &(data, ck) in self.parts {
            if c < ck {
                return &data[(ni * ck + c) * self.plane..][..self.plane];
            }
            c -= ck;
        }
        unreachable!("Parts::new checked that the channels add up to cin")
    }
}
