//! dafc's load-time rewrites (`dafc_runtime::rewrite`: 3×3×3 and 3×3 convolutions on the
//! Winograd kernels, 3-D transposed convolutions on the polyphase kernel) against each runtime's own
//! convolution (the independent oracle here; the model fixtures check them against PyTorch), on
//! one-node models: with and without bias, with a fused Relu and with a Relu that must not be
//! fused, odd sizes, N = 2, the networks' deconvolution geometries, a `Concat` read in place by
//! the convolution after it; the errors of malformed nodes; and `dafc optimize`.

use dafc_runtime::{Backend, NamedTensor, Session, SessionOptions, Threads};
use prost::Message;
use tract_onnx::pb::attribute_proto::AttributeType;
use tract_onnx::pb::tensor_shape_proto::{dimension, Dimension};
use tract_onnx::pb::type_proto::{Tensor as TensorType, Value};
use tract_onnx::pb::*;

/// Deterministic values in [-1, 1).
fn values(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}

fn value_info(name: &str, shape: &[usize]) -> ValueInfoProto {
    let dims = shape
        .iter()
        .map(|&d| Dimension {
            value: Some(dimension::Value::DimValue(d as i64)),
            ..Default::default()
        })
        .collect();
    ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(Value::TensorType(TensorType {
                elem_type: 1,
                shape: Some(TensorShapeProto { dim: dims }),
            })),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn initializer(name: &str, dims: &[usize], data: Vec<f32>) -> TensorProto {
    TensorProto {
        name: name.into(),
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: 1,
        float_data: data,
        ..Default::default()
    }
}

fn ints(name: &str, v: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: AttributeType::Ints as i32,
        ints: v.to_vec(),
        ..Default::default()
    }
}

/// How the one convolution of a test model is followed.
#[derive(Clone, Copy, Debug)]
enum Tail {
    /// Nothing: the convolution is the output.
    None,
    /// A Relu that is the convolution's only reader (fused).
    Relu,
    /// A Relu and an Add that both read the convolution (not fused).
    ReluAndAdd,
}

/// The node under test.
#[derive(Clone, Copy, Debug)]
enum Layer {
    /// Conv, 3×3×3, pads 1, strides 1.
    Conv,
    /// Conv, 3×3, pads 1, strides 1 (2-D, X of rank 4).
    Conv2d,
    /// ConvTranspose with this kernel, strides 2, pads 1 and output padding.
    Deconv {
        kernel: [usize; 3],
        output_padding: usize,
    },
}

impl Layer {
    fn output(&self, x: &[usize], cout: usize) -> Vec<usize> {
        match *self {
            Layer::Conv | Layer::Conv2d => {
                let mut o = x.to_vec();
                o[1] = cout;
                o
            }
            Layer::Deconv {
                kernel,
                output_padding,
            } => {
                let o = |i: usize| (x[2 + i] - 1) * 2 + kernel[i] + output_padding - 2;
                vec![x[0], cout, o(0), o(1), o(2)]
            }
        }
    }
}

/// `Y = tail(layer(X; W, B))`.
fn conv_model(x: [usize; 5], cout: usize, bias: bool, tail: Tail) -> Vec<u8> {
    layer_model(Layer::Conv, &x, cout, bias, tail)
}

