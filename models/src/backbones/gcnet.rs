//! GCNet, Kendall version with the quarter-size cost volume ("gcnetAKQ",
//! `src/baselines/GCNet/models/gcnet.py:77-283`) and its DAF variants, which filter the cost
//! volume before `cost_aggregation_kendall` (`src/modules/attenStereoNet_{embed,dfn,pac}_gcnet.py`,
//! ops.md §8).

use crate::builder::blocks::{downscale, seq_conv_bn};
use crate::builder::{BuildError, BuildResult, Builder, ConvSpec};
use crate::filters::sga::daf_sga;
use crate::filters::{dfn, pac, sabf};
use crate::ir::{Dim, ValueId};
use crate::zoo::{Filter, Settings};
use dafc_ops::{AttrMap, DafOp};

/// Feature channels `F` (`gcnet.py:91`).
const F: usize = 32;
/// Residual blocks in the feature extractor (`gcnet.py:94`).
const RES_BLOCKS: usize = 8;
/// The quarter-size flavour halves the images first (`gcnet.py:241-244`).
const IMG_DS_SCALE: usize = 2;

/// Module registration order of `GCNet.__init__` (`gcnet.py:100-131`); the DAF wrappers register
/// their filter module after it. Forward uses the filter before the 3-D net.
const REGISTRATION_ORDER: &[&str] = &[
    "convbn0",
    "res_block",
    "conv1",
    "conv3dbn_1",
    "conv3dbn_2",
    "block_3d_1",
    "block_3d_2",
    "block_3d_3",
    "block_3d_4",
    "deconvbn1",
    "deconvbn2",
    "deconvbn3",
    "deconvbn4",
    "deconv5",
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
    let (h, w) = (b.shape(left)[2], b.shape(left)[3]);
    // both images at H/2, bilinear align_corners=True (gcnet.py:243-244)
    let imgl = downscale(b, "imgl", left, IMG_DS_SCALE, true)?;
    let imgr = downscale(b, "imgr", right, IMG_DS_SCALE, true)?;
    let f_left = feature_extraction(b, imgl)?;
    let f_right = feature_extraction(b, imgr)?;

    // cost_volume_faster, D = maxdisp/(2·2) = 48 at H/4, left half never masked (Q1, gcnet.py:255)
    let levels = s.max_disp / (2 * IMG_DS_SCALE);
    let ccv = DafOp::from_attributes(
        "ConcatCostVolume",
        &AttrMap::new()
            .int("max_disparity", levels as i64)
            .int("mask_left", 0),
    )
    .map_err(|e| BuildError::new("cost_volume", e.to_string()))?;
    let cv = b.daf("cost_volume", &ccv, &[Some(f_left), Some(f_right)])?;

    let cv = match filter {
        Filter::None => cv,
        Filter::Sabf => {
            // embedding of the left image at H//4 = H//(2·img_ds_scale) (attenStereoNet_embed_gcnet.py:90-110)
            let small = downscale(b, "left_scale", left, 2 * IMG_DS_SCALE, true)?;
            let embed = sabf::embed_net(b, "embednet", small)?;
            sabf::bilateral_filter(b, "bifilter", cv, embed, s)?
        }
        Filter::Dfn => {
            // the filter generator on the same H//4 image (attenStereoNet_dfn_gcnet.py:93-113)
            let small = downscale(b, "left_scale", left, 2 * IMG_DS_SCALE, true)?;
            let f = dfn::filter_generator(b, "dfn_generator", small, s.kernel_size)?;
            dfn::dynamic_filter(b, "dfn_layer", cv, &f, s)?
        }
        Filter::Pac => {
            // guide = f_imgl, the raw conv1 feature (attenStereoNet_pac_gcnet.py:96-97)
            pac::pixel_adaptive_conv(b, "pacconv", cv, f_left, 2 * F, 2 * F, s)?
        }
        // the DAF-SGA block, guided by the full-size left image, downsample scale 4 for the
        // quarter-size volume (attenStereoNet_sga_gcnet.py:43, 106-107)
        Filter::Sga => daf_sga(b, "sga_costAgg", cv, left, 2 * F, s)?,
    };

    // [N,1,maxdisp/2,H/2,W/2]; the reference views it as [N,maxdisp/2,H/2,W/2], adds the channel
    // back and upsamples trilinearly to [maxdisp,H,W] with align_corners=True (gcnet.py:263-271),
    // which is resizing the 5-D output directly
    let cost = cost_aggregation_kendall(b, cv)?;
    let full = b.resize_linear("cost_upsample", cost, &[Dim::Known(s.max_disp), h, w], true)?;
    let full = b.squeeze("cost_upsample.squeeze", full, 1)?;
    // softmax of +cost, not −cost (Q7, gcnet.py:272)
    let disp = b.soft_argmax("prob", "disparityregression", full)?;
    b.reorder_params(mark, "", REGISTRATION_ORDER)?;
    Ok(disp)
}

