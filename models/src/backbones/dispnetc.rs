//! DispNetC (`src/baselines/DispNet/models/dispnet.py:252-443`, `is_bn=True`, 1-D correlation)
//! and its DAF variants, which insert the filter on the correlation before `conv3a`
//! (`src/modules/attenStereoNet_{embed,dfn,pac}_dispnetc.py`, ops.md §8).
//!
//! The plain network returns `disp1` upsampled to `64·H6 × 64·W6` (`dispnet.py:392-438`), the
//! DAF wrappers to `8·H3 × 8·W3` (`attenStereoNet_embed_dispnetc.py:156-170`); both are H×W for
//! the allowed input sizes (multiples of 64, Q18), so one graph serves all four.

use crate::builder::blocks::{downscale, seq_conv_bn};
use crate::builder::{BuildError, BuildResult, Builder, ConvSpec};
use crate::filters::sga::daf_sga;
use crate::filters::{dfn, pac, sabf};
use crate::ir::ValueId;
use crate::zoo::{Filter, Settings};
use dafc_ops::{AttrMap, DafOp};

/// Module registration order of `DispNet.__init__` (`dispnet.py:286-348`): `conv_redir` and
/// `conv3a` come before `conv2`, and each decoder level registers `upconv_disp` before
/// `conv_disp`. The DAF wrappers register their filter module after all of these.
const REGISTRATION_ORDER: &[&str] = &[
    "conv1",
    "conv_redir",
    "conv3a",
    "conv2",
    "conv3b",
    "conv4a",
    "conv4b",
    "conv5a",
    "conv5b",
    "conv6a",
    "conv6b",
    "upconv_disp6",
    "conv_disp6",
    "upc5",
    "ic5",
    "upconv_disp5",
    "conv_disp5",
    "upc4",
    "ic4",
    "upconv_disp4",
    "conv_disp4",
    "upc3",
    "ic3",
    "upconv_disp3",
    "conv_disp3",
    "upc2",
    "ic2",
    "upconv_disp2",
    "conv_disp2",
    "upc1",
    "ic1",
    "upconv_disp1",
    "conv_disp1",
    "embednet",
    "dfn_generator",
    "pacconv",
    "sga_costAgg",
];

/// Build the eval graph; returns the disparity [N,H,W].
pub fn build(
    b: &mut Builder,
    left: ValueId,
    right: ValueId,
    filter: Filter,
    s: &Settings,
) -> BuildResult<ValueId> {
    let mark = b.param_mark();
    let corr_levels = s.max_disp / 4;

    // shared encoder on both images: conv1 (k7 s2 p3), conv2 (k5 s2 p2), BN + ReLU (dispnet.py:288, 297)
    let conv1 = ConvSpec::new(2, 3, 64, 7, 2, 3);
    let conv2 = ConvSpec::new(2, 64, 128, 5, 2, 2);
    let c1_left = seq_conv_bn(b, "conv1", left, &conv1, false, true)?;
    let f_left = seq_conv_bn(b, "conv2", c1_left, &conv2, false, true)?;
    let c1_right = seq_conv_bn(b, "conv1", right, &conv1, false, true)?;
    let f_right = seq_conv_bn(b, "conv2", c1_right, &conv2, false, true)?;

    let corr = correlation(b, f_left, f_right, corr_levels)?;
    let corr = match filter {
        Filter::None => corr,
        Filter::Sabf => {
            // embedding of the left image at H/4, align_corners=True (attenStereoNet_embed_dispnetc.py:92-104)
            let small = downscale(b, "left_scale", left, 4, true)?;
            let embed = sabf::embed_net(b, "embednet", small)?;
            sabf::bilateral_filter(b, "bifilter", corr, embed, s)?
        }
        Filter::Dfn => {
            // filtered_correlation1D ≡ DynamicFilter(Corr1D(L, R)) (filter_corr1D.py:57-84, ops.md §8b)
            let small = downscale(b, "left_scale", left, 4, true)?;
            let f = dfn::filter_generator(b, "dfn_generator", small, s.kernel_size)?;
            dfn::dynamic_filter(b, "corr_func.dfn", corr, &f, s)?
        }
        Filter::Pac => {
            // guide = the left conv2 feature out_x (attenStereoNet_pac_dispnetc.py:114-132); the
            // disparities are the channels and get mixed (Q11)
            pac::pixel_adaptive_conv(b, "pacconv", corr, f_left, corr_levels, corr_levels, s)?
        }
        Filter::Sga => {
            // the correlation as a 1-channel volume [N,1,D,H/4,W/4] through the DAF-SGA block,
            // guided by the full-size left image (attenStereoNet_sga_dispnetc.py:100-107)
            let volume = b.unsqueeze("sga_costAgg.in", corr, 1);
            let volume = daf_sga(b, "sga_costAgg", volume, left, 1, s)?;
            b.squeeze("sga_costAgg.out", volume, 1)?
        }
    };
    let redir = seq_conv_bn(
        b,
        "conv_redir",
        f_left,
        &ConvSpec::new(2, 128, 64, 1, 1, 0),
        false,
        true,
    )?;
    let x = b.concat("conv3a.in", &[corr, redir], 1)?;
    let x = seq_conv_bn(
        b,
        "conv3a",
        x,
        &ConvSpec::new(2, 64 + corr_levels, 256, 5, 2, 2),
        false,
        true,
    )?;
    let c3 = conv3x3(b, "conv3b", x, 256, 256)?;
    let x = down3x3(b, "conv4a", c3, 256, 512)?;
    let c4 = conv3x3(b, "conv4b", x, 512, 512)?;
    let x = down3x3(b, "conv5a", c4, 512, 512)?;
    let c5 = conv3x3(b, "conv5b", x, 512, 512)?;
    let x = down3x3(b, "conv6a", c5, 512, 1024)?;
    let x = conv3x3(b, "conv6b", x, 1024, 1024)?;
    let disp6 = disp_head(b, "conv_disp6", x, 1024)?;

    // decoder: ic_l(cat(upc_l(x), shortcut, upconv_disp_{l+1}(disp_{l+1}))), then disp_l (dispnet.py:395-435)
    let x = decoder_level(b, 5, x, c5, disp6, 1024, 512)?;
    let disp5 = disp_head(b, "conv_disp5", x, 512)?;
    let x = decoder_level(b, 4, x, c4, disp5, 512, 256)?;
    let disp4 = disp_head(b, "conv_disp4", x, 256)?;
    let x = decoder_level(b, 3, x, c3, disp4, 256, 128)?;
    let disp3 = disp_head(b, "conv_disp3", x, 128)?;
    let x = decoder_level(b, 2, x, f_left, disp3, 128, 64)?;
    let disp2 = disp_head(b, "conv_disp2", x, 64)?;
    let x = decoder_level(b, 1, x, c1_left, disp2, 64, 32)?;
    // upconv_disp1 is registered but only a training head would read it
    b.unused_conv("upconv_disp1.0", &[1, 1, 4, 4], None);
    b.unused_batch_norm("upconv_disp1.1", 1);
    let disp1 = disp_head(b, "conv_disp1", x, 32)?;

    // the disparity at H/2, resized to 8·H3 × 8·W3, align_corners=True, not rescaled (Q12, Q18)
    let h3w3 = b.shape(disp3)[2..].to_vec();
    let out_size: Vec<_> = h3w3.iter().map(|d| d.mul(8)).collect();
    let full = b.resize_linear("disp_out3", disp1, &out_size, true)?;
    let disp = b.squeeze("disp_out3.squeeze", full, 1)?;

    b.reorder_params(mark, "", REGISTRATION_ORDER)?;
    Ok(disp)
}