fn layer_model(layer: Layer, x: &[usize], cout: usize, bias: bool, tail: Tail) -> Vec<u8> {
    let cin = x[1];
    let kernel = match layer {
        Layer::Conv => vec![3, 3, 3],
        Layer::Conv2d => vec![3, 3],
        Layer::Deconv { kernel, .. } => kernel.to_vec(),
    };
    let taps: usize = kernel.iter().product();
    let wdims: Vec<usize> = match layer {
        Layer::Conv | Layer::Conv2d => [cout, cin].into_iter().chain(kernel).collect(),
        Layer::Deconv { .. } => [cin, cout].into_iter().chain(kernel).collect(),
    };
    let mut inputs = vec!["X".to_string(), "W".to_string()];
    let mut inits = vec![initializer(
        "W",
        &wdims,
        values(cout * cin * taps, 7)
            .into_iter()
            .map(|v| v / ((taps * cin) as f32).sqrt())
            .collect(),
    )];
    if bias {
        inputs.push("B".into());
        inits.push(initializer("B", &[cout], values(cout, 11)));
    }
    let conv_out = if matches!(tail, Tail::None) { "Y" } else { "C" };
    let (op_type, attribute) = match layer {
        Layer::Conv => (
            "Conv",
            vec![
                ints("kernel_shape", &[3, 3, 3]),
                ints("pads", &[1; 6]),
                ints("strides", &[1; 3]),
                ints("dilations", &[1; 3]),
            ],
        ),
        Layer::Conv2d => (
            "Conv",
            vec![
                ints("kernel_shape", &[3, 3]),
                ints("pads", &[1; 4]),
                ints("strides", &[1; 2]),
                ints("dilations", &[1; 2]),
            ],
        ),
        Layer::Deconv {
            kernel,
            output_padding,
        } => (
            "ConvTranspose",
            vec![
                ints("kernel_shape", &kernel.map(|k| k as i64)),
                ints("pads", &[1; 6]),
                ints("strides", &[2; 3]),
                ints("output_padding", &[output_padding as i64; 3]),
            ],
        ),
    };
    let mut nodes = vec![NodeProto {
        name: "conv".into(),
        op_type: op_type.into(),
        input: inputs,
        output: vec![conv_out.into()],
        attribute,
        ..Default::default()
    }];
    let node = |op: &str, ins: &[&str], out: &str| NodeProto {
        name: out.into(),
        op_type: op.into(),
        input: ins.iter().map(|s| s.to_string()).collect(),
        output: vec![out.into()],
        ..Default::default()
    };
    match tail {
        Tail::None => {}
        Tail::Relu => nodes.push(node("Relu", &["C"], "Y")),
        Tail::ReluAndAdd => {
            nodes.push(node("Relu", &["C"], "R"));
            nodes.push(node("Add", &["C", "R"], "Y"));
        }
    }
    let y = layer.output(x, cout);
    encode_model("conv", nodes, inits, vec![value_info("X", x)], &y)
}

/// An opset-17 model of `nodes` with output `Y` of shape `y`, encoded.
fn encode_model(
    name: &str,
    nodes: Vec<NodeProto>,
    initializer: Vec<TensorProto>,
    input: Vec<ValueInfoProto>,
    y: &[usize],
) -> Vec<u8> {
    ModelProto {
        ir_version: 8,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: 17,
        }],
        graph: Some(GraphProto {
            name: name.into(),
            node: nodes,
            initializer,
            input,
            output: vec![value_info("Y", y)],
            ..Default::default()
        }),
        ..Default::default()
    }
    .encode_to_vec()
}

fn run(bytes: &[u8], backend: Backend, rewrite: bool, x: &NamedTensor) -> (Vec<f32>, usize) {
    let opts = SessionOptions {
        backend,
        threads: Threads(2),
        rewrite,
        ..Default::default()
    };
    let mut s = Session::from_bytes(bytes, "conv.onnx", opts)
        .unwrap_or_else(|e| panic!("{backend:?} rewrite={rewrite}: {e:#}"));
    let n = s.rewrites().nodes();
    let out = s.run(vec![x.clone()]).unwrap();
    (out.into_iter().next().unwrap().2, n)
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .fold(0.0f32, |m, (p, q)| m.max((p - q).abs()))
}

/// Two float32 convolutions differ by summation order: the scale of rounding in a 27·cin-term
/// sum. Winograd F(2,3) (points 0, ±1) adds a few roundings of the same size. A wrong tap,
/// edge tile or bias is off by the size of the values themselves.
fn tolerance(direct: &[f32], cin: usize) -> f32 {
    let scale = direct.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    1e-5 * scale * ((27 * cin) as f32).sqrt()
}

/// Each runtime's own convolution vs dafc's Winograd kernel under tract and onnxruntime.
fn check(x: [usize; 5], cout: usize, bias: bool, tail: Tail) {
    check_layer(Layer::Conv, &x, cout, bias, tail)
}

