//! Parameterised layers: convolutions (2-D/3-D, plain and transposed) and eval BatchNorm.

use super::{join, BuildError, BuildResult, Builder};
use crate::ir::{Attr, BnFormula, Dim, ParamRole, ValueId};

/// A convolution as `nn.Conv{2,3}d` / `nn.ConvTranspose{2,3}d` take it. Sizes are per spatial
/// axis (D,H,W or H,W); use [`ConvSpec::new`] for a cubic/square kernel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConvSpec {
    pub cin: usize,
    pub cout: usize,
    pub kernel: Vec<usize>,
    pub stride: Vec<usize>,
    pub pad: Vec<usize>,
    pub dilation: Vec<usize>,
    pub output_padding: Vec<usize>,
    pub bias: bool,
}

impl ConvSpec {
    /// `dims`-D conv (2 or 3), kernel k, stride s, padding p, dilation 1, no bias.
    pub fn new(dims: usize, cin: usize, cout: usize, k: usize, s: usize, p: usize) -> Self {
        ConvSpec {
            cin,
            cout,
            kernel: vec![k; dims],
            stride: vec![s; dims],
            pad: vec![p; dims],
            dilation: vec![1; dims],
            output_padding: vec![0; dims],
            bias: false,
        }
    }
    pub fn bias(mut self, b: bool) -> Self {
        self.bias = b;
        self
    }
    pub fn dilation(mut self, d: usize) -> Self {
        self.dilation = vec![d; self.kernel.len()];
        self
    }
    pub fn output_padding(mut self, op: usize) -> Self {
        self.output_padding = vec![op; self.kernel.len()];
        self
    }
    /// Per-axis kernel (GANet's (3,4,4) transposed 3-D conv).
    pub fn kernel_per_axis(mut self, k: &[usize]) -> Self {
        self.kernel = k.to_vec();
        self
    }

    fn onnx_attrs(&self, transposed: bool) -> Vec<(String, Attr)> {
        let ints = |v: &[usize]| Attr::Ints(v.iter().map(|&x| x as i64).collect());
        let pads: Vec<usize> = self.pad.iter().chain(self.pad.iter()).copied().collect();
        let mut a = vec![
            ("kernel_shape".to_string(), ints(&self.kernel)),
            ("strides".to_string(), ints(&self.stride)),
            ("pads".to_string(), ints(&pads)),
            ("dilations".to_string(), ints(&self.dilation)),
            ("group".to_string(), Attr::Int(1)),
        ];
        if transposed && self.output_padding.iter().any(|&p| p != 0) {
            a.push(("output_padding".to_string(), ints(&self.output_padding)));
        }
        a
    }
}

/// Options of an eval BatchNorm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BnSpec {
    pub formula: BnFormula,
    /// The reference's eps (1e-5 in every one of these networks).
    pub eps: f32,
}

impl Default for BnSpec {
    fn default() -> Self {
        BnSpec {
            formula: BnFormula::Standard,
            eps: 1e-5,
        }
    }
}

impl BnSpec {
    /// The GANet-lib SyncBatchNorm of the DAF-SGA blocks (Q14).
    pub fn ganet_sync() -> Self {
        BnSpec {
            formula: BnFormula::GanetSync,
            ..Self::default()
        }
    }
}

impl Builder {
    fn check_channels(
        &self,
        name: &str,
        x: ValueId,
        cin: usize,
        rank: usize,
    ) -> BuildResult<Vec<Dim>> {
        let shape = self.shape(x).to_vec();
        if shape.len() != rank {
            return Err(BuildError::new(
                name,
                format!("expects a rank-{rank} input, got shape {}", fmt(&shape)),
            ));
        }
        if shape[1].known() != Some(cin) {
            return Err(BuildError::new(
                name,
                format!("expects {cin} input channels, got shape {}", fmt(&shape)),
            ));
        }
        Ok(shape)
    }

    /// `nn.Conv{2,3}d` named `name` (declares `name.weight` and, with bias, `name.bias`).
    pub fn conv(&mut self, name: &str, x: ValueId, spec: &ConvSpec) -> BuildResult<ValueId> {
        let nd = spec.kernel.len();
        let shape = self.check_channels(name, x, spec.cin, nd + 2)?;
        let mut out = vec![shape[0], Dim::Known(spec.cout)];
        for i in 0..nd {
            out.push(
                shape[2 + i]
                    .window_out(
                        spec.kernel[i],
                        spec.stride[i],
                        2 * spec.pad[i],
                        spec.dilation[i],
                    )
                    .ok_or_else(|| {
                        BuildError::new(
                            name,
                            format!(
                                "input size {} does not fit kernel {} stride {} padding {}",
                                shape[2 + i],
                                spec.kernel[i],
                                spec.stride[i],
                                spec.pad[i]
                            ),
                        )
                    })?,
            );
        }
        Ok(self.conv_node(name, x, spec, false, out))
    }