/// `correlation1D_map_V1(D)`: Σ_c L·R(x−d), summed over channels, not averaged (Q12, ops.md §6.1).
fn correlation(
    b: &mut Builder,
    left: ValueId,
    right: ValueId,
    levels: usize,
) -> BuildResult<ValueId> {
    let op = DafOp::from_attributes(
        "Correlation1D",
        &AttrMap::new().int("max_disparity", levels as i64),
    )
    .map_err(|e| BuildError::new("corr_func", e.to_string()))?;
    b.daf("corr_func", &op, &[Some(left), Some(right)])
}

/// `conv3x3_bn`: Conv k3 p1 (no bias) + BN + ReLU.
fn conv3x3(
    b: &mut Builder,
    name: &str,
    x: ValueId,
    cin: usize,
    cout: usize,
) -> BuildResult<ValueId> {
    seq_conv_bn(
        b,
        name,
        x,
        &ConvSpec::new(2, cin, cout, 3, 1, 1),
        false,
        true,
    )
}

/// `downsample_conv_bn(k=3)`: Conv k3 s2 p1 (no bias) + BN + ReLU.
fn down3x3(
    b: &mut Builder,
    name: &str,
    x: ValueId,
    cin: usize,
    cout: usize,
) -> BuildResult<ValueId> {
    seq_conv_bn(
        b,
        name,
        x,
        &ConvSpec::new(2, cin, cout, 3, 2, 1),
        false,
        true,
    )
}

/// `conv_disp_l = conv3x3_bn(cin, 1, is_bn=False)`: Conv k3 p1 with bias + ReLU (dispnet.py:314-315).
fn disp_head(b: &mut Builder, name: &str, x: ValueId, cin: usize) -> BuildResult<ValueId> {
    let y = b.conv(
        &format!("{name}.0"),
        x,
        &ConvSpec::new(2, cin, 1, 3, 1, 1).bias(true),
    )?;
    Ok(b.relu(&format!("{name}.1"), y))
}

/// One decoder level `l`: `upc_l` (ConvT k4 s2 p1 + BN + ReLU) of `x`, the encoder `shortcut`,
/// `upconv_disp_{l+1}` (ConvT 1→1 k4 s2 p1 + BN + ReLU) of the coarser disparity, concatenated
/// in that order and fused by `ic_l` (conv3x3_bn).
fn decoder_level(
    b: &mut Builder,
    level: usize,
    x: ValueId,
    shortcut: ValueId,
    coarse_disp: ValueId,
    cin: usize,
    cout: usize,
) -> BuildResult<ValueId> {
    let up4 = |cin, cout| ConvSpec::new(2, cin, cout, 4, 2, 1);
    let up = seq_conv_bn(b, &format!("upc{level}"), x, &up4(cin, cout), true, true)?;
    let up_disp = seq_conv_bn(
        b,
        &format!("upconv_disp{}", level + 1),
        coarse_disp,
        &up4(1, 1),
        true,
        true,
    )?;
    let skip = b.shape(shortcut)[1].known().expect("known channels");
    let cat = b.concat(&format!("ic{level}.in"), &[up, shortcut, up_disp], 1)?;
    conv3x3(b, &format!("ic{level}"), cat, cout + skip + 1, cout)
}
