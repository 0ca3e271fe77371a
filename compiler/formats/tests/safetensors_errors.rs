//! Broken safetensors files are refused with errors that say what is wrong.

use dafc_formats::safetensors::{encode_raw, parse, RawTensor};
use dafc_formats::Dtype;

fn err(bytes: &[u8]) -> String {
    match parse(bytes, "w.safetensors") {
        Ok(_) => panic!("loaded"),
        Err(e) => {
            eprintln!("{e}");
            let e = e.to_string();
            assert!(e.starts_with("w.safetensors: "), "{e}");
            e
        }
    }
}

/// A file with this JSON header (padded) and `data_len` zero bytes of data.
fn with_header(json: &str, data_len: usize) -> Vec<u8> {
    let mut h = json.to_string();
    while !h.len().is_multiple_of(8) {
        h.push(' ');
    }
    let mut out = (h.len() as u64).to_le_bytes().to_vec();
    out.extend(h.as_bytes());
    out.extend(vec![0u8; data_len]);
    out
}

fn assert_has(e: &str, parts: &[&str]) {
    for p in parts {
        assert!(e.contains(p), "expected {p:?} in: {e}");
    }
}

#[test]
fn truncated_files() {
    let a = [0u8; 24];
    let good = encode_raw(
        &[RawTensor {
            name: "conv.weight",
            dtype: Dtype::F32,
            shape: &[2, 3],
            bytes: &a,
        }],
        &[],
    )
    .unwrap();
    assert!(parse(&good, "ok").is_ok());
    assert_has(
        &err(&good[..good.len() - 1]),
        &[
            "tensor 'conv.weight'",
            "out of range",
            "23 bytes",
            "truncated",
        ],
    );
    assert_has(
        &err(&good[..20]),
        &["header length", "larger than the file (20 bytes)"],
    );
    assert_has(&err(&good[..5]), &["truncated", "8-byte header length"]);
    assert_has(&err(&[]), &["truncated"]);
}

#[test]
fn header_length_of_2_pow_62() {
    let mut b = (1u64 << 62).to_le_bytes().to_vec();
    b.extend(b"{}      ");
    assert_has(
        &err(&b),
        &["header length 4611686018427387904 is larger than the file (16 bytes)"],
    );
    let mut b = u64::MAX.to_le_bytes().to_vec();
    b.extend(b"{}");
    assert_has(&err(&b), &["header length 18446744073709551615"]);
}

#[test]
fn bad_json() {
    assert_has(
        &err(&with_header("{\"a\": ", 0)),
        &["header is not a valid JSON object"],
    );
    assert_has(
        &err(&with_header("[1, 2]", 0)),
        &["header is not a valid JSON object"],
    );
    assert_has(
        &err(&with_header("{\"a\": 1}", 0)),
        &["tensor 'a': bad header record"],
    );
    let e = err(&with_header(
        r#"{"a": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4], "extra": 1}}"#,
        4,
    ));
    assert_has(&e, &["tensor 'a'", "unknown field `extra`"]);
    let e = err(&with_header(r#"{"a": {"dtype": "F32", "shape": [1]}}"#, 4));
    assert_has(&e, &["missing field `data_offsets`"]);
    let e = err(&with_header(
        r#"{"a": {"dtype": "F32", "shape": [-1], "data_offsets": [0, 4]}}"#,
        4,
    ));
    assert_has(&e, &["tensor 'a': bad header record"]);
    let e = err(&with_header(
        r#"{"a": {"dtype": "C64", "shape": [1], "data_offsets": [0, 8]}}"#,
        8,
    ));
    assert_has(&e, &["unsupported dtype 'C64'"]);
    let e = err(&with_header(r#"{"__metadata__": {"n": 3}}"#, 0));
    assert_has(&e, &["'__metadata__'", "not a string"]);
    let mut bad_utf8 = with_header("{\"\u{e9}\": 1}", 0);
    bad_utf8[10] = 0xff;
    assert_has(&err(&bad_utf8), &["not a valid JSON object"]);
    let e = err(&with_header(
        r#"{"a": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}, "a": {"dtype": "F32", "shape": [1], "data_offsets": [4, 8]}}"#,
        8,
    ));
    assert_has(&e, &["'a' appears twice"]);
}

#[test]
fn offsets_out_of_range_overlapping_or_leaving_holes() {
    let t = |name: &str, shape: &str, b: u64, e: u64| {
        format!(r#""{name}": {{"dtype": "F32", "shape": {shape}, "data_offsets": [{b}, {e}]}}"#)
    };
    let e = err(&with_header(&format!("{{{}}}", t("a", "[4]", 0, 16)), 8));
    assert_has(
        &e,
        &[
            "tensor 'a'",
            "data_offsets [0, 16] are out of range",
            "8 bytes",
        ],
    );
    let e = err(&with_header(
        &format!("{{{}}}", t("a", "[4]", 0, u64::MAX)),
        8,
    ));
    assert_has(&e, &["out of range"]);
    let e = err(&with_header(
        &format!("{{{}, {}}}", t("a", "[2]", 0, 8), t("b", "[2]", 4, 12)),
        12,
    ));
    assert_has(&e, &["tensor 'b' (bytes 4..12) overlaps tensor 'a'"]);
    let e = err(&with_header(
        &format!("{{{}, {}}}", t("a", "[1]", 0, 4), t("b", "[1]", 8, 12)),
        12,
    ));
    assert_has(&e, &["bytes 4..8 of the data buffer belong to no tensor"]);
    let e = err(&with_header(&format!("{{{}}}", t("a", "[1]", 0, 4)), 12));
    assert_has(&e, &["8 bytes after the last tensor"]);
    let e = err(&with_header(&format!("{{{}}}", t("a", "[3]", 0, 8)), 8));
    assert_has(
        &e,
        &["shape [3] of F32 needs 12 bytes, data_offsets [0, 8] hold 8"],
    );
    let e = err(&with_header(&format!("{{{}}}", t("a", "[1]", 8, 4)), 8));
    assert_has(&e, &["run backwards"]);
    let e = err(&with_header(
        &format!(
            "{{{}}}",
            t("a", "[4294967296, 4294967296, 4294967296]", 0, 8)
        ),
        8,
    ));
    assert_has(&e, &["overflows"]);
    // empty tensors may share an offset with others
    let ok = with_header(
        &format!(
            "{{{}, {}, {}}}",
            t("a", "[0]", 0, 0),
            t("b", "[1]", 0, 4),
            t("c", "[0, 5]", 4, 4)
        ),
        4,
    );
    assert_eq!(parse(&ok, "ok").unwrap().tensors.len(), 3);
}

#[test]
fn writer_refuses_inconsistent_tensors() {
    let e = encode_raw(
        &[RawTensor {
            name: "a",
            dtype: Dtype::F32,
            shape: &[2],
            bytes: &[0; 4],
        }],
        &[],
    )
    .unwrap_err()
    .to_string();
    assert_has(&e, &["tensor 'a'", "does not match its 4 bytes"]);
    let e = encode_raw(
        &[RawTensor {
            name: "__metadata__",
            dtype: Dtype::U8,
            shape: &[],
            bytes: &[0],
        }],
        &[],
    )
    .unwrap_err()
    .to_string();
    assert_has(&e, &["reserved"]);
}
