//! Pixel-adaptive convolution: `PacConv2d` (`src/modules/pac.py:753-804`, ops.md §3) as the DAF
//! models build it (`kernel_type='gaussian'`, no kernel normalisation, "same" padding), applied
//! with our `PixelAdaptiveConv` op. The guide is the backbone's choice (ops.md §3.4).

use crate::builder::{join, BuildError, BuildResult, Builder};
use crate::ir::{ParamRole, ValueId};
use crate::zoo::Settings;
use dafc_ops::{AttrMap, DafOp};

/// The `PixelAdaptiveConv` op of the settings: k, dilation, padding dilation·(k−1)/2
/// (`attenStereoNet_pac_gcnet.py:49`).
pub fn pac_op(s: &Settings) -> BuildResult<DafOp> {
    let attrs = AttrMap::new()
        .int("kernel_size", s.kernel_size as i64)
        .int("dilation", s.dilation as i64)
        .int("padding", (s.dilation * (s.kernel_size - 1) / 2) as i64);
    DafOp::from_attributes("PixelAdaptiveConv", &attrs)
        .map_err(|e| BuildError::new("pacconv", e.to_string()))
}

/// `PacConv2d(cin, cout, k, dilation, bias=True)` named `prefix` on `x` ([N,cin,h,w], or a cost
/// volume [N,cin,D,h,w] whose slices all get the same weights, Q19), adapted by `guide`
/// [N,F,h,w]. Declares `prefix.weight` [cout,cin,k,k] and `prefix.bias` [cout].
pub fn pixel_adaptive_conv(
    b: &mut Builder,
    prefix: &str,
    x: ValueId,
    guide: ValueId,
    cin: usize,
    cout: usize,
    s: &Settings,
) -> BuildResult<ValueId> {
    let op = pac_op(s)?;
    let k = s.kernel_size;
    let w = b.param(
        &join(prefix, "weight"),
        &[cout, cin, k, k],
        ParamRole::Weight,
    );
    let bias = b.param(&join(prefix, "bias"), &[cout], ParamRole::Bias);
    b.daf(prefix, &op, &[Some(x), Some(guide), Some(w), Some(bias)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::{Dim, Symbol};

    #[test]
    fn pac_mixes_channels_and_keeps_the_size() {
        let mut b = Builder::new("t");
        let corr = b.input(
            "corr",
            vec![
                Dim::Known(1),
                Dim::Known(48),
                Dim::Known(16),
                Dim::Known(32),
            ],
        );
        let guide = b.input(
            "guide",
            vec![
                Dim::Known(1),
                Dim::Known(128),
                Dim::Known(16),
                Dim::Known(32),
            ],
        );
        let y = pixel_adaptive_conv(&mut b, "pacconv", corr, guide, 48, 48, &Settings::default())
            .unwrap();
        assert_eq!(b.shape(y), b.shape(corr));
        let names: Vec<(&str, &[usize])> = b
            .graph()
            .params
            .iter()
            .map(|p| (p.name.as_str(), p.shape.as_slice()))
            .collect();
        assert_eq!(
            names,
            vec![
                ("pacconv.weight", &[48, 48, 5, 5][..]),
                ("pacconv.bias", &[48][..])
            ]
        );
        let node = b.graph().nodes.last().unwrap();
        assert_eq!(node.attr("padding"), Some(&crate::ir::Attr::Int(4)));
    }

    #[test]
    fn pac_on_a_symbolic_cost_volume() {
        let mut b = Builder::new("t");
        let (h, w) = (Dim::sym(Symbol::H).div(4), Dim::sym(Symbol::W).div(4));
        let cv = b.input(
            "cv",
            vec![Dim::sym(Symbol::N), Dim::Known(64), Dim::Known(48), h, w],
        );
        let guide = b.input("guide", vec![Dim::sym(Symbol::N), Dim::Known(32), h, w]);
        let y = pixel_adaptive_conv(&mut b, "pacconv", cv, guide, 64, 64, &Settings::default())
            .unwrap();
        assert_eq!(b.shape(y), b.shape(cv));
    }

    #[test]
    fn pac_rejects_a_volume_with_other_channels() {
        let mut b = Builder::new("t");
        let cv = b.input(
            "cv",
            vec![
                Dim::Known(1),
                Dim::Known(32),
                Dim::Known(8),
                Dim::Known(8),
                Dim::Known(8),
            ],
        );
        let guide = b.input(
            "guide",
            vec![Dim::Known(1), Dim::Known(32), Dim::Known(8), Dim::Known(8)],
        );
        assert!(
            pixel_adaptive_conv(&mut b, "pacconv", cv, guide, 64, 64, &Settings::default())
                .is_err()
        );
    }
}
