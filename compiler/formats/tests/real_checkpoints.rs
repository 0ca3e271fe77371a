//! The two real checkpoints of the reference load, and every tensor equals the safetensors
//! file that the reference script `regen_weights.py` writes independently (numpy + json).

use dafc_formats::safetensors;
use dafc_formats::state_dict::{load_bytes, FileKind};
use dafc_formats::{load, Dtype, StateDict, TensorData};
use std::path::{Path, PathBuf};
use std::process::Command;

fn reference_dir() -> PathBuf {
    match std::env::var_os("DAFC_REFERENCE_DIR") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference"),
    }
}

fn python() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python")
}

/// `regen_weights.py fixtures/<variant> --safetensors OUT [--prefix P]`, written under target/.
fn regenerate(variant: &str, prefix: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dafc-formats");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join(format!(
        "{variant}{}.safetensors",
        prefix.trim_end_matches('.')
    ));
    let status = Command::new(python())
        .arg(reference_dir().join("regen_weights.py"))
        .arg(reference_dir().join("fixtures").join(variant))
        .arg("--safetensors")
        .arg(&out)
        .args(["--prefix", prefix])
        .status()
        .expect("run regen_weights.py with the project venv (scripts/setup.sh makes it)");
    assert!(
        status.success(),
        "regen_weights.py {variant}: sha256 mismatch"
    );
    out
}

fn assert_same(got: &StateDict, want: &StateDict, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: entry count");
    for (name, w) in want.iter() {
        let g = got
            .get(name)
            .unwrap_or_else(|| panic!("{what}: '{name}' missing"));
        assert_eq!(g.shape, w.shape, "{what}: shape of '{name}'");
        assert_eq!(g.dtype, w.dtype, "{what}: dtype of '{name}'");
        // bitwise, so NaNs and signed zeros count too
        match (&g.data, &w.data) {
            (TensorData::F32(a), TensorData::F32(b)) => assert!(
                a.iter()
                    .map(|v| v.to_bits())
                    .eq(b.iter().map(|v| v.to_bits())),
                "{what}: values of '{name}'"
            ),
            (a, b) => assert_eq!(a, b, "{what}: values of '{name}'"),
        }
    }
    // same order as the state_dict (the reference writes safetensors in state_dict order)
    assert!(got.names().eq(want.names()), "{what}: order");
}

fn check(file: &str, variant: &str, entries: usize, kind: FileKind) {
    let path = reference_dir().join("checkpoints").join(file);
    if !path.exists() {
        eprintln!("skipped: {} is absent", path.display());
        return;
    }
    let bytes = std::fs::read(&path).unwrap();
    let (raw, found) = load_bytes(&bytes, file).unwrap();
    assert_eq!(found, kind);
    assert!(raw.names().all(|n| n.starts_with("module.")));
    let sd = load(&path).unwrap();
    assert_eq!(sd.len(), entries);
    assert!(sd.names().all(|n| !n.starts_with("module.")));
    let nbt = sd
        .get("convbn0.1.num_batches_tracked")
        .expect("num_batches_tracked");
    assert_eq!((nbt.dtype, nbt.shape.as_slice()), (Dtype::I64, &[][..]));
    assert_eq!(sd.get("convbn0.0.weight").unwrap().shape, [32, 3, 5, 5]);

    let plain = safetensors::read(regenerate(variant, "")).unwrap();
    assert_same(&sd, &plain.tensors, file);
    let meta: std::collections::HashMap<_, _> = plain.metadata.iter().cloned().collect();
    assert_eq!(meta.get("variant").map(String::as_str), Some(variant));
    assert_eq!(meta.get("format").map(String::as_str), Some("pt"));

    // The DataParallel-prefixed file matches the raw checkpoint, and load() strips it too.
    let prefixed_path = regenerate(variant, "module.");
    let prefixed = safetensors::read(&prefixed_path).unwrap();
    assert_same(&raw, &prefixed.tensors, file);
    assert_same(&load(&prefixed_path).unwrap(), &plain.tensors, file);
}

#[test]
fn zip_checkpoint_matches_the_reference_weights() {
    check("gcnet_none.tar", "gcnet_none", 214, FileKind::TorchZip);
}

#[test]
fn legacy_checkpoint_matches_the_reference_weights() {
    check("gcnet_pac.pth", "gcnet_pac", 216, FileKind::TorchLegacy);
}

#[test]
fn our_safetensors_writer_round_trips_a_checkpoint() {
    let path = reference_dir().join("checkpoints/gcnet_none.tar");
    if !path.exists() {
        return;
    }
    let sd = load(&path).unwrap();
    let bytes = safetensors::encode(&sd, &[("source".into(), "gcnet_none.tar".into())]).unwrap();
    let back = safetensors::parse(&bytes, "mem").unwrap();
    assert_same(&back.tensors, &sd, "round trip");
}