/// Each runtime's own layer vs dafc's kernel under tract and onnxruntime.
fn check_layer(layer: Layer, x: &[usize], cout: usize, bias: bool, tail: Tail) {
    let bytes = layer_model(layer, x, cout, bias, tail);
    let input: NamedTensor = ("X".into(), x.to_vec(), values(x.iter().product(), 3));
    let what = format!("{layer:?} x {x:?} cout {cout} bias {bias} {tail:?}");
    let (direct, n0) = run(&bytes, Backend::Tract, false, &input);
    assert_eq!(n0, 0, "{what}: --no-rewrite rewrote");
    let (ort_direct, _) = run(&bytes, Backend::Ort, false, &input);
    // A stride-2 deconvolution output sums at most 2×2×2 taps per channel: 27 bounds it too.
    let tol = tolerance(&direct, x[1]);
    assert!(
        max_diff(&direct, &ort_direct) <= tol,
        "{what}: tract and onnxruntime disagree"
    );
    for backend in [Backend::Tract, Backend::Ort] {
        let (got, n) = run(&bytes, backend, true, &input);
        assert_eq!(n, 1, "{what} {backend:?}: rewritten nodes");
        assert_eq!(got.len(), direct.len(), "{what} {backend:?}");
        let d = max_diff(&got, &direct);
        println!("{what} {backend:?}: max |rewritten - direct| {d:.2e} (tol {tol:.2e})");
        assert!(d <= tol, "{what} {backend:?}: {d} > {tol}");
    }
}

#[test]
fn conv_relu_fused_at_network_like_channels() {
    check([1, 32, 6, 8, 16], 32, true, Tail::Relu);
}

#[test]
fn conv_without_bias_at_odd_sizes_and_two_images() {
    check([2, 5, 3, 5, 7], 3, false, Tail::None);
}

#[test]
fn conv_whose_output_is_read_twice_keeps_its_relu() {
    check([1, 8, 4, 6, 9], 16, true, Tail::ReluAndAdd);
}

#[test]
fn single_voxel_depth_and_width() {
    check([1, 3, 1, 4, 1], 2, true, Tail::Relu);
}

#[test]
fn conv2d_as_psmnet_feature_extraction() {
    check_layer(Layer::Conv2d, &[1, 32, 12, 40], 32, true, Tail::Relu);
    check_layer(Layer::Conv2d, &[1, 128, 5, 9], 128, false, Tail::None);
}

#[test]
fn conv2d_at_odd_sizes_two_images_and_a_relu_read_twice() {
    check_layer(Layer::Conv2d, &[2, 5, 7, 3], 3, true, Tail::ReluAndAdd);
    check_layer(Layer::Conv2d, &[1, 3, 1, 1], 2, false, Tail::Relu);
}

#[test]
fn deconv_as_psmnet_and_gcnet_upsample() {
    let layer = Layer::Deconv {
        kernel: [3, 3, 3],
        output_padding: 1,
    };
    check_layer(layer, &[1, 16, 3, 4, 6], 8, true, Tail::None);
    check_layer(layer, &[2, 3, 2, 3, 5], 9, false, Tail::Relu);
}

#[test]
fn deconv_as_ganet_upsample() {
    let layer = Layer::Deconv {
        kernel: [3, 4, 4],
        output_padding: 0,
    };
    check_layer(layer, &[1, 16, 3, 4, 6], 8, false, Tail::Relu);
    check_layer(layer, &[1, 5, 1, 1, 3], 11, true, Tail::ReluAndAdd);
}

/// A file that holds a `WinogradConv3d` node with a weight of the wrong shape.
fn bad_node_model() -> Vec<u8> {
    let mut m = ModelProto::decode(&*conv_model([1, 2, 3, 3, 3], 2, false, Tail::None)).unwrap();
    let g = m.graph.as_mut().unwrap();
    g.initializer[0] = initializer("W", &[2, 2, 3, 3, 1], vec![0.0; 36]);
    let n = &mut g.node[0];
    n.op_type = "WinogradConv3d".into();
    n.domain = dafc_runtime::rewrite::RUNTIME_DOMAIN.into();
    n.attribute.clear();
    m.opset_import.push(OperatorSetIdProto {
        domain: dafc_runtime::rewrite::RUNTIME_DOMAIN.into(),
        version: 1,
    });
    m.encode_to_vec()
}

