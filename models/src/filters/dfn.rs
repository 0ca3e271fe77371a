//! Dynamic filtering: the filter-generating network `filterGenerator` (`src/modules/dfn.py:187-293`,
//! ops.md §4.2) and the application of our `DynamicLocalFilter` op (ops.md §4.3, §4.4).

use crate::builder::{join, BuildError, BuildResult, Builder, ConvSpec};
use crate::ir::ValueId;
use crate::zoo::Settings;
use dafc_ops::{AttrMap, DafOp};

/// The slope of every generator activation (`dfn.py:136, 172`: `nn.LeakyReLU(0.01)`).
const LEAKY_SLOPE: f32 = 0.01;

/// What the generator predicts per pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DynamicFilters {
    /// [N,k²,h,w], softmax-normalised over the k² taps.
    pub filters: ValueId,
    /// [N,1,h,w], added after filtering (LeakyReLU-ed, not softmaxed: Q9).
    pub bias: ValueId,
}

/// `filterGenerator(F=32, dynamic_filter_size=(k,k), in_channels=3)` on `image` [N,3,h,w]
/// (h, w even: stride-2 conv then a deconv with output_padding 1). Declares
/// `prefix.conv1.conv` ... `prefix.conv11.conv` (deconv8: `prefix.deconv8.deconv`).
pub fn filter_generator(
    b: &mut Builder,
    prefix: &str,
    image: ValueId,
    kernel_size: usize,
) -> BuildResult<DynamicFilters> {
    let p = |n: &str| join(prefix, n);
    // BasicConv2d: Conv2d(bias=True) + LeakyReLU(0.01), on every layer including conv11 (dfn.py:113-142)
    let layer = |b: &mut Builder, n: &str, x: ValueId, spec: ConvSpec| -> BuildResult<ValueId> {
        let y = b.conv(&p(&format!("{n}.conv")), x, &spec.bias(true))?;
        Ok(b.leaky_relu(&p(&format!("{n}.relu")), y, LEAKY_SLOPE))
    };
    let c3 = |cin, cout, s| ConvSpec::new(2, cin, cout, 3, s, 1);
    let f = 32;
    let x = layer(b, "conv1", image, c3(3, f, 1))?;
    let x = layer(b, "conv2", x, c3(f, f, 2))?;
    let x = layer(b, "conv3", x, c3(f, 2 * f, 1))?;
    let x = layer(b, "conv4", x, c3(2 * f, 2 * f, 1))?;
    let x = layer(b, "conv5", x, c3(2 * f, 4 * f, 1))?;
    let x = layer(b, "conv6", x, c3(4 * f, 2 * f, 1))?;
    let x = layer(b, "conv7", x, c3(2 * f, 2 * f, 1))?;
    // BasicDeConv2d: ConvTranspose2d(k3, s2, p1, output_padding 1, bias) + LeakyReLU (dfn.py:147-178, 226-228)
    let y = b.conv_transpose(
        &p("deconv8.deconv"),
        x,
        &c3(2 * f, 2 * f, 2).output_padding(1).bias(true),
    )?;
    let x = b.leaky_relu(&p("deconv8.relu"), y, LEAKY_SLOPE);
    let x = layer(b, "conv9", x, c3(2 * f, 2 * f, 1))?;
    let x = layer(b, "conv10", x, ConvSpec::new(2, 2 * f, 4 * f, 1, 1, 0))?;
    let taps = kernel_size * kernel_size;
    let x = layer(b, "conv11", x, ConvSpec::new(2, 4 * f, taps + 1, 1, 1, 0))?;
    // filters = Softmax2d(x[:, :k²]), bias = x[:, k²:k²+1] (dfn.py:281-290)
    let logits = b.slice(&p("filters"), x, 1, 0, taps)?;
    let filters = b.softmax(&p("soft_max"), logits, 1)?;
    let bias = b.slice(&p("filters_biases"), x, 1, taps, taps + 1)?;
    Ok(DynamicFilters { filters, bias })
}

