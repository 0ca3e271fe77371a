//! How many threads the kernels of a session may use: its session config entry `dafc.threads`
//! (set before `register_custom_ops_library`), else the environment's `DAFC_THREADS`, else all
//! cores. onnxruntime's own `intra_op_num_threads` is not readable through its C API, and a host
//! that runs one single-threaded session per core needs the kernels to stay on theirs.

use dafc_runtime::Threads;
use ort_sys::{OrtApi, OrtSessionOptions, OrtStatusPtr};
use std::ffi::{c_char, c_int, CStr};

/// The session config entry.
pub const ENTRY: &CStr = c"dafc.threads";
/// The environment variable read when the entry is not set.
pub const ENV: &str = "DAFC_THREADS";

/// The thread count for a session registered with `options`.
///
/// # Safety
/// `api` is the host's API table and `options` its valid session options.
pub unsafe fn for_session(
    api: &OrtApi,
    options: *const OrtSessionOptions,
) -> Result<Threads, String> {
    let entry = unsafe { config_entry(api, options, ENTRY)? };
    let env = std::env::var(ENV).ok();
    match (entry, env) {
        (Some(v), _) => parse(&v, "the session config entry dafc.threads"),
        (None, Some(v)) => parse(&v, "the environment variable DAFC_THREADS"),
        (None, None) => Ok(Threads::default()),
    }
}

/// A thread count ≥ 1, or 0 for all cores.
fn parse(v: &str, source: &str) -> Result<Threads, String> {
    match v.trim().parse::<usize>() {
        Ok(0) => Ok(Threads::default()),
        Ok(n) => Ok(Threads(n)),
        Err(_) => Err(format!(
            "libdafc_ort: {source} is {v:?}: expected a thread count (1, 2, …; 0 = all cores)"
        )),
    }
}

/// The value of a session config entry, None if it is not set.
unsafe fn config_entry(
    api: &OrtApi,
    options: *const OrtSessionOptions,
    key: &CStr,
) -> Result<Option<String>, String> {
    let mut has: c_int = 0;
    unsafe {
        check(
            api,
            (api.HasSessionConfigEntry)(options, key.as_ptr(), &mut has),
        )?
    };
    if has == 0 {
        return Ok(None);
    }
    // a null buffer asks for the size, terminating zero included
    let mut size = 0usize;
    unsafe {
        check(
            api,
            (api.GetSessionConfigEntry)(options, key.as_ptr(), std::ptr::null_mut(), &mut size),
        )?
    };
    let mut buf = vec![0u8; size.max(1)];
    unsafe {
        check(
            api,
            (api.GetSessionConfigEntry)(
                options,
                key.as_ptr(),
                buf.as_mut_ptr().cast::<c_char>(),
                &mut size,
            ),
        )?
    };
    let value = CStr::from_bytes_until_nul(&buf)
        .map_err(|_| format!("libdafc_ort: the session config entry {key:?} is not a C string"))?;
    Ok(Some(value.to_string_lossy().into_owned()))
}

/// An ORT status as a Result (the status released).
unsafe fn check(api: &OrtApi, status: OrtStatusPtr) -> Result<(), String> {
    if status.0.is_null() {
        return Ok(());
    }
    let msg = unsafe { CStr::from_ptr((api.GetErrorMessage)(status.0)) }
        .to_string_lossy()
        .into_owned();
    unsafe { (api.ReleaseStatus)(status.0) };
    Err(format!("libdafc_ort: reading the session config: {msg}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_counts_parse_or_name_their_source() {
        assert_eq!(parse("3", "x"), Ok(Threads(3)));
        assert_eq!(parse(" 1 ", "x"), Ok(Threads(1)));
        assert_eq!(parse("0", "x"), Ok(Threads::default()));
        let e = parse("many", "the session config entry dafc.threads").unwrap_err();
        assert!(e.contains("dafc.threads is \"many\""), "{e}");
        assert!(parse("-1", "x").is_err());
    }
}