#[test]
fn a_bad_winograd_node_is_an_error_naming_node_and_input() {
    let bytes = bad_node_model();
    let x: NamedTensor = ("X".into(), vec![1, 2, 3, 3, 3], vec![0.5; 54]);
    for backend in [Backend::Tract, Backend::Ort] {
        let opts = SessionOptions {
            backend,
            ..Default::default()
        };
        let e = Session::from_bytes(&bytes, "bad.onnx", opts)
            .and_then(|mut s| s.run(vec![x.clone()]))
            .map(|_| ())
            .unwrap_err();
        let e = format!("{e:#}");
        println!("{backend:?}: {e}");
        assert!(
            e.contains("conv") && e.contains("WinogradConv3d") && e.contains("input W"),
            "{backend:?}: {e}"
        );
    }
}

#[test]
fn dafc_optimize_writes_the_rewritten_model() {
    let x = [1, 4, 3, 4, 5];
    let dir = dafc_conformance::models::scratch_dir();
    let plain = dir.join("winograd_plain.onnx");
    let opt = dir.join("winograd_opt.onnx");
    std::fs::write(&plain, conv_model(x, 6, true, Tail::Relu)).unwrap();
    let o = dafc_conformance::cli::run([
        "optimize",
        plain.to_str().unwrap(),
        "-o",
        opt.to_str().unwrap(),
    ]);
    let text = dafc_conformance::cli::stdout(&o);
    assert!(o.status.success(), "{}", dafc_conformance::cli::stderr(&o));
    assert!(
        text.contains("1 3×3×3 convolution(s)") && text.contains("1 with the Relu fused"),
        "{text}"
    );
    let m = ModelProto::decode(&*std::fs::read(&opt).unwrap()).unwrap();
    let g = m.graph.as_ref().unwrap();
    assert_eq!(g.node.len(), 1, "the Relu is fused");
    assert_eq!(g.node[0].op_type, "WinogradConv3d");
    // The file's own WinogradConv3d runs even with the load-time rewrite off.
    let input: NamedTensor = ("X".into(), x.to_vec(), values(x.iter().product(), 5));
    let plain_bytes = std::fs::read(&plain).unwrap();
    let opt_bytes = std::fs::read(&opt).unwrap();
    let (want, _) = run(&plain_bytes, Backend::Tract, false, &input);
    for backend in [Backend::Tract, Backend::Ort] {
        let (got, n) = run(&opt_bytes, backend, false, &input);
        assert_eq!(n, 0, "{backend:?}");
        let (d, tol) = (max_diff(&got, &want), tolerance(&want, x[1]));
        assert!(d <= tol, "{backend:?}: {d} > {tol}");
    }
    let _ = std::fs::remove_file(plain);
    let _ = std::fs::remove_file(opt);
}

/// `Y = Conv(Concat([A, B], axis 1); W)` (3×3×3 or 3×3, stride 1, pad 1), with A `a` and B `b`
/// as graph inputs (their channels `a[1]`, `b[1]`).
fn concat_conv_model(a: &[usize], b: &[usize], cout: usize) -> Vec<u8> {
    let rank = a.len();
    let cin = a[1] + b[1];
    let taps = 3usize.pow(rank as u32 - 2);
    let wdims: Vec<usize> = [cout, cin].into_iter().chain(vec![3; rank - 2]).collect();
    let w = values(cout * cin * taps, 5)
        .into_iter()
        .map(|v| v / ((taps * cin) as f32).sqrt())
        .collect();
    let mut y = a.to_vec();
    y[1] = cout;
    let nodes = vec![
        NodeProto {
            name: "cat".into(),
            op_type: "Concat".into(),
            input: vec!["A".into(), "B".into()],
            output: vec!["AB".into()],
            attribute: vec![AttributeProto {
                name: "axis".into(),
                r#type: AttributeType::Int as i32,
                i: 1,
                ..Default::default()
            }],
            ..Default::default()
        },
        NodeProto {
            name: "conv".into(),
            op_type: "Conv".into(),
            input: vec!["AB".into(), "W".into()],
            output: vec!["Y".into()],
            attribute: vec![
                ints("kernel_shape", &vec![3; rank - 2]),
                ints("pads", &vec![1; 2 * (rank - 2)]),
            ],
            ..Default::default()
        },
    ];
    let inputs = vec![value_info("A", a), value_info("B", b)];
    encode_model(
        "concat_conv",
        nodes,
        vec![initializer("W", &wdims, w)],
        inputs,
        &y,
    )
}

