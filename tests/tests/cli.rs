//! The `dafc` command line as a user meets it: listing, exporting, inspecting, running, and the
//! error messages (with a non-zero exit that is not a panic's 101) for bad input.

use dafc_conformance::cli::{assert_fails_with, run, stderr, stdout};
use dafc_conformance::models::{fixture_weights, scratch_dir};
use dafc_formats::state_dict::{self, Entry, StateDict};
use dafc_models::zoo::Variant;
use std::path::{Path, PathBuf};
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    scratch_dir().join(name)
}

#[test]
fn list_shows_the_19_variants_and_the_paper_counts() {
    let o = run(["list"]);
    assert!(o.status.success());
    let s = stdout(&o);
    for v in Variant::all() {
        assert!(
            s.lines().any(|l| l.starts_with(&format!("{} ", v.name()))),
            "{v} missing:\n{s}"
        );
    }
    assert!(
        s.contains("47,239,460") && s.contains("45,187,860"),
        "dispnetc-sga reference vs paper count:\n{s}"
    );
    assert!(s.contains("2,051,600"));
}

#[test]
fn export_then_inspect_a_small_model() {
    let out = tmp("dispnetc.onnx");
    let o = run([
        "export",
        "dispnetc-pac",
        "--height",
        "64",
        "--width",
        "128",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("synthetic weights"),
        "says the weights are synthetic"
    );
    let s = stdout(&o);
    assert!(
        s.contains("custom ops   Correlation1D, PixelAdaptiveConv"),
        "{s}"
    );
    let o = run(["inspect", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    for p in [
        "left",
        "[1,3,64,128]",
        "disparity",
        "ai.dafstereo:1",
        "PixelAdaptiveConv kernel_size=5 dilation=2 padding=4",
        "function bodies: ai.dafstereo::Correlation1D",
        "dafc.variant = dispnetc-pac",
    ] {
        assert!(s.contains(p), "inspect lacks {p:?}:\n{s}");
    }
}

#[test]
fn bad_cli_input_gets_a_clear_message() {
    let out = tmp("x.onnx");
    let o = out.to_str().unwrap();
    assert_fails_with(
        &run(["export", "dispnet-sga", "-o", o]),
        &["unknown variant 'dispnet-sga'", "dispnetc-sga"],
    );
    assert_fails_with(
        &run([
            "export", "ganet", "--height", "100", "--width", "192", "-o", o,
        ]),
        &["input height 100", "multiple of 48"],
    );
    assert_fails_with(
        &run([
            "export", "psmnet", "--height", "128", "--width", "256", "-o", o,
        ]),
        &["at least 256"],
    );
    assert_fails_with(
        &run(["export", "gcnet", "--height", "64", "-o", o]),
        &["both --height and --width"],
    );
    assert_fails_with(
        &run([
            "export",
            "gcnet",
            "--max-disp",
            "190",
            "--height",
            "64",
            "--width",
            "64",
            "-o",
            o,
        ]),
        &["max disparity 190"],
    );
    assert_fails_with(
        &run(["export", "gcnet", "-o", "/nonexistent-dir/x.onnx"]),
        &["cannot write /nonexistent-dir/x.onnx", "does not exist"],
    );
    assert_fails_with(
        &run([
            "export",
            "gcnet",
            "--weights",
            "/nonexistent.pth",
            "--height",
            "64",
            "--width",
            "64",
            "-o",
            o,
        ]),
        &["cannot read weights /nonexistent.pth"],
    );
    // not an ONNX file
    let junk = tmp("junk.onnx");
    std::fs::write(&junk, b"definitely not protobuf \xff\xff\xff").unwrap();
    assert_fails_with(
        &run(["inspect", junk.to_str().unwrap()]),
        &["junk.onnx", "not a valid ONNX model"],
    );
    assert_fails_with(
        &run([
            "run",
            junk.to_str().unwrap(),
            "--input",
            "x=/nonexistent.npy",
            "--output-dir",
            "/tmp",
        ]),
        &["nonexistent.npy"],
    );
}

fn write_sd(path: &Path, entries: Vec<(String, Entry)>) {
    let mut sd = StateDict::new();
    for (n, e) in entries {
        sd.insert(n, e, "test").unwrap();
    }
    dafc_formats::safetensors::write(path, &sd, &[]).unwrap();
}

#[test]
fn weight_binding_errors_name_the_keys_and_shapes() {
    let v = Variant::parse("gcnet").unwrap();
    let good = state_dict::load(fixture_weights(v, None).unwrap())
        .unwrap()
        .into_entries();
    let out = tmp("w.onnx");
    let export = |w: &Path| {
        run([
            "export",
            "gcnet",
            "--weights",
            w.to_str().unwrap(),
            "--height",
            "64",
            "--width",
            "64",
            "-o",
            out.to_str().unwrap(),
        ])
    };

    // a missing key
    let missing = tmp("missing.safetensors");
    write_sd(
        &missing,
        good.iter()
            .filter(|(n, _)| n != "conv1.weight")
            .cloned()
            .collect(),
    );
    assert_fails_with(
        &export(&missing),
        &["missing.safetensors", "1 missing key(s): conv1.weight"],
    );
    // ... which --allow-missing accepts
    let o = run([
        "export",
        "gcnet",
        "--weights",
        missing.to_str().unwrap(),
        "--allow-missing",
        "--height",
        "64",
        "--width",
        "64",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    // an unexpected key
    let extra = tmp("extra.safetensors");
    let mut e = good.clone();
    e.push(("head.fc.weight".into(), good[0].1.clone()));
    write_sd(&extra, e);
    assert_fails_with(&export(&extra), &["1 unexpected key(s): head.fc.weight"]);

    // a wrong shape
    let shaped = tmp("shape.safetensors");
    let e: Vec<(String, Entry)> = good
        .iter()
        .map(|(n, en)| {
            if n == "conv1.bias" {
                let mut en = en.clone();
                en.shape = vec![en.numel(), 1];
                (n.clone(), en)
            } else {
                (n.clone(), en.clone())
            }
        })
        .collect();
    write_sd(&shaped, e);
    assert_fails_with(
        &export(&shaped),
        &["shape mismatch: conv1.bias is [32, 1] in the file, the network needs [32]"],
    );

    // a truncated file
    let bytes = std::fs::read(fixture_weights(v, None).unwrap()).unwrap();
    let cut = tmp("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert_fails_with(&export(&cut), &["cut.safetensors"]);
}

/// A pickle that would call `os.system("touch <marker>")` if it were executed, in the legacy
/// layout (magic, protocol, sys-info, object, storage keys).
fn hostile_legacy(marker: &Path) -> Vec<u8> {
    let cmd = format!("touch {}", marker.display());
    let mut p = Vec::new();
    let pickle_of = |body: &mut Vec<u8>| {
        let mut v = vec![0x80, 2];
        v.append(body);
        v.push(b'.');
        v
    };
    // magic number 0x1950a86a20f9469cfc6c as LONG1, protocol 1001 as BININT2, {} sys info
    let mut m = vec![
        0x8a, 10, 0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19,
    ];
    p.extend(pickle_of(&mut m));
    p.extend(pickle_of(&mut vec![b'M', 0xe9, 0x03]));
    p.extend(pickle_of(&mut vec![b'}']));
    let mut obj = b"cos\nsystem\n".to_vec();
    obj.push(b'X');
    obj.extend((cmd.len() as u32).to_le_bytes());
    obj.extend(cmd.as_bytes());
    obj.extend(b"\x85R"); // TUPLE1, REDUCE
    p.extend(pickle_of(&mut obj));
    p.extend(pickle_of(&mut vec![b']']));
    p
}

#[test]
fn a_hostile_pickle_is_refused_and_nothing_runs() {
    let marker = tmp("pwned");
    let _ = std::fs::remove_file(&marker);
    let evil = tmp("evil.pth");
    std::fs::write(&evil, hostile_legacy(&marker)).unwrap();
    let o = run([
        "export",
        "gcnet",
        "--weights",
        evil.to_str().unwrap(),
        "--height",
        "64",
        "--width",
        "64",
        "-o",
        tmp("e.onnx").to_str().unwrap(),
    ]);
    assert_fails_with(&o, &["evil.pth", "os.system"]);
    assert!(!marker.exists(), "the pickle's payload ran");
}

/// The two real PyTorch checkpoints (zip and legacy) give the same model as the safetensors path.
#[test]
fn real_checkpoints_import_like_safetensors() {
    for (file, fixture) in [("gcnet_none.tar", "gcnet"), ("gcnet_pac.pth", "gcnet-pac")] {
        let v = Variant::parse(fixture).unwrap();
        let ckpt = dafc_conformance::reference_dir()
            .join("checkpoints")
            .join(file);
        let st = fixture_weights(v, Some("module.")).unwrap();
        let mut models = Vec::new();
        for w in [ckpt.as_path(), st.as_path()] {
            let out = tmp(&format!("{file}.{}.onnx", models.len()));
            let o = run([
                "export",
                fixture,
                "--weights",
                w.to_str().unwrap(),
                "--height",
                "64",
                "--width",
                "128",
                "-o",
                out.to_str().unwrap(),
            ]);
            assert!(o.status.success(), "{file}: {}", stderr(&o));
            models.push(dafc::onnx::read::read(&out).unwrap());
        }
        let inits = |m: &onnx_protobuf::ModelProto| -> Vec<(String, Vec<u8>)> {
            m.graph
                .initializer
                .iter()
                .map(|t| (t.name.clone(), t.raw_data.clone()))
                .collect()
        };
        assert_eq!(
            inits(&models[0]),
            inits(&models[1]),
            "{file}: initializers differ from the safetensors export"
        );
    }
}

/// `./scripts/demo.sh`, the README's main command, end to end.
#[test]
fn the_readme_main_command_works() {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let o = Command::new("bash")
        .arg(root.join("scripts/demo.sh"))
        .current_dir(&root)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "demo.sh failed:\n{}\n{}",
        stdout(&o),
        stderr(&o)
    );
    let (h, w, disp) = dafc_formats::pfm::read_gray(root.join("out/disparity.pfm")).unwrap();
    assert_eq!((h, w), (500, 741), "the disparity has the image's size");
    assert!(
        disp.iter()
            .all(|v| v.is_finite() && *v >= 0.0 && *v <= 192.0),
        "GCNet's softmax regression stays in 0..192"
    );
    assert!(root.join("out/disparity.png").exists());

    // The same model with a KITTI PNG output and the Motorcycle ground truth (∞ = no value):
    // the PNG holds round(256 · disparity) of the PFM, and the printed errors are the ones
    // computed here from the PFM.
    let reference = dafc_conformance::reference_dir().join("stereo");
    let kitti = tmp("motorcycle_kitti.png");
    let gt = reference.join("motorcycle_disp_gt.npy");
    let args = [
        "run".to_string(),
        root.join("out/gcnet.onnx").display().to_string(),
        "--left".into(),
        reference.join("motorcycle_left.png").display().to_string(),
        "--right".into(),
        reference.join("motorcycle_right.png").display().to_string(),
        "-o".into(),
        kitti.display().to_string(),
        "--gt".into(),
        gt.display().to_string(),
    ];
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut reader = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&kitti).unwrap(),
    ))
    .read_info()
    .unwrap();
    let mut buf = vec![0u8; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.height, info.width), (500, 741));
    assert_eq!(
        (info.color_type, info.bit_depth),
        (png::ColorType::Grayscale, png::BitDepth::Sixteen)
    );
    for (b, d) in buf.chunks_exact(2).zip(&disp) {
        let want = if *d == 0.0 { 1.0 } else { (d * 256.0).round() };
        assert_eq!(f32::from(u16::from_be_bytes([b[0], b[1]])), want, "{d}");
    }
    let (_, truth) = dafc_formats::npy::read_f32(&gt).unwrap();
    let valid: Vec<(f64, f64)> = disp
        .iter()
        .zip(&truth)
        .filter(|(_, g)| g.is_finite() && **g > 0.0)
        .map(|(d, g)| (f64::from(*d), f64::from(*g)))
        .collect();
    let epe = valid.iter().map(|(d, g)| (d - g).abs()).sum::<f64>() / valid.len() as f64;
    let bad3 =
        valid.iter().filter(|(d, g)| (d - g).abs() > 3.0).count() as f64 / valid.len() as f64;
    let line = format!(
        "({} pixels with a value): EPE {epe:.3} px, >1 px",
        valid.len()
    );
    let out = stdout(&o);
    assert!(out.contains(&line), "expected {line:?} in:\n{out}");
    assert!(
        out.contains(&format!(">3 px {:.2}%", 100.0 * bad3)),
        "{out}"
    );

    eval_scores_every_pair(&root.join("out/gcnet.onnx"), &reference);
}

/// `[h, w, 3]` bytes of an 8-bit RGB PNG.
fn read_rgb8(path: &Path) -> (usize, usize, Vec<u8>) {
    let mut r = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()))
        .read_info()
        .unwrap();
    let mut buf = vec![0u8; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    buf.truncate(info.buffer_size());
    (info.height as usize, info.width as usize, buf)
}

