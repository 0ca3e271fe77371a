//! GANet-deep as the DAF wrappers run it in eval (`attenStereoNet_*_ganet_deep.py` over
//! `GANet_deep_syncbn_v2.py`): Feature to H/3 for both images, the image guidance network, the
//! concatenation cost volume with maxdisp//3+1 planes, the optional filter on it, then the
//! 7-SGA cost aggregation and the LGA/softmin head (ops.md §7.2, §2.5).

mod aggregation;

use crate::builder::blocks::{
    basic_convs, feature_hourglass, guidance_sg_heads, Conv2xKind, SgaGuidance, GUIDANCE_CHILDREN,
};
use crate::builder::{join, BnSpec, BuildError, BuildResult, Builder, ConvSpec};
use crate::filters::dfn::{dynamic_filter, filter_generator};
use crate::filters::pac::pixel_adaptive_conv;
use crate::filters::sabf::{bilateral_filter, embed_net};
use crate::ir::ValueId;
use crate::zoo::{Filter, Settings};
use dafc_ops::{AttrMap, DafOp};

/// Registration order of the wrapper's children: GANet's own, then each filter's.
const CHILDREN: [&str; 12] = [
    "conv_start",
    "conv_x",
    "conv_y",
    "conv_refine",
    "bn_relu",
    "feature",
    "guidance",
    "cost_agg",
    "embednet",
    "bifilter",
    "dfn_generator",
    "pacconv",
];

/// GANet-deep `Feature` (`GANet_deep_syncbn_v2.py:81-143`): [N,3,H,W] → [N,32,H/3,W/3].
fn feature(b: &mut Builder, prefix: &str, img: ValueId, bn: BnSpec) -> BuildResult<ValueId> {
    let x = basic_convs(
        b,
        prefix,
        img,
        &[
            ("conv_start.0", ConvSpec::new(2, 3, 32, 3, 1, 1), true),
            ("conv_start.1", ConvSpec::new(2, 32, 32, 5, 3, 2), true),
            ("conv_start.2", ConvSpec::new(2, 32, 32, 3, 1, 1), true),
        ],
        bn,
    )?;
    feature_hourglass(b, prefix, x, Conv2xKind::UpGanet, bn)
}

/// GANet-deep `Guidance` (`GANet_deep_syncbn_v2.py:145-209`): the seven SGA heads and the two
/// full-resolution LGA heads.
fn guidance(
    b: &mut Builder,
    prefix: &str,
    g_in: ValueId,
    bn: BnSpec,
) -> BuildResult<(SgaGuidance, [ValueId; 2])> {
    let p = |n: &str| join(prefix, n);
    let mark = b.param_mark();
    let conv0 = ("conv0", ConvSpec::new(2, 64, 16, 3, 1, 1), true);
    let rem = basic_convs(b, prefix, g_in, &[conv0], bn)?;
    let x = basic_convs(
        b,
        prefix,
        rem,
        &[
            ("conv1.0", ConvSpec::new(2, 16, 32, 5, 3, 2), true),
            ("conv1.1", ConvSpec::new(2, 32, 32, 3, 1, 1), true),
        ],
        bn,
    )?;
    let sg = guidance_sg_heads(b, prefix, x, bn, true)?;
    let mut lg = [rem; 2];
    for (i, l) in lg.iter_mut().enumerate() {
        let n = p(&format!("weight_lg{}", i + 1));
        let y = basic_convs(
            b,
            &n,
            rem,
            &[("0", ConvSpec::new(2, 16, 16, 3, 1, 1), true)],
            bn,
        )?;
        *l = b.conv(&join(&n, "1"), y, &ConvSpec::new(2, 16, 75, 3, 1, 1))?;
    }
    let mut children = GUIDANCE_CHILDREN.to_vec();
    children.extend(["weight_lg1", "weight_lg2"]);
    b.reorder_params(mark, prefix, &children)?;
    Ok((sg, lg))
}

/// `F.interpolate(x, [H//3, W//3], bilinear, align_corners=False)`: the guidance input of the
/// SABF and DFN filters at the cost resolution (every GANet variant uses ac=False, Q13).
fn third_image(b: &mut Builder, left: ValueId) -> BuildResult<ValueId> {
    crate::builder::blocks::downscale(b, "x_scale", left, 3, false)
}