    /// `nn.ConvTranspose{2,3}d` named `name` (weight `[cin, cout, k...]`).
    pub fn conv_transpose(
        &mut self,
        name: &str,
        x: ValueId,
        spec: &ConvSpec,
    ) -> BuildResult<ValueId> {
        let nd = spec.kernel.len();
        let shape = self.check_channels(name, x, spec.cin, nd + 2)?;
        let mut out = vec![shape[0], Dim::Known(spec.cout)];
        for i in 0..nd {
            out.push(
                shape[2 + i]
                    .transposed_out(
                        spec.kernel[i],
                        spec.stride[i],
                        2 * spec.pad[i],
                        spec.dilation[i],
                        spec.output_padding[i],
                    )
                    .ok_or_else(|| {
                        BuildError::new(
                            name,
                            format!(
                                "input size {} does not fit transposed kernel {} stride {}",
                                shape[2 + i],
                                spec.kernel[i],
                                spec.stride[i]
                            ),
                        )
                    })?,
            );
        }
        Ok(self.conv_node(name, x, spec, true, out))
    }

    /// Declare the weight (`[cout, cin, k...]`, transposed `[cin, cout, k...]`) and the optional
    /// bias of a convolution, and append its node with output shape `out`.
    fn conv_node(
        &mut self,
        name: &str,
        x: ValueId,
        spec: &ConvSpec,
        transposed: bool,
        out: Vec<Dim>,
    ) -> ValueId {
        let mut wshape = if transposed {
            vec![spec.cin, spec.cout]
        } else {
            vec![spec.cout, spec.cin]
        };
        wshape.extend(&spec.kernel);
        let w = self.param(&join(name, "weight"), &wshape, ParamRole::Weight);
        let mut ins = vec![x, w];
        if spec.bias {
            ins.push(self.param(&join(name, "bias"), &[spec.cout], ParamRole::Bias));
        }
        let op = if transposed { "ConvTranspose" } else { "Conv" };
        self.op(name, op, &ins, spec.onnx_attrs(transposed), out)
    }

    /// Eval `nn.BatchNorm{2,3}d` named `name`, declaring its five state_dict entries.
    pub fn batch_norm(&mut self, name: &str, x: ValueId, spec: BnSpec) -> BuildResult<ValueId> {
        let shape = self.shape(x).to_vec();
        let c = shape
            .get(1)
            .and_then(|d| d.known())
            .ok_or_else(|| BuildError::new(name, "needs a known channel count"))?;
        let first = self.param_len();
        let w = self.param(&join(name, "weight"), &[c], ParamRole::BnWeight);
        let b = self.param(&join(name, "bias"), &[c], ParamRole::BnBias);
        let m = self.param(&join(name, "running_mean"), &[c], ParamRole::BnMean);
        let v = self.param(&join(name, "running_var"), &[c], ParamRole::BnVar);
        self.unused_param(&join(name, "num_batches_tracked"), &[], ParamRole::BnCount);
        self.set_bn_formula(first, spec.formula);
        Ok(self.op(
            name,
            "BatchNormalization",
            &[x, w, b, m, v],
            vec![("epsilon".into(), Attr::Float(spec.eps))],
            shape,
        ))
    }

    /// Declare a whole BatchNorm whose output the eval graph never reads.
    pub fn unused_batch_norm(&mut self, name: &str, c: usize) {
        for (n, role) in [
            ("weight", ParamRole::BnWeight),
            ("bias", ParamRole::BnBias),
            ("running_mean", ParamRole::BnMean),
            ("running_var", ParamRole::BnVar),
        ] {
            self.unused_param(&join(name, n), &[c], role);
        }
        self.unused_param(&join(name, "num_batches_tracked"), &[], ParamRole::BnCount);
    }

    /// Declare a conv (or transposed conv) whose output the eval graph never reads;
    /// `bias` is the bias length, if it has one.
    pub fn unused_conv(&mut self, name: &str, wshape: &[usize], bias: Option<usize>) {
        self.unused_param(&join(name, "weight"), wshape, ParamRole::Weight);
        if let Some(c) = bias {
            self.unused_param(&join(name, "bias"), &[c], ParamRole::Bias);
        }
    }
}

pub(crate) fn fmt(shape: &[Dim]) -> String {
    dafc_ops::shape::fmt_shape(shape)
}
