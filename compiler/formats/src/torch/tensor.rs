//! Turn a [`TensorRef`] (storage + offset + size + stride) into an [`Entry`] with its own
//! C-ordered values. Contiguous tensors (what checkpoints nearly always hold) are one slice;
//! other strided views are gathered element by element.

use super::pickle::TensorRef;
use crate::dtype::decode_le;
use crate::state_dict::Entry;
use crate::FormatError;

/// How many bytes of output a checkpoint may still produce. Tensors may share a storage (tied
/// weights, views of one buffer), so the output may exceed the file, but not without bound:
/// reusing one memoized tensor under many names must not turn a small file into gigabytes.
#[derive(Debug, Clone)]
pub struct OutputBudget {
    left: usize,
}

impl OutputBudget {
    /// Output may be this many times the file's size (plus 1 MiB of slack for tiny files).
    pub const FACTOR: usize = 8;

    pub fn for_file(len: usize) -> Self {
        OutputBudget {
            left: len.saturating_mul(Self::FACTOR).saturating_add(1 << 20),
        }
    }

    /// Take `n` bytes, or fail with a message about `what`.
    pub fn charge(&mut self, n: usize, what: &str) -> Result<(), String> {
        match self.left.checked_sub(n) {
            Some(left) => {
                self.left = left;
                Ok(())
            }
            None => Err(format!(
                "{what}: the tensors would need more than {}x the file's size (storages shared too often?)",
                Self::FACTOR
            )),
        }
    }
}

/// Build tensor `name` from the raw bytes of its storage. Every index is checked against the
/// storage first, a view larger than its storage (an `expand`ed tensor) is refused, and the
/// output is charged to `budget` before it is allocated.
pub fn materialize(
    name: &str,
    t: &TensorRef,
    storage: &[u8],
    budget: &mut OutputBudget,
    context: &str,
) -> Result<Entry, FormatError> {
    let bad = |what: String| FormatError::invalid(context, format!("tensor '{name}': {what}"));
    let dtype = t.storage.dtype;
    let es = dtype.size();
    if !storage.len().is_multiple_of(es) {
        return Err(bad(format!(
            "storage '{}' has {} bytes, not a whole number of {dtype} elements",
            t.storage.key,
            storage.len()
        )));
    }
    // A legacy view selects part of the storage.
    let (base, avail) = match t.storage.view {
        None => (0usize, storage.len() / es),
        Some((off, len)) => {
            let end = off.checked_add(len).filter(|&e| e <= storage.len() / es);
            if end.is_none() {
                return Err(bad(format!(
                    "storage view {off}+{len} goes past the {} elements of storage '{}'",
                    storage.len() / es,
                    t.storage.key
                )));
            }
            (off, len)
        }
    };
    let overflow = || bad(format!("size {:?} overflows", t.size));
    let numel = t
        .size
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .ok_or_else(overflow)?;
    let shape = t.size.clone();
    if numel == 0 {
        return Ok(Entry {
            dtype,
            shape,
            data: decode_le(dtype, &[], context)?,
        });
    }
    // The last element the view touches; it must lie inside the storage.
    let mut last = t.offset;
    for (&d, &s) in t.size.iter().zip(&t.stride) {
        last = (d - 1)
            .checked_mul(s)
            .and_then(|x| x.checked_add(last))
            .ok_or_else(overflow)?;
    }
    if last >= avail {
        return Err(bad(format!(
            "storage shorter than tensor: size {:?} stride {:?} at offset {} needs {} elements, storage '{}' has {avail}",
            t.size,
            t.stride,
            t.offset,
            last as u128 + 1,
            t.storage.key
        )));
    }
    if numel > avail {
        return Err(bad(format!(
            "{numel} elements in a view of {avail} (overlapping strides, e.g. an expanded tensor) are not supported"
        )));
    }
    budget
        .charge(numel * es, &format!("tensor '{name}'"))
        .map_err(&bad)?;
    let elems = &storage[base * es..(base + avail) * es];
    let bytes = if is_contiguous(&t.size, &t.stride) {
        elems[t.offset * es..(t.offset + numel) * es].to_vec()
    } else {
        gather(elems, es, t.offset, &t.size, &t.stride, numel)
    };
    Ok(Entry {
        dtype,
        shape,
        data: decode_le(dtype, &bytes, context)?,
    })
}

