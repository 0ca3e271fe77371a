//! The ops of [`super::RUNTIME_DOMAIN`], independent of any runtime: attributes, output shape,
//! evaluation through [`crate::kernels`]. The tract and onnxruntime adapters wrap this.

use super::{
    CONCAT_WINOGRAD_CONV2D, CONCAT_WINOGRAD_CONV3D, CONV_TRANSPOSE3D, WINOGRAD_CONV2D,
    WINOGRAD_CONV3D,
};
use crate::kernels::deconv::{Axis, ConvTranspose3d};
use crate::kernels::winograd::{WinogradConv2d, WinogradConv3d};
use crate::kernels::Threads;
use dafc_ops::OpError;

/// Where a node's attributes come from (an ONNX node, onnxruntime's kernel info).
pub trait AttrLookup {
    fn int(&self, name: &str) -> Option<i64>;
    fn ints(&self, name: &str) -> Option<Vec<i64>>;
}

/// One parsed node of the runtime domain.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum RuntimeOp {
    /// `concat`: the convolution of the channel concatenation of its first two inputs
    /// ([`CONCAT_WINOGRAD_CONV3D`]), read in place
    WinogradConv3d {
        relu: bool,
        concat: bool,
    },
    WinogradConv2d {
        relu: bool,
        concat: bool,
    },
    ConvTranspose3d {
        strides: [usize; 3],
        /// begin z, y, x then end z, y, x (ONNX order)
        pads: [usize; 6],
        output_padding: [usize; 3],
        relu: bool,
    },
}

/// The op types of the domain.
pub const OP_TYPES: [&str; 5] = [
    WINOGRAD_CONV3D,
    WINOGRAD_CONV2D,
    CONCAT_WINOGRAD_CONV3D,
    CONCAT_WINOGRAD_CONV2D,
    CONV_TRANSPOSE3D,
];

/// The names of the data inputs of a one-input and of a concatenating op (errors, adapters).
const ONE_INPUT: [&str; 1] = ["X"];
const TWO_INPUTS: [&str; 2] = ["X0", "X1"];

fn non_negative<const N: usize>(
    op: &str,
    name: &str,
    v: Option<Vec<i64>>,
    default: [usize; N],
    min: usize,
) -> Result<[usize; N], String> {
    let Some(v) = v else {
        return Ok(default);
    };
    let ok = v.len() == N && v.iter().all(|&x| x >= min as i64);
    if !ok {
        return Err(format!(
            "{op}: attribute {name} must be {N} integers ≥ {min}, found {v:?}"
        ));
    }
    let mut a = [0; N];
    for (d, s) in a.iter_mut().zip(v) {
        *d = s as usize;
    }
    Ok(a)
}

impl RuntimeOp {
    pub fn parse(op_type: &str, attrs: &dyn AttrLookup) -> Result<RuntimeOp, String> {
        let relu = match attrs.int("relu") {
            None | Some(0) => false,
            Some(1) => true,
            Some(v) => {
                return Err(format!(
                    "{op_type}: attribute relu must be 0 or 1, found {v}"
                ))
            }
        };
        match op_type {
            WINOGRAD_CONV3D => Ok(RuntimeOp::WinogradConv3d {
                relu,
                concat: false,
            }),
            WINOGRAD_CONV2D => Ok(RuntimeOp::WinogradConv2d {
                relu,
                concat: false,
            }),
            CONCAT_WINOGRAD_CONV3D => Ok(RuntimeOp::WinogradConv3d { relu, concat: true }),
            CONCAT_WINOGRAD_CONV2D => Ok(RuntimeOp::WinogradConv2d { relu, concat: true }),
            CONV_TRANSPOSE3D => {
                let op = CONV_TRANSPOSE3D;
                let strides = non_negative(op, "strides", attrs.ints("strides"), [1; 3], 1)?;
                let pads = non_negative(op, "pads", attrs.ints("pads"), [0; 6], 0)?;
                let output_padding = non_negative(
                    op,
                    "output_padding",
                    attrs.ints("output_padding"),
                    [0; 3],
                    0,
                )?;
                if output_padding.iter().zip(&strides).any(|(p, s)| p >= s) {
                    return Err(format!(
                        "{op}: attribute output_padding {output_padding:?} must be below strides {strides:?}"
                    ));
                }
                Ok(RuntimeOp::ConvTranspose3d {
                    strides,
                    pads,
                    output_padding,
                    relu,
                })
            }
            other => Err(format!(
                "unknown op type '{other}' in domain {} (known: {})",
                super::RUNTIME_DOMAIN,
                OP_TYPES.join(", ")
            )),
        }
    }

