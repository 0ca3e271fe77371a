//! Every op rejects bad attributes and bad input shapes with a message that names the op, the
//! attribute or input, and what was expected.

use dafc_ops::{AttrMap, AttrValue, DafOp, Dim, OpError};

fn attr_err(op: &str, attrs: AttrMap) -> String {
    DafOp::from_attributes(op, &attrs).unwrap_err().to_string()
}

fn shape_err(op: &str, attrs: AttrMap, shapes: &[Option<Vec<usize>>]) -> String {
    let op = DafOp::from_attributes(op, &attrs).unwrap();
    let refs: Vec<Option<&[usize]>> = shapes.iter().map(|s| s.as_deref()).collect();
    op.infer_shape(&refs).unwrap_err().to_string()
}

fn s(v: &[usize]) -> Option<Vec<usize>> {
    Some(v.to_vec())
}

fn contains(msg: &str, parts: &[&str]) {
    for p in parts {
        assert!(msg.contains(p), "message {msg:?} lacks {p:?}");
    }
}

#[test]
fn unknown_op_and_unknown_attribute() {
    let e = attr_err("Sga", AttrMap::new());
    contains(&e, &["unknown op type 'Sga'", "SemiGlobalAggregation"]);
    let e = attr_err("SemiGlobalAggregation", AttrMap::new().int("radius", 2));
    contains(
        &e,
        &[
            "SemiGlobalAggregation",
            "attribute radius",
            "unknown",
            "no attributes",
        ],
    );
    let e = attr_err("Correlation1D", AttrMap::new().int("max_disp", 4));
    contains(&e, &["Correlation1D", "max_disp", "known: max_disparity"]);
}

#[test]
fn attribute_types_are_checked() {
    let e = attr_err(
        "LocalGuidedAggregation",
        AttrMap::new().float("radius", 2.0),
    );
    contains(
        &e,
        &[
            "LocalGuidedAggregation",
            "attribute radius",
            "must be an INT, found FLOAT 2",
        ],
    );
    let e = attr_err("SegAwareBilateralFilter", AttrMap::new().int("sigma_s", 1));
    contains(
        &e,
        &[
            "SegAwareBilateralFilter",
            "sigma_s",
            "must be a FLOAT, found INT 1",
        ],
    );
    let mut m = AttrMap::new();
    m.0.insert("dilation".into(), AttrValue::Other("STRING"));
    contains(
        &attr_err("DynamicLocalFilter", m),
        &["dilation", "found STRING"],
    );
}

#[test]
fn bad_attribute_values() {
    let cases: &[(&str, AttrMap, &[&str])] = &[
        (
            "PixelAdaptiveConv",
            AttrMap::new().int("kernel_size", 4),
            &["PixelAdaptiveConv", "kernel_size", "= 4", "odd"],
        ),
        (
            "PixelAdaptiveConv",
            AttrMap::new().int("kernel_size", 0),
            &["kernel_size", "= 0", "in 1..=255"],
        ),
        (
            "PixelAdaptiveConv",
            AttrMap::new().int("dilation", 0),
            &["dilation", "= 0"],
        ),
        (
            "PixelAdaptiveConv",
            AttrMap::new().int("padding", 3),
            &["padding", "= 3", "'same' padding", "= 4"],
        ),
        (
            "DynamicLocalFilter",
            AttrMap::new().int("kernel_size", 6),
            &["DynamicLocalFilter", "kernel_size", "= 6", "odd"],
        ),
        (
            "DynamicLocalFilter",
            AttrMap::new().int("dilation", 0),
            &["DynamicLocalFilter", "dilation", "= 0"],
        ),
        (
            "LocalGuidedAggregation",
            AttrMap::new().int("radius", -1),
            &["LocalGuidedAggregation", "radius", "= -1"],
        ),
        (
            "LocalGuidedAggregation",
            AttrMap::new().int("iterations", 0),
            &["iterations", "= 0"],
        ),
        (
            "SegAwareBilateralFilter",
            AttrMap::new().float("sigma_s", 0.0),
            &["SegAwareBilateralFilter", "sigma_s", "= 0", "> 0"],
        ),
        (
            "SegAwareBilateralFilter",
            AttrMap::new().float("sigma_s", -0.5),
            &["sigma_s", "= -0.5"],
        ),
        (
            "SegAwareBilateralFilter",
            AttrMap::new().float("sigma_r", 0.0),
            &["sigma_r", "> 0"],
        ),
        (
            "SegAwareBilateralFilter",
            AttrMap::new().float("sigma_r", f32::NAN),
            &["sigma_r", "NaN"],
        ),
        (
            "SegAwareBilateralFilter",
            AttrMap::new().int("dilation", 0),
            &["SegAwareBilateralFilter", "dilation", "= 0"],
        ),
        (
            "Correlation1D",
            AttrMap::new().int("max_disparity", 0),
            &["Correlation1D", "max_disparity", "= 0", "must be in 1..="],
        ),
        (
            "ConcatCostVolume",
            AttrMap::new().int("max_disparity", 0),
            &["ConcatCostVolume", "max_disparity", "= 0"],
        ),
        (
            "ConcatCostVolume",
            AttrMap::new().int("mask_left", 2),
            &["ConcatCostVolume", "mask_left", "= 2", "0..=1"],
        ),
    ];
    for (op, attrs, parts) in cases {
        contains(&attr_err(op, attrs.clone()), parts);
    }
}

