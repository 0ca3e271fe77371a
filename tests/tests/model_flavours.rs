//! Export flavours end to end: fp16 storage for every variant on both runtimes (mean drift from
//! the float32 reference ≤ 0.05 px), and `--dynamic` exports, which run at two sizes and equal the
//! fixed-size exports.

use dafc_conformance::models::{
    bounds, export_fixture_model, fixture_io, fixture_size, fixture_weights, stats, within, Flavour,
};
use dafc_models::zoo::{Settings, Variant};
use dafc_runtime::{Backend, NamedTensor, Session, SessionOptions};

fn run(
    model: &std::path::Path,
    backend: Backend,
    inputs: Vec<NamedTensor>,
) -> (Vec<usize>, Vec<f32>) {
    let mut s = Session::load(
        model,
        SessionOptions {
            backend,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{backend:?}: {e:#}"));
    let mut out = s
        .run(inputs)
        .unwrap_or_else(|e| panic!("{}: {backend:?}: {e:#}", model.display()));
    let (_, shape, data) = out.remove(0);
    (shape, data)
}

/// fp16 weights, f32 compute: the drift from the reference is the weights' rounding, amplified.
fn fp16(name: &str) {
    let v = Variant::parse(name).unwrap();
    let model = export_fixture_model(
        v,
        &fixture_weights(v, None).unwrap(),
        Flavour {
            fp16: true,
            dynamic: false,
        },
    )
    .unwrap();
    let io = fixture_io(v).unwrap();
    let (inputs, want) = (io.inputs, io.output);
    for backend in [Backend::Tract, Backend::Ort] {
        let (_, got) = run(&model, backend, inputs.clone());
        let st = stats(&got, &want);
        println!("{v:14} fp16 {backend:?}: {st}");
        assert!(
            st.mean <= 0.05,
            "{v} fp16 {backend:?}: mean drift {} px > 0.05",
            st.mean
        );
    }
}

macro_rules! fp16_tests {
    ($($t:ident => $n:literal),* $(,)?) => { $( #[test] fn $t() { fp16($n); } )* };
}

fp16_tests! {
    fp16_dispnetc_none => "dispnetc", fp16_dispnetc_sabf => "dispnetc-sabf", fp16_dispnetc_dfn => "dispnetc-dfn", fp16_dispnetc_pac => "dispnetc-pac", fp16_dispnetc_sga => "dispnetc-sga",
    fp16_gcnet_none => "gcnet", fp16_gcnet_sabf => "gcnet-sabf", fp16_gcnet_dfn => "gcnet-dfn", fp16_gcnet_pac => "gcnet-pac",
    fp16_psmnet_none => "psmnet", fp16_psmnet_sabf => "psmnet-sabf", fp16_psmnet_dfn => "psmnet-dfn", fp16_psmnet_pac => "psmnet-pac",
    fp16_ganet_none => "ganet", fp16_ganet_sabf => "ganet-sabf", fp16_ganet_dfn => "ganet-dfn", fp16_ganet_pac => "ganet-pac",
}

// psmnet-sga and gcnet-sga meet the target with their default fp16 policy, which keeps the
// modules they are sensitive to in float32 (`Variant::fp16_keep_fp32`: fully in fp16 they drift
// 0.105 and 0.058 px). The policy itself is checked below: what is stored in which precision.
#[test]
fn fp16_gcnet_sga() {
    fp16("gcnet-sga");
}
#[test]
fn fp16_psmnet_sga() {
    fp16("psmnet-sga");
}

/// The default fp16 policy of psmnet-sga: feature extraction in float16, the cost aggregation
/// it is sensitive to in float32; `keep_fp32 = Some(vec![])` stores everything in float16.
#[test]
fn fp16_policy_stores_the_sensitive_modules_in_fp32() {
    use dafc::export::{export, ExportRequest};
    use dafc::onnx::Precision;
    use onnx_protobuf::tensor_proto::DataType;
    use onnx_protobuf::{Message, ModelProto};
    let v = Variant::parse("psmnet-sga").unwrap();
    let stored = |keep: Option<Vec<String>>| {
        let mut req = ExportRequest::new(v, Settings::default().with_size(256, 256));
        req.precision = Precision::Fp16;
        req.keep_fp32 = keep;
        let r = export(&req, &mut |_| {}).unwrap();
        let m = ModelProto::parse_from_bytes(&r.bytes).unwrap();
        let of = |prefix: &str, dt: DataType| {
            m.graph
                .initializer
                .iter()
                .filter(|t| t.name.starts_with(prefix) && t.data_type == dt as i32)
                .count()
        };
        (
            of("feature_extraction", DataType::FLOAT16),
            of("sga_costAgg", DataType::FLOAT16),
            of("sga_costAgg", DataType::FLOAT),
            r.fp32_params,
        )
    };
    let (fe16, sga16, sga32, fp32) = stored(None);
    assert!(
        fe16 > 0 && sga16 == 0 && sga32 > 0,
        "{fe16} {sga16} {sga32}"
    );
    assert!(fp32 > 0);
    let (fe16, sga16, _, fp32) = stored(Some(vec![]));
    assert!(fe16 > 0 && sga16 > 0, "{fe16} {sga16}");
    assert_eq!(fp32, 0);
}

/// A `--dynamic` export: at the fixture size it meets the fixture's bounds on both runtimes and
/// equals the fixed-size export; at a second size it equals a fixed-size export of that size.
fn dynamic(name: &str) {
    let v = Variant::parse(name).unwrap();
    let weights = fixture_weights(v, None).unwrap();
    let dyn_model = export_fixture_model(
        v,
        &weights,
        Flavour {
            fp16: false,
            dynamic: true,
        },
    )
    .unwrap();
    let fixed = export_fixture_model(v, &weights, Flavour::default()).unwrap();
    let io = fixture_io(v).unwrap();
    let (inputs, oshape, want) = (io.inputs, io.output_shape, io.output);
    for backend in [Backend::Tract, Backend::Ort] {
        let (shape, got) = run(&dyn_model, backend, inputs.clone());
        assert_eq!(shape, oshape);
        let st = stats(&got, &want);
        println!("{v:14} dynamic {backend:?} at the fixture size: {st}");
        assert!(
            within(st, bounds(v)),
            "{v} dynamic {backend:?}: {st} exceeds {}",
            bounds(v)
        );
        let (_, fixed_out) = run(&fixed, backend, inputs.clone());
        let same = stats(&got, &fixed_out);
        // tract runs the same concrete plan for both (identical in practice); onnxruntime picks
        // other conv/resize code paths when shapes are symbolic at load, so the two differ by
        // float32 rounding, which must stay within the variant's float32-noise bounds.
        let ok = match backend {
            Backend::Tract => same.max <= 1e-4,
            _ => within(same, bounds(v)),
        };
        println!("{v:14} dynamic vs fixed export, {backend:?}: {same}");
        assert!(
            ok,
            "{v} {backend:?}: dynamic and fixed exports differ by {same}"
        );
    }
    // a second size: one more size-rule step in width
    let (h, w) = fixture_size(v).unwrap();
    let w2 = w + v.size_multiple();
    let crop = |t: &NamedTensor| -> NamedTensor {
        let (n, c) = (t.1[0], t.1[1]);
        let mut d = Vec::with_capacity(n * c * h * w2);
        for plane in t.2.chunks(h * w) {
            for row in plane.chunks(w) {
                d.extend_from_slice(row);
                d.extend_from_slice(&row[..w2 - w]); // wrap the first columns around: any content will do
            }
        }
        (t.0.clone(), vec![n, c, h, w2], d)
    };
    let inputs2: Vec<NamedTensor> = inputs.iter().map(crop).collect();
    let mut req = dafc::export::ExportRequest::new(v, Settings::default().with_size(h, w2));
    req.weights = Some(weights.clone());
    let bytes = dafc::export::export(&req, &mut |_| {}).unwrap().bytes;
    let fixed2 =
        dafc_conformance::models::scratch_dir().join(format!("{}.{h}x{w2}.onnx", v.fixture_name()));
    std::fs::write(&fixed2, bytes).unwrap();
    let (shape, got) = run(&dyn_model, Backend::Tract, inputs2.clone());
    assert_eq!(shape, vec![1, h, w2]);
    let (_, want2) = run(&fixed2, Backend::Tract, inputs2);
    let same = stats(&got, &want2);
    println!("{v:14} dynamic at {h}x{w2} vs fixed export: {same}");
    assert!(
        same.max <= 1e-4,
        "{v}: dynamic and fixed {h}x{w2} exports differ by {same}"
    );
}

#[test]
fn dynamic_dispnetc_sabf() {
    dynamic("dispnetc-sabf");
}
#[test]
fn dynamic_gcnet_dfn() {
    dynamic("gcnet-dfn");
}
#[test]
fn dynamic_psmnet_sga() {
    dynamic("psmnet-sga");
}
#[test]
fn dynamic_ganet_pac() {
    dynamic("ganet-pac");
}
