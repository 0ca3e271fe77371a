//! `libdafc_ort.so`: an onnxruntime custom-op library with the seven `ai.dafstereo` ops.
//!
//! ```python
//! so = onnxruntime.SessionOptions()
//! so.register_custom_ops_library("target/release/libdafc_ort.so")
//! ```
//!
//! The host calls [`RegisterCustomOps`] with its `OrtApiBase`. We take the host's `OrtApi`
//! (version [`ort_sys::ORT_API_VERSION`], i.e. onnxruntime >= 1.31), give it to `ort`, and add
//! two process-wide, never-freed domains to the session options: `ai.dafstereo` (the seven
//! ops) and `ai.dafstereo.runtime` (`WinogradConv3d`, `ConvTranspose3d`: in models written by
//! `dafc optimize`), one pair per kernel thread count ([`threads`]: the session config entry
//! `dafc.threads`, else `DAFC_THREADS`, else all cores). No panic may
//! cross this C boundary: everything runs under `catch_unwind`, and failures become an ORT
//! error status with the message.

mod status;
mod threads;

use dafc_runtime::Threads;
use ort::operator::OperatorDomain;
use ort::AsPointer;
use ort_sys::{OrtApiBase, OrtSessionOptions, OrtStatus};
use status::{fail, ok};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;

/// ORT keeps raw pointers into the domain and its operators for as long as any session uses
/// them, so the domain lives until the process ends.
struct Leaked(OperatorDomain);
// SAFETY: the domain is created once and then only read (its pointer handed to ORT, which
// synchronises its own use of it).
unsafe impl Send for Leaked {}
unsafe impl Sync for Leaked {}

/// `ai.dafstereo` (the seven ops) and `ai.dafstereo.runtime` (the rewrites' ops, for models
/// written by `dafc optimize`), made once per kernel thread count and kept: sessions with the
/// same count share them.
type Domains = Result<(Leaked, Leaked), String>;
static DOMAINS: Mutex<Vec<(Threads, Domains)>> = Mutex::new(Vec::new());

/// The entry point `SessionOptions.register_custom_ops_library` looks up.
///
/// # Safety
/// `options` and `api_base` must be the valid pointers onnxruntime passes.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn RegisterCustomOps(
    options: *mut OrtSessionOptions,
    api_base: *const OrtApiBase,
) -> *mut OrtStatus {
    if api_base.is_null() || options.is_null() {
        // No api base, no way to build a status: a real onnxruntime never does this.
        return std::ptr::null_mut();
    }
    match catch_unwind(AssertUnwindSafe(|| unsafe { register(options, api_base) })) {
        Ok(status) => status,
        Err(_) => unsafe { fail(api_base, "libdafc_ort: RegisterCustomOps panicked") },
    }
}

unsafe fn register(options: *mut OrtSessionOptions, api_base: *const OrtApiBase) -> *mut OrtStatus {
    let api = unsafe { ((*api_base).GetApi)(ort_sys::ORT_API_VERSION) };
    if api.is_null() {
        let version = unsafe { std::ffi::CStr::from_ptr(((*api_base).GetVersionString)()) }
            .to_string_lossy()
            .into_owned();
        let msg = format!(
            "libdafc_ort needs onnxruntime API {} (onnxruntime >= 1.{}); the host is onnxruntime {version}",
            ort_sys::ORT_API_VERSION,
            ort_sys::ORT_API_VERSION
        );
        return unsafe { fail(api_base, &msg) };
    }
    // First call wins; later calls (more sessions) keep the same table, which is the same host.
    ort::set_api(unsafe { (*api).clone() });
    let threads = match unsafe { threads::for_session(&*api, options) } {
        Ok(t) => t,
        Err(msg) => return unsafe { fail(api_base, &msg) },
    };
    let mut all = DOMAINS.lock().unwrap_or_else(|e| e.into_inner());
    let i = match all.iter().position(|(t, _)| *t == threads) {
        Some(i) => i,
        None => {
            let make = || -> Result<(Leaked, Leaked), String> {
                let named = |name: &str, e: ort::Error| format!("creating the {name} domain: {e}");
                let ops = dafc_runtime::ort::operator_domain(threads)
                    .map_err(|e| named("ai.dafstereo", e))?;
                let runtime = dafc_runtime::ort::runtime_domain(threads)
                    .map_err(|e| named(dafc_runtime::rewrite::RUNTIME_DOMAIN, e))?;
                Ok((Leaked(ops), Leaked(runtime)))
            };
            all.push((threads, make()));
            all.len() - 1
        }
    };
    let (ops, runtime) = match &all[i].1 {
        Ok((Leaked(a), Leaked(b))) => (a, b),
        Err(e) => return unsafe { fail(api_base, &format!("libdafc_ort: {e}")) },
    };
    for d in [ops, runtime] {
        let status = unsafe { ((*api).AddCustomOpDomain)(options, d.ptr().cast_mut()) };
        if !status.0.is_null() {
            return ok(status);
        }
    }
    std::ptr::null_mut()
}
