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

#[cfg(test)]
mod tests {
    use super::guarded;

    #[test]
    fn a_panic_becomes_an_error_naming_the_op() {
        // ort::Error needs the library; without it this test cannot say anything.
        super::super::environment().expect("onnxruntime (run scripts/setup.sh)");
        let r: ort::Result<()> = guarded("node n (SemiGlobalAggregation)", || {
            panic!("index out of bounds")
        });
        let msg = r.unwrap_err().to_string();
        assert!(
            msg.contains("node n (SemiGlobalAggregation): panicked: index out of bounds"),
            "{msg}"
        );
    }
}
