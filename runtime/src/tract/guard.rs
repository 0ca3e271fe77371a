//! tract on a user's bytes: a panic inside tract while it loads or plans a model becomes an
//! error naming the model, not a crash of the process.
//!
//! `dafc run` hands tract whatever `.onnx` file it is given, and tract (like most parsers of a
//! rich format) has `unwrap`s and `unimplemented!`s on paths valid models never take. We run
//! those phases under [`std::panic::catch_unwind`]; a process-wide panic hook, installed once,
//! keeps quiet for panics inside a guarded call on this thread (their message goes into the
//! error instead of onto stderr) and hands every other panic to the hook that was there before.
//!
//! Limits: a panic on another thread that tract spawned is reported by that thread's hook as
//! usual (tract loads and plans on the calling thread); an allocation failure aborts the process
//! as it does anywhere in Rust.

use super::onnx_with_dafc_ops;
use crate::rewrite::RewriteReport;
use anyhow::{anyhow, Result};
use std::cell::{Cell, RefCell};
use std::panic::{self, AssertUnwindSafe};
use std::sync::Once;

thread_local! {
    /// How many guarded calls are running on this thread (they may nest).
    static GUARDED: Cell<usize> = const { Cell::new(0) };
    /// The message and location of the last guarded panic on this thread.
    static LAST: RefCell<Option<String>> = const { RefCell::new(None) };
}

static HOOK: Once = Once::new();

fn payload_text(p: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

fn install_hook() {
    HOOK.call_once(|| {
        let previous = panic::take_hook();
        panic::set_hook(Box::new(move |info| {
            if GUARDED.with(Cell::get) > 0 {
                let at = info
                    .location()
                    .map(|l| format!(" (at {}:{})", l.file(), l.line()))
                    .unwrap_or_default();
                let text = format!("{}{at}", payload_text(info.payload()));
                LAST.with(|m| *m.borrow_mut() = Some(text));
            } else {
                previous(info);
            }
        }));
    });
}

/// Run `f` (tract loading or planning `label`); a panic inside it becomes
/// `tract failed on model <label> while <what>: ...`.
pub(crate) fn catch_tract<T>(label: &str, what: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    install_hook();
    GUARDED.with(|g| g.set(g.get() + 1));
    let r = panic::catch_unwind(AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(g.get() - 1));
    r.unwrap_or_else(|payload| {
        let msg = LAST
            .with(|m| m.borrow_mut().take())
            .unwrap_or_else(|| payload_text(&*payload));
        Err(anyhow!(
            "tract failed on model {label} while {what}: tract panicked: {msg}"
        ))
    })
}

/// tract's model of ONNX `bytes` with the dafc ops registered, as [`crate::Session`] loads it
/// (the file's output shapes are ignored: they come from shape inference). Errors and panics of
/// tract name `label`.
pub fn read_model(label: &str, bytes: &[u8]) -> Result<tract_onnx::prelude::InferenceModel> {
    use tract_onnx::prelude::Framework;
    catch_tract(label, "loading it", || {
        // Output shapes come from the ops' shape inference; the file's declared output shapes
        // would clash with symbolic inputs.
        onnx_with_dafc_ops()
            .with_ignore_output_shapes(true)
            .model_for_read(&mut &*bytes)
            .map_err(|e| anyhow!("model {label}: tract cannot load it: {e:#}"))
    })
}

/// [`read_model`] after dafc's load-time rewrites ([`crate::rewrite`]) when `rewrite` is set;
/// also returns what they changed.
pub fn read_model_rewritten(
    label: &str,
    bytes: &[u8],
    rewrite: bool,
) -> Result<(tract_onnx::prelude::InferenceModel, RewriteReport)> {
    use tract_onnx::prelude::Framework;
    if !rewrite {
        return Ok((read_model(label, bytes)?, RewriteReport::default()));
    }
    catch_tract(label, "loading it", || {
        let onnx = onnx_with_dafc_ops().with_ignore_output_shapes(true);
        let mut proto = onnx
            .proto_model_for_read(&mut &*bytes)
            .map_err(|e| anyhow!("model {label}: tract cannot load it: {e:#}"))?;
        let report = crate::rewrite::rewrite(&mut proto);
        let model = onnx
            .model_for_proto_model(&proto)
            .map_err(|e| anyhow!("model {label}: tract cannot load it: {e:#}"))?;
        Ok((model, report))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_an_error_naming_the_model() {
        let e = catch_tract::<()>("bad.onnx", "loading it", || panic!("boom {}", 7))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("tract failed on model bad.onnx while loading it") && e.contains("boom 7"),
            "{e}"
        );
        // errors and values pass through; unguarded code is unaffected
        assert_eq!(catch_tract("m", "x", || Ok(3)).unwrap(), 3);
        let e = catch_tract::<()>("m", "x", || Err(anyhow!("plain"))).unwrap_err();
        assert_eq!(e.to_string(), "plain");
        assert!(std::panic::catch_unwind(|| panic!("outside")).is_err());
    }
}