#[test]
fn sga_shapes() {
    let x = s(&[1, 32, 4, 8, 8]);
    let g = s(&[1, 32, 5, 8, 8]);
    let op = "SemiGlobalAggregation";
    let bad = s(&[1, 32, 4, 8, 8]);
    let e = shape_err(
        op,
        AttrMap::new(),
        &[x.clone(), g.clone(), g.clone(), g.clone(), bad],
    );
    assert_eq!(
        e,
        "SemiGlobalAggregation: input G_left has shape [1,32,4,8,8], expected [1,32,5,8,8]"
    );
    let e = shape_err(
        op,
        AttrMap::new(),
        &[
            s(&[1, 32, 8, 8]),
            g.clone(),
            g.clone(),
            g.clone(),
            g.clone(),
        ],
    );
    contains(&e, &["input X", "rank 4", "expected rank 5"]);
    let e = shape_err(
        op,
        AttrMap::new(),
        &[
            x.clone(),
            g.clone(),
            s(&[1, 16, 5, 8, 8]),
            g.clone(),
            g.clone(),
        ],
    );
    contains(&e, &["input G_up", "[1,16,5,8,8]", "expected [1,32,5,8,8]"]);
    let e = shape_err(
        op,
        AttrMap::new(),
        &[x.clone(), g.clone(), g.clone(), g.clone()],
    );
    contains(&e, &["expected 5 inputs, got 4"]);
    let e = shape_err(
        op,
        AttrMap::new(),
        &[x, g.clone(), g.clone(), g.clone(), None],
    );
    contains(&e, &["input G_left", "required but missing"]);
}

#[test]
fn lga_shapes() {
    let a = AttrMap::new().int("radius", 2).int("iterations", 2);
    let e = shape_err(
        "LocalGuidedAggregation",
        a.clone(),
        &[s(&[1, 7, 13, 21]), s(&[1, 27, 13, 21])],
    );
    assert_eq!(
        e,
        "LocalGuidedAggregation: input F has shape [1,27,13,21], expected [1,75,13,21]"
    );
    let e = shape_err(
        "LocalGuidedAggregation",
        a,
        &[s(&[1, 7, 13]), s(&[1, 75, 13, 21])],
    );
    contains(&e, &["input X", "rank 3", "expected rank 4"]);
}

#[test]
fn pac_shapes() {
    let op = "PixelAdaptiveConv";
    let a = AttrMap::new()
        .int("kernel_size", 5)
        .int("dilation", 2)
        .int("padding", 4);
    let e = shape_err(
        op,
        a.clone(),
        &[
            s(&[2, 3, 13, 21]),
            s(&[2, 5, 13, 21]),
            s(&[4, 3, 3, 3]),
            s(&[4]),
        ],
    );
    contains(&e, &["input W", "[4,3,3,3]", "expected [4,3,5,5]"]);
    let e = shape_err(
        op,
        a.clone(),
        &[
            s(&[2, 3, 13, 21]),
            s(&[2, 5, 13, 20]),
            s(&[4, 3, 5, 5]),
            None,
        ],
    );
    contains(&e, &["input Guide", "[2,5,13,20]", "expected [2,5,13,21]"]);
    let e = shape_err(
        op,
        a.clone(),
        &[
            s(&[2, 3, 13, 21]),
            s(&[2, 5, 13, 21]),
            s(&[4, 2, 5, 5]),
            None,
        ],
    );
    contains(&e, &["input W", "expected [4,3,5,5]"]);
    let e = shape_err(
        op,
        a.clone(),
        &[
            s(&[2, 3, 13, 21]),
            s(&[2, 5, 13, 21]),
            s(&[4, 3, 5, 5]),
            s(&[3]),
        ],
    );
    contains(&e, &["input B", "[3]", "expected [4]"]);
    let e = shape_err(
        op,
        a,
        &[
            s(&[2, 3, 1, 13, 21, 1]),
            s(&[2, 5, 13, 21]),
            s(&[4, 3, 5, 5]),
            None,
        ],
    );
    contains(&e, &["input X", "rank 6", "expected rank 4 or 5"]);
}

