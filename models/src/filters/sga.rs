//! The DAF-SGA block `SGA_CostAggregation(is_guide_from_img=True, downsample_scale=4,
//! is_lga=False, cost_volume_in_channels=Cin)` (`sga_11.py:471-523`, ops.md §7.1): guidance from
//! the full-resolution left image (GetInput4Guidance + Guidance_11), then CostAggregation_11 with
//! 4 SGA blocks. Every BN of `sga_11.py` is the GANet-lib SyncBatchNorm (Q14).

use crate::builder::blocks::{
    basic_conv, basic_conv_no_bn, basic_convs, conv2x, feature_hourglass, guidance_sg_heads,
    sga_block, Conv2xKind, SgaGuidance, GUIDANCE_CHILDREN,
};
use crate::builder::{join, BnSpec, BuildError, BuildResult, Builder, ConvSpec};
use crate::ir::ValueId;
use crate::zoo::Settings;

/// The backbones force the downsample scale to 4 whatever the argument says
/// (`attenStereoNet_sga_psm.py:33`, `_dispnetc.py:45`, `_gcnet.py:43` for quarter GCNet).
const DS: usize = 4;

/// Apply the DAF-SGA block named `prefix` (the reference's `sga_costAgg`) to `cost_volume`
/// [N,Cin,D,H/4,W/4], guided by `left_image` [N,3,H,W]. Returns the aggregated volume, same
/// shape, non-negative (final ReLU).
pub fn daf_sga(
    b: &mut Builder,
    prefix: &str,
    cost_volume: ValueId,
    left_image: ValueId,
    cin: usize,
    _s: &Settings,
) -> BuildResult<ValueId> {
    let cv = b.shape(cost_volume).to_vec();
    if cv.len() != 5 || cv[1].known() != Some(cin) {
        return Err(BuildError::new(
            prefix,
            format!(
                "expects a cost volume [N,{cin},D,H/4,W/4], got rank {}",
                cv.len()
            ),
        ));
    }
    let bn = BnSpec::ganet_sync();
    let g_in = input_for_guidance(b, &join(prefix, "get_g_from_img"), left_image, bn)?;
    let g = guidance_11(b, &join(prefix, "guidance"), g_in, bn)?;
    cost_aggregation_11(b, &join(prefix, "cost_agg"), cost_volume, &g, cin, bn)
}

/// `GetInput4Guidance(4)` (`sga_11.py:434-465`): [N,64,H,W] = cat(image branch, upsampled Feature).
fn input_for_guidance(
    b: &mut Builder,
    prefix: &str,
    img: ValueId,
    bn: BnSpec,
) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let mark = b.param_mark();
    let g = basic_convs(
        b,
        prefix,
        img,
        &[
            ("conv_start.0", ConvSpec::new(2, 3, 16, 3, 1, 1), true),
            ("conv_start.1", ConvSpec::new(2, 16, 32, 3, 1, 1), true),
        ],
        bn,
    )?;
    let f = feature(b, &p("feature"), img, bn)?;
    let f = b.conv(&p("conv_refine"), f, &ConvSpec::new(2, 32, 32, 3, 1, 1))?;
    let s = b.shape(f).to_vec();
    let f = b.resize_linear(&p("upsample"), f, &[s[2].mul(DS), s[3].mul(DS)], false)?;
    let f = b.batch_norm(&p("bn_relu.0"), f, bn)?;
    let f = b.relu(&p("bn_relu.1"), f);
    b.reorder_params(
        mark,
        prefix,
        &["conv_start", "conv_refine", "feature", "bn_relu"],
    )?;
    b.concat(&p("cat"), &[g, f], 1)
}

/// `Feature(4)` (`sga_11.py:104-198`): conv_start to H/4, then the double hourglass with the
/// k3 output_padding-1 deconvs.
fn feature(b: &mut Builder, prefix: &str, img: ValueId, bn: BnSpec) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let mut x = img;
    for (i, (cin, s)) in [(3, 1), (32, 2), (32, 2), (32, 1)].into_iter().enumerate() {
        x = basic_conv(
            b,
            &p(&format!("conv_start.{i}")),
            x,
            &ConvSpec::new(2, cin, 32, 3, s, 1),
            false,
            bn,
            true,
        )?;
    }
    feature_hourglass(b, prefix, x, Conv2xKind::UpDaf, bn)
}

