//! Bad files and bad inputs through the `dafc` command line, one test per error class: the
//! process exits with 1 (not a panic's 101, not an abort) and the message names the file and
//! the problem. Classes `cli.rs` already covers (an ONNX file that is not protobuf, missing,
//! unexpected, misshapen or truncated weights, a hostile pickle) are not repeated here.
//!
//! Models are the shared single-op fixtures (a few hundred bytes) rewritten with tract's prost
//! types, and one small DispNetC export; inputs are tiny.

use dafc_conformance::cli::{assert_fails_with, run, stderr};
use dafc_conformance::models::scratch_dir;
use dafc_conformance::reference_dir;
use dafc_conformance::rewrite::{read_model, to_bytes};
use std::path::{Path, PathBuf};
use std::process::Output;
use tract_onnx::pb;

fn tmp(name: &str) -> PathBuf {
    scratch_dir().join(name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn op_case(name: &str) -> PathBuf {
    reference_dir().join("ops").join(name)
}

fn fixture(name: &str) -> pb::ModelProto {
    read_model(&op_case(name).join("model.onnx")).unwrap()
}

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn write_model(name: &str, m: &pb::ModelProto) -> PathBuf {
    write(name, &to_bytes(m))
}

/// `dafc run MODEL --input N=F ... --output-dir DIR` on the Correlation1D fixture's inputs,
/// with `Right` replaced by `right`.
fn run_corr1d(model: &Path, right: &Path, extra: &[&str]) -> Output {
    let case = op_case("corr1d_n2c8_13x21_d12");
    let left = format!("Left={}", case.join("input_Left.npy").display());
    let right = format!("Right={}", right.display());
    let dir = tmp("run_out");
    let mut args = vec![
        "run",
        s(model),
        "--input",
        &left,
        "--input",
        &right,
        "--output-dir",
        s(&dir),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

fn npy_with_header(header: &str, data: &[u8]) -> Vec<u8> {
    let mut v = b"\x93NUMPY\x01\x00".to_vec();
    v.extend_from_slice(&(header.len() as u16).to_le_bytes());
    v.extend_from_slice(header.as_bytes());
    v.extend_from_slice(data);
    v
}

// ---------------------------------------------------------------------------------------------
// ONNX

#[test]
fn onnx_truncated_is_refused_naming_the_file() {
    let bytes = std::fs::read(op_case("sga_n1c2d5_13x21").join("model.onnx")).unwrap();
    let cut = write("cut.onnx", &bytes[..bytes.len() / 2]);
    for cmd in ["inspect", "check"] {
        assert_fails_with(
            &run([cmd, s(&cut)]),
            &["cut.onnx", "not a valid ONNX model", "truncated"],
        );
    }
    let out = tmp("never-written.onnx");
    assert_fails_with(
        &run(["optimize", s(&cut), "-o", s(&out)]),
        &["cut.onnx", "not a valid ONNX model", "truncated"],
    );
    assert!(!out.exists(), "optimize wrote a file for a truncated model");
    // through `dafc run` too, before tract sees it
    assert_fails_with(
        &run_corr1d(
            &cut,
            &op_case("corr1d_n2c8_13x21_d12").join("input_Right.npy"),
            &[],
        ),
        &["cut.onnx", "not a valid ONNX model"],
    );
}

#[test]
fn onnx_wrong_ir_version_is_refused() {
    for v in [0, 2, 99] {
        let mut m = fixture("corr1d_n2c8_13x21_d12");
        m.ir_version = v;
        let p = write_model(&format!("ir{v}.onnx"), &m);
        let msg = format!("ONNX IR version {v} is not supported");
        let parts = [
            &format!("ir{v}.onnx"),
            msg.as_str(),
            "dafc reads IR versions 3 to 14",
        ];
        assert_fails_with(&run(["inspect", s(&p)]), &parts);
        let right = op_case("corr1d_n2c8_13x21_d12").join("input_Right.npy");
        assert_fails_with(&run_corr1d(&p, &right, &[]), &parts);
    }
}

#[test]
fn onnx_node_naming_a_missing_tensor_is_refused() {
    let mut m = fixture("sga_n1c2d5_13x21");
    m.graph.as_mut().unwrap().node[0].input[2] = "G_upp".into();
    let p = write_model("missing_tensor.onnx", &m);
    assert_fails_with(
        &run(["inspect", s(&p)]),
        &[
            "missing_tensor.onnx",
            "node SemiGlobalAggregation_0 (SemiGlobalAggregation) input 2",
            "tensor 'G_upp'",
            "neither a graph input, an initializer nor a node output",
        ],
    );
    // a graph output nothing produces
    let mut m = fixture("sga_n1c2d5_13x21");
    m.graph.as_mut().unwrap().output[0].name = "Z".into();
    let p = write_model("missing_output.onnx", &m);
    assert_fails_with(
        &run(["inspect", s(&p)]),
        &["missing_output.onnx", "graph output 'Z'", "tensor 'Z'"],
    );
}

#[test]
fn onnx_initializer_whose_data_disagrees_with_its_dims_is_refused() {
    /// name, dims, raw_data, float_data, message parts
    type Case = (
        &'static str,
        Vec<i64>,
        Vec<u8>,
        Vec<f32>,
        &'static [&'static str],
    );
    let cases: [Case; 4] = [
        (
            "short_raw",
            vec![2, 3],
            vec![0; 20],
            vec![],
            &[
                "initializer 'extra'",
                "need 24 bytes of raw_data, the file stores 20",
            ],
        ),
        (
            "short_float_data",
            vec![4],
            vec![],
            vec![1.0, 2.0],
            &[
                "initializer 'extra'",
                "need 4 entries of float_data, the file stores 2",
            ],
        ),
        (
            // 2^62 · 2^62 values: refused without allocating, without overflow
            "overflow",
            vec![1 << 62, 1 << 62],
            vec![0; 4],
            vec![],
            &["initializer 'extra'", "more values than fit in 64 bits"],
        ),
        (
            "negative_dim",
            vec![3, -1],
            vec![0; 12],
            vec![],
            &["initializer 'extra'", "negative dim -1"],
        ),
    ];
    for (name, dims, raw, floats, parts) in cases {
        let mut m = fixture("corr1d_n2c8_13x21_d12");
        m.graph.as_mut().unwrap().initializer.push(pb::TensorProto {
            name: "extra".into(),
            dims,
            data_type: pb::tensor_proto::DataType::Float as i32,
            raw_data: raw,
            float_data: floats,
            ..Default::default()
        });
        let file = format!("{name}.onnx");
        let p = write_model(&file, &m);
        let mut all = vec![file.as_str()];
        all.extend_from_slice(parts);
        assert_fails_with(&run(["inspect", s(&p)]), &all);
    }
    // a Constant node's tensor is checked like an initializer
    let mut m = fixture("corr1d_n2c8_13x21_d12");
    let g = m.graph.as_mut().unwrap();
    g.node.push(pb::NodeProto {
        name: "k".into(),
        op_type: "Constant".into(),
        output: vec!["k_out".into()],
        attribute: vec![pb::AttributeProto {
            name: "value".into(),
            r#type: pb::attribute_proto::AttributeType::Tensor as i32,
            t: Some(pb::TensorProto {
                name: "kv".into(),
                dims: vec![1000],
                data_type: pb::tensor_proto::DataType::Float as i32,
                raw_data: vec![0; 8],
                ..Default::default()
            }),
            ..Default::default()
        }],
        ..Default::default()
    });
    let p = write_model("constant.onnx", &m);
    assert_fails_with(
        &run(["inspect", s(&p)]),
        &[
            "constant.onnx",
            "node k (Constant) attribute value (tensor 'kv')",
            "need 4000 bytes of raw_data, the file stores 8",
        ],
    );
}

#[test]
fn onnx_custom_attribute_of_the_wrong_type_is_refused_naming_node_and_attribute() {
    let mut m = fixture("pac_4d_k5d2_n2_13x21");
    let a = m.graph.as_mut().unwrap().node[0]
        .attribute
        .iter_mut()
        .find(|a| a.name == "kernel_size")
        .unwrap();
    a.r#type = pb::attribute_proto::AttributeType::Float as i32;
    a.f = 5.0;
    let p = write_model("float_kernel_size.onnx", &m);
    let parts = [
        "float_kernel_size.onnx",
        "node PixelAdaptiveConv_0 (PixelAdaptiveConv)",
        "attribute kernel_size must be an INT, found FLOAT 5",
    ];
    assert_fails_with(&run(["inspect", s(&p)]), &parts);
    let case = op_case("pac_4d_k5d2_n2_13x21");
    let inputs: Vec<String> = ["X", "Guide", "W", "B"]
        .iter()
        .map(|n| {
            format!(
                "--input={n}={}",
                case.join(format!("input_{n}.npy")).display()
            )
        })
        .collect();
    let mut args = vec!["run".to_string(), s(&p).to_string()];
    args.extend(inputs);
    args.extend(["--output-dir".into(), s(&tmp("pac_out")).into()]);
    for runtime in ["tract", "ort"] {
        let mut a = args.clone();
        a.extend(["--runtime".into(), runtime.into()]);
        assert_fails_with(&run(&a), &parts);
    }
    // a STRING where an INT belongs
    let mut m = fixture("corr1d_n2c8_13x21_d12");
    let a = &mut m.graph.as_mut().unwrap().node[0].attribute[0];
    a.r#type = pb::attribute_proto::AttributeType::String as i32;
    a.s = b"twelve".to_vec();
    let p = write_model("string_max_disparity.onnx", &m);
    assert_fails_with(
        &run(["inspect", s(&p)]),
        &[
            "string_max_disparity.onnx",
            "node Correlation1D_0 (Correlation1D)",
            "attribute max_disparity must be an INT, found STRING",
        ],
    );
}

// ---------------------------------------------------------------------------------------------
// NPY (`dafc run --input`), PFM (`dafc check --expect`), PNG (`dafc run --left/--right`)

#[test]
fn npy_bad_header_and_overflowing_shape_are_refused() {
    let model = op_case("corr1d_n2c8_13x21_d12").join("model.onnx");
    let cases: [(&str, Vec<u8>, &[&str]); 5] = [
        ("not_npy.npy", b"PK\x03\x04 a zip, not an array".to_vec(), &["missing the \\x93NUMPY magic"]),
        (
            "no_descr.npy",
            npy_with_header("{'fortran_order': False, 'shape': (2,), }\n", &[0; 8]),
            &["no 'descr' in header"],
        ),
        (
            "header_too_long.npy",
            {
                let mut v = npy_with_header("{'descr': '<f4'", &[]);
                v[8..10].copy_from_slice(&60000u16.to_le_bytes());
                v
            },
            &["header claims 60000 bytes"],
        ),
        (
            "overflow.npy",
            npy_with_header(
                "{'descr': '<f4', 'fortran_order': False, 'shape': (9999999999999, 9999999999), }\n",
                &[],
            ),
            &["overflows"],
        ),
        (
            // fits in 64 bits, but claims 4 TB the file does not have: refused before allocating
            "huge.npy",
            npy_with_header(
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1000000, 1000000), }\n",
                &[0; 16],
            ),
            &["needs 4000000000000 data bytes, the file has 16"],
        ),
    ];
    for (name, bytes, parts) in cases {
        let p = write(name, &bytes);
        let mut all = vec!["--input Right", name];
        all.extend_from_slice(parts);
        assert_fails_with(&run_corr1d(&model, &p, &[]), &all);
    }
}

#[test]
fn pfm_bad_header_and_overflowing_size_are_refused() {
    let case = op_case("corr1d_n2c8_13x21_d12");
    let model = case.join("model.onnx");
    let cases: [(&str, &[u8], &[&str]); 4] = [
        ("magic.pfm", b"P6\n3 2\n255\n", &["not a PFM file"]),
        (
            "scale.pfm",
            b"Pf\n3 2\nabc\n",
            &["scale \"abc\" is not a number"],
        ),
        (
            "overflow.pfm",
            b"PF\n99999999999 99999999999\n-1.0\n",
            &["overflows"],
        ),
        (
            "huge.pfm",
            b"Pf\n100000 100000\n-1.0\n\0\0\0\0",
            &["need 40000000000 bytes, the file has 4"],
        ),
    ];
    for (name, bytes, parts) in cases {
        let p = write(name, bytes);
        let o = run([
            "check",
            s(&model),
            &format!("--input=Left={}", case.join("input_Left.npy").display()),
            &format!("--input=Right={}", case.join("input_Right.npy").display()),
            "--expect",
            s(&p),
        ]);
        let mut all = vec!["--expect", name];
        all.extend_from_slice(parts);
        assert_fails_with(&o, &all);
    }
}

/// A PNG file from its chunks (CRCs computed): signature, IHDR, then `rest`.
fn png(width: u32, height: u32, color_type: u8, rest: &[(&[u8; 4], Vec<u8>)]) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = width.to_be_bytes().to_vec();
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([8, color_type, 0, 0, 0]);
    let mut chunks = vec![(b"IHDR", ihdr)];
    chunks.extend(rest.iter().cloned());
    for (kind, data) in chunks {
        out.extend((data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend(&data);
        out.extend(&body);
        out.extend(crc32(&body).to_be_bytes());
    }
    out
}

/// An 8-bit RGB PNG of `h × w` (zlib with stored blocks), a gradient.
fn rgb_png(h: u32, w: u32) -> Vec<u8> {
    let mut raw = Vec::new();
    for y in 0..h {
        raw.push(0); // filter: none
        for x in 0..w {
            raw.extend([
                (x * 7 % 256) as u8,
                (y * 5 % 256) as u8,
                ((x + y) % 256) as u8,
            ]);
        }
    }
    let mut z = vec![0x78, 0x01];
    let chunks: Vec<&[u8]> = raw.chunks(65535).collect();
    for (i, c) in chunks.iter().enumerate() {
        z.push(u8::from(i + 1 == chunks.len()));
        z.extend((c.len() as u16).to_le_bytes());
        z.extend((!(c.len() as u16)).to_le_bytes());
        z.extend(*c);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for &x in &raw {
        a = (a + x as u32) % 65521;
        b = (b + a) % 65521;
    }
    z.extend(((b << 16) | a).to_be_bytes());
    png(w, h, 2, &[(b"IDAT", z), (b"IEND", vec![])])
}

/// A DispNetC export at 64x128 or with dynamic sizes (synthetic weights), made once per run.
fn dispnetc(dynamic: bool) -> PathBuf {
    let p = scratch_dir().join(format!(
        "dispnetc_{}.onnx",
        if dynamic { "dynamic" } else { "64x128" }
    ));
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _g = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    if !p.exists() {
        let mut args = vec!["export", "dispnetc", "-o", s(&p)];
        if dynamic {
            args.push("--dynamic");
        } else {
            args.extend(["--height", "64", "--width", "128"]);
        }
        let o = run(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    p
}

fn run_stereo(model: &Path, left: &Path, right: &Path) -> Output {
    run([
        "run",
        s(model),
        "--left",
        s(left),
        "--right",
        s(right),
        "-o",
        s(&tmp("disp.pfm")),
    ])
}

#[test]
fn png_bad_header_and_overflowing_size_are_refused() {
    let model = dispnetc(false);
    let good = write("good.png", &rgb_png(8, 8));
    let idat_end = [
        (b"IDAT", vec![0x78, 0x01, 0x01, 0, 0, 0xff, 0xff]),
        (b"IEND", vec![]),
    ];
    let mut bad_crc = rgb_png(8, 8);
    bad_crc[29] ^= 0xff; // IHDR's CRC
    let cases: Vec<(&str, Vec<u8>, &[&str])> = vec![
        (
            "jpeg.png",
            b"\xff\xd8\xff\xe0 JFIF".to_vec(),
            &["not a PNG file"],
        ),
        ("bad_crc.png", bad_crc, &["bad PNG header"]),
        (
            "zero_width.png",
            png(0, 8, 2, &idat_end),
            &["bad PNG header"],
        ),
        (
            "bad_color_type.png",
            png(8, 8, 5, &idat_end),
            &["bad PNG header"],
        ),
        (
            // the largest size PNG allows: 2^31-1 squared, 24 bytes of pixel data
            "overflow.png",
            png(0x7fff_ffff, 0x7fff_ffff, 6, &idat_end),
            &["claims 2147483647x2147483647 pixels"],
        ),
        (
            // 30000 x 30000 RGB is 2.7 GB of pixels; the file could not hold them compressed
            "huge.png",
            png(30000, 30000, 2, &idat_end),
            &["claims 30000x30000 pixels", "more than"],
        ),
        (
            "truncated.png",
            rgb_png(8, 8)[..60].to_vec(),
            &["bad PNG data"],
        ),
    ];
    for (name, bytes, parts) in cases {
        let p = write(name, &bytes);
        let mut all = vec![name];
        all.extend_from_slice(parts);
        assert_fails_with(&run_stereo(&model, &p, &good), &all);
    }
}

/// `--gt` that is not a disparity map of the left image's size, or an unknown `-o` format:
/// refused naming the file, before the model runs.
#[test]
fn bad_ground_truth_and_output_format_are_refused() {
    let model = dispnetc(false);
    let good = write("gt_left.png", &rgb_png(8, 8));
    let small = tmp("gt_small.npy");
    dafc_formats::npy::write_f32(&small, &[4, 8], &[1.0; 32]).unwrap();
    let cube = tmp("gt_cube.npy");
    dafc_formats::npy::write_f32(&cube, &[2, 8, 8], &[1.0; 128]).unwrap();
    // the pair and one more flag with its file
    let run_with = |flag: &str, file: &Path| {
        run([
            "run",
            s(&model),
            "--left",
            s(&good),
            "--right",
            s(&good),
            flag,
            s(file),
        ])
    };
    let gt_run = |gt: &Path| run_with("--gt", gt);
    assert_fails_with(&gt_run(&small), &["gt_small.npy is 4x8", "8x8"]);
    assert_fails_with(&gt_run(&cube), &["gt_cube.npy", "[2, 8, 8]", "[H,W]"]);
    assert_fails_with(&gt_run(&good), &["gt_left.png", "16-bit grayscale"]);
    assert_fails_with(&gt_run(&tmp("gt.jpg")), &["gt.jpg", ".pfm, .npy or KITTI"]);
    assert_fails_with(
        &run_with("-o", &tmp("disp.tiff")),
        &["disp.tiff", ".pfm, .npy or .png"],
    );
}

// ---------------------------------------------------------------------------------------------
// Run time: the input does not fit the model

#[test]
fn wrong_input_size_for_a_fixed_size_model_names_input_and_shapes() {
    let case = op_case("corr1d_n2c8_13x21_d12");
    let model = case.join("model.onnx");
    let short = write(
        "right_short.npy",
        &dafc_formats::npy::encode_f32(&[2, 8, 13, 20], &vec![0.5; 2 * 8 * 13 * 20]),
    );
    for runtime in ["tract", "ort"] {
        assert_fails_with(
            &run_corr1d(&model, &short, &["--runtime", runtime]),
            &[
                "model.onnx",
                "input Right has shape [2,8,13,20], expected [2,8,13,21]",
            ],
        );
    }
    // stereo mode: images larger than a fixed-size model, and a pair of two sizes
    let m = dispnetc(false);
    let big = write("big.png", &rgb_png(70, 130));
    let small = write("small.png", &rgb_png(60, 120));
    assert_fails_with(
        &run_stereo(&m, &big, &big),
        &["the images are 70x130", "takes 64x128", "--dynamic"],
    );
    assert_fails_with(
        &run_stereo(&m, &big, &small),
        &["big.png is 70x130", "small.png is 60x120", "one size"],
    );
}

#[test]
fn wrong_dtype_names_input_and_types() {
    let case = op_case("corr1d_n2c8_13x21_d12");
    let model = case.join("model.onnx");
    let mut f64_bytes = Vec::new();
    for i in 0..2 * 8 * 13 * 21 {
        f64_bytes.extend((i as f64).to_le_bytes());
    }
    let f64_npy = write(
        "right_f64.npy",
        &npy_with_header(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 8, 13, 21), }\n",
            &f64_bytes,
        ),
    );
    assert_fails_with(
        &run_corr1d(&model, &f64_npy, &[]),
        &[
            "--input Right",
            "right_f64.npy holds float64 (<f8) values",
            "the model's input Right takes float32",
        ],
    );
    // a model input of another element type
    let mut m = fixture("corr1d_n2c8_13x21_d12");
    for i in &mut m.graph.as_mut().unwrap().input {
        if let Some(pb::type_proto::Value::TensorType(t)) =
            i.r#type.as_mut().and_then(|t| t.value.as_mut())
        {
            if i.name == "Right" {
                t.elem_type = pb::tensor_proto::DataType::Int64 as i32;
            }
        }
    }
    let p = write_model("int64_input.onnx", &m);
    assert_fails_with(
        &run_corr1d(&p, &case.join("input_Right.npy"), &[]),
        &[
            "--input Right",
            "the model's input Right has element type INT64",
            "float32 inputs only",
        ],
    );
}

#[test]
fn a_size_breaking_the_rule_of_a_dynamic_model_is_refused_naming_the_rule() {
    let m = dispnetc(true);
    let l = write(
        "left_70x100.npy",
        &dafc_formats::npy::encode_f32(&[1, 3, 70, 100], &vec![0.0; 3 * 70 * 100]),
    );
    let spec_l = format!("left={}", l.display());
    let spec_r = format!("right={}", l.display());
    let o = run([
        "run",
        s(&m),
        "--input",
        &spec_l,
        "--input",
        &spec_r,
        "--output-dir",
        s(&tmp("dyn_out")),
    ]);
    assert_fails_with(
        &o,
        &[
            "dispnetc_dynamic.onnx",
            "input left has shape [1,3,70,100], expected [N,3,H,W]",
            "multiples of 64, at least 64",
            "dispnetc",
        ],
    );
    // stereo mode pads the pair to the rule instead: a 50x70 pair runs at 64x128 and the
    // disparity comes back at the images' size
    let img = write("pair_50x70.png", &rgb_png(50, 70));
    let o = run_stereo(&m, &img, &img);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains("disparity 50x70 (model input 64x128)"),
        "{out}"
    );
}

// ---------------------------------------------------------------------------------------------
// `dafc eval`: the pair list and the folders

/// Every file of every pair is checked before the model loads (the model path here does not
/// even exist): the error names the list's line or the left image, and the missing file.
#[test]
fn eval_refuses_missing_files_and_bad_lists_before_loading_the_model() {
    let dir = tmp("eval_errors");
    let _ = std::fs::remove_dir_all(&dir);
    for d in ["l", "r", "g"] {
        std::fs::create_dir_all(dir.join(d)).unwrap();
    }
    let img = rgb_png(8, 8);
    for f in [
        "l/000000_10.png",
        "r/000000_10.png",
        "l/000001_10.png",
        "g/000000_10.png",
    ] {
        std::fs::write(dir.join(f), &img).unwrap();
    }
    let no_model = s(&dir.join("absent.onnx")).to_string();
    let list = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        run(["eval", &no_model, "--pairs", s(&p)])
    };
    assert_fails_with(
        &list(
            "missing.txt",
            "# KITTI\nl/000000_10.png r/000000_10.png\nl/000001_10.png r/000001_10.png\n",
        ),
        &[
            "missing.txt line 3",
            "the right image",
            "r/000001_10.png does not exist",
        ],
    );
    assert_fails_with(
        &list("short.txt", "l/000000_10.png\n"),
        &[
            "short.txt line 1",
            "expected LEFT RIGHT [GT], found 1 field",
        ],
    );
    assert_fails_with(
        &list(
            "gt.txt",
            "l/000000_10.png r/000000_10.png l/000001_10.png.jpg\n",
        ),
        &[
            "gt.txt line 1",
            "the ground truth",
            "000001_10.png.jpg does not exist",
        ],
    );
    std::fs::write(dir.join("g/gt.tiff"), b"x").unwrap();
    assert_fails_with(
        &list("gtfmt.txt", "l/000000_10.png r/000000_10.png g/gt.tiff\n"),
        &["gtfmt.txt line 1", "gt.tiff", ".pfm, .npy or .png"],
    );
    assert_fails_with(
        &list(
            "twice.txt",
            "l/000000_10.png r/000000_10.png\nl/000000_10.png r/000000_10.png\n",
        ),
        &[
            "twice.txt line 2",
            "twice.txt line 1",
            "would both write the disparity map \"l_000000_10\"",
        ],
    );
    assert_fails_with(
        &list("empty.txt", "# nothing\n"),
        &["empty.txt holds no pair"],
    );
    assert_fails_with(
        &run(["eval", &no_model, "--pairs", s(&dir.join("absent.txt"))]),
        &["cannot read the pair list", "absent.txt"],
    );
    // folders: every left .png needs its right image (and ground truth) of the same name
    let dirs = |gt: bool| {
        let mut a = vec![
            "eval".to_string(),
            no_model.clone(),
            "--left-dir".into(),
            s(&dir.join("l")).into(),
            "--right-dir".into(),
            s(&dir.join("r")).into(),
        ];
        if gt {
            a.extend(["--gt-dir".into(), s(&dir.join("g")).into()]);
        }
        run(a)
    };
    assert_fails_with(
        &dirs(false),
        &[
            "l/000001_10.png",
            "the right image",
            "r/000001_10.png does not exist",
        ],
    );
    std::fs::write(dir.join("r/000001_10.png"), &img).unwrap();
    assert_fails_with(
        &dirs(true),
        &[
            "l/000001_10.png",
            "the ground truth",
            "g/000001_10.png does not exist",
        ],
    );
    // an unwritable --csv, before the model loads
    let csv_dir = dir.join("g");
    let o = run([
        "eval",
        &no_model,
        "--left-dir",
        s(&dir.join("l")),
        "--right-dir",
        s(&dir.join("r")),
        "--csv",
        s(&csv_dir),
    ]);
    assert_fails_with(&o, &["--csv", "cannot create it"]);
    // all there: now the model is what is missing
    assert_fails_with(&dirs(false), &["absent.onnx"]);
    let empty = dir.join("none");
    std::fs::create_dir_all(&empty).unwrap();
    let o = run([
        "eval",
        &no_model,
        "--left-dir",
        s(&empty),
        "--right-dir",
        s(&empty),
    ]);
    assert_fails_with(&o, &["--left-dir", "no .png image in it"]);
}
