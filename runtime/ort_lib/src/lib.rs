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
//! `dafc optimize`). No panic may
//! cross this C boundary: everything runs under `catch_unwind`, and failures become an ORT
//! error status with the message.

mod status;

use ort::operator::OperatorDomain;
use ort::AsPointer;
use ort_sys::{OrtApiBase, OrtSessionOptions, OrtStatus};
use status::{fail, ok};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::OnceLock;

/// ORT keeps raw pointers into the domain and its operators for as long as any session uses
/// them, so the domain lives until the process ends.
struct Leaked(OperatorDomain);
// SAFETY: the domain is created once and then only read (its pointer handed to ORT, which
// synchronises its own use of it).
unsafe impl Send for Leaked {}
unsafe impl Sync for Leaked {}

static DOMAIN: OnceLock<Result<Leaked, String>> = OnceLock::new();
/// `ai.dafstereo.runtime` (the rewrites' ops), for models written by `dafc optimize`.
static RUNTIME_DOMAIN: OnceLock<Result<Leaked, String>> = OnceLock::new();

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
    let domain = DOMAIN.get_or_init(|| {
        dafc_runtime::ort::operator_domain(dafc_runtime::Threads::default())
            .map(Leaked)
            .map_err(|e| e.to_string())
    });
    let runtime_domain = RUNTIME_DOMAIN.get_or_init(|| {
        dafc_runtime::ort::runtime_domain(dafc_runtime::Threads::default())
            .map(Leaked)
            .map_err(|e| e.to_string())
    });
    for (name, domain) in [
        ("ai.dafstereo", domain),
        (dafc_runtime::rewrite::RUNTIME_DOMAIN, runtime_domain),
    ] {
        let status = match domain {
            Ok(Leaked(d)) => unsafe { ((*api).AddCustomOpDomain)(options, d.ptr().cast_mut()) },
            Err(e) => {
                let msg = format!("libdafc_ort: creating the {name} domain: {e}");
                return unsafe { fail(api_base, &msg) };
            }
        };
        if !status.0.is_null() {
            return ok(status);
        }
    }
    std::ptr::null_mut()
}
