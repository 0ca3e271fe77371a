//! [`DafOp`]: one value for "a validated node of one of our seven ops", with dispatch.

use crate::attrs::{AttrSource, AttrValue};
use crate::ops::{ccv, corr1d, dfn, lga, pac, sabf, sga};
use crate::shape::fmt_shape;
use crate::{DimLike, OpError, OpSchema, Tensor, TensorView};

/// A node of one of the seven ops, with its attributes parsed and validated.
#[derive(Debug, Clone, PartialEq)]
pub enum DafOp {
    SemiGlobalAggregation(sga::SemiGlobalAggregation),
    LocalGuidedAggregation(lga::LocalGuidedAggregation),
    PixelAdaptiveConv(pac::PixelAdaptiveConv),
    DynamicLocalFilter(dfn::DynamicLocalFilter),
    SegAwareBilateralFilter(sabf::SegAwareBilateralFilter),
    Correlation1D(corr1d::Correlation1D),
    ConcatCostVolume(ccv::ConcatCostVolume),
}

impl DafOp {
    /// Parse and validate the attributes of a node of `op_type`.
    pub fn from_attributes(op_type: &str, src: &dyn AttrSource) -> Result<Self, OpError> {
        Ok(match op_type {
            "SemiGlobalAggregation" => {
                DafOp::SemiGlobalAggregation(sga::SemiGlobalAggregation::from_attributes(src)?)
            }
            "LocalGuidedAggregation" => {
                DafOp::LocalGuidedAggregation(lga::LocalGuidedAggregation::from_attributes(src)?)
            }
            "PixelAdaptiveConv" => {
                DafOp::PixelAdaptiveConv(pac::PixelAdaptiveConv::from_attributes(src)?)
            }
            "DynamicLocalFilter" => {
                DafOp::DynamicLocalFilter(dfn::DynamicLocalFilter::from_attributes(src)?)
            }
            "SegAwareBilateralFilter" => {
                DafOp::SegAwareBilateralFilter(sabf::SegAwareBilateralFilter::from_attributes(src)?)
            }
            "Correlation1D" => DafOp::Correlation1D(corr1d::Correlation1D::from_attributes(src)?),
            "ConcatCostVolume" => {
                DafOp::ConcatCostVolume(ccv::ConcatCostVolume::from_attributes(src)?)
            }
            other => return Err(OpError::UnknownOp(other.to_string())),
        })
    }