    pub fn op_type(&self) -> &'static str {
        match self {
            RuntimeOp::WinogradConv3d { concat: false, .. } => WINOGRAD_CONV3D,
            RuntimeOp::WinogradConv2d { concat: false, .. } => WINOGRAD_CONV2D,
            RuntimeOp::WinogradConv3d { concat: true, .. } => CONCAT_WINOGRAD_CONV3D,
            RuntimeOp::WinogradConv2d { concat: true, .. } => CONCAT_WINOGRAD_CONV2D,
            RuntimeOp::ConvTranspose3d { .. } => CONV_TRANSPOSE3D,
        }
    }

    /// The names of the data inputs, which come before `W` and the optional `B`.
    pub fn data_inputs(&self) -> &'static [&'static str] {
        match self {
            RuntimeOp::WinogradConv3d { concat: true, .. }
            | RuntimeOp::WinogradConv2d { concat: true, .. } => &TWO_INPUTS,
            _ => &ONE_INPUT,
        }
    }

    /// The rank of `X`, `W` and the output: 4 for the 2-D op, 5 otherwise.
    pub fn rank(&self) -> usize {
        match self {
            RuntimeOp::WinogradConv2d { .. } => 4,
            _ => 5,
        }
    }

    pub fn relu(&self) -> bool {
        match self {
            RuntimeOp::WinogradConv3d { relu, .. }
            | RuntimeOp::WinogradConv2d { relu, .. }
            | RuntimeOp::ConvTranspose3d { relu, .. } => *relu,
        }
    }

    /// The geometry of a transposed convolution with kernel `k` (None for the Winograd op).
    pub fn axes(&self, k: &[usize]) -> Option<[Axis; 3]> {
        let RuntimeOp::ConvTranspose3d {
            strides,
            pads,
            output_padding,
            ..
        } = self
        else {
            return None;
        };
        Some(std::array::from_fn(|i| Axis {
            kernel: k[i],
            stride: strides[i],
            pad_begin: pads[i],
            pad_end: pads[3 + i],
            output_padding: output_padding[i],
        }))
    }

    /// The weight's required shape, as text for errors.
    fn weight_rule(&self, cin: usize) -> String {
        match self {
            RuntimeOp::WinogradConv3d { .. } => format!("[cout, {cin}, 3, 3, 3]"),
            RuntimeOp::WinogradConv2d { .. } => format!("[cout, {cin}, 3, 3]"),
            RuntimeOp::ConvTranspose3d { .. } => format!("[{cin}, cout, kd, kh, kw]"),
        }
    }

    /// Check the data inputs ([`Self::data_inputs`]) and `W` and give the output shape (of
    /// [`Self::rank`]).
    pub fn output_shape(&self, xs: &[&[usize]], w: &[usize]) -> Result<Vec<usize>, OpError> {
        let op = self.op_type();
        let input = |input: &'static str, problem: String| OpError::Input { op, input, problem };
        let rank = self.rank();
        let names = self.data_inputs();
        if xs.len() != names.len() {
            return Err(input(
                names[0],
                format!("takes {} data inputs, got {}", names.len(), xs.len()),
            ));
        }
        for (x, name) in xs.iter().zip(names) {
            if x.len() != rank {
                return Err(input(name, format!("must have rank {rank}, found {x:?}")));
            }
        }
        // a concatenation along the channels: every other axis agrees
        let x0 = xs[0];
        for (x, name) in xs.iter().zip(names).skip(1) {
            if x[0] != x0[0] || x[2..] != x0[2..] {
                return Err(input(
                    name,
                    format!(
                        "shape {x:?} must match {} {x0:?} on every axis but the channels",
                        names[0]
                    ),
                ));
            }
        }
        let mut x = x0.to_vec();
        x[1] = xs.iter().map(|x| x[1]).sum();
        let x = &x[..];
        let bad_w = || {
            input(
                "W",
                format!("must be {}, found {w:?}", self.weight_rule(x[1])),
            )
        };
        if w.len() != rank {
            return Err(bad_w());
        }
        match self {
            RuntimeOp::WinogradConv3d { .. } | RuntimeOp::WinogradConv2d { .. } => {
                if w[1] != x[1] || w[2..].iter().any(|&k| k != 3) {
                    return Err(bad_w());
                }
                let mut o = x.to_vec();
                o[1] = w[0];
                Ok(o)
            }
            RuntimeOp::ConvTranspose3d { .. } => {
                if w[0] != x[1] {
                    return Err(bad_w());
                }
                let axes = self.axes(&w[2..]).expect("a transposed convolution");
                let [d, h, o_w] = crate::kernels::deconv::output_spatial(&axes, &x[2..])?;
                Ok(vec![x[0], w[1], d, h, o_w])
            }
        }
    }

    /// Evaluate into `out` (of [`Self::output_shape`]'s size); `xs` are the data inputs
    /// (shape, data).
    pub fn run(
        &self,
        xs: &[(&[usize], &[f32])],
        w: (&[usize], &[f32]),
        bias: Option<&[f32]>,
        out: &mut [f32],
        threads: Threads,
    ) -> Result<(), OpError> {
        let shapes: Vec<&[usize]> = xs.iter().map(|x| x.0).collect();
        self.output_shape(&shapes, w.0)?;
        // the shape of the (concatenated) input
        let mut x_shape = xs[0].0.to_vec();
        x_shape[1] = xs.iter().map(|x| x.0[1]).sum();
        let parts: Vec<(&[f32], usize)> = xs.iter().map(|x| (x.1, x.0[1])).collect();
        match self {
            RuntimeOp::WinogradConv2d { relu, .. } => {
                let s: [usize; 4] = x_shape.try_into().expect("checked by output_shape");
                // As for the 3-D op: the weight transform is a tiny share of the work.
                WinogradConv2d::new(w.1, w.0[0], w.0[1], bias, *relu)?
                    .run_parts(s, &parts, out, threads)
            }
            RuntimeOp::WinogradConv3d { relu, .. } => {
                let s: [usize; 5] = x_shape.try_into().expect("checked by output_shape");
                // The weight transform is ~0.1% of a convolution's work: done per run, so the
                // op stays a pure function of its inputs.
                WinogradConv3d::new(w.1, w.0[0], w.0[1], bias, *relu)?
                    .run_parts(s, &parts, out, threads)
            }
            RuntimeOp::ConvTranspose3d { relu, .. } => {
                let s: [usize; 5] = x_shape.try_into().expect("checked by output_shape");
                let axes = self.axes(&w.0[2..]).expect("a transposed convolution");
                ConvTranspose3d::new(w.1, w.0[0], w.0[1], axes, bias, *relu)?
                    .run(s, xs[0].1, out, threads)
            }
        }
    }
}
