//! Parameter-free ops, each with its output shape: activations, arithmetic, concat, slicing,
//! reshaping, resizing, pooling, softmax, reductions, and our custom ops.

use super::layers::fmt;
use super::{BuildError, BuildResult, Builder};
use crate::ir::{Attr, Dim, ValueId};
use dafc_ops::{AttrValue, DafOp, DOMAIN};

fn a(name: &str, v: Attr) -> (String, Attr) {
    (name.to_string(), v)
}

fn ints(v: &[i64]) -> Attr {
    Attr::Ints(v.to_vec())
}

/// NumPy broadcasting of two shapes (known dims must agree or be 1).
fn broadcast(name: &str, x: &[Dim], y: &[Dim]) -> BuildResult<Vec<Dim>> {
    let r = x.len().max(y.len());
    let pad = |s: &[Dim]| -> Vec<Dim> {
        std::iter::repeat_n(Dim::Known(1), r - s.len())
            .chain(s.iter().copied())
            .collect()
    };
    let (x, y) = (pad(x), pad(y));
    x.iter()
        .zip(&y)
        .map(|(&p, &q)| match (p, q) {
            (Dim::Known(1), o) | (o, Dim::Known(1)) => Ok(o),
            (p, q) if p == q => Ok(p),
            _ => Err(BuildError::new(
                name,
                format!("cannot broadcast {} with {}", fmt(&x), fmt(&y)),
            )),
        })
        .collect()
}

impl Builder {
    fn unary(&mut self, name: &str, op: &str, x: ValueId, attrs: Vec<(String, Attr)>) -> ValueId {
        let s = self.shape(x).to_vec();
        self.op(name, op, &[x], attrs, s)
    }

    pub fn relu(&mut self, name: &str, x: ValueId) -> ValueId {
        self.unary(name, "Relu", x, vec![])
    }

    pub fn leaky_relu(&mut self, name: &str, x: ValueId, alpha: f32) -> ValueId {
        self.unary(name, "LeakyRelu", x, vec![a("alpha", Attr::Float(alpha))])
    }

    pub fn neg(&mut self, name: &str, x: ValueId) -> ValueId {
        self.unary(name, "Neg", x, vec![])
    }

    pub fn abs(&mut self, name: &str, x: ValueId) -> ValueId {
        self.unary(name, "Abs", x, vec![])
    }

    fn binary(&mut self, name: &str, op: &str, x: ValueId, y: ValueId) -> BuildResult<ValueId> {
        let s = broadcast(name, self.shape(x), self.shape(y))?;
        Ok(self.op(name, op, &[x, y], vec![], s))
    }

    pub fn add(&mut self, name: &str, x: ValueId, y: ValueId) -> BuildResult<ValueId> {
        self.binary(name, "Add", x, y)
    }

    pub fn mul(&mut self, name: &str, x: ValueId, y: ValueId) -> BuildResult<ValueId> {
        self.binary(name, "Mul", x, y)
    }

    pub fn div(&mut self, name: &str, x: ValueId, y: ValueId) -> BuildResult<ValueId> {
        self.binary(name, "Div", x, y)
    }

    pub fn max(&mut self, name: &str, x: ValueId, y: ValueId) -> BuildResult<ValueId> {
        self.binary(name, "Max", x, y)
    }

    /// A scalar f32 constant (shape `[]`... stored as `[1]` for broadcasting).
    pub fn scalar(&mut self, name: &str, v: f32) -> ValueId {
        self.const_f32(name, &[1], vec![v])
    }

