//! Reusable blocks of several networks, named as the reference modules name their children.
//!
//! GANet-family blocks (used by GANet-deep and by the DAF-SGA block, `sga_11.py`):
//! `BasicConv`, `Conv2x`, `SGABlock`, the double-hourglass `Feature` trunk and the SGA-weight
//! heads of `Guidance`.

use super::{join, BnSpec, BuildResult, Builder, ConvSpec};
use crate::ir::{Dim, ValueId};
use dafc_ops::{AttrMap, DafOp};

/// GANet `BasicConv` (`sga_11.py:27-52`, `GANet_deep_syncbn_v2.py:25-50`): `prefix.conv`
/// (no bias, plain or transposed) → `prefix.bn` → ReLU if `relu`.
pub fn basic_conv(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    spec: &ConvSpec,
    deconv: bool,
    bn: BnSpec,
    relu: bool,
) -> BuildResult<ValueId> {
    let name = join(prefix, "conv");
    let y = if deconv {
        b.conv_transpose(&name, x, spec)?
    } else {
        b.conv(&name, x, spec)?
    };
    let y = b.batch_norm(&join(prefix, "bn"), y, bn)?;
    Ok(if relu {
        b.relu(&join(prefix, "relu"), y)
    } else {
        y
    })
}

/// One layer of [`basic_convs`]: its name under the run's prefix, its convolution, and whether
/// a ReLU follows.
pub type ConvLayer<'a> = (&'a str, ConvSpec, bool);

/// A straight run of (not transposed) `BasicConv`s, each feeding the next, as the reference's
/// `nn.Sequential` stacks them; one layer is a run too.
pub fn basic_convs(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    layers: &[ConvLayer],
    bn: BnSpec,
) -> BuildResult<ValueId> {
    layers.iter().try_fold(x, |x, (name, spec, relu)| {
        basic_conv(b, &join(prefix, name), x, spec, false, bn, *relu)
    })
}

/// `BasicConv(bn=False)`: the module still owns a `bn` child, which the state_dict lists and
/// forward never applies (`CostAggregation_11.conv_end`, `sga_11.py:393`).
pub fn basic_conv_no_bn(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    spec: &ConvSpec,
    relu: bool,
) -> BuildResult<ValueId> {
    let y = b.conv(&join(prefix, "conv"), x, spec)?;
    b.unused_batch_norm(&join(prefix, "bn"), spec.cout);
    Ok(if relu {
        b.relu(&join(prefix, "relu"), y)
    } else {
        y
    })
}

/// The first conv of a `Conv2x`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Conv2xKind {
    /// Conv k3 s2 p1 (halves H, W (and D)).
    Down,
    /// DAF-SGA deconv: ConvTranspose k3 s2 p1 output_padding 1, 2-D and 3-D (`sga_11.py:61-77`, Q15).
    UpDaf,
    /// GANet-deep deconv: ConvTranspose2d k4 s2 p1, ConvTranspose3d (3,4,4) s2 p1: D → 2D−1
    /// (`GANet_deep_syncbn_v2.py:59-65`, Q15).
    UpGanet,
}

/// `Conv2x(cin, cout, deconv, is_3d, concat=True, bn=True, relu)`: conv1 (BN, ReLU) →
/// `cat(x, rem)` → conv2 = BasicConv(2·cout → cout, k3 p1, BN, ReLU if `relu`).
#[allow(clippy::too_many_arguments)]
pub fn conv2x(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    rem: ValueId,
    cin: usize,
    cout: usize,
    kind: Conv2xKind,
    dims: usize,
    bn: BnSpec,
    relu: bool,
) -> BuildResult<ValueId> {
    let spec = match kind {
        Conv2xKind::Down => ConvSpec::new(dims, cin, cout, 3, 2, 1),
        Conv2xKind::UpDaf => ConvSpec::new(dims, cin, cout, 3, 2, 1).output_padding(1),
        Conv2xKind::UpGanet if dims == 3 => {
            ConvSpec::new(3, cin, cout, 4, 2, 1).kernel_per_axis(&[3, 4, 4])
        }
        Conv2xKind::UpGanet => ConvSpec::new(dims, cin, cout, 4, 2, 1),
    };
    let y = basic_conv(
        b,
        &join(prefix, "conv1"),
        x,
        &spec,
        kind != Conv2xKind::Down,
        bn,
        true,
    )?;
    let y = b.concat(&join(prefix, "cat"), &[y, rem], 1)?;
    basic_conv(
        b,
        &join(prefix, "conv2"),
        y,
        &ConvSpec::new(dims, 2 * cout, cout, 3, 1, 1),
        false,
        bn,
        relu,
    )
}

