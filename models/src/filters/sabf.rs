//! Segmentation-aware bilateral filtering (the reference's "embed" variants): the embedding
//! network `embed_net` (`src/modules/embednetwork.py:220-316`, ops.md §5.4) and the application
//! of our `SegAwareBilateralFilter` op to a cost volume (ops.md §5.3, §5.5).

use crate::builder::{join, BuildError, BuildResult, Builder, ConvSpec};
use crate::ir::ValueId;
use crate::zoo::Settings;
use dafc_ops::{AttrMap, DafOp};

/// Channels of the embedding `embed_net` produces.
pub const EMBEDDING_CHANNELS: usize = 64;

/// `embed_net` on `image` [N,3,h,w] (the downscaled left image): returns the embedding
/// [N,64,h,w]. Declares `prefix.conv1_0` ... `prefix.avgConv` in registration order
/// (which is also the forward order).
pub fn embed_net(b: &mut Builder, prefix: &str, image: ValueId) -> BuildResult<ValueId> {
    let p = |n: &str| join(prefix, n);
    let size = b.shape(image)[2..].to_vec();
    // every conv is a 3×3 "same" conv with bias, followed by ReLU (embednetwork.py:227-246, 290-307)
    let conv_relu =
        |b: &mut Builder, n: &str, x: ValueId, cin: usize, cout: usize| -> BuildResult<ValueId> {
            let y = b.conv(&p(n), x, &ConvSpec::new(2, cin, cout, 3, 1, 1).bias(true))?;
            Ok(b.relu(&p(&format!("{n}.relu")), y))
        };
    let a = conv_relu(b, "conv1_0", image, 3, 64)?;
    let b1 = conv_relu(b, "conv1_1", a, 64, 64)?;
    let x = b.max_pool(&p("max_pool1"), b1, 3, 2, 1)?;
    let c = conv_relu(b, "conv2_0", x, 64, 128)?;
    let d = conv_relu(b, "conv2_1", c, 128, 128)?;
    let x = b.max_pool(&p("max_pool2"), d, 3, 2, 1)?;
    let e = conv_relu(b, "conv3_0", x, 128, 256)?;
    let e = conv_relu(b, "conv3_1", e, 256, 256)?;
    let e = conv_relu(b, "conv3_2", e, 256, 256)?;
    // the three coarse maps go back to the input size, align_corners=True (embednetwork.py:299-308)
    let up_c = b.resize_linear(&p("up_conv2_0"), c, &size, true)?;
    let up_d = b.resize_linear(&p("up_conv2_1"), d, &size, true)?;
    let up_e = b.resize_linear(&p("up_conv3_2"), e, &size, true)?;
    let fused = b.concat(&p("fused"), &[image, a, b1, up_c, up_d, up_e], 1)?;
    // 1×1 fusion conv, no activation: the embedding is signed
    b.conv(
        &p("avgConv"),
        fused,
        &ConvSpec::new(
            2,
            3 + 64 + 64 + 128 + 128 + 256,
            EMBEDDING_CHANNELS,
            1,
            1,
            0,
        )
        .bias(true),
    )
}

/// The `SegAwareBilateralFilter` op of the settings (σs, σr, dilation).
pub fn bilateral_op(s: &Settings) -> BuildResult<DafOp> {
    let attrs = AttrMap::new()
        .float("sigma_s", s.sigma_s)
        .float("sigma_r", s.sigma_r)
        .int("dilation", s.dilation as i64);
    DafOp::from_attributes("SegAwareBilateralFilter", &attrs)
        .map_err(|e| BuildError::new("bifilter", e.to_string()))
}

/// Bilateral filtering of `x` guided by `embedding` [N,F,h,w]: one op node. `x` is DispNetC's
/// correlation [N,D,h,w] or a 3-D net's cost volume [N,C,D,h,w]; in the 5-D case every
/// disparity slice gets the same per-pixel weights, which is what the reference's slice loop
/// computes (`attenStereoNet_embed_gcnet.py:106-110`, Q19).
pub fn bilateral_filter(
    b: &mut Builder,
    name: &str,
    x: ValueId,
    embedding: ValueId,
    s: &Settings,
) -> BuildResult<ValueId> {
    let op = bilateral_op(s)?;
    b.daf(name, &op, &[Some(x), Some(embedding)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::{Dim, Symbol};

    fn image(b: &mut Builder, h: Dim, w: Dim) -> ValueId {
        b.input("left", vec![Dim::Known(1), Dim::Known(3), h, w])
    }

    #[test]
    fn embedding_keeps_the_input_size_and_has_64_channels() {
        let mut b = Builder::new("t");
        let x = image(&mut b, Dim::Known(32), Dim::Known(64));
        let e = embed_net(&mut b, "embednet", x).unwrap();
        assert_eq!(
            b.shape(e),
            &[
                Dim::Known(1),
                Dim::Known(64),
                Dim::Known(32),
                Dim::Known(64)
            ]
        );
        let names: Vec<&str> = b.graph().params.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names.first(), Some(&"embednet.conv1_0.weight"));
        assert_eq!(names.last(), Some(&"embednet.avgConv.bias"));
        assert_eq!(names.len(), 16);
        assert_eq!(
            b.graph().param("embednet.avgConv.weight").unwrap().shape,
            vec![64, 643, 1, 1]
        );
    }

    #[test]
    fn embedding_and_filter_work_on_symbolic_sizes() {
        let mut b = Builder::new("t");
        let (h, w) = (Dim::sym(Symbol::H), Dim::sym(Symbol::W));
        let x = image(&mut b, h, w);
        let e = embed_net(&mut b, "embednet", x).unwrap();
        assert_eq!(b.shape(e)[2..], [h, w]);
        let cv = b.input(
            "cv",
            vec![Dim::Known(1), Dim::Known(64), Dim::Known(48), h, w],
        );
        let y = bilateral_filter(&mut b, "bifilter", cv, e, &Settings::default()).unwrap();
        assert_eq!(b.shape(y), b.shape(cv));
        let corr = b.input("corr", vec![Dim::Known(1), Dim::Known(48), h, w]);
        let y = bilateral_filter(&mut b, "bifilter", corr, e, &Settings::default()).unwrap();
        assert_eq!(b.shape(y), b.shape(corr));
    }

    #[test]
    fn filter_rejects_a_guide_of_another_size() {
        let mut b = Builder::new("t");
        let x = image(&mut b, Dim::Known(16), Dim::Known(16));
        let e = embed_net(&mut b, "embednet", x).unwrap();
        let corr = b.input(
            "corr",
            vec![Dim::Known(1), Dim::Known(48), Dim::Known(8), Dim::Known(16)],
        );
        assert!(bilateral_filter(&mut b, "bifilter", corr, e, &Settings::default()).is_err());
    }
}
