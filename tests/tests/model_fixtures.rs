//! Every variant end to end: the fixture weights (regenerated with the reference's numpy script
//! as safetensors) exported by dafc at the fixture's size, run under tract and under onnxruntime
//! with dafc's kernels, compared with the real PyTorch output on the three statistics of the
//! reference README §6. The sessions use dafc's defaults, so every 3×3×3 stride-1 convolution
//! runs on the Winograd kernel (`dafc_runtime::rewrite`): this is also its end-to-end oracle.

use dafc_conformance::models::{
    bounds, export_fixture_model, fixture_io, fixture_weights, stats, within, Flavour,
};
use dafc_models::zoo::Variant;
use dafc_runtime::{Backend, Session, SessionOptions};

fn check(name: &str) {
    let v = Variant::parse(name).unwrap();
    let weights = fixture_weights(v, None).unwrap();
    let model = export_fixture_model(v, &weights, Flavour::default())
        .unwrap_or_else(|e| panic!("{v}: export: {e:#}"));
    let io = fixture_io(v).unwrap();
    let (inputs, oshape, want) = (io.inputs, io.output_shape, io.output);
    let b = bounds(v);
    let mut failures = Vec::new();
    for backend in [Backend::Tract, Backend::Ort] {
        let mut s = Session::load(
            &model,
            SessionOptions {
                backend,
                ..Default::default()
            },
        )
        .unwrap_or_else(|e| panic!("{v} {backend:?}: {e:#}"));
        // Only DispNetC without SGA has no 3-D convolutions.
        let has_3d_convs = !name.starts_with("dispnetc") || name.ends_with("-sga");
        let rw = s.rewrites();
        assert_eq!(
            rw.winograd_convs > 0,
            has_3d_convs,
            "{v} {backend:?}: Winograd rewrite {rw:?}"
        );
        // The `Conv2x` blocks of GANet-deep (and of the SGA variants' guidance branch)
        // concatenate right before a 3×3 convolution: here the convolutions reading the two
        // parts in place meet their end-to-end oracle.
        assert!(
            rw.fused_concats > 0 || !(name.starts_with("ganet") || name.ends_with("-sga")),
            "{v} {backend:?}: no concatenation read in place: {rw:?}"
        );
        let t = std::time::Instant::now();
        let out = s
            .run(inputs.clone())
            .unwrap_or_else(|e| panic!("{v} {backend:?}: {e:#}"));
        let (_, shape, got) = &out[0];
        assert_eq!(shape, &oshape, "{v} {backend:?}: output shape");
        let st = stats(got, &want);
        println!(
            "{v:14} {backend:?}: {st}  (bound {b}; {:.2} s; rewrites: {} Winograd 3-D, {} Winograd 2-D, {} polyphase, {} concatenations read in place)",
            t.elapsed().as_secs_f64(),
            rw.winograd_convs,
            rw.winograd_convs_2d,
            rw.conv_transposes,
            rw.fused_concats
        );
        if !within(st, b) {
            failures.push(format!("{backend:?}: {st} exceeds {b}"));
        }
    }
    assert!(failures.is_empty(), "{v}: {}", failures.join("; "));
}

macro_rules! variants {
    ($($t:ident => $n:literal),* $(,)?) => { $( #[test] fn $t() { check($n); } )* };
}

variants! {
    dispnetc_none => "dispnetc", dispnetc_sabf => "dispnetc-sabf", dispnetc_dfn => "dispnetc-dfn", dispnetc_pac => "dispnetc-pac", dispnetc_sga => "dispnetc-sga",
    gcnet_none => "gcnet", gcnet_sabf => "gcnet-sabf", gcnet_dfn => "gcnet-dfn", gcnet_pac => "gcnet-pac", gcnet_sga => "gcnet-sga",
    psmnet_none => "psmnet", psmnet_sabf => "psmnet-sabf", psmnet_dfn => "psmnet-dfn", psmnet_pac => "psmnet-pac", psmnet_sga => "psmnet-sga",
    ganet_none => "ganet", ganet_sabf => "ganet-sabf", ganet_dfn => "ganet-dfn", ganet_pac => "ganet-pac",
}
