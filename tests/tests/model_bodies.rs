//! Every variant on STOCK onnxruntime, through the model-local function bodies alone (no dafc
//! kernels registered): the exported model passes `onnx.checker.check_model(full_check=True)`,
//! runs, and its disparity meets the same reference bounds as the kernels do.

use dafc_conformance::models::{
    bounds, export_fixture_model, fixture_dir, fixture_io, fixture_weights, scratch_dir, stats,
    venv_python, within, Flavour,
};
use dafc_models::zoo::Variant;
use std::process::Command;

fn check(name: &str) {
    let v = Variant::parse(name).unwrap();
    let model =
        export_fixture_model(v, &fixture_weights(v, None).unwrap(), Flavour::default()).unwrap();
    let out = scratch_dir().join(format!("{}.bodies.npy", v.fixture_name()));
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../compiler/tests/python/run_with_bodies.py"
    );
    let d = fixture_dir(v);
    let t = std::time::Instant::now();
    let o = Command::new(venv_python().unwrap())
        .arg(script)
        .arg(&model)
        .arg(&out)
        .arg(format!("left={}", d.join("input_left.npy").display()))
        .arg(format!("right={}", d.join("input_right.npy").display()))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{v}: stock onnxruntime on function bodies failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (shape, got) = dafc_formats::npy::read_f32(&out).unwrap();
    let io = fixture_io(v).unwrap();
    assert_eq!(shape, io.output_shape, "{v}: output shape");
    assert!(
        got.iter().all(|x| x.is_finite()),
        "{v}: non-finite disparity"
    );
    let st = stats(&got, &io.output);
    println!(
        "{v:14} function bodies on stock onnxruntime: {st} ({:.1} s)",
        t.elapsed().as_secs_f64()
    );
    assert!(within(st, bounds(v)), "{v}: {st} exceeds {}", bounds(v));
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
