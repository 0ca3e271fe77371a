//! GANet-deep's `CostAggregation` (7 SGA blocks) and its eval head `DispAgg`
//! (`GANet_deep_syncbn_v2.py:248-413`, ops.md §2.5, §7.2). The BN is the vacancy
//! SynchronizedBatchNorm: standard BN in eval (Q14).

use crate::builder::blocks::disparity_regression;
use crate::builder::blocks::{basic_convs, conv2x, sga_block, Conv2xKind, SgaGuidance};
use crate::builder::{join, BnSpec, BuildError, BuildResult, Builder, ConvSpec};
use crate::ir::{Dim, ValueId};
use dafc_ops::{AttrMap, DafOp};

/// Registration order of `CostAggregation`'s children (`GANet_deep_syncbn_v2.py:326-359`).
const CHILDREN: [&str; 20] = [
    "conv_start",
    "conv1a",
    "conv2a",
    "deconv1a",
    "deconv2a",
    "conv1b",
    "conv2b",
    "deconv1b",
    "deconv2b",
    "deconv0b",
    "sga1",
    "sga2",
    "sga3",
    "sga11",
    "sga12",
    "sga13",
    "sga14",
    "disp0",
    "disp1",
    "disp2",
];

/// `CostAggregation.forward` in eval (`GANet_deep_syncbn_v2.py:362-413`): cost volume
/// [N,64,D3,H/3,W/3] → disparity [N,H,W] via `disp2`. `lg1`, `lg2` are the full-resolution
/// LGA guidance [N,75,H,W].
pub fn cost_aggregation(
    b: &mut Builder,
    prefix: &str,
    cv: ValueId,
    g: &SgaGuidance,
    lg: [ValueId; 2],
    max_disp: usize,
) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let bn = BnSpec::default();
    let (sg3, sg13, sg14) = match (g.sg3, g.sg13, g.sg14) {
        (Some(a), Some(c), Some(d)) => (a, c, d),
        _ => {
            return Err(BuildError::new(
                prefix,
                "GANet-deep needs all seven SGA guidance heads",
            ))
        }
    };
    let up = Conv2xKind::UpGanet;
    let down = Conv2xKind::Down;
    let mark = b.param_mark();
    let x = basic_convs(
        b,
        prefix,
        cv,
        &[("conv_start", ConvSpec::new(3, 64, 32, 3, 1, 1), false)],
        bn,
    )?;
    let rem0 = sga_block(b, &p("sga1"), x, g.sg1, bn)?;
    // disp0 (training head on rem0) is skipped in eval
    let x = basic_convs(
        b,
        prefix,
        rem0,
        &[("conv1a", ConvSpec::new(3, 32, 48, 3, 2, 1), true)],
        bn,
    )?;
    let rem1 = sga_block(b, &p("sga11"), x, g.sg11, bn)?;
    let rem2 = basic_convs(
        b,
        prefix,
        rem1,
        &[("conv2a", ConvSpec::new(3, 48, 64, 3, 2, 1), true)],
        bn,
    )?;
    let x = conv2x(b, &p("deconv2a"), rem2, rem1, 64, 48, up, 3, bn, true)?;
    let rem1 = sga_block(b, &p("sga12"), x, g.sg12, bn)?;
    let x = conv2x(b, &p("deconv1a"), rem1, rem0, 48, 32, up, 3, bn, false)?;
    let rem0 = sga_block(b, &p("sga2"), x, g.sg2, bn)?;
    // disp1 (training head on rem0) is skipped in eval
    let x = conv2x(b, &p("conv1b"), rem0, rem1, 32, 48, down, 3, bn, true)?;
    let rem1 = sga_block(b, &p("sga13"), x, sg13, bn)?;
    let x = conv2x(b, &p("conv2b"), rem1, rem2, 48, 64, down, 3, bn, true)?;
    let x = conv2x(b, &p("deconv2b"), x, rem1, 64, 48, up, 3, bn, true)?;
    let x = sga_block(b, &p("sga14"), x, sg14, bn)?;
    let x = conv2x(b, &p("deconv1b"), x, rem0, 48, 32, up, 3, bn, false)?;
    let x = sga_block(b, &p("sga3"), x, sg3, bn)?;
    let disp = disp_agg(b, &p("disp2"), x, lg, max_disp)?;
    // never called in forward: deconv0b = Conv2x(8, 8, deconv, 3-D); the training heads disp0, disp1
    b.unused_conv(&p("deconv0b.conv1.conv"), &[8, 8, 3, 4, 4], None);
    b.unused_batch_norm(&p("deconv0b.conv1.bn"), 8);
    b.unused_conv(&p("deconv0b.conv2.conv"), &[8, 16, 3, 3, 3], None);
    b.unused_batch_norm(&p("deconv0b.conv2.bn"), 8);
    b.unused_conv(&p("disp0.conv32x1"), &[1, 32, 3, 3, 3], None);
    b.unused_conv(&p("disp1.conv32x1"), &[1, 32, 3, 3, 3], None);
    b.reorder_params(mark, prefix, &CHILDREN)?;
    Ok(disp)
}

/// `DispAgg.forward` (`GANet_deep_syncbn_v2.py:266-281`, ops.md §2.5, Q6, Q20).
fn disp_agg(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    lg: [ValueId; 2],
    max_disp: usize,
) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let v = b.conv(&p("conv32x1"), x, &ConvSpec::new(3, 32, 1, 3, 1, 1))?;
    let s = b.shape(x).to_vec();
    // size [maxdisp+1, 3·(H/3), 3·(W/3)], trilinear, align_corners=False
    let v = b.resize_linear(
        &p("upsample"),
        v,
        &[Dim::Known(max_disp + 1), s[3].mul(3), s[4].mul(3)],
        false,
    )?;
    let v = b.squeeze(&p("squeeze"), v, 1)?;
    let v = lga2(b, &p("lga1"), v, lg[0])?;
    let v = b.neg(&p("softmin.neg"), v);
    let v = b.softmax(&p("softmin"), v, 1)?;
    let v = lga2(b, &p("lga2"), v, lg[1])?;
    let v = b.l1_normalize(&p("normalize"), v, 1)?;
    disparity_regression(b, prefix, v)
}

/// `DispAgg.lga`: L1-normalise the 75 filter taps, then LGA2 (same filters twice).
fn lga2(b: &mut Builder, name: &str, x: ValueId, g: ValueId) -> BuildResult<ValueId> {
    let g = b.l1_normalize(&join(name, "normalize"), g, 1)?;
    let op = DafOp::from_attributes(
        "LocalGuidedAggregation",
        &AttrMap::new().int("radius", 2).int("iterations", 2),
    )
    .map_err(|e| BuildError::new(name, e.to_string()))?;
    b.daf(name, &op, &[Some(x), Some(g)])
}