/// The SGA weights of one block: split the guidance `g` [N,20C,H,W] into 4 blocks of 5C
/// (down, up, right, left), view each as [N,C,5,H,W] and L1-normalise over the 5 weights
/// (`sga_11.py:369-373`, ops.md §1.5).
pub fn sga_weights(
    b: &mut Builder,
    prefix: &str,
    g: ValueId,
    c: usize,
) -> BuildResult<[ValueId; 4]> {
    let s = b.shape(g).to_vec();
    let view = vec![s[0], Dim::Known(c), Dim::Known(5), s[2], s[3]];
    let mut out = Vec::with_capacity(4);
    for (i, dir) in ["down", "up", "right", "left"].iter().enumerate() {
        let k = b.slice(
            &join(prefix, &format!("k_{dir}")),
            g,
            1,
            i * 5 * c,
            (i + 1) * 5 * c,
        )?;
        let k = b.reshape(&join(prefix, &format!("k_{dir}.view")), k, view.clone())?;
        out.push(b.l1_normalize(&join(prefix, &format!("k_{dir}.normalize")), k, 2)?);
    }
    Ok([out[0], out[1], out[2], out[3]])
}

/// `SGABlock(channels=C, refine=True)` (`sga_11.py:347-383`): SGA → `bn_relu` → `conv_refine`
/// (BasicConv 3-D k3 p1, BN, no ReLU) → `+ x` → ReLU. `g` is its guidance [N,20C,H,W].
pub fn sga_block(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    g: ValueId,
    bn: BnSpec,
) -> BuildResult<ValueId> {
    let c = b.shape(x)[1].known().expect("known channels");
    let [k1, k2, k3, k4] = sga_weights(b, prefix, g, c)?;
    let op = DafOp::from_attributes("SemiGlobalAggregation", &AttrMap::new())
        .expect("SGA takes no attributes");
    let y = b.daf(
        &join(prefix, "SGA"),
        &op,
        &[Some(x), Some(k1), Some(k2), Some(k3), Some(k4)],
    )?;
    let y = b.batch_norm(&join(prefix, "bn_relu.0"), y, bn)?;
    let y = b.relu(&join(prefix, "bn_relu.1"), y);
    let y = basic_conv(
        b,
        &join(prefix, "conv_refine"),
        y,
        &ConvSpec::new(3, c, c, 3, 1, 1),
        false,
        bn,
        false,
    )?;
    let y = b.add(&join(prefix, "add"), y, x)?;
    Ok(b.relu(&join(prefix, "relu"), y))
}