/// Build the eval graph; returns the disparity [N,H,W].
pub fn build(
    b: &mut Builder,
    left: ValueId,
    right: ValueId,
    filter: Filter,
    s: &Settings,
) -> BuildResult<ValueId> {
    // D3 = maxdisp/3+1 planes go down twice (k3 s2 p1) and back with (3,4,4) deconvs (D → 2D−1):
    // only D3 ≡ 1 (mod 4) comes back to itself, i.e. maxdisp a multiple of 12 (192, 180, 72)
    if !s.max_disp.is_multiple_of(12) {
        return Err(BuildError::new(
            "ganet",
            format!(
                "max disparity {} is not allowed: GANet-deep needs a multiple of 12",
                s.max_disp
            ),
        ));
    }
    let bn = BnSpec::default();
    let mark = b.param_mark();
    let rem = feature(b, "feature", left, bn)?;
    let f_x = basic_convs(
        b,
        "",
        rem,
        &[("conv_x", ConvSpec::new(2, 32, 32, 3, 1, 1), true)],
        bn,
    )?;
    let f_y = feature(b, "feature", right, bn)?;
    let f_y = basic_convs(
        b,
        "",
        f_y,
        &[("conv_y", ConvSpec::new(2, 32, 32, 3, 1, 1), true)],
        bn,
    )?;

    // guidance input: cat(image branch, ×3 upsampled refined left features) [N,64,H,W]
    let g = basic_convs(
        b,
        "",
        left,
        &[
            ("conv_start.0", ConvSpec::new(2, 3, 16, 3, 1, 1), true),
            ("conv_start.1", ConvSpec::new(2, 16, 32, 3, 1, 1), true),
        ],
        bn,
    )?;
    let x1 = b.conv("conv_refine", rem, &ConvSpec::new(2, 32, 32, 3, 1, 1))?;
    let sz = b.shape(x1).to_vec();
    let x1 = b.resize_linear(
        "conv_refine.upsample",
        x1,
        &[sz[2].mul(3), sz[3].mul(3)],
        false,
    )?;
    let x1 = b.batch_norm("bn_relu.0", x1, bn)?;
    let x1 = b.relu("bn_relu.1", x1);
    let g_in = b.concat("guidance_input", &[g, x1], 1)?;
    let (sg, lg) = guidance(b, "guidance", g_in, bn)?;

    // `maxdisp//3 + 1` planes, following GetCostVolume (`GANet_deep_syncbn_v2.py:456`)
    let d3 = s.max_disp / 3 + 1;
    let ccv = DafOp::from_attributes(
        "ConcatCostVolume",
        &AttrMap::new()
            .int("max_disparity", d3 as i64)
            .int("mask_left", 0),
    )
    .map_err(|e| BuildError::new("cv", e.to_string()))?;
    let cv = b.daf("cv", &ccv, &[Some(f_x), Some(f_y)])?;
    let cv = match filter {
        Filter::None => cv,
        Filter::Sabf => {
            // `attenStereoNet_embed_ganet_deep.py:104-123`
            let small = third_image(b, left)?;
            let embed = embed_net(b, "embednet", small)?;
            bilateral_filter(b, "bifilter", cv, embed, s)?
        }
        Filter::Dfn => {
            // `attenStereoNet_dfn_ganet_deep.py:119-131`
            let small = third_image(b, left)?;
            let f = filter_generator(b, "dfn_generator", small, s.kernel_size)?;
            dynamic_filter(b, "dfn_layer", cv, &f, s)?
        }
        // guided by f_x, the left feature after conv_x (`attenStereoNet_pac_ganet_deep.py:120-143`)
        Filter::Pac => pixel_adaptive_conv(b, "pacconv", cv, f_x, 64, 64, s)?,
        Filter::Sga => {
            return Err(BuildError::new(
                "ganet",
                "GANet has no DAF-SGA variant: it contains SGA and LGA already",
            ))
        }
    };
    let disp = aggregation::cost_aggregation(b, "cost_agg", cv, &sg, lg, s.max_disp)?;
    b.reorder_params(mark, "", &CHILDREN)?;
    Ok(disp)
}

#[cfg(test)]
mod tests {
    use crate::zoo::{build, Backbone, Filter, Settings, Variant};

    #[test]
    fn every_variant_builds_fixed_and_dynamic_with_a_full_size_output() {
        for filter in [Filter::None, Filter::Sabf, Filter::Dfn, Filter::Pac] {
            let v = Variant {
                backbone: Backbone::GANet,
                filter,
            };
            for s in [
                Settings::default().with_size(96, 144),
                Settings::default().dynamic(),
            ] {
                let g = build(v, &s).unwrap_or_else(|e| panic!("{v}: {e}"));
                assert_eq!(
                    g.value(g.outputs[0]).shape,
                    vec![s.batch, s.height, s.width],
                    "{v}"
                );
                let count = |op: &str| g.nodes.iter().filter(|n| n.op_type == op).count();
                assert_eq!(
                    (
                        count("SemiGlobalAggregation"),
                        count("LocalGuidedAggregation")
                    ),
                    (7, 2),
                    "{v}"
                );
            }
        }
    }
}