    pub fn concat(&mut self, name: &str, xs: &[ValueId], axis: usize) -> BuildResult<ValueId> {
        let first = self.shape(xs[0]).to_vec();
        let mut total = Dim::Known(0);
        for &x in xs {
            let s = self.shape(x);
            let same_rest = s.len() == first.len()
                && s.iter()
                    .zip(&first)
                    .enumerate()
                    .all(|(i, (p, q))| i == axis || p == q);
            if !same_rest {
                return Err(BuildError::new(
                    name,
                    format!(
                        "cannot concatenate {} with {} on axis {axis}",
                        fmt(&first),
                        fmt(s)
                    ),
                ));
            }
            total = match (total, s[axis]) {
                (Dim::Known(p), Dim::Known(q)) => Dim::Known(p + q),
                (Dim::Known(0), d) => d,
                (t, d) if t == d => t.mul(2),
                _ => {
                    return Err(BuildError::new(
                        name,
                        format!("cannot add symbolic sizes on axis {axis}"),
                    ))
                }
            };
        }
        let mut out = first;
        out[axis] = total;
        let ins: Vec<ValueId> = xs.to_vec();
        Ok(self.op(
            name,
            "Concat",
            &ins,
            vec![a("axis", Attr::Int(axis as i64))],
            out,
        ))
    }

    /// `x[..., start:end, ...]` on `axis` (known bounds).
    pub fn slice(
        &mut self,
        name: &str,
        x: ValueId,
        axis: usize,
        start: usize,
        end: usize,
    ) -> BuildResult<ValueId> {
        let mut s = self.shape(x).to_vec();
        if let Some(n) = s[axis].known() {
            if end > n || start >= end {
                return Err(BuildError::new(
                    name,
                    format!(
                        "slice {start}..{end} out of range for axis {axis} of {}",
                        fmt(&s)
                    ),
                ));
            }
        }
        s[axis] = Dim::Known(end - start);
        let st = self.const_i64(&format!("{name}.starts"), vec![start as i64]);
        let en = self.const_i64(&format!("{name}.ends"), vec![end as i64]);
        let ax = self.const_i64(&format!("{name}.axes"), vec![axis as i64]);
        Ok(self.op(name, "Slice", &[x, st, en, ax], vec![], s))
    }

    pub fn reshape(&mut self, name: &str, x: ValueId, shape: Vec<Dim>) -> BuildResult<ValueId> {
        let t = self.shape_tensor(name, &shape)?;
        Ok(self.op(name, "Reshape", &[x, t], vec![], shape))
    }

    pub fn squeeze(&mut self, name: &str, x: ValueId, axis: usize) -> BuildResult<ValueId> {
        let mut s = self.shape(x).to_vec();
        if s.get(axis) != Some(&Dim::Known(1)) {
            return Err(BuildError::new(
                name,
                format!("cannot squeeze axis {axis} of {}", fmt(&s)),
            ));
        }
        s.remove(axis);
        let ax = self.const_i64(&format!("{name}.axes"), vec![axis as i64]);
        Ok(self.op(name, "Squeeze", &[x, ax], vec![], s))
    }

    pub fn unsqueeze(&mut self, name: &str, x: ValueId, axis: usize) -> ValueId {
        let mut s = self.shape(x).to_vec();
        s.insert(axis, Dim::Known(1));
        let ax = self.const_i64(&format!("{name}.axes"), vec![axis as i64]);
        self.op(name, "Unsqueeze", &[x, ax], vec![], s)
    }