/// The `DynamicLocalFilter` op of the settings (k, dilation).
pub fn dynamic_filter_op(s: &Settings) -> BuildResult<DafOp> {
    let attrs = AttrMap::new()
        .int("kernel_size", s.kernel_size as i64)
        .int("dilation", s.dilation as i64);
    DafOp::from_attributes("DynamicLocalFilter", &attrs)
        .map_err(|e| BuildError::new("dfn_layer", e.to_string()))
}

/// `DynamicFilterLayer(k, dilation)` on `x` (DispNetC's correlation [N,D,h,w] or a cost volume
/// [N,C,D,h,w]): one op node; the same filters and bias for every channel and slice (Q19).
pub fn dynamic_filter(
    b: &mut Builder,
    name: &str,
    x: ValueId,
    f: &DynamicFilters,
    s: &Settings,
) -> BuildResult<ValueId> {
    let op = dynamic_filter_op(s)?;
    b.daf(name, &op, &[Some(x), Some(f.filters), Some(f.bias)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::{Dim, Symbol};

    #[test]
    fn generator_predicts_k2_filters_and_one_bias_at_the_input_size() {
        let mut b = Builder::new("t");
        let x = b.input(
            "left",
            vec![Dim::Known(2), Dim::Known(3), Dim::Known(16), Dim::Known(32)],
        );
        let f = filter_generator(&mut b, "dfn_generator", x, 5).unwrap();
        assert_eq!(
            b.shape(f.filters),
            &[
                Dim::Known(2),
                Dim::Known(25),
                Dim::Known(16),
                Dim::Known(32)
            ]
        );
        assert_eq!(
            b.shape(f.bias),
            &[Dim::Known(2), Dim::Known(1), Dim::Known(16), Dim::Known(32)]
        );
        let g = b.graph();
        assert_eq!(g.params.len(), 22);
        assert_eq!(
            g.param("dfn_generator.conv11.conv.weight").unwrap().shape,
            vec![26, 128, 1, 1]
        );
        assert_eq!(
            g.param("dfn_generator.deconv8.deconv.weight")
                .unwrap()
                .shape,
            vec![64, 64, 3, 3]
        );
        // the LeakyReLU is applied before the split, on all 26 channels (Q9)
        assert_eq!(
            g.nodes.iter().filter(|n| n.op_type == "LeakyRelu").count(),
            11
        );
    }

    #[test]
    fn generator_and_filter_work_on_symbolic_sizes() {
        let mut b = Builder::new("t");
        let (h, w) = (Dim::sym(Symbol::H).div(4), Dim::sym(Symbol::W).div(4));
        let x = b.input(
            "left",
            vec![
                Dim::sym(Symbol::N),
                Dim::Known(3),
                Dim::sym(Symbol::H),
                Dim::sym(Symbol::W),
            ],
        );
        let x = b.resize_linear("left_scale", x, &[h, w], true).unwrap();
        let f = filter_generator(&mut b, "dfn_generator", x, 5).unwrap();
        assert_eq!(b.shape(f.filters)[2..], [h, w]);
        let cv = b.input(
            "cv",
            vec![Dim::sym(Symbol::N), Dim::Known(64), Dim::Known(48), h, w],
        );
        let y = dynamic_filter(&mut b, "dfn_layer", cv, &f, &Settings::default()).unwrap();
        assert_eq!(b.shape(y), b.shape(cv));
    }

    #[test]
    fn filter_needs_k2_filters_of_the_settings() {
        let mut b = Builder::new("t");
        let x = b.input(
            "left",
            vec![Dim::Known(1), Dim::Known(3), Dim::Known(8), Dim::Known(8)],
        );
        let f = filter_generator(&mut b, "dfn_generator", x, 3).unwrap();
        let corr = b.input(
            "corr",
            vec![Dim::Known(1), Dim::Known(48), Dim::Known(8), Dim::Known(8)],
        );
        assert!(dynamic_filter(&mut b, "dfn_layer", corr, &f, &Settings::default()).is_err());
    }
}
