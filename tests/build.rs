//! Stamps the test exports with a hash of everything an export is made from (the compiler,
//! the model definitions, the op schemas, the weight readers), so every test binary of this
//! package shares one cached export per model until that source changes. A stamp per test
//! binary (its build time) kept one ~160 MB DispNetC copy per binary: 5.6 GB in CI.

use std::collections::hash_map::DefaultHasher;
use std::hash::Hasher;
use std::path::Path;

const SOURCES: [&str; 5] = [
    "../compiler/src",
    "../compiler/formats/src",
    "../models/src",
    "../custom_ops/src",
    "../Cargo.lock",
];

fn hash_tree(path: &Path, h: &mut DefaultHasher) {
    if path.is_dir() {
        let mut entries: Vec<_> = std::fs::read_dir(path)
            .into_iter()
            .flatten()
            .flatten()
            .map(|e| e.path())
            .collect();
        entries.sort();
        for p in entries {
            hash_tree(&p, h);
        }
    } else if let Ok(bytes) = std::fs::read(path) {
        h.write(path.to_string_lossy().as_bytes());
        h.write(&bytes);
    }
}

fn main() {
    let mut h = DefaultHasher::new();
    for s in SOURCES {
        println!("cargo:rerun-if-changed={s}");
        hash_tree(Path::new(s), &mut h);
    }
    println!("cargo:rustc-env=DAFC_EXPORT_STAMP={:016x}", h.finish());
}
