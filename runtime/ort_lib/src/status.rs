//! Building the `OrtStatus*` that RegisterCustomOps returns (null = success).

use ort_sys::{OrtApiBase, OrtErrorCode, OrtStatus, OrtStatusPtr};
use std::ffi::CString;

/// An error status with `msg`, made with API version 1, which every onnxruntime has (the
/// version we need may be the very thing that is missing).
///
/// # Safety
/// `base` must be the host's valid `OrtApiBase`.
pub unsafe fn fail(base: *const OrtApiBase, msg: &str) -> *mut OrtStatus {
    let api1 = unsafe { ((*base).GetApi)(1) };
    if api1.is_null() {
        // Cannot happen with any onnxruntime; there is no other way to report it.
        return std::ptr::null_mut();
    }
    let msg = CString::new(msg.replace('\0', " ")).unwrap_or_default();
    unsafe { ((*api1).CreateStatus)(OrtErrorCode::ORT_FAIL, msg.as_ptr()).0 }
}

/// The raw pointer of an ORT call's status.
pub fn ok(status: OrtStatusPtr) -> *mut OrtStatus {
    status.0
}
