//! PSMNet (stacked hourglass) as the DAF wrappers run it in eval (`attenStereoNet_*_psm.py`,
//! `psmnet_submodule.py`): SPP features at H/4, the concatenation cost volume of
//! `cost_volume_faster` (left half never masked, Q1), the optional filter on the cost volume,
//! three hourglasses, and softmax(+cost) regression over `max_disp` levels (Q7).

use crate::builder::{join, BnSpec, BuildError, BuildResult, Builder, ConvSpec};
use crate::filters::dfn::{dynamic_filter, filter_generator};
use crate::filters::pac::pixel_adaptive_conv;
use crate::filters::sabf::{bilateral_filter, embed_net};
use crate::filters::sga::daf_sga;
use crate::ir::{Dim, ValueId};
use crate::zoo::{Filter, Settings};
use dafc_ops::{AttrMap, DafOp};

/// `convbn` / `convbn_3d` (`psmnet_submodule.py:56-67`): `prefix.0` conv (no bias), `prefix.1` BN.
fn convbn(b: &mut Builder, prefix: &str, x: ValueId, spec: &ConvSpec) -> BuildResult<ValueId> {
    let y = b.conv(&join(prefix, "0"), x, spec)?;
    b.batch_norm(&join(prefix, "1"), y, BnSpec::default())
}

/// `convbn` + ReLU inside an `nn.Sequential` at `prefix` (`prefix.0.0`, `prefix.0.1`).
fn convbn_relu(b: &mut Builder, prefix: &str, x: ValueId, spec: &ConvSpec) -> BuildResult<ValueId> {
    let y = convbn(b, &join(prefix, "0"), x, spec)?;
    Ok(b.relu(&join(prefix, "1"), y))
}

/// `BasicBlock` (`psmnet_submodule.py:70-92`): conv1 (convbn+ReLU), conv2 (convbn), + the
/// (downsampled) input; no ReLU after the sum. `padding = dilation` when dilated.
fn basic_block(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    cin: usize,
    planes: usize,
    stride: usize,
    dilation: usize,
) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let pad = dilation; // `dilation if dilation > 1 else pad`, with pad = 1 everywhere
    let y = convbn_relu(
        b,
        &p("conv1"),
        x,
        &ConvSpec::new(2, cin, planes, 3, stride, pad).dilation(dilation),
    )?;
    let y = convbn(
        b,
        &p("conv2"),
        y,
        &ConvSpec::new(2, planes, planes, 3, 1, pad).dilation(dilation),
    )?;
    let skip = if stride != 1 || cin != planes {
        convbn(
            b,
            &p("downsample"),
            x,
            &ConvSpec::new(2, cin, planes, 1, stride, 0),
        )?
    } else {
        x
    };
    b.add(&p("add"), y, skip)
}

/// `_make_layer` (`psmnet_submodule.py:162-178`).
#[allow(clippy::too_many_arguments)]
fn layer(
    b: &mut Builder,
    prefix: &str,
    mut x: ValueId,
    cin: usize,
    planes: usize,
    blocks: usize,
    stride: usize,
    dilation: usize,
) -> BuildResult<ValueId> {
    for i in 0..blocks {
        let (c, s) = if i == 0 { (cin, stride) } else { (planes, 1) };
        x = basic_block(b, &join(prefix, &i.to_string()), x, c, planes, s, dilation)?;
    }
    Ok(x)
}

/// `feature_extraction` (`psmnet_submodule.py:123-212`): [N,3,H,W] → [N,32,H/4,W/4]. Applied
/// to both images with the same (shared) parameters.
pub fn feature_extraction(b: &mut Builder, prefix: &str, img: ValueId) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let mut x = img;
    for (i, (cin, s)) in [(3, 2), (32, 1), (32, 1)].into_iter().enumerate() {
        x = convbn(
            b,
            &p(&format!("firstconv.{}", 2 * i)),
            x,
            &ConvSpec::new(2, cin, 32, 3, s, 1),
        )?;
        x = b.relu(&p(&format!("firstconv.{}", 2 * i + 1)), x);
    }
    let x = layer(b, &p("layer1"), x, 32, 32, 3, 1, 1)?;
    let raw = layer(b, &p("layer2"), x, 32, 64, 16, 2, 1)?;
    let x = layer(b, &p("layer3"), raw, 64, 128, 3, 1, 1)?;
    let skip = layer(b, &p("layer4"), x, 128, 128, 3, 1, 2)?;
    let size = b.shape(skip)[2..].to_vec();
    // SPP branches 1..4 pool 64, 32, 16, 8; concatenated as (raw, skip, b4, b3, b2, b1)
    let mut branches = Vec::new();
    for (i, k) in [64usize, 32, 16, 8].into_iter().enumerate() {
        let n = p(&format!("branch{}", i + 1));
        let y = b.avg_pool(&join(&n, "0"), skip, k, k, 0)?;
        let y = convbn(b, &join(&n, "1"), y, &ConvSpec::new(2, 128, 32, 1, 1, 0))?;
        let y = b.relu(&join(&n, "2"), y);
        branches.push(b.resize_linear(&join(&n, "upsample"), y, &size, true)?);
    }
    let cat = b.concat(
        &p("cat"),
        &[
            raw,
            skip,
            branches[3],
            branches[2],
            branches[1],
            branches[0],
        ],
        1,
    )?;
    let y = convbn(
        b,
        &p("lastconv.0"),
        cat,
        &ConvSpec::new(2, 320, 128, 3, 1, 1),
    )?;
    let y = b.relu(&p("lastconv.1"), y);
    b.conv(&p("lastconv.2"), y, &ConvSpec::new(2, 128, 32, 1, 1, 0))
}