/// C order: the stride of each dim is the product of the later sizes (dims of size 1 may
/// have any stride).
fn is_contiguous(size: &[usize], stride: &[usize]) -> bool {
    let mut expect = 1usize;
    for (&d, &s) in size.iter().zip(stride).rev() {
        if d != 1 && s != expect {
            return false;
        }
        expect = expect.saturating_mul(d);
    }
    true
}

/// Copy the elements of a strided view in C order. The caller checked that every index is
/// inside `elems`.
fn gather(
    elems: &[u8],
    es: usize,
    offset: usize,
    size: &[usize],
    stride: &[usize],
    numel: usize,
) -> Vec<u8> {
    let mut out = Vec::with_capacity(numel * es);
    let mut idx = vec![0usize; size.len()];
    for _ in 0..numel {
        let at: usize = offset + idx.iter().zip(stride).map(|(i, s)| i * s).sum::<usize>();
        out.extend_from_slice(&elems[at * es..(at + 1) * es]);
        // advance the multi-index, last dim fastest
        for k in (0..size.len()).rev() {
            idx[k] += 1;
            if idx[k] < size[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dtype::{Dtype, TensorData};
    use crate::torch::pickle::StorageRef;

    fn t(offset: usize, size: &[usize], stride: &[usize]) -> TensorRef {
        TensorRef {
            storage: StorageRef {
                key: "0".into(),
                dtype: Dtype::F32,
                view: None,
            },
            offset,
            size: size.to_vec(),
            stride: stride.to_vec(),
        }
    }

    fn storage(n: usize) -> Vec<u8> {
        (0..n).flat_map(|i| (i as f32).to_le_bytes()).collect()
    }

    #[test]
    fn contiguous_and_strided_views() {
        let s = storage(6);
        let e = materialize(
            "w",
            &t(1, &[2, 2], &[2, 1]),
            &s,
            &mut OutputBudget::for_file(0),
            "c",
        )
        .unwrap();
        assert_eq!(e.data, TensorData::F32(vec![1.0, 2.0, 3.0, 4.0]));
        // the transpose of a 2x3 matrix
        let e = materialize(
            "w",
            &t(0, &[3, 2], &[1, 3]),
            &s,
            &mut OutputBudget::for_file(0),
            "c",
        )
        .unwrap();
        assert_eq!(e.data, TensorData::F32(vec![0.0, 3.0, 1.0, 4.0, 2.0, 5.0]));
        assert_eq!(e.shape, vec![3, 2]);
        let e = materialize(
            "n",
            &t(5, &[], &[]),
            &s,
            &mut OutputBudget::for_file(0),
            "c",
        )
        .unwrap();
        assert_eq!(e.data, TensorData::F32(vec![5.0]));
        let e = materialize(
            "z",
            &t(99, &[0, 3], &[3, 1]),
            &s,
            &mut OutputBudget::for_file(0),
            "c",
        )
        .unwrap();
        assert!(e.data.is_empty());
    }

    #[test]
    fn refuses_views_outside_their_storage() {
        let s = storage(6);
        let e = materialize(
            "conv.weight",
            &t(0, &[7], &[1]),
            &s,
            &mut OutputBudget::for_file(0),
            "c.pt",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("'conv.weight'") && e.contains("storage shorter than tensor"),
            "{e}"
        );
        let e = materialize(
            "b",
            &t(0, &[1000], &[0]),
            &s,
            &mut OutputBudget::for_file(0),
            "c",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("overlapping"), "{e}");
        let e = materialize(
            "b",
            &t(0, &[usize::MAX, 2], &[2, 1]),
            &s,
            &mut OutputBudget::for_file(0),
            "c",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("overflows"), "{e}");
    }
}
