//! Writes the small seed corpus of the fuzz targets (`fuzz/corpus/<target>/`), from the same
//! builders the tests use. Run on purpose only:
//! `DAFC_FUZZ_SEEDS=fuzz/corpus cargo test -p dafc-formats --test fuzz_seeds -- --ignored`

mod common;
use common::*;
use dafc_formats::safetensors::{encode_raw, RawTensor};
use dafc_formats::{npy, pfm, Dtype};
use std::path::{Path, PathBuf};

fn put(dir: &Path, target: &str, name: &str, bytes: &[u8]) {
    let d = dir.join(target);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join(name), bytes).unwrap();
}

fn zip_seed() -> (Vec<u8>, Vec<u8>) {
    let mut p = Pickler::new();
    p.op(b'}')
        .mark()
        .str("epoch")
        .int(1)
        .str("state_dict")
        .ordered_dict()
        .mark();
    p.str("module.w")
        .tensor("FloatStorage", "0", 6, 0, &[3, 2], &[1, 3]);
    p.str("module.n").contiguous("LongStorage", "1", &[]);
    p.op(b'u')
        .op(b'}')
        .mark()
        .str("_metadata")
        .op(b'}')
        .op(b'u')
        .op(b'b');
    p.str("loss").float(0.25).op(b'u');
    let pkl = p.stop();
    let z = zip_checkpoint(
        &pkl,
        &[
            ("0", &f32_bytes(&[0.0, 1.0, 2.0, 3.0, 4.0, 5.0])),
            ("1", &3i64.to_le_bytes()),
        ],
    );
    (pkl, z)
}

fn legacy_seed() -> (Vec<u8>, Vec<u8>) {
    let obj = state_dict_pickle(&[("conv.weight", "140", &[2, 2]), ("conv.bias", "141", &[2])]);
    let file = legacy_checkpoint(
        &obj,
        &[
            ("140", 4, &f32_bytes(&[1.0; 4])),
            ("141", 2, &f32_bytes(&[2.0; 2])),
        ],
    );
    (obj, file)
}

fn safetensors_seeds() -> Vec<Vec<u8>> {
    let f = f32_bytes(&[1.0, -2.0]);
    let h = [0u8, 0x3c];
    let i = 5i64.to_le_bytes();
    vec![
        encode_raw(
            &[
                RawTensor {
                    name: "a",
                    dtype: Dtype::F32,
                    shape: &[2],
                    bytes: &f,
                },
                RawTensor {
                    name: "h",
                    dtype: Dtype::F16,
                    shape: &[1, 1],
                    bytes: &h,
                },
                RawTensor {
                    name: "n",
                    dtype: Dtype::I64,
                    shape: &[],
                    bytes: &i,
                },
            ],
            &[("format".into(), "pt".into())],
        )
        .unwrap(),
        encode_raw(
            &[RawTensor {
                name: "bf",
                dtype: Dtype::BF16,
                shape: &[1],
                bytes: &h,
            }],
            &[],
        )
        .unwrap(),
    ]
}

#[test]
#[ignore = "writes the fuzz seed corpus; run on purpose"]
fn write_fuzz_seeds() {
    let Some(dir) = std::env::var_os("DAFC_FUZZ_SEEDS").map(PathBuf::from) else {
        panic!("set DAFC_FUZZ_SEEDS to the corpus directory");
    };
    put(
        &dir,
        "npy",
        "f32_2x3.npy",
        &npy::encode_f32(&[2, 3], &[0.5; 6]),
    );
    put(&dir, "npy", "f32_scalar.npy", &npy::encode_f32(&[], &[1.0]));
    let mut v2 = b"\x93NUMPY\x02\x00".to_vec();
    let h = "{'descr': '<i8', 'fortran_order': False, 'shape': (2,), }\n";
    v2.extend((h.len() as u32).to_le_bytes());
    v2.extend(h.as_bytes());
    v2.extend([1u8, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0]);
    put(&dir, "npy", "i8_v2.npy", &v2);

    put(
        &dir,
        "pfm",
        "gray_le.pfm",
        &pfm::encode(2, 3, 1, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap(),
    );
    let mut be = b"PF\n2 1\n1.0\n".to_vec();
    for x in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
        be.extend(x.to_be_bytes());
    }
    put(&dir, "pfm", "colour_be.pfm", &be);

    for (i, s) in safetensors_seeds().iter().enumerate() {
        put(&dir, "safetensors", &format!("seed{i}.safetensors"), s);
    }

    let (zpkl, z) = zip_seed();
    let (lobj, l) = legacy_seed();
    // the seeds are valid files, so the fuzzer starts from the accepting paths
    for f in [&z, &l] {
        assert_eq!(
            dafc_formats::state_dict::load_bytes(f, "seed")
                .unwrap()
                .0
                .len(),
            2
        );
    }
    put(&dir, "torch_load", "tiny_zip.pt", &z);
    put(&dir, "torch_load", "tiny_legacy.pth", &l);
    put(
        &dir,
        "torch_load",
        "tiny.safetensors",
        &safetensors_seeds()[0],
    );
    put(&dir, "pickle", "zip_data.pkl", &zpkl);
    put(&dir, "pickle", "legacy_object.pkl", &lobj);
    put(
        &dir,
        "pickle",
        "protocol4_frame.pkl",
        &hostile_stack_global("collections", "OrderedDict", ""),
    );
}