/// `hourglass(32).forward(x, presqu, postsqu)` (`psmnet_submodule.py:11-53`) → (out, pre, post).
fn hourglass(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    presqu: Option<ValueId>,
    postsqu: Option<ValueId>,
) -> BuildResult<(ValueId, ValueId, ValueId)> {
    let p = |n: &str| join(prefix, n);
    let c3 = |cin, cout, s| ConvSpec::new(3, cin, cout, 3, s, 1);
    let out = convbn_relu(b, &p("conv1"), x, &c3(32, 64, 2))?;
    let pre = convbn(b, &p("conv2"), out, &c3(64, 64, 1))?;
    let pre = match postsqu {
        Some(post) => b.add(&p("pre_add"), pre, post)?,
        None => pre,
    };
    let pre = b.relu(&p("pre_relu"), pre);
    let out = convbn_relu(b, &p("conv3"), pre, &c3(64, 64, 2))?;
    let out = convbn_relu(b, &p("conv4"), out, &c3(64, 64, 1))?;
    let up = |cin, cout| ConvSpec::new(3, cin, cout, 3, 2, 1).output_padding(1);
    let y = b.conv_transpose(&p("conv5.0"), out, &up(64, 64))?;
    let y = b.batch_norm(&p("conv5.1"), y, BnSpec::default())?;
    let post = b.add(&p("post_add"), y, presqu.unwrap_or(pre))?;
    let post = b.relu(&p("post_relu"), post);
    let y = b.conv_transpose(&p("conv6.0"), post, &up(64, 32))?;
    let out = b.batch_norm(&p("conv6.1"), y, BnSpec::default())?;
    Ok((out, pre, post))
}

/// `classif{i}`: convbn_3d + ReLU + Conv3d(32→1).
fn classif(b: &mut Builder, prefix: &str, x: ValueId) -> BuildResult<ValueId> {
    let y = convbn_relu(b, prefix, x, &ConvSpec::new(3, 32, 32, 3, 1, 1))?;
    b.conv(&join(prefix, "2"), y, &ConvSpec::new(3, 32, 1, 3, 1, 1))
}

/// Registration order of the wrapper's children: PSMNet's own, then each filter's.
const CHILDREN: [&str; 14] = [
    "feature_extraction",
    "dres0",
    "dres1",
    "dres2",
    "dres3",
    "dres4",
    "classif1",
    "classif2",
    "classif3",
    "embednet",
    "dfn_generator",
    "pacconv",
    "sga_costAgg",
    "bifilter",
];

/// `F.interpolate(left, [H//4, W//4], bilinear, align_corners=True)`: the guidance input of the
/// SABF and DFN filters at the cost resolution (no anti-aliasing, Q13).
fn quarter_image(b: &mut Builder, left: ValueId) -> BuildResult<ValueId> {
    crate::builder::blocks::downscale(b, "left_scale", left, 4, true)
}

