//! Panics must never unwind into onnxruntime (an `extern "C"` boundary): every callback body
//! runs under [`guarded`], which turns a panic into an `ort::Error` naming the op.

use std::panic::{catch_unwind, AssertUnwindSafe};

/// Run `f`; a panic becomes an error `"<what>: panicked: <message>"`.
pub fn guarded<T>(what: &str, f: impl FnOnce() -> ort::Result<T>) -> ort::Result<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = if let Some(s) = p.downcast_ref::<&str>() {
                s.to_string()
            } else if let Some(s) = p.downcast_ref::<String>() {
                s.clone()
            } else {
                "(no message)".to_string()
            };
            Err(ort::Error::new(format!("{what}: panicked: {msg}")))
        }
    }
}