/// The double hourglass of GANet's `Feature` after `conv_start` (`sga_11.py:144-198`,
/// `GANet_deep_syncbn_v2.py:89-143`): 32 → 48 → 64 → 96 → 128 and back, twice; 32 channels out
/// at the input resolution. `up` is the deconv flavour (Q15). Declares `prefix.conv1a` ...
/// `prefix.deconv1b` in registration order.
pub fn feature_hourglass(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    up: Conv2xKind,
    bn: BnSpec,
) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let down = |b: &mut Builder, n: &str, x, cin, cout| {
        basic_conv(
            b,
            &p(n),
            x,
            &ConvSpec::new(2, cin, cout, 3, 2, 1),
            false,
            bn,
            true,
        )
    };
    let rem0 = x;
    let rem1 = down(b, "conv1a", rem0, 32, 48)?;
    let rem2 = down(b, "conv2a", rem1, 48, 64)?;
    let rem3 = down(b, "conv3a", rem2, 64, 96)?;
    let rem4 = down(b, "conv4a", rem3, 96, 128)?;
    let rem3 = conv2x(b, &p("deconv4a"), rem4, rem3, 128, 96, up, 2, bn, true)?;
    let rem2 = conv2x(b, &p("deconv3a"), rem3, rem2, 96, 64, up, 2, bn, true)?;
    let rem1 = conv2x(b, &p("deconv2a"), rem2, rem1, 64, 48, up, 2, bn, true)?;
    let rem0 = conv2x(b, &p("deconv1a"), rem1, rem0, 48, 32, up, 2, bn, true)?;
    let rem1 = conv2x(
        b,
        &p("conv1b"),
        rem0,
        rem1,
        32,
        48,
        Conv2xKind::Down,
        2,
        bn,
        true,
    )?;
    let rem2 = conv2x(
        b,
        &p("conv2b"),
        rem1,
        rem2,
        48,
        64,
        Conv2xKind::Down,
        2,
        bn,
        true,
    )?;
    let rem3 = conv2x(
        b,
        &p("conv3b"),
        rem2,
        rem3,
        64,
        96,
        Conv2xKind::Down,
        2,
        bn,
        true,
    )?;
    let x = conv2x(
        b,
        &p("conv4b"),
        rem3,
        rem4,
        96,
        128,
        Conv2xKind::Down,
        2,
        bn,
        true,
    )?;
    let x = conv2x(b, &p("deconv4b"), x, rem3, 128, 96, up, 2, bn, true)?;
    let x = conv2x(b, &p("deconv3b"), x, rem2, 96, 64, up, 2, bn, true)?;
    let x = conv2x(b, &p("deconv2b"), x, rem1, 64, 48, up, 2, bn, true)?;
    conv2x(b, &p("deconv1b"), x, rem0, 48, 32, up, 2, bn, true)
}

/// The SGA guidance weights of GANet's `Guidance` / `Guidance_11` that the cost aggregation reads.
#[derive(Debug, Clone, Copy)]
pub struct SgaGuidance {
    pub sg1: ValueId,
    pub sg2: ValueId,
    pub sg11: ValueId,
    pub sg12: ValueId,
    /// Only GANet-deep's 7-layer aggregation reads these; `None` when declared unused (DAF-SGA).
    pub sg3: Option<ValueId>,
    pub sg13: Option<ValueId>,
    pub sg14: Option<ValueId>,
}

/// The trunk of `Guidance` after `conv1` (`sga_11.py:238-280`, `GANet_deep_syncbn_v2.py:154-195`):
/// conv2, conv3 (32 ch) and conv11 (÷2), conv12, conv13, conv14 (48 ch) with their
/// `weight_sg*` heads. With `all_heads = false` (DAF-SGA) sg3/sg13/sg14 and conv13/conv14 are
/// declared but not computed: their outputs are dead in the reference (Q16). Parameters come
/// out in forward order; the caller restores the registration order of `Guidance`.
pub fn guidance_sg_heads(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    bn: BnSpec,
    all_heads: bool,
) -> BuildResult<SgaGuidance> {
    let p = |n: &str| join(prefix, n);
    let bc = |b: &mut Builder, n: &str, x, cin, cout, s| {
        basic_conv(
            b,
            &p(n),
            x,
            &ConvSpec::new(2, cin, cout, 3, s, 1),
            false,
            bn,
            true,
        )
    };
    let head = |b: &mut Builder, n: &str, x, cin, cout| {
        b.conv(&p(n), x, &ConvSpec::new(2, cin, cout, 3, 1, 1))
    };
    let sg1 = head(b, "weight_sg1", x, 32, 640)?;
    let x = bc(b, "conv2", x, 32, 32, 1)?;
    let sg2 = head(b, "weight_sg2", x, 32, 640)?;
    let (x, sg3) = if all_heads {
        let x = bc(b, "conv3", x, 32, 32, 1)?;
        (x, Some(head(b, "weight_sg3", x, 32, 640)?))
    } else {
        // conv3 feeds conv11, so it is computed; only its head is dead
        let x = bc(b, "conv3", x, 32, 32, 1)?;
        b.unused_conv(&p("weight_sg3"), &[640, 32, 3, 3], None);
        (x, None)
    };
    let x = bc(b, "conv11.0", x, 32, 48, 2)?;
    let x = bc(b, "conv11.1", x, 48, 48, 1)?;
    let sg11 = head(b, "weight_sg11", x, 48, 960)?;
    let x = bc(b, "conv12", x, 48, 48, 1)?;
    let sg12 = head(b, "weight_sg12", x, 48, 960)?;
    let (sg13, sg14) = if all_heads {
        let x = bc(b, "conv13", x, 48, 48, 1)?;
        let sg13 = head(b, "weight_sg13", x, 48, 960)?;
        let x = bc(b, "conv14", x, 48, 48, 1)?;
        (Some(sg13), Some(head(b, "weight_sg14", x, 48, 960)?))
    } else {
        for n in ["conv13", "conv14"] {
            b.unused_conv(&p(&format!("{n}.conv")), &[48, 48, 3, 3], None);
            b.unused_batch_norm(&p(&format!("{n}.bn")), 48);
        }
        b.unused_conv(&p("weight_sg13"), &[960, 48, 3, 3], None);
        b.unused_conv(&p("weight_sg14"), &[960, 48, 3, 3], None);
        (None, None)
    };
    Ok(SgaGuidance {
        sg1,
        sg2,
        sg11,
        sg12,
        sg3,
        sg13,
        sg14,
    })
}

