//! Synthetic inputs for `bench` and `check` when the user gives none: every graph input at its
//! declared fixed shape, filled from a seeded xorshift generator (uniform in [−1, 1)), so runs
//! are repeatable and every runtime sees the same numbers.

use anyhow::{bail, Result};
use dafc_ops::{Dim, DimLike};
use dafc_runtime::{NamedTensor, Session};

/// One tensor per input of `s`; a symbolic or missing shape is an error naming the input,
/// with `remedy` saying what the user can do instead.
pub fn fixed_shape_inputs(s: &Session, remedy: &str) -> Result<Vec<NamedTensor>> {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut inputs = Vec::new();
    for i in s.inputs() {
        let Some(shape) = &i.shape else {
            bail!("input {} has no declared shape: {remedy}", i.name)
        };
        let dims: Option<Vec<usize>> = shape.iter().map(Dim::as_known).collect();
        let Some(dims) = dims else {
            bail!("input {} has a symbolic shape {shape:?}: {remedy}", i.name)
        };
        let data = (0..dims.iter().product::<usize>())
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect();
        inputs.push((i.name.clone(), dims, data));
    }
    Ok(inputs)
}