/// Rows y0.., columns x0.. (`h×w`) of an `iw`-wide map of `c` values per pixel.
fn crop<T: Copy>(
    v: &[T],
    iw: usize,
    c: usize,
    (y0, x0, h, w): (usize, usize, usize, usize),
) -> Vec<T> {
    (y0..y0 + h)
        .flat_map(|y| v[(y * iw + x0) * c..(y * iw + x0 + w) * c].iter().copied())
        .collect()
}

fn write_rgb8(path: &Path, h: usize, w: usize, data: &[u8]) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut e = png::Encoder::new(f, w as u32, h as u32);
    e.set_color(png::ColorType::Rgb);
    e.set_depth(png::BitDepth::Eight);
    e.write_header().unwrap().write_image_data(data).unwrap();
}

/// `dafc eval` over a list of two crops of different sizes (the dynamic model pads each by its
/// size rule), one with a ground truth and one without: the maps it writes are those `dafc run`
/// writes for the same pair, and the printed errors, per pair and pooled, are those computed
/// here from the maps it wrote and the cropped ground truth.
fn eval_scores_every_pair(model: &Path, reference: &Path) {
    let dir = tmp("eval");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("scene/a")).unwrap();
    std::fs::create_dir_all(dir.join("scene/b")).unwrap();
    let (ih, iw, left) = read_rgb8(&reference.join("motorcycle_left.png"));
    let (_, _, right) = read_rgb8(&reference.join("motorcycle_right.png"));
    let (_, truth) = dafc_formats::npy::read_f32(reference.join("motorcycle_disp_gt.npy")).unwrap();
    assert_eq!(truth.len(), ih * iw);
    let crops = [("a", (150, 200, 96, 160)), ("b", (300, 400, 120, 200))];
    let mut list = String::from("# two crops of Motorcycle\n");
    for (i, (name, c)) in crops.iter().enumerate() {
        let (h, w) = (c.2, c.3);
        write_rgb8(
            &dir.join(format!("scene/{name}/im0.png")),
            h,
            w,
            &crop(&left, iw, 3, *c),
        );
        write_rgb8(
            &dir.join(format!("scene/{name}/im1.png")),
            h,
            w,
            &crop(&right, iw, 3, *c),
        );
        let gt = if i == 0 {
            dafc_formats::npy::write_f32(
                dir.join("scene/a/gt.npy"),
                &[h, w],
                &crop(&truth, iw, 1, *c),
            )
            .unwrap();
            " scene/a/gt.npy"
        } else {
            ""
        };
        list += &format!("scene/{name}/im0.png scene/{name}/im1.png{gt}\n");
    }
    std::fs::write(dir.join("pairs.txt"), list).unwrap();
    let o = run([
        "eval",
        model.to_str().unwrap(),
        "--pairs",
        dir.join("pairs.txt").to_str().unwrap(),
        "--output-dir",
        dir.join("out").to_str().unwrap(),
        "--format",
        "pfm",
        "--csv",
        dir.join("pairs.csv").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);

    // the first pair through `dafc run`: the same map, bit for bit
    let single = dir.join("single.pfm");
    let r = run([
        "run",
        model.to_str().unwrap(),
        "--left",
        dir.join("scene/a/im0.png").to_str().unwrap(),
        "--right",
        dir.join("scene/a/im1.png").to_str().unwrap(),
        "-o",
        single.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    // the stems repeat (im0): the outputs are named after the paths in the list
    let (h, w, a) = dafc_formats::pfm::read_gray(dir.join("out/scene_a_im0.pfm")).unwrap();
    assert_eq!((h, w), (96, 160));
    let (_, _, b) = dafc_formats::pfm::read_gray(&single).unwrap();
    assert!(
        a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
        "eval and run differ"
    );
    let (h, w, _) = dafc_formats::pfm::read_gray(dir.join("out/scene_b_im0.pfm")).unwrap();
    assert_eq!((h, w), (120, 200));

    let gt = crop(&truth, iw, 1, crops[0].1);
    let valid: Vec<f64> = a
        .iter()
        .zip(&gt)
        .filter(|(_, g)| g.is_finite() && **g > 0.0)
        .map(|(d, g)| (f64::from(*d) - f64::from(*g)).abs())
        .collect();
    assert!(valid.len() > 1000, "the crop has ground truth");
    let epe = valid.iter().sum::<f64>() / valid.len() as f64;
    let bad3 = valid.iter().filter(|e| **e > 3.0).count() as f64 / valid.len() as f64;
    let figures = format!(
        "({} pixels with a value): EPE {epe:.3} px, >1 px",
        valid.len()
    );
    let lines: Vec<&str> = out.lines().collect();
    let line_a = lines
        .iter()
        .find(|l| l.starts_with("[1/2] scene_a_im0 96x160 in "))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        line_a.contains(&figures) && line_a.contains(&format!(">3 px {:.2}%", 100.0 * bad3)),
        "{line_a}"
    );
    assert!(out.contains("[2/2] scene_b_im0 120x200 in "), "{out}");
    assert!(out.contains("(no ground truth)"), "{out}");
    // one pair with a ground truth: pooled = its own figures
    let pooled = lines
        .iter()
        .find(|l| l.contains("pooled"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        pooled.contains("1 of 2 pairs") && pooled.contains(&figures),
        "{pooled}"
    );

    // the CSV: a header and one row per pair, the figures at full precision
    let csv = std::fs::read_to_string(dir.join("pairs.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert_eq!(rows[0][0], "name");
    let (ra, rb) = (&rows[1], &rows[2]);
    assert_eq!((ra[0], ra[4], ra[5]), ("scene_a_im0", "96", "160"), "{csv}");
    assert!(ra[3].ends_with("scene/a/gt.npy"), "{csv}");
    assert_eq!(ra[9].parse::<usize>().unwrap(), valid.len());
    let close = |field: &str, want: f64| {
        (field.parse::<f64>().unwrap() - want).abs() <= 1e-9 * want.max(1.0)
    };
    assert!(close(ra[10], epe) && close(ra[13], bad3), "{csv}");
    assert_eq!((rb[0], rb[3], rb[10]), ("scene_b_im0", "", ""), "{csv}");
}

/// `dafc run` in generic mode on a shared single-op model, and `dafc check` across the runtimes.
#[test]
fn generic_run_and_check_on_an_op_fixture() {
    let case = dafc_conformance::reference_dir().join("ops/sga_n1c2d5_13x21");
    let model = case.join("model.onnx");
    let inputs: Vec<String> = ["X", "G_down", "G_up", "G_right", "G_left"]
        .iter()
        .map(|n| {
            format!(
                "--input={n}={}",
                case.join(format!("input_{n}.npy")).display()
            )
        })
        .collect();
    let dir = tmp("run_out");
    let mut args: Vec<String> = vec!["run".into(), model.display().to_string()];
    args.extend(inputs.iter().cloned());
    args.extend(["--output-dir".into(), dir.display().to_string()]);
    let o = run(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, got) = dafc_formats::npy::read_f32(dir.join("Y.npy")).unwrap();
    let (_, want) = dafc_formats::npy::read_f32(case.join("output.npy")).unwrap();
    assert_eq!(got, want, "SGA through `dafc run` is bit-exact");

    // check: tract and onnxruntime+dafc agree with each other and with --expect; the fixture
    // model has no function bodies, which check reports as a failed third runtime.
    let mut args: Vec<String> = vec!["check".into(), model.display().to_string()];
    args.extend(inputs.iter().cloned());
    args.extend([
        "--expect".into(),
        case.join("output.npy").display().to_string(),
    ]);
    let o = run(&args);
    let out = stdout(&o);
    assert!(
        out.contains("tract+dafc vs onnxruntime+dafc") && out.contains("max abs 0.000e0"),
        "{out}"
    );
    assert!(out.contains("no function bodies"), "{out}");
    assert_eq!(
        o.status.code(),
        Some(1),
        "a runtime that cannot run is a failed check"
    );

    // a model exported with bodies passes on all three
    let exported = tmp("check_dispnetc_dfn.onnx");
    let o = run([
        "export",
        "dispnetc-dfn",
        "--height",
        "64",
        "--width",
        "128",
        "-o",
        exported.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(["check", exported.to_str().unwrap()]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    assert!(
        stdout(&o).contains("onnxruntime (function bodies)") && stdout(&o).contains("check passed"),
        "{}",
        stdout(&o)
    );
}