/// Registration order of the children of GANet's `Guidance` / `Guidance_11` (without the LGA heads).
pub const GUIDANCE_CHILDREN: [&str; 15] = [
    "conv0",
    "conv1",
    "conv2",
    "conv3",
    "conv11",
    "conv12",
    "conv13",
    "conv14",
    "weight_sg1",
    "weight_sg2",
    "weight_sg3",
    "weight_sg11",
    "weight_sg12",
    "weight_sg13",
    "weight_sg14",
];

/// `nn.Sequential(Conv, BatchNorm[, ReLU])` named `prefix`: the conv is child `0`, the BN child
/// `1` (DispNet's `downsample_conv_bn`/`conv3x3_bn`, GCNet's `convbn`/`convbn_3d`). With
/// `deconv` the conv is transposed (DispNet's `upconv4x4_bn`, GCNet's `deconvbn_3d`).
pub fn seq_conv_bn(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    spec: &ConvSpec,
    deconv: bool,
    relu: bool,
) -> BuildResult<ValueId> {
    let name = join(prefix, "0");
    let y = if deconv {
        b.conv_transpose(&name, x, spec)?
    } else {
        b.conv(&name, x, spec)?
    };
    let y = b.batch_norm(&join(prefix, "1"), y, BnSpec::default())?;
    Ok(if relu {
        b.relu(&join(prefix, "2"), y)
    } else {
        y
    })
}

/// Resize the spatial axes of `x` [N,C,H,W] to `[H//factor, W//factor]` with bilinear
/// `F.interpolate(..., align_corners)`: how the backbones downscale the left image for a
/// guidance network (ops.md §0.2, Q13; no anti-aliasing).
pub fn downscale(
    b: &mut Builder,
    name: &str,
    x: ValueId,
    factor: usize,
    align_corners: bool,
) -> BuildResult<ValueId> {
    let sizes: Vec<Dim> = b.shape(x)[2..].iter().map(|d| d.div(factor)).collect();
    b.resize_linear(name, x, &sizes, align_corners)
}

/// Soft-argmax regression over axis 1 of `prob` [N,D,H,W] (probabilities): `Σ_d d·p_d` as
/// Mul by the constant ramp 0..D−1 and ReduceSum, giving [N,H,W] (`gcnet.py:221-233`,
/// `psmnet_submodule.py:111-120`).
pub fn disparity_regression(b: &mut Builder, name: &str, prob: ValueId) -> BuildResult<ValueId> {
    let d = b.shape(prob)[1]
        .known()
        .ok_or_else(|| super::BuildError::new(name, "needs a known number of disparity levels"))?;
    let ramp = b.const_f32(
        &join(name, "disparities"),
        &[1, d, 1, 1],
        (0..d).map(|i| i as f32).collect(),
    );
    let weighted = b.mul(&join(name, "weighted"), prob, ramp)?;
    Ok(b.reduce_sum(name, weighted, 1, false))
}