/// `feature_extraction` (`gcnet.py:143-153`), shared by both images: convbn0 (k5 s2 p2) + ReLU,
/// 8 residual `BasicBlock`s, then `conv1` (k3 p1, bias, no BN or ReLU). Output [N,32,H/4,W/4].
fn feature_extraction(b: &mut Builder, img: ValueId) -> BuildResult<ValueId> {
    let mut y = seq_conv_bn(
        b,
        "convbn0",
        img,
        &ConvSpec::new(2, 3, F, 5, 2, 2),
        false,
        true,
    )?;
    for i in 0..RES_BLOCKS {
        y = basic_block(b, &format!("res_block.{i}"), y)?;
    }
    b.conv("conv1", y, &ConvSpec::new(2, F, F, 3, 1, 1).bias(true))
}

/// `BasicBlock` (`gcnet.py:34-46`): relu(convbn1) → convbn2 → + x → relu.
fn basic_block(b: &mut Builder, prefix: &str, x: ValueId) -> BuildResult<ValueId> {
    let spec = ConvSpec::new(2, F, F, 3, 1, 1);
    let y = seq_conv_bn(b, &format!("{prefix}.convbn1"), x, &spec, false, true)?;
    let y = seq_conv_bn(b, &format!("{prefix}.convbn2"), y, &spec, false, false)?;
    let y = b.add(&format!("{prefix}.add"), y, x)?;
    Ok(b.relu(&format!("{prefix}.relu"), y))
}

/// `convbn_3d(k3, p1)` + ReLU.
fn conv3d_relu(
    b: &mut Builder,
    name: &str,
    x: ValueId,
    cin: usize,
    cout: usize,
    stride: usize,
) -> BuildResult<ValueId> {
    seq_conv_bn(
        b,
        name,
        x,
        &ConvSpec::new(3, cin, cout, 3, stride, 1),
        false,
        true,
    )
}

/// `Conv3DBlock_Kendall` (`gcnet.py:62-75`): three convbn_3d + ReLU, the first strided; returns
/// (last, first) — the first feeds the next block.
fn block_3d(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    cin: usize,
    cout: usize,
) -> BuildResult<(ValueId, ValueId)> {
    let first = conv3d_relu(b, &format!("{prefix}.convbn_3d_1"), x, cin, cout, 2)?;
    let y = conv3d_relu(b, &format!("{prefix}.convbn_3d_2"), first, cout, cout, 1)?;
    let y = conv3d_relu(b, &format!("{prefix}.convbn_3d_3"), y, cout, cout, 1)?;
    Ok((y, first))
}

/// `deconvbn_3d` (ConvT3d k3 s2 p1 op1, no bias, + BN) of `x`, + `residual`, ReLU (`gcnet.py:212-215`).
fn deconv_add_relu(
    b: &mut Builder,
    name: &str,
    x: ValueId,
    residual: ValueId,
    cin: usize,
    cout: usize,
) -> BuildResult<ValueId> {
    let y = seq_conv_bn(
        b,
        name,
        x,
        &ConvSpec::new(3, cin, cout, 3, 2, 1).output_padding(1),
        true,
        false,
    )?;
    let y = b.add(&format!("{name}.add"), y, residual)?;
    Ok(b.relu(&format!("{name}.relu"), y))
}

/// `cost_aggregation_kendall` (`gcnet.py:188-219`) on the cost volume [N,64,D,H/4,W/4]: the
/// strided blocks start from `cv` and from each other's *first* conv, as in Kendall's paper.
/// Returns `deconv5`'s output [N,1,2D,H/2,W/2].
fn cost_aggregation_kendall(b: &mut Builder, cv: ValueId) -> BuildResult<ValueId> {
    let x = conv3d_relu(b, "conv3dbn_1", cv, 2 * F, F, 1)?;
    let res_l20 = conv3d_relu(b, "conv3dbn_2", x, F, F, 1)?;
    let (res_l23, out_21) = block_3d(b, "block_3d_1", cv, 2 * F, 2 * F)?;
    let (res_l26, out_24) = block_3d(b, "block_3d_2", out_21, 2 * F, 2 * F)?;
    let (res_l29, out_27) = block_3d(b, "block_3d_3", out_24, 2 * F, 2 * F)?;
    let (x, _) = block_3d(b, "block_3d_4", out_27, 2 * F, 4 * F)?;
    let x = deconv_add_relu(b, "deconvbn1", x, res_l29, 4 * F, 2 * F)?;
    let x = deconv_add_relu(b, "deconvbn2", x, res_l26, 2 * F, 2 * F)?;
    let x = deconv_add_relu(b, "deconvbn3", x, res_l23, 2 * F, 2 * F)?;
    let x = deconv_add_relu(b, "deconvbn4", x, res_l20, 2 * F, F)?;
    // last deconv: bias, no BN or ReLU (gcnet.py:131)
    b.conv_transpose(
        "deconv5",
        x,
        &ConvSpec::new(3, F, 1, 3, 2, 1).output_padding(1).bias(true),
    )
}