    /// Bi/trilinear resize of the trailing spatial axes to `sizes`, PyTorch `F.interpolate`
    /// semantics (`align_corners` ↔ `align_corners` / `pytorch_half_pixel`, ops.md §0.2).
    ///
    /// Written as two `Resize` nodes when the last axis and another one both change: the last
    /// axis first (at the input's size of the others), then the rest. Linear resizing is
    /// separable and ONNX defines its coordinates per axis, so this is the same interpolation;
    /// but tract resamples one axis at a time in axis order, vectorised over the axes after it,
    /// so the last axis, resampled last and at the full output size, ran one scalar per output
    /// element: GCNet's cost upsampling to [192,256,512] took 0.37 s of its 1.96 s, 0.22 s
    /// after the split (one node per axis, innermost first, was slower: 0.25 s).
    pub fn resize_linear(
        &mut self,
        name: &str,
        x: ValueId,
        sizes: &[Dim],
        align_corners: bool,
    ) -> BuildResult<ValueId> {
        let s = self.shape(x).to_vec();
        let mut out = s[..2].to_vec();
        out.extend_from_slice(sizes);
        if out.len() != s.len() {
            return Err(BuildError::new(
                name,
                format!("resize of {} to {} spatial sizes", fmt(&s), sizes.len()),
            ));
        }
        let last = s.len() - 1;
        let others_change = (2..last).any(|k| s[k] != out[k]);
        if s[last] != out[last] && others_change {
            let mut first = s;
            first[last] = out[last];
            let x = self.resize_node(&format!("{name}.last_axis"), x, first, align_corners)?;
            return self.resize_node(name, x, out, align_corners);
        }
        self.resize_node(name, x, out, align_corners)
    }

    /// One linear `Resize` node of `x` to `out` (all axes).
    fn resize_node(
        &mut self,
        name: &str,
        x: ValueId,
        out: Vec<Dim>,
        align_corners: bool,
    ) -> BuildResult<ValueId> {
        let t = self.shape_tensor(name, &out)?;
        let mode = if align_corners {
            "align_corners"
        } else {
            "pytorch_half_pixel"
        };
        let ins = [Some(x), None, None, Some(t)];
        Ok(self.node(
            name,
            "Resize",
            "",
            &ins,
            vec![
                a("mode", Attr::String("linear".into())),
                a("coordinate_transformation_mode", Attr::String(mode.into())),
            ],
            vec![(crate::ir::DType::F32, out)],
        )[0])
    }

    fn pool(
        &mut self,
        name: &str,
        op: &str,
        x: ValueId,
        k: usize,
        s: usize,
        p: usize,
    ) -> BuildResult<ValueId> {
        let shape = self.shape(x).to_vec();
        let nd = shape.len() - 2;
        let mut out = shape[..2].to_vec();
        for d in &shape[2..] {
            out.push(d.window_out(k, s, 2 * p, 1).ok_or_else(|| {
                BuildError::new(name, format!("pool does not fit {}", fmt(&shape)))
            })?);
        }
        let mut attrs = vec![
            a("kernel_shape", ints(&vec![k as i64; nd])),
            a("strides", ints(&vec![s as i64; nd])),
            a("pads", ints(&vec![p as i64; 2 * nd])),
        ];
        if op == "AveragePool" {
            // nn.AvgPool2d default count_include_pad=True
            attrs.push(a("count_include_pad", Attr::Int(1)));
        }
        Ok(self.op(name, op, &[x], attrs, out))
    }

    /// `nn.MaxPool{2,3}d(k, s, p)`: padding is −inf, as ONNX MaxPool pads.
    pub fn max_pool(
        &mut self,
        name: &str,
        x: ValueId,
        k: usize,
        s: usize,
        p: usize,
    ) -> BuildResult<ValueId> {
        self.pool(name, "MaxPool", x, k, s, p)
    }

    pub fn avg_pool(
        &mut self,
        name: &str,
        x: ValueId,
        k: usize,
        s: usize,
        p: usize,
    ) -> BuildResult<ValueId> {
        self.pool(name, "AveragePool", x, k, s, p)
    }

    /// A `Softmax` node; see [`Builder::softmax`] for the lowering the networks use.
    pub(super) fn softmax_node(&mut self, name: &str, x: ValueId, axis: usize) -> ValueId {
        self.unary(name, "Softmax", x, vec![a("axis", Attr::Int(axis as i64))])
    }

    pub fn exp(&mut self, name: &str, x: ValueId) -> ValueId {
        self.unary(name, "Exp", x, vec![])
    }

    pub fn sub(&mut self, name: &str, x: ValueId, y: ValueId) -> BuildResult<ValueId> {
        self.binary(name, "Sub", x, y)
    }

