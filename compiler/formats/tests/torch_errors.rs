//! Broken and hostile PyTorch checkpoints are refused with errors that say what is wrong,
//! and nothing in them is ever executed.

mod common;
use common::*;
use dafc_formats::state_dict::load_bytes;
use std::path::{Path, PathBuf};

fn err(bytes: &[u8], name: &str) -> String {
    match load_bytes(bytes, name) {
        Ok(_) => panic!("{name} loaded"),
        Err(e) => {
            eprintln!("{e}");
            e.to_string()
        }
    }
}

fn reference(file: &str) -> Option<Vec<u8>> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/reference/checkpoints")
        .join(file);
    std::fs::read(p).ok()
}

fn assert_has(e: &str, parts: &[&str]) {
    for p in parts {
        assert!(e.contains(p), "expected {p:?} in: {e}");
    }
}

#[test]
fn truncated_zip_checkpoint() {
    let Some(b) = reference("gcnet_none.tar") else {
        return;
    };
    let e = err(&b[..b.len() / 2], "half.tar");
    assert_has(&e, &["half.tar", "not a readable zip archive (truncated?)"]);
    let e = err(&b[..b.len() - 10], "cut.tar");
    assert_has(&e, &["cut.tar", "zip"]);
    // a zip whose storage entry is shorter than the tensor it holds
    let pkl = state_dict_pickle(&[("conv.weight", "0", &[2, 3])]);
    let e = err(
        &zip_checkpoint(&pkl, &[("0", &f32_bytes(&[1.0; 4]))]),
        "short.pt",
    );
    assert_has(
        &e,
        &[
            "short.pt",
            "tensor 'conv.weight'",
            "storage shorter than tensor",
            "needs 6 elements",
            "has 4",
        ],
    );
    let e = err(&zip_checkpoint(&pkl, &[]), "nostorage.pt");
    assert_has(
        &e,
        &[
            "storage '0' of tensor 'conv.weight' is missing",
            "archive/data/0",
        ],
    );
}

#[test]
fn truncated_legacy_checkpoint() {
    let Some(b) = reference("gcnet_pac.pth") else {
        return;
    };
    let e = err(&b[..b.len() - 100], "cut.pth");
    assert_has(&e, &["cut.pth", "truncated: storage", "elements"]);
    let e = err(&b[..20_000], "cut2.pth");
    assert_has(&e, &["cut2.pth", "pickle at offset", "truncated"]);
    let mut extra = b.clone();
    extra.extend([0u8; 3]);
    assert_has(
        &err(&extra, "long.pth"),
        &["3 bytes after the last storage"],
    );
    let obj = state_dict_pickle(&[("bn.running_mean", "9", &[8])]);
    let e = err(
        &legacy_checkpoint(&obj, &[("9", 5, &f32_bytes(&[0.0; 5]))]),
        "short.pth",
    );
    assert_has(
        &e,
        &["tensor 'bn.running_mean'", "storage shorter than tensor"],
    );
}

#[test]
fn unknown_pickle_opcode() {
    let mut pkl = state_dict_pickle(&[("w", "0", &[1])]);
    let at = pkl.len() - 1;
    pkl.insert(at, 0xfe);
    let e = err(&zip_checkpoint(&pkl, &[("0", &f32_bytes(&[1.0]))]), "op.pt");
    assert_has(
        &e,
        &[
            "op.pt",
            "archive/data.pkl",
            &format!("pickle at offset {at}"),
            "unknown pickle opcode 0xfe",
        ],
    );
    let mut obj = state_dict_pickle(&[("w", "0", &[1])]);
    obj.insert(2, 0xfe);
    let e = err(
        &legacy_checkpoint(&obj, &[("0", 1, &f32_bytes(&[1.0]))]),
        "op.pth",
    );
    assert_has(&e, &["op.pth", "unknown pickle opcode 0xfe"]);
}

/// A command that would leave a file behind if anything ran it.
fn canary() -> (PathBuf, String) {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dafc-formats-canary");
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("pwned");
    let _ = std::fs::remove_file(&f);
    let cmd = format!("touch {}", f.display());
    (f, cmd)
}

#[test]
fn hostile_reduce_is_refused_not_run() {
    let (canary_file, cmd) = canary();
    for (module, name) in [
        ("os", "system"),
        ("posix", "system"),
        ("subprocess", "Popen"),
        ("builtins", "eval"),
        ("builtins", "exec"),
        ("torch", "load"),
    ] {
        let want = format!("global '{module}.{name}' is not allowed");
        // protocol 2's GLOBAL and protocol 4's STACK_GLOBAL
        for pkl in [
            hostile_global(module, name, &cmd),
            hostile_stack_global(module, name, &cmd),
        ] {
            // as a bare stream (the first pickle of a legacy file)
            let e = err(&pkl, "evil.pth");
            assert_has(&e, &["evil.pth", &want]);
            // as the checkpoint object of a well-formed legacy file
            let e = err(&legacy_checkpoint(&pkl, &[]), "evil2.pth");
            assert_has(&e, &["evil2.pth", &want]);
            // as a zip checkpoint's data.pkl
            let e = err(&zip_checkpoint(&pkl, &[]), "evil.pt");
            assert_has(&e, &["evil.pt", "data.pkl", &want]);
        }
    }
    // hidden inside an otherwise valid state_dict, as a value
    let mut p = Pickler::new();
    p.ordered_dict()
        .mark()
        .str("w")
        .contiguous("FloatStorage", "0", &[1]);
    p.str("x")
        .global("os", "system")
        .str(&cmd)
        .op(0x85)
        .op(b'R')
        .op(b'u');
    let e = err(
        &zip_checkpoint(&p.stop(), &[("0", &f32_bytes(&[1.0]))]),
        "mixed.pt",
    );
    assert_has(&e, &["global 'os.system' is not allowed"]);
    assert!(!canary_file.exists(), "a hostile pickle was executed");
}