/// A `Concat` along the channels read only by a 3×3(×3) convolution: the rewritten convolution
/// reads both parts in place (no `Concat` left), on both runtimes, and agrees with tract's own
/// `Concat` + `Conv`.
#[test]
fn concat_read_in_place_by_the_conv() {
    for (a, b, cout) in [
        (vec![2, 3, 3, 4, 5], vec![2, 5, 3, 4, 5], 4),
        (vec![1, 16, 2, 5, 9], vec![1, 16, 2, 5, 9], 8),
        (vec![2, 3, 7, 9], vec![2, 4, 7, 9], 5),
    ] {
        let bytes = concat_conv_model(&a, &b, cout);
        let inputs: Vec<NamedTensor> = vec![
            ("A".into(), a.clone(), values(a.iter().product(), 1)),
            ("B".into(), b.clone(), values(b.iter().product(), 2)),
        ];
        let session = |backend, rewrite| {
            let opts = SessionOptions {
                backend,
                threads: Threads(2),
                rewrite,
                ..Default::default()
            };
            Session::from_bytes(&bytes, "concat_conv.onnx", opts).unwrap()
        };
        let direct = session(Backend::Tract, false).run(inputs.clone()).unwrap();
        let tol = tolerance(&direct[0].2, a[1] + b[1]);
        for backend in [Backend::Tract, Backend::Ort] {
            let mut s = session(backend, true);
            let rw = s.rewrites();
            assert_eq!(rw.fused_concats, 1, "{a:?} {b:?} {backend:?}: {rw:?}");
            let got = s.run(inputs.clone()).unwrap();
            assert_eq!(
                got[0].1, direct[0].1,
                "{a:?} {b:?} {backend:?}: output shape"
            );
            let d = max_diff(&got[0].2, &direct[0].2);
            println!("{a:?} + {b:?} {backend:?}: max |fused - tract| {d:.2e} (tol {tol:.2e})");
            assert!(d <= tol, "{a:?} {b:?} {backend:?}: {d} > {tol}");
        }
    }
}

/// A `ConcatWinogradConv3d` node whose two parts disagree on a spatial size is an error that
/// names the node and the part, on both runtimes.
#[test]
fn a_concat_winograd_node_with_mismatched_parts_is_an_error() {
    let bytes = concat_conv_model(&[1, 2, 3, 3, 3], &[1, 2, 3, 3, 3], 2);
    let mut m = ModelProto::decode(&*bytes).unwrap();
    dafc_runtime::rewrite::rewrite(&mut m);
    // the second part one row taller than the first
    let g = m.graph.as_mut().unwrap();
    assert_eq!(g.node.len(), 1, "the Concat was folded in");
    assert_eq!(
        g.node[0].op_type,
        dafc_runtime::rewrite::CONCAT_WINOGRAD_CONV3D
    );
    g.input[1] = value_info("B", &[1, 2, 3, 4, 3]);
    let bytes = m.encode_to_vec();
    let inputs: Vec<NamedTensor> = vec![
        ("A".into(), vec![1, 2, 3, 3, 3], vec![0.5; 54]),
        ("B".into(), vec![1, 2, 3, 4, 3], vec![0.5; 72]),
    ];
    for backend in [Backend::Tract, Backend::Ort] {
        let opts = SessionOptions {
            backend,
            ..Default::default()
        };
        let e = Session::from_bytes(&bytes, "bad_concat.onnx", opts)
            .and_then(|mut s| s.run(inputs.clone()))
            .map(|_| ())
            .unwrap_err();
        let e = format!("{e:#}");
        println!("{backend:?}: {e}");
        assert!(
            e.contains("conv") && e.contains("ConcatWinogradConv3d") && e.contains("X1"),
            "{backend:?}: {e}"
        );
    }
}
