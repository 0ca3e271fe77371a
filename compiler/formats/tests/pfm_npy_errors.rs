//! Broken PFM and NPY files are refused with errors that say what is wrong.

use dafc_formats::{npy, pfm};

fn assert_has(e: &str, parts: &[&str]) {
    for p in parts {
        assert!(e.contains(p), "expected {p:?} in: {e}");
    }
}

fn pfm_err(bytes: &[u8]) -> String {
    let e = pfm::parse(bytes, "d.pfm").unwrap_err().to_string();
    eprintln!("{e}");
    assert!(e.starts_with("d.pfm: "), "{e}");
    e
}

#[test]
fn pfm_bad_headers() {
    assert_has(
        &pfm_err(b"P6\n1 1\n255\n..."),
        &["not a PFM file", "\"P6\""],
    );
    assert_has(&pfm_err(b""), &["truncated header: no magic"]);
    assert_has(&pfm_err(b"Pf\n"), &["truncated header: no width"]);
    assert_has(&pfm_err(b"Pf\n4"), &["truncated header: no height"]);
    assert_has(
        &pfm_err(b"Pf\n-4 2\n-1\n"),
        &["width \"-4\" is not a positive integer"],
    );
    assert_has(
        &pfm_err(b"Pf\n4 0\n-1\n"),
        &["height \"0\" is not a positive integer"],
    );
    assert_has(
        &pfm_err(b"Pf\n1 1\nabc\n"),
        &["scale \"abc\" is not a number"],
    );
    assert_has(&pfm_err(b"Pf\n1 1\n0.0\n\0\0\0\0"), &["non-zero"]);
    assert_has(&pfm_err(b"Pf\n1 1\n-1.0"), &["nothing after the scale"]);
    assert_has(
        &pfm_err(b"Pf\n2 2\n-1.0\n\0\0\0\0"),
        &["2 x 2 x 1 floats need 16 bytes, the file has 4"],
    );
    assert_has(
        &pfm_err(b"Pf\n1 1\n-1.0\n\0\0\0\0\0"),
        &["need 4 bytes, the file has 5"],
    );
    assert_has(&pfm_err(b"Pf\n1 1\n-1.0\n"), &["the file has 0"]);
    let long = format!("Pf\n{} 1\n-1\n", "9".repeat(100));
    assert_has(&pfm_err(long.as_bytes()), &["width is not a number"]);
}

#[test]
fn pfm_overflowing_sizes() {
    let e = pfm_err(b"PF\n18446744073709551615 18446744073709551615\n-1\n\0\0\0\0");
    assert_has(&e, &["overflows"]);
    let e = pfm_err(b"Pf\n4294967296 4294967296\n-1\n\0\0\0\0");
    assert_has(&e, &["overflows"]);
    let e = pfm_err(b"Pf\n100000 100000\n-1\n\0\0\0\0");
    assert_has(&e, &["need 40000000000 bytes, the file has 4"]);
}

#[test]
fn pfm_files_round_trip_through_disk() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("dafc-formats");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("disp.pfm");
    let v: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
    pfm::write_gray(&p, 3, 4, &v).unwrap();
    assert_eq!(pfm::read_gray(&p).unwrap(), (3, 4, v.clone()));
    pfm::write(&p, 2, 2, 3, &v).unwrap();
    let e = pfm::read_gray(&p).unwrap_err().to_string();
    assert_has(&e, &["disp.pfm", "colour"]);
    let e = pfm::read(dir.join("absent.pfm")).unwrap_err().to_string();
    assert_has(&e, &["absent.pfm"]);
}

fn npy_with_header(header: &str) -> Vec<u8> {
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((header.len() as u16).to_le_bytes());
    b.extend(header.as_bytes());
    b
}

fn npy_err(bytes: &[u8]) -> String {
    let e = npy::parse(bytes, "a.npy").unwrap_err().to_string();
    eprintln!("{e}");
    assert!(e.starts_with("a.npy: "), "{e}");
    e
}

#[test]
fn npy_bad_headers() {
    assert_has(&npy_err(b"\x93NUMPX\x01\x00\x00\x00"), &["magic"]);
    assert_has(
        &npy_err(b"\x93NUMPY\x04\x00\x00\x00"),
        &["unsupported .npy format version 4"],
    );
    assert_has(
        &npy_err(b"\x93NUMPY\x01\x00\xff\x00{"),
        &["header claims 255 bytes"],
    );
    assert_has(
        &npy_err(b"\x93NUMPY\x02\x00\xff\xff\xff\xff{"),
        &["header claims 4294967295 bytes"],
    );
    assert_has(
        &npy_err(&npy_with_header(
            "{'fortran_order': False, 'shape': (1,), }\n",
        )),
        &["no 'descr'"],
    );
    assert_has(
        &npy_err(&npy_with_header(
            "{'descr': '>f4', 'fortran_order': False, 'shape': (1,), }\n",
        )),
        &["unsupported dtype '>f4'"],
    );
    assert_has(
        &npy_err(&npy_with_header(
            "{'descr': '<f4', 'fortran_order': True, 'shape': (1,), }\n",
        )),
        &["Fortran"],
    );
    assert_has(
        &npy_err(&npy_with_header(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (-1,), }\n",
        )),
        &["no valid 'shape'"],
    );
    assert_has(
        &npy_err(&npy_with_header(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }\n",
        )),
        &["needs 16 data bytes, the file has 0"],
    );
    let mut bad = npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (1,), }\n");
    bad[12] = 0xff;
    assert_has(&npy_err(&bad), &["not UTF-8"]);
}

#[test]
fn npy_overflowing_shapes() {
    let e = npy_err(&npy_with_header(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296), }\n",
    ));
    assert_has(&e, &["overflows"]);
    let e = npy_err(&npy_with_header(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (4611686018427387904,), }\n",
    ));
    assert_has(&e, &["overflows"]);
    let e = npy_err(&npy_with_header(
        "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999,), }\n",
    ));
    assert_has(&e, &["no valid 'shape'"]);
}
