//! The rewrite rules on small hand-made graphs.

use super::*;
use tract_onnx::pb::{TensorProto, ValueInfoProto};

fn ints(name: &str, v: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

fn node(op: &str, ins: &[&str], out: &str, attrs: Vec<AttributeProto>) -> NodeProto {
    NodeProto {
        op_type: op.into(),
        name: out.into(),
        input: ins.iter().map(|s| s.to_string()).collect(),
        output: vec![out.into()],
        attribute: attrs,
        ..Default::default()
    }
}

fn conv(x: &str, w: &str, out: &str, stride: i64, pad: i64) -> NodeProto {
    node(
        "Conv",
        &[x, w],
        out,
        vec![
            ints("kernel_shape", &[3, 3, 3]),
            ints("strides", &[stride; 3]),
            ints("pads", &[pad; 6]),
            ints("dilations", &[1, 1, 1]),
        ],
    )
}

fn weight(name: &str, dims: &[i64]) -> TensorProto {
    TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: 1,
        ..Default::default()
    }
}

fn model(nodes: Vec<NodeProto>, inits: Vec<TensorProto>, outputs: &[&str]) -> ModelProto {
    ModelProto {
        graph: Some(GraphProto {
            node: nodes,
            initializer: inits,
            output: outputs
                .iter()
                .map(|o| ValueInfoProto {
                    name: o.to_string(),
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn ops(m: &ModelProto) -> Vec<(String, String, i64)> {
    m.graph
        .as_ref()
        .unwrap()
        .node
        .iter()
        .map(|n| {
            let relu = n
                .attribute
                .iter()
                .find(|a| a.name == "relu")
                .map_or(-1, |a| a.i);
            (n.op_type.clone(), n.output[0].clone(), relu)
        })
        .collect()
}

#[test]
fn rewrites_eligible_convs_and_fuses_a_sole_relu() {
    let mut m = model(
        vec![
            conv("x", "w", "c1", 1, 1),
            node("Relu", &["c1"], "r1", vec![]),
            conv("r1", "w", "c2", 1, 1),
            node("Relu", &["c2"], "r2", vec![]),
            node("Add", &["c2", "r2"], "y", vec![]),
        ],
        vec![weight("w", &[4, 4, 3, 3, 3])],
        &["y"],
    );
    let r = rewrite(&mut m);
    assert_eq!(
        r,
        RewriteReport {
            winograd_convs: 2,
            winograd_convs_2d: 0,
            conv_transposes: 0,
            fused_relus: 1,
            fused_concats: 0,
        }
    );
    // c2 has two readers: its Relu stays.
    assert_eq!(
        ops(&m),
        vec![
            ("WinogradConv3d".into(), "r1".into(), 1),
            ("WinogradConv3d".into(), "c2".into(), 0),
            ("Relu".into(), "r2".into(), -1),
            ("Add".into(), "y".into(), -1),
        ]
    );
    let n = &m.graph.as_ref().unwrap().node[0];
    assert_eq!(n.domain, RUNTIME_DOMAIN);
    assert_eq!(n.input, vec!["x".to_string(), "w".to_string()]);
    assert!(m
        .opset_import
        .iter()
        .any(|o| o.domain == RUNTIME_DOMAIN && o.version == 1));
}

#[test]
fn leaves_other_convolutions_alone() {
    let two_d = node(
        "Conv",
        &["x", "w2"],
        "a",
        vec![ints("kernel_shape", &[3, 3]), ints("pads", &[1; 4])],
    );
    let two_d = NodeProto {
        // 2-D kernel_shape on a 3-D weight: inconsistent, left to the runtime to refuse
        input: vec!["x".into(), "w".into()],
        ..two_d
    };
    let mut grouped = conv("x", "w", "f", 1, 1);
    grouped.attribute.push(AttributeProto {
        name: "group".into(),
        r#type: AttributeType::Int as i32,
        i: 2,
        ..Default::default()
    });
    let mut no_pads = conv("x", "w", "g", 1, 1);
    no_pads.attribute.retain(|a| a.name != "pads");
    let mut m = model(
        vec![
            two_d,
            conv("x", "w", "b", 2, 1),        // stride 2
            conv("x", "w", "c", 1, 0),        // no padding
            conv("x", "w5", "d", 1, 1),       // 5×5×5 kernel
            conv("x", "computed", "e", 1, 1), // weights computed at run time
            grouped,
            no_pads, // ONNX default padding is 0
        ],
        vec![
            weight("w", &[4, 4, 3, 3, 3]),
            weight("w5", &[4, 4, 5, 5, 5]),
        ],
        &["a", "b", "c", "d", "e", "f", "g"],
    );
    let before = m.clone();
    assert_eq!(rewrite(&mut m), RewriteReport::default());
    assert_eq!(m, before);
}

#[test]
fn a_relu_feeding_a_graph_output_is_fused_but_a_conv_output_read_by_the_graph_is_not() {
    let mut m = model(
        vec![conv("x", "w", "c", 1, 1), node("Relu", &["c"], "y", vec![])],
        vec![weight("w", &[2, 3, 3, 3, 3])],
        &["y", "c"],
    );
    assert_eq!(rewrite(&mut m).fused_relus, 0);
    let mut m = model(
        vec![conv("x", "w", "c", 1, 1), node("Relu", &["c"], "y", vec![])],
        vec![weight("w", &[2, 3, 3, 3, 3])],
        &["y"],
    );
    assert_eq!(rewrite(&mut m).fused_relus, 1);
    assert_eq!(ops(&m), vec![("WinogradConv3d".into(), "y".into(), 1)]);
}

#[test]
fn fp16_weights_behind_a_cast_are_constants() {
    let mut w16 = weight("w16", &[2, 3, 3, 3, 3]);
    w16.data_type = 10;
    let cast = node(
        "Cast",
        &["w16"],
        "w",
        vec![AttributeProto {
            name: "to".into(),
            r#type: AttributeType::Int as i32,
            i: 1,
            ..Default::default()
        }],
    );
    let mut m = model(vec![cast, conv("x", "w", "y", 1, 1)], vec![w16], &["y"]);
    assert_eq!(rewrite(&mut m).winograd_convs, 1);
}

fn deconv(x: &str, w: &str, out: &str, attrs: Vec<AttributeProto>) -> NodeProto {
    node("ConvTranspose", &[x, w], out, attrs)
}

#[test]
fn transposed_convolutions_get_their_defaults_filled_in() {
    let mut m = model(
        vec![
            deconv(
                "x",
                "w",
                "a",
                vec![
                    ints("kernel_shape", &[3, 4, 4]),
                    ints("strides", &[2, 2, 2]),
                    ints("pads", &[1; 6]),
                ],
            ),
            node("Relu", &["a"], "b", vec![]),
        ],
        vec![weight("w", &[4, 8, 3, 4, 4])],
        &["b"],
    );
    let r = rewrite(&mut m);
    assert_eq!(
        (r.conv_transposes, r.fused_relus, r.winograd_convs),
        (1, 1, 0)
    );
    let n = &m.graph.as_ref().unwrap().node[0];
    assert_eq!(n.op_type, CONV_TRANSPOSE3D);
    assert_eq!(n.output, vec!["b".to_string()]);
    let get = |name: &str| n.attribute.iter().find(|a| a.name == name).unwrap().clone();
    assert_eq!(get("strides").ints, vec![2, 2, 2]);
    assert_eq!(get("pads").ints, vec![1; 6]);
    assert_eq!(get("output_padding").ints, vec![0; 3]);
    assert_eq!(get("relu").i, 1);
}

#[test]
fn transposed_convolutions_the_kernel_does_not_cover_are_left_alone() {
    let mut with_output_shape = deconv("x", "w", "a", vec![ints("strides", &[2; 3])]);
    with_output_shape
        .attribute
        .push(ints("output_shape", &[8, 8, 8]));
    let mut m = model(
        vec![
            with_output_shape,
            deconv("x", "w", "b", vec![ints("dilations", &[2; 3])]),
            deconv("x", "w2", "c", vec![ints("strides", &[2; 2])]), // 2-D
            // output padding must stay below the stride
            deconv("x", "w", "d", vec![ints("output_padding", &[1; 3])]),
            deconv("x", "computed", "e", vec![]),
            deconv("x", "w1", "f", vec![ints("strides", &[2; 3])]), // one output channel
        ],
        vec![
            weight("w", &[4, 8, 3, 3, 3]),
            weight("w2", &[4, 8, 3, 3]),
            weight("w1", &[32, 1, 3, 3, 3]),
        ],
        &["a", "b", "c", "d", "e", "f"],
    );
    let before = m.clone();
    assert_eq!(rewrite(&mut m), RewriteReport::default());
    assert_eq!(m, before);
}

fn conv2d(x: &str, w: &str, out: &str, stride: i64, pad: i64, dilation: i64) -> NodeProto {
    node(
        "Conv",
        &[x, w],
        out,
        vec![
            ints("kernel_shape", &[3, 3]),
            ints("strides", &[stride; 2]),
            ints("pads", &[pad; 4]),
            ints("dilations", &[dilation; 2]),
        ],
    )
}

#[test]
fn rewrites_eligible_2d_convs_next_to_3d_ones() {
    let same = node(
        "Conv",
        &["x", "w2", "b"],
        "c2",
        vec![AttributeProto {
            name: "auto_pad".into(),
            r#type: AttributeType::String as i32,
            s: b"SAME_UPPER".to_vec(),
            ..Default::default()
        }],
    );
    let mut m = model(
        vec![
            conv2d("x", "w2", "c1", 1, 1, 1),
            node("Relu", &["c1"], "r1", vec![]),
            same,
            conv("v", "w3", "c3", 1, 1),
        ],
        vec![weight("w2", &[8, 4, 3, 3]), weight("w3", &[4, 4, 3, 3, 3])],
        &["r1", "c2", "c3"],
    );
    let r = rewrite(&mut m);
    assert_eq!(
        r,
        RewriteReport {
            winograd_convs: 1,
            winograd_convs_2d: 2,
            conv_transposes: 0,
            fused_relus: 1,
            fused_concats: 0,
        }
    );
    assert_eq!(r.nodes(), 3);
    assert_eq!(
        ops(&m),
        vec![
            ("WinogradConv2d".into(), "r1".into(), 1),
            ("WinogradConv2d".into(), "c2".into(), 0),
            ("WinogradConv3d".into(), "c3".into(), 0),
        ]
    );
    let g = m.graph.as_ref().unwrap();
    assert!(g.node.iter().all(|n| n.domain == RUNTIME_DOMAIN));
    assert_eq!(
        g.node[1].input,
        vec!["x".to_string(), "w2".into(), "b".into()]
    );
}

#[test]
fn leaves_other_2d_convolutions_alone() {
    let mut grouped = conv2d("x", "w", "e", 1, 1, 1);
    grouped.attribute.push(AttributeProto {
        name: "group".into(),
        r#type: AttributeType::Int as i32,
        i: 2,
        ..Default::default()
    });
    let mut no_pads = conv2d("x", "w", "g", 1, 1, 1);
    no_pads.attribute.retain(|a| a.name != "pads");
    let one_by_one = node(
        "Conv",
        &["x", "w1"],
        "c",
        vec![ints("kernel_shape", &[1, 1]), ints("pads", &[0; 4])],
    );
    let mut m = model(
        vec![
            conv2d("x", "w", "a", 1, 2, 2), // dilation 2 (PSMNet layer4)
            conv2d("x", "w", "b", 2, 1, 1), // stride 2
            one_by_one,
            conv2d("x", "w1", "d", 1, 1, 1), // a 1×1 weight behind 3×3 attributes
            grouped,
            conv2d("x", "w", "f", 1, 0, 1), // no padding
            no_pads,
            conv2d("x", "w5", "h", 1, 1, 1), // 5×5 weight
            conv2d("x", "computed", "i", 1, 1, 1),
        ],
        vec![
            weight("w", &[4, 4, 3, 3]),
            weight("w1", &[4, 4, 1, 1]),
            weight("w5", &[4, 4, 5, 5]),
        ],
        &["a", "b", "c", "d", "e", "f", "g", "h", "i"],
    );
    let before = m.clone();
    assert_eq!(rewrite(&mut m), RewriteReport::default());
    assert_eq!(m, before);
}

#[test]
fn two_and_three_dimensional_convolutions_are_both_rewritten() {
    let mut m = model(
        vec![conv2d("x", "w2", "a", 1, 1, 1), conv("a4", "w", "b", 1, 1)],
        vec![weight("w2", &[4, 4, 3, 3]), weight("w", &[4, 4, 3, 3, 3])],
        &["a", "b"],
    );
    let r = rewrite(&mut m);
    assert_eq!((r.winograd_convs_2d, r.winograd_convs), (1, 1));
}

#[test]
fn wide_2d_convolutions_stay_with_the_runtime() {
    let mut m = model(
        vec![
            conv2d("x", "w", "a", 1, 1, 1),
            conv2d("x", "v", "b", 1, 1, 1),
        ],
        vec![weight("w", &[256, 64, 3, 3]), weight("v", &[128, 64, 3, 3])],
        &["a", "b"],
    );
    assert_eq!(rewrite(&mut m).winograd_convs_2d, 1);
}

fn int(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Int as i32,
        i,
        ..Default::default()
    }
}

fn concat(ins: &[&str], out: &str, axis: i64) -> NodeProto {
    node("Concat", ins, out, vec![int("axis", axis)])
}

fn inputs_of(m: &ModelProto, out: &str) -> Vec<String> {
    let g = m.graph.as_ref().unwrap();
    let n = g.node.iter().find(|n| n.output[0] == out).unwrap();
    n.input.clone()
}

#[test]
fn fuses_a_channel_concat_read_only_by_a_winograd_conv() {
    let mut m = model(
        vec![
            concat(&["a", "b"], "cat", 1),
            conv("cat", "w", "c", 1, 1),
            node("Relu", &["c"], "y", vec![]),
        ],
        vec![weight("w", &[4, 6, 3, 3, 3])],
        &["y"],
    );
    let r = rewrite(&mut m);
    assert_eq!(
        (r.winograd_convs, r.fused_concats, r.fused_relus),
        (1, 1, 1)
    );
    assert_eq!(
        ops(&m),
        vec![(CONCAT_WINOGRAD_CONV3D.to_string(), "y".to_string(), 1)]
    );
    assert_eq!(inputs_of(&m, "y"), ["a", "b", "w"]);

    // 2-D, with a bias
    let mut c2 = conv("cat", "w", "y", 1, 1);
    c2.input.push("bias".into());
    c2.attribute[0] = ints("kernel_shape", &[3, 3]);
    c2.attribute[1] = ints("strides", &[1, 1]);
    c2.attribute[2] = ints("pads", &[1; 4]);
    c2.attribute[3] = ints("dilations", &[1, 1]);
    let mut m = model(
        vec![concat(&["a", "b"], "cat", 1), c2],
        vec![weight("w", &[4, 6, 3, 3])],
        &["y"],
    );
    assert_eq!(rewrite(&mut m).fused_concats, 1);
    assert_eq!(
        ops(&m),
        vec![(CONCAT_WINOGRAD_CONV2D.to_string(), "y".to_string(), 0)]
    );
    assert_eq!(inputs_of(&m, "y"), ["a", "b", "w", "bias"]);
}

#[test]
fn keeps_concats_the_conv_cannot_read_in_place() {
    let cases = [
        // another reader of the concatenation
        (
            vec![
                concat(&["a", "b"], "cat", 1),
                conv("cat", "w", "c", 1, 1),
                node("Add", &["c", "cat"], "y", vec![]),
            ],
            1,
        ),
        // not along the channels
        (
            vec![concat(&["a", "b"], "cat", 2), conv("cat", "w", "y", 1, 1)],
            1,
        ),
        // three parts
        (
            vec![
                concat(&["a", "b", "e"], "cat", 1),
                conv("cat", "w", "y", 1, 1),
            ],
            1,
        ),
        // a convolution that stays tract's (stride 2)
        (
            vec![concat(&["a", "b"], "cat", 1), conv("cat", "w", "y", 2, 1)],
            0,
        ),
    ];
    for (nodes, convs) in cases {
        let mut m = model(nodes, vec![weight("w", &[4, 6, 3, 3, 3])], &["y"]);
        let r = rewrite(&mut m);
        assert_eq!((r.winograd_convs, r.fused_concats), (convs, 0));
        assert!(ops(&m).iter().any(|(op, _, _)| op == "Concat"));
    }
}