#[test]
fn dfn_sabf_shapes() {
    let a = AttrMap::new().int("kernel_size", 5).int("dilation", 2);
    let e = shape_err(
        "DynamicLocalFilter",
        a.clone(),
        &[s(&[1, 2, 4, 9, 14]), s(&[1, 9, 9, 14]), None],
    );
    assert_eq!(
        e,
        "DynamicLocalFilter: input Filters has shape [1,9,9,14], expected [1,25,9,14]"
    );
    let e = shape_err(
        "DynamicLocalFilter",
        a,
        &[s(&[1, 2, 9, 14]), s(&[1, 25, 9, 14]), s(&[1, 2, 9, 14])],
    );
    contains(&e, &["input Bias", "expected [1,1,9,14]"]);
    let e = shape_err(
        "SegAwareBilateralFilter",
        AttrMap::new(),
        &[s(&[2, 3, 13, 21]), s(&[1, 8, 13, 21])],
    );
    contains(
        &e,
        &[
            "SegAwareBilateralFilter: input Embedding",
            "[1,8,13,21]",
            "expected [2,8,13,21]",
        ],
    );
}

#[test]
fn correlation_and_volume_shapes() {
    for op in ["Correlation1D", "ConcatCostVolume"] {
        let e = shape_err(
            op,
            AttrMap::new(),
            &[s(&[1, 8, 13, 21]), s(&[1, 8, 13, 20])],
        );
        contains(
            &e,
            &[op, "input Right", "[1,8,13,20]", "expected [1,8,13,21]"],
        );
        let e = shape_err(
            op,
            AttrMap::new(),
            &[s(&[1, 0, 13, 21]), s(&[1, 0, 13, 21])],
        );
        contains(&e, &["input Left", "empty dimension"]);
    }
}

#[test]
fn shape_inference_with_symbolic_sizes() {
    let h = || Dim::from("H");
    let w = || Dim::from("W");
    let op = DafOp::from_attributes("ConcatCostVolume", &AttrMap::new().int("max_disparity", 48))
        .unwrap();
    let l = [Dim::Known(1), Dim::Known(32), h(), w()];
    let out = op.infer_shape(&[Some(&l[..]), Some(&l[..])]).unwrap();
    assert_eq!(
        out,
        vec![Dim::Known(1), Dim::Known(64), Dim::Known(48), h(), w()]
    );
    let op = DafOp::from_attributes("PixelAdaptiveConv", &AttrMap::new()).unwrap();
    let x = vec![Dim::Known(1), Dim::Known(64), Dim::Known(48), h(), w()];
    let g = [Dim::Known(1), Dim::Known(32), h(), w()];
    let wt = [Dim::Known(64), Dim::Known(64), Dim::Known(5), Dim::Known(5)];
    let out = op
        .infer_shape(&[Some(&x[..]), Some(&g[..]), Some(&wt[..]), None])
        .unwrap();
    assert_eq!(out, x);
    // A known mismatch is still caught among symbolic dims.
    let op = DafOp::from_attributes("SegAwareBilateralFilter", &AttrMap::new()).unwrap();
    let e = op
        .infer_shape(&[
            Some(&x[..]),
            Some(&[Dim::Known(2), Dim::Known(16), h(), w()][..]),
        ])
        .unwrap_err();
    assert!(
        matches!(
            e,
            OpError::Input {
                input: "Embedding",
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn reference_rejects_bad_shapes_instead_of_panicking() {
    use dafc_ops::TensorView;
    let op = DafOp::from_attributes("DynamicLocalFilter", &AttrMap::new()).unwrap();
    let x = vec![0.0; 2 * 3 * 4];
    let f = vec![0.0; 9 * 3 * 4];
    let e = op
        .reference(&[
            Some(TensorView::new(&[1, 2, 3, 4], &x)),
            Some(TensorView::new(&[1, 9, 3, 4], &f)),
            None,
        ])
        .unwrap_err();
    assert!(e.to_string().contains("Filters"), "{e}");
}

#[test]
fn every_schema_documents_itself() {
    for s in dafc_ops::schemas() {
        assert!(!s.doc.is_empty() && !s.inputs.is_empty(), "{}", s.op_type);
        assert!(dafc_ops::schema(s.op_type).is_some());
        // every attribute has a doc and the parser accepts the defaults
        for a in s.attributes {
            assert!(!a.doc.is_empty(), "{}.{}", s.op_type, a.name);
        }
        DafOp::from_attributes(s.op_type, &AttrMap::new()).unwrap();
    }
}
