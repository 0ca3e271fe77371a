//! The declared parameters of every variant equal the reference state_dict
//! (`shared/reference/keys/<variant>.keys.tsv`): same names in the same order, same shapes and
//! dtypes, BN buffers included; and the learnable count equals `param_counts.json`.

use dafc_models::zoo::{build, Settings, Variant};
use std::path::PathBuf;

fn keys_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/keys")
}

/// (name, shape, dtype) rows of a keys file.
fn reference_keys(v: Variant) -> Vec<(String, String, String)> {
    let path = keys_dir().join(format!("{}.keys.tsv", v.fixture_name()));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (f[0].to_string(), f[1].to_string(), f[2].to_string())
        })
        .collect()
}

fn check(v: Variant) {
    let m = v.min_size();
    let g = build(v, &Settings::default().with_size(m, m)).unwrap_or_else(|e| panic!("{v}: {e}"));
    let ours: Vec<(String, String, String)> = g
        .params
        .iter()
        .map(|p| {
            let shape: Vec<String> = p.shape.iter().map(|d| d.to_string()).collect();
            (
                p.name.clone(),
                format!("[{}]", shape.join(",")),
                p.dtype.torch_name().to_string(),
            )
        })
        .collect();
    let reference = reference_keys(v);
    let missing: Vec<_> = reference
        .iter()
        .filter(|r| !ours.iter().any(|o| o.0 == r.0))
        .map(|r| &r.0)
        .collect();
    let extra: Vec<_> = ours
        .iter()
        .filter(|o| !reference.iter().any(|r| r.0 == o.0))
        .map(|o| &o.0)
        .collect();
    assert!(
        missing.is_empty() && extra.is_empty(),
        "{v}: missing {} keys {:?}..., unexpected {} keys {:?}...",
        missing.len(),
        &missing[..missing.len().min(8)],
        extra.len(),
        &extra[..extra.len().min(8)]
    );
    for (o, r) in ours.iter().zip(&reference) {
        assert_eq!(
            o, r,
            "{v}: parameter differs (ours vs reference), or the order does"
        );
    }
    assert_eq!(
        g.learnable_count(),
        v.reference_param_count(),
        "{v}: learnable parameter count"
    );
}

macro_rules! variant_tests {
    ($($test:ident => $name:literal),* $(,)?) => {
        $( #[test] fn $test() { check(Variant::parse($name).unwrap()); } )*
    };
}

variant_tests! {
    dispnetc_none => "dispnetc", dispnetc_sabf => "dispnetc-sabf", dispnetc_dfn => "dispnetc-dfn", dispnetc_pac => "dispnetc-pac", dispnetc_sga => "dispnetc-sga",
    gcnet_none => "gcnet", gcnet_sabf => "gcnet-sabf", gcnet_dfn => "gcnet-dfn", gcnet_pac => "gcnet-pac", gcnet_sga => "gcnet-sga",
    psmnet_none => "psmnet", psmnet_sabf => "psmnet-sabf", psmnet_dfn => "psmnet-dfn", psmnet_pac => "psmnet-pac", psmnet_sga => "psmnet-sga",
    ganet_none => "ganet", ganet_sabf => "ganet-sabf", ganet_dfn => "ganet-dfn", ganet_pac => "ganet-pac",
}

#[test]
fn nineteen_variants_with_unique_names() {
    let all = Variant::all();
    assert_eq!(all.len(), 19);
    for v in &all {
        assert_eq!(Variant::parse(&v.name()).unwrap(), *v);
        assert_eq!(Variant::parse(&v.fixture_name()).unwrap(), *v);
        assert!(keys_dir()
            .join(format!("{}.keys.tsv", v.fixture_name()))
            .exists());
    }
    assert!(Variant::parse("ganet-sga")
        .unwrap_err()
        .contains("unknown variant"));
}