/// `Guidance_11(4, is_lga=False)` (`sga_11.py:200-297`): conv0 at full resolution, conv1 to H/4,
/// then the SGA heads (sg3/sg13/sg14 dead).
fn guidance_11(
    b: &mut Builder,
    prefix: &str,
    g_in: ValueId,
    bn: BnSpec,
) -> BuildResult<SgaGuidance> {
    let mark = b.param_mark();
    let x = basic_convs(
        b,
        prefix,
        g_in,
        &[
            ("conv0", ConvSpec::new(2, 64, 16, 3, 1, 1), true),
            ("conv1.0", ConvSpec::new(2, 16, 32, 3, 2, 1), true),
            ("conv1.1", ConvSpec::new(2, 32, 32, 3, 2, 1), true),
        ],
        bn,
    )?;
    let g = guidance_sg_heads(b, prefix, x, bn, false)?;
    b.reorder_params(mark, prefix, &GUIDANCE_CHILDREN)?;
    Ok(g)
}

/// `CostAggregation_11(Cin)` (`sga_11.py:386-429`).
fn cost_aggregation_11(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    g: &SgaGuidance,
    cin: usize,
    bn: BnSpec,
) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let mark = b.param_mark();
    let x = basic_convs(
        b,
        prefix,
        x,
        &[("conv_start", ConvSpec::new(3, cin, 32, 3, 1, 1), false)],
        bn,
    )?;
    let rem0 = sga_block(b, &p("sga1"), x, g.sg1, bn)?;
    let x = basic_convs(
        b,
        prefix,
        rem0,
        &[("conv1a", ConvSpec::new(3, 32, 48, 3, 2, 1), true)],
        bn,
    )?;
    let rem1 = sga_block(b, &p("sga11"), x, g.sg11, bn)?;
    let x = basic_convs(
        b,
        prefix,
        rem1,
        &[("conv2a", ConvSpec::new(3, 48, 64, 3, 2, 1), true)],
        bn,
    )?;
    let x = conv2x(
        b,
        &p("deconv2a"),
        x,
        rem1,
        64,
        48,
        Conv2xKind::UpDaf,
        3,
        bn,
        true,
    )?;
    let x = sga_block(b, &p("sga12"), x, g.sg12, bn)?;
    let x = conv2x(
        b,
        &p("deconv1a"),
        x,
        rem0,
        48,
        32,
        Conv2xKind::UpDaf,
        3,
        bn,
        false,
    )?;
    let x = sga_block(b, &p("sga2"), x, g.sg2, bn)?;
    // conv_end: BasicConv(bn=False, relu=True); its bn is registered but never applied
    let x = basic_conv_no_bn(
        b,
        &p("conv_end"),
        x,
        &ConvSpec::new(3, 32, cin, 3, 1, 1),
        true,
    )?;
    b.reorder_params(
        mark,
        prefix,
        &[
            "conv_start",
            "conv_end",
            "conv1a",
            "conv2a",
            "deconv1a",
            "deconv2a",
            "sga1",
            "sga2",
            "sga11",
            "sga12",
        ],
    )?;
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::{Dim, Symbol};

    #[test]
    fn four_sga_blocks_keep_the_volume_shape_on_symbolic_sizes() {
        let mut b = Builder::new("t");
        let (n, h, w) = (
            Dim::sym(Symbol::N),
            Dim::sym(Symbol::H),
            Dim::sym(Symbol::W),
        );
        let img = b.input("left", vec![n, Dim::Known(3), h, w]);
        let cv = b.input(
            "cv",
            vec![n, Dim::Known(64), Dim::Known(48), h.div(4), w.div(4)],
        );
        let y = daf_sga(&mut b, "sga_costAgg", cv, img, 64, &Settings::default()).unwrap();
        assert_eq!(b.shape(y), b.shape(cv));
        let g = b.graph();
        assert_eq!(
            g.nodes
                .iter()
                .filter(|n| n.op_type == "SemiGlobalAggregation")
                .count(),
            4
        );
        // registration order: image guidance, guidance, aggregation; dead heads declared, unread
        assert_eq!(
            g.params[0].name,
            "sga_costAgg.get_g_from_img.conv_start.0.conv.weight"
        );
        let unread: Vec<&str> = g
            .params
            .iter()
            .filter(|p| p.value.is_none() && !p.name.ends_with("num_batches_tracked"))
            .map(|p| p.name.as_str())
            .collect();
        assert!(unread.contains(&"sga_costAgg.guidance.weight_sg13.weight"));
        assert!(unread.contains(&"sga_costAgg.cost_agg.conv_end.bn.running_var"));
        assert_eq!(
            g.params.last().unwrap().name,
            "sga_costAgg.cost_agg.sga12.conv_refine.bn.num_batches_tracked"
        );
        // every BN of sga_11.py is the GANet-lib SyncBatchNorm (Q14)
        assert!(g
            .params
            .iter()
            .filter(|p| p.bn_formula.is_some())
            .all(|p| p.bn_formula == Some(crate::ir::BnFormula::GanetSync)));
    }
}