/// Build the eval graph; returns the disparity [N,H,W].
pub fn build(
    b: &mut Builder,
    left: ValueId,
    right: ValueId,
    filter: Filter,
    s: &Settings,
) -> BuildResult<ValueId> {
    // D/4 planes go through two stride-2 3-D convs and back through output_padding-1 deconvs
    // (the hourglasses, and CostAggregation_11 for SGA): D/4 must divide by 4
    if !s.max_disp.is_multiple_of(16) {
        return Err(BuildError::new(
            "psmnet",
            format!(
                "max disparity {} is not allowed: PSMNet needs a multiple of 16",
                s.max_disp
            ),
        ));
    }
    let mark = b.param_mark();
    let fx = feature_extraction(b, "feature_extraction", left)?;
    let fy = feature_extraction(b, "feature_extraction", right)?;
    let ccv = DafOp::from_attributes(
        "ConcatCostVolume",
        &AttrMap::new()
            .int("max_disparity", (s.max_disp / 4) as i64)
            .int("mask_left", 0),
    )
    .map_err(|e| BuildError::new("cost_volume", e.to_string()))?;
    let cost = b.daf("cost_volume", &ccv, &[Some(fx), Some(fy)])?;
    let cost = match filter {
        Filter::None => cost,
        Filter::Sga => daf_sga(b, "sga_costAgg", cost, left, 64, s)?,
        Filter::Sabf => {
            // embedding of the left image downscaled to the cost resolution, ac=True
            // (`attenStereoNet_embed_psm.py:62-68`)
            let small = quarter_image(b, left)?;
            let embed = embed_net(b, "embednet", small)?;
            bilateral_filter(b, "bifilter", cost, embed, s)?
        }
        Filter::Dfn => {
            // `attenStereoNet_dfn_psm.py:79-99`
            let small = quarter_image(b, left)?;
            let f = filter_generator(b, "dfn_generator", small, s.kernel_size)?;
            dynamic_filter(b, "dfn_layer", cost, &f, s)?
        }
        // guided by the left PSMNet feature (`attenStereoNet_pac_psm.py:82-112`, ops.md §3.4)
        Filter::Pac => pixel_adaptive_conv(b, "pacconv", cost, fx, 64, 64, s)?,
    };
    let c3 = ConvSpec::new(3, 32, 32, 3, 1, 1);
    // dres0/dres1 are Sequential(convbn_3d, ReLU, convbn_3d[, ReLU]): convbn at .0/.2
    let x = convbn(b, "dres0.0", cost, &ConvSpec::new(3, 64, 32, 3, 1, 1))?;
    let x = b.relu("dres0.1", x);
    let x = convbn(b, "dres0.2", x, &c3)?;
    let cost0 = b.relu("dres0.3", x);
    let x = convbn(b, "dres1.0", cost0, &c3)?;
    let x = b.relu("dres1.1", x);
    let x = convbn(b, "dres1.2", x, &c3)?;
    let cost0 = b.add("dres1.add", x, cost0)?;

    let (out1, pre1, post1) = hourglass(b, "dres2", cost0, None, None)?;
    let out1 = b.add("out1", out1, cost0)?;
    let (out2, _pre2, post2) = hourglass(b, "dres3", out1, Some(pre1), Some(post1))?;
    let out2 = b.add("out2", out2, cost0)?;
    // dres4 takes (out2, pre1, post2), as the original PSMNet does
    let (out3, _pre3, _post3) = hourglass(b, "dres4", out2, Some(pre1), Some(post2))?;
    let out3 = b.add("out3", out3, cost0)?;

    let cost1 = classif(b, "classif1", out1)?;
    let c2 = classif(b, "classif2", out2)?;
    let cost2 = b.add("cost2", c2, cost1)?;
    let c3 = classif(b, "classif3", out3)?;
    let cost3 = b.add("cost3", c3, cost2)?;

    let (h, w) = (b.shape(left)[2], b.shape(left)[3]);
    let up = b.resize_linear(
        "cost3.upsample",
        cost3,
        &[Dim::Known(s.max_disp), h, w],
        true,
    )?;
    let up = b.squeeze("cost3.squeeze", up, 1)?;
    let disp = b.soft_argmax("pred3.softmax", "pred3", up)?;
    b.reorder_params(mark, "", &CHILDREN)?;
    Ok(disp)
}

#[cfg(test)]
mod tests {
    use crate::zoo::{build, Backbone, Filter, Settings, Variant};

    #[test]
    fn every_variant_builds_fixed_and_dynamic_with_a_full_size_output() {
        for filter in Filter::ALL {
            let v = Variant {
                backbone: Backbone::PSMNet,
                filter,
            };
            for s in [
                Settings::default().with_size(256, 320),
                Settings::default().dynamic(),
            ] {
                let g = build(v, &s).unwrap_or_else(|e| panic!("{v}: {e}"));
                assert_eq!(
                    g.value(g.outputs[0]).shape,
                    vec![s.batch, s.height, s.width],
                    "{v}"
                );
                // softmax(+cost) over max_disp levels (Q7)
                assert!(!g.nodes.iter().any(|n| n.op_type == "Neg"), "{v}");
            }
        }
    }
}
