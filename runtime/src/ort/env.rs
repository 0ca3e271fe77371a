//! Finding and loading `libonnxruntime.so` without ever panicking.
//!
//! `ort` with `load-dynamic` panics when dlopen fails, and `ort::Error::new` itself needs the
//! library, so the path is checked first and failures are reported as `anyhow` errors.

use anyhow::{anyhow, bail, Context, Result};
use std::path::PathBuf;
use std::sync::OnceLock;

/// Where `scripts/setup.sh` records the wheel's library, relative to the workspace root.
const PATH_FILE: &str = ".venv/ort_dylib_path";

/// The library to load: `$ORT_DYLIB_PATH`, else the path recorded in `.venv/ort_dylib_path`.
pub fn dylib_path() -> Result<PathBuf> {
    if let Ok(p) = std::env::var("ORT_DYLIB_PATH") {
        if !p.is_empty() {
            let p = PathBuf::from(p);
            if !p.is_file() {
                bail!(
                    "ORT_DYLIB_PATH={} does not exist (run scripts/setup.sh)",
                    p.display()
                );
            }
            return Ok(p);
        }
    }
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(PATH_FILE);
    let text = std::fs::read_to_string(&file).with_context(|| {
        format!("onnxruntime not found: ORT_DYLIB_PATH is unset and {} is unreadable (run scripts/setup.sh)", file.display())
    })?;
    let p = PathBuf::from(text.trim());
    if !p.is_file() {
        bail!(
            "{} names {}, which does not exist (run scripts/setup.sh)",
            file.display(),
            p.display()
        );
    }
    Ok(p)
}

static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The process-wide ORT environment (ORT allows one per process), loading the library first.
pub fn environment() -> Result<ort::environment::Environment> {
    ENV.get_or_init(|| {
        let path = dylib_path().map_err(|e| format!("{e:#}"))?;
        let builder = ort::init_from(&path)
            .map_err(|e| format!("loading onnxruntime from {}: {e}", path.display()))?;
        builder
            .with_name("dafc")
            .build()
            .map_err(|e| format!("creating the onnxruntime environment: {e}"))
    })
    .clone()
    .map_err(|e| anyhow!(e))
}