#[test]
fn structural_errors_name_the_problem() {
    // a non-tensor in the state_dict
    let mut p = Pickler::new();
    p.ordered_dict().mark().str("epoch").int(1).op(b'u');
    assert_has(
        &err(&zip_checkpoint(&p.stop(), &[]), "a.pt"),
        &["entry 'epoch' of the checkpoint is a int, not a tensor"],
    );
    // a pickled module (not a dict) under 'model'
    let mut p = Pickler::new();
    p.op(b'}').str("model").op(b']').op(b's');
    assert_has(
        &err(&zip_checkpoint(&p.stop(), &[]), "m.pt"),
        &["'model' is a list, not a dict of tensors"],
    );
    // wrong magic in a legacy stream
    let mut p = Pickler::new();
    p.int(7);
    assert_has(
        &err(&p.stop(), "x.pth"),
        &["first pickle is not the magic number"],
    );
    // a zip that is not a checkpoint
    let z = {
        use std::io::Write;
        let mut z = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
        z.start_file(
            "readme.txt",
            zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Stored),
        )
        .unwrap();
        z.write_all(b"hi").unwrap();
        z.finish().unwrap().into_inner()
    };
    assert_has(&err(&z, "r.zip"), &["no '<name>/data.pkl' entry"]);
    // trailing junk after data.pkl's STOP
    let mut pkl = state_dict_pickle(&[]);
    pkl.extend(b"junk");
    assert_has(
        &err(&zip_checkpoint(&pkl, &[]), "j.pt"),
        &["4 bytes after the pickle's STOP"],
    );
    // a huge claimed string length is checked before allocation
    let mut p = Pickler::new();
    p.op(0x8d).out.extend(u64::MAX.to_le_bytes());
    assert_has(
        &err(&zip_checkpoint(&p.stop(), &[]), "s.pt"),
        &["truncated: a length of 18446744073709551615 bytes"],
    );
    // a corrupt stored entry fails its CRC
    let pkl = state_dict_pickle(&[("w", "0", &[2])]);
    let mut z = zip_checkpoint(&pkl, &[("0", &f32_bytes(&[1.0, 2.0]))]);
    let at = z
        .windows(8)
        .position(|w| w == f32_bytes(&[1.0, 2.0]))
        .unwrap();
    z[at] ^= 1;
    assert_has(
        &err(&z, "crc.pt"),
        &["entry 'archive/data/0'", "cannot be read"],
    );
    // an entry marked deflate-compressed (torch never writes those)
    let mut z = zip_checkpoint(&state_dict_pickle(&[]), &[]);
    let local = z.windows(4).position(|w| w == b"PK\x03\x04").unwrap();
    let central = z.windows(4).position(|w| w == b"PK\x01\x02").unwrap();
    z[local + 8] = 8;
    z[central + 10] = 8;
    let e = err(&z, "deflate.pt");
    assert_has(&e, &["deflate.pt", "entry 'archive/data.pkl'"]);
}

#[test]
fn memo_reuse_cannot_multiply_a_small_file() {
    // one 64 KiB tensor, memoized, then listed under 2000 more names: 128 MiB of output from
    // a file of about 100 KiB
    let build = |copies: usize| {
        let mut p = Pickler::new();
        p.ordered_dict()
            .mark()
            .str("w0")
            .contiguous("FloatStorage", "0", &[16384]);
        p.op(b'q').op(200);
        for i in 1..=copies {
            p.str(&format!("w{i}")).op(b'h').op(200);
        }
        p.op(b'u');
        zip_checkpoint(&p.stop(), &[("0", &f32_bytes(&[0.5; 16384]))])
    };
    // tied weights (a few names for one tensor) are fine
    let (sd, _) = load_bytes(&build(2), "tied.pt").unwrap();
    assert_eq!(sd.len(), 3);
    assert_eq!(sd.get("w2"), sd.get("w0"));
    let e = err(&build(2000), "bomb.pt");
    assert_has(&e, &["bomb.pt", "more than 8x the file's size"]);
}

#[test]
fn oversized_keys_and_ranks_are_refused() {
    let long_key = "7".repeat(65);
    let pkl = state_dict_pickle(&[("w", &long_key, &[1])]);
    assert_has(
        &err(&zip_checkpoint(&pkl, &[]), "k.pt"),
        &["storage key of 65 bytes"],
    );
    let dims = vec![1usize; 65];
    let pkl = state_dict_pickle(&[("w", "0", &dims)]);
    let e = err(&zip_checkpoint(&pkl, &[("0", &f32_bytes(&[1.0]))]), "r.pt");
    assert_has(&e, &["tensor size has 65 dimensions, more than 64"]);
}