    /// `Transpose` with `perm` (output axis k is input axis `perm[k]`).
    pub fn transpose(&mut self, name: &str, x: ValueId, perm: &[usize]) -> ValueId {
        let s = self.shape(x);
        let out: Vec<Dim> = perm.iter().map(|&k| s[k]).collect();
        let perm: Vec<i64> = perm.iter().map(|&k| k as i64).collect();
        self.op(name, "Transpose", &[x], vec![a("perm", ints(&perm))], out)
    }

    fn reduce(&mut self, name: &str, op: &str, x: ValueId, axis: usize, keepdims: bool) -> ValueId {
        let mut s = self.shape(x).to_vec();
        if keepdims {
            s[axis] = Dim::Known(1);
        } else {
            s.remove(axis);
        }
        let keep = a("keepdims", Attr::Int(keepdims as i64));
        // At opset 17 only ReduceSum takes its axes as an input (since 13); the other reductions
        // still take an `axes` attribute (they move to an input at opset 18).
        if op == "ReduceSum" {
            let ax = self.const_i64(&format!("{name}.axes"), vec![axis as i64]);
            self.op(name, op, &[x, ax], vec![keep], s)
        } else {
            self.op(
                name,
                op,
                &[x],
                vec![keep, a("axes", ints(&[axis as i64]))],
                s,
            )
        }
    }

    pub fn reduce_sum(&mut self, name: &str, x: ValueId, axis: usize, keepdims: bool) -> ValueId {
        self.reduce(name, "ReduceSum", x, axis, keepdims)
    }

    pub fn reduce_max(&mut self, name: &str, x: ValueId, axis: usize, keepdims: bool) -> ValueId {
        self.reduce(name, "ReduceMax", x, axis, keepdims)
    }

    pub fn reduce_l1(&mut self, name: &str, x: ValueId, axis: usize, keepdims: bool) -> ValueId {
        self.reduce(name, "ReduceL1", x, axis, keepdims)
    }

    /// `F.normalize(x, p=1, dim=axis)`: `x / max(Σ|x|, 1e-12)` (clamp, not add; ops.md §0.4).
    pub fn l1_normalize(&mut self, name: &str, x: ValueId, axis: usize) -> BuildResult<ValueId> {
        let n = self.reduce_l1(&format!("{name}.l1"), x, axis, true);
        let eps = self.scalar(&format!("{name}.eps"), 1e-12);
        let n = self.max(&format!("{name}.clamp"), n, eps)?;
        self.div(name, x, n)
    }

    /// A node of one of our ops, attributes written explicitly.
    pub fn daf(
        &mut self,
        name: &str,
        op: &DafOp,
        inputs: &[Option<ValueId>],
    ) -> BuildResult<ValueId> {
        let shapes: Vec<Option<Vec<Dim>>> = inputs
            .iter()
            .map(|i| i.map(|v| self.shape(v).to_vec()))
            .collect();
        let refs: Vec<Option<&[Dim]>> = shapes.iter().map(|s| s.as_deref()).collect();
        let out = op
            .infer_shape(&refs)
            .map_err(|e| BuildError::new(name, e.to_string()))?;
        let attrs = op
            .attributes()
            .into_iter()
            .map(|(n, v)| {
                let v = match v {
                    AttrValue::Int(i) => Attr::Int(i),
                    AttrValue::Float(f) => Attr::Float(f),
                    AttrValue::Other(t) => unreachable!("our ops have no {t} attributes"),
                };
                (n.to_string(), v)
            })
            .collect();
        // trailing absent optional inputs are dropped, as ONNX writers do
        let mut ins = inputs.to_vec();
        while ins.last() == Some(&None) {
            ins.pop();
        }
        Ok(self.node(
            name,
            op.op_type(),
            DOMAIN,
            &ins,
            attrs,
            vec![(crate::ir::DType::F32, out)],
        )[0])
    }
}