    pub fn schema(&self) -> &'static OpSchema {
        match self {
            DafOp::SemiGlobalAggregation(_) => &sga::SCHEMA,
            DafOp::LocalGuidedAggregation(_) => &lga::SCHEMA,
            DafOp::PixelAdaptiveConv(_) => &pac::SCHEMA,
            DafOp::DynamicLocalFilter(_) => &dfn::SCHEMA,
            DafOp::SegAwareBilateralFilter(_) => &sabf::SCHEMA,
            DafOp::Correlation1D(_) => &corr1d::SCHEMA,
            DafOp::ConcatCostVolume(_) => &ccv::SCHEMA,
        }
    }

    pub fn op_type(&self) -> &'static str {
        self.schema().op_type
    }

    /// Every attribute with its value, in schema order: what an exporter writes on the node
    /// (always explicitly, never relying on defaults).
    pub fn attributes(&self) -> Vec<(&'static str, AttrValue)> {
        use AttrValue::{Float, Int};
        let i = |v: usize| Int(v as i64);
        match self {
            DafOp::SemiGlobalAggregation(_) => vec![],
            DafOp::LocalGuidedAggregation(o) => {
                vec![("radius", i(o.radius)), ("iterations", i(o.iterations))]
            }
            DafOp::PixelAdaptiveConv(o) => vec![
                ("kernel_size", i(o.kernel_size)),
                ("dilation", i(o.dilation)),
                ("padding", i(o.padding)),
            ],
            DafOp::DynamicLocalFilter(o) => vec![
                ("kernel_size", i(o.kernel_size)),
                ("dilation", i(o.dilation)),
            ],
            DafOp::SegAwareBilateralFilter(o) => vec![
                ("sigma_s", Float(o.sigma_s)),
                ("sigma_r", Float(o.sigma_r)),
                ("dilation", i(o.dilation)),
            ],
            DafOp::Correlation1D(o) => vec![("max_disparity", i(o.max_disparity))],
            DafOp::ConcatCostVolume(o) => vec![
                ("max_disparity", i(o.max_disparity)),
                ("mask_left", Int(o.mask_left as i64)),
            ],
        }
    }

    /// Check the input count against the schema: `inputs[i]` is `None` for an absent optional input.
    fn check_arity<T>(&self, inputs: &[Option<T>]) -> Result<(), OpError> {
        let s = self.schema();
        let (req, all) = (s.required_inputs(), s.inputs.len());
        let expected = if req == all {
            format!("{all}")
        } else {
            format!("{req} to {all}")
        };
        if inputs.len() < req || inputs.len() > all {
            return Err(OpError::Arity {
                op: s.op_type,
                expected,
                got: inputs.len(),
            });
        }
        for (spec, inp) in s.inputs.iter().zip(inputs) {
            if inp.is_none() && !spec.optional {
                return Err(OpError::input(
                    s.op_type,
                    spec.name,
                    "is required but missing",
                ));
            }
        }
        Ok(())
    }

    /// Infer the output shape from the input shapes (schema order; `None` = absent optional input).
    /// Works with symbolic dimensions: only known dimensions are compared.
    pub fn infer_shape<D: DimLike>(&self, inputs: &[Option<&[D]>]) -> Result<Vec<D>, OpError> {
        self.check_arity(inputs)?;
        let get = |i: usize| inputs.get(i).copied().flatten();
        let req = |i: usize| get(i).expect("arity checked");
        match self {
            DafOp::SemiGlobalAggregation(op) => {
                op.infer_shape(req(0), [req(1), req(2), req(3), req(4)])
            }
            DafOp::LocalGuidedAggregation(op) => op.infer_shape(req(0), req(1)),
            DafOp::PixelAdaptiveConv(op) => op.infer_shape(req(0), req(1), req(2), get(3)),
            DafOp::DynamicLocalFilter(op) => op.infer_shape(req(0), req(1), get(2)),
            DafOp::SegAwareBilateralFilter(op) => op.infer_shape(req(0), req(1)),
            DafOp::Correlation1D(op) => op.infer_shape(req(0), req(1)),
            DafOp::ConcatCostVolume(op) => op.infer_shape(req(0), req(1)),
        }
    }

    /// Run the reference kernel. Shapes are validated first, so bad input is an error, not a panic.
    pub fn reference(&self, inputs: &[Option<TensorView>]) -> Result<Tensor, OpError> {
        let shapes: Vec<Option<&[usize]>> = inputs.iter().map(|t| t.map(|t| t.shape)).collect();
        let out_shape = self.infer_shape(&shapes)?;
        let get = |i: usize| inputs.get(i).copied().flatten();
        let req = |i: usize| get(i).expect("arity checked");
        let mut out = Tensor::zeros(&out_shape);
        match self {
            DafOp::SemiGlobalAggregation(op) => {
                op.reference(req(0), [req(1), req(2), req(3), req(4)], &mut out.data)
            }
            DafOp::LocalGuidedAggregation(op) => op.reference(req(0), req(1), &mut out.data),
            DafOp::PixelAdaptiveConv(op) => {
                op.reference(req(0), req(1), req(2), get(3), &mut out.data)
            }
            DafOp::DynamicLocalFilter(op) => op.reference(req(0), req(1), get(2), &mut out.data),
            DafOp::SegAwareBilateralFilter(op) => op.reference(req(0), req(1), &mut out.data),
            DafOp::Correlation1D(op) => op.reference(req(0), req(1), &mut out.data),
            DafOp::ConcatCostVolume(op) => op.reference(req(0), req(1), &mut out.data),
        }
        Ok(out)
    }
}

/// Shape-checking helpers shared by the op modules.
pub(crate) mod check {
    use super::*;

    /// `input` must have one of the ranks in `ranks`.
    pub(crate) fn rank<D: DimLike>(
        op: &'static str,
        input: &'static str,
        shape: &[D],
        ranks: &[usize],
        layout: &str,
    ) -> Result<(), OpError> {
        if !ranks.contains(&shape.len()) {
            let want: Vec<String> = ranks.iter().map(|r| r.to_string()).collect();
            return Err(OpError::input(
                op,
                input,
                format!(
                    "has rank {} (shape {}), expected rank {} ({layout})",
                    shape.len(),
                    fmt_shape(shape),
                    want.join(" or ")
                ),
            ));
        }
        Ok(())
    }

    /// `input` must have shape `expected` (symbolic dimensions are not compared).
    pub(crate) fn shape<D: DimLike>(
        op: &'static str,
        input: &'static str,
        actual: &[D],
        expected: &[D],
    ) -> Result<(), OpError> {
        let same = actual.len() == expected.len()
            && actual
                .iter()
                .zip(expected)
                .all(|(a, e)| crate::shape::dims_agree(a, e));
        if !same {
            return Err(OpError::input(
                op,
                input,
                format!(
                    "has shape {}, expected {}",
                    fmt_shape(actual),
                    fmt_shape(expected)
                ),
            ));
        }
        Ok(())
    }

    /// A dimension that must be known and non-zero for the op to mean anything.
    pub(crate) fn nonzero<D: DimLike>(
        op: &'static str,
        input: &'static str,
        shape: &[D],
    ) -> Result<(), OpError> {
        if shape.iter().any(|d| d.as_known() == Some(0)) {
            return Err(OpError::input(
                op,
                input,
                format!("has an empty dimension (shape {})", fmt_shape(shape)),
            ));
        }
        Ok(())
    }
}
