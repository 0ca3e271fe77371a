//! Structure-aware: the input is `[u16 LE pickle length][data.pkl][storage bytes]`, wrapped
//! here into a valid zip checkpoint (storage `0` = all the storage bytes, `1` = their first
//! half), so mutations reach the unpickler and tensor code of the zip loader instead of
//! failing the archive's CRC checks.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::io::{Cursor, Write};
use zip::write::SimpleFileOptions;

fuzz_target!(|data: &[u8]| {
    let Some((len, rest)) = data.split_first_chunk::<2>() else { return };
    let n = (u16::from_le_bytes(*len) as usize).min(rest.len());
    let (pkl, storage) = rest.split_at(n);
    let opt = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut z = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let mut add = |name: &str, bytes: &[u8]| {
        z.start_file(name, opt).unwrap();
        z.write_all(bytes).unwrap();
    };
    add("archive/data.pkl", pkl);
    add("archive/byteorder", b"little");
    add("archive/data/0", storage);
    add("archive/data/1", &storage[..storage.len() / 2]);
    let bytes = z.finish().unwrap().into_inner();
    if let Ok(sd) = dafc_formats::torch::zip_format::parse(&bytes, "fuzz.pt") {
        for (_, e) in sd.iter() {
            assert_eq!(e.numel(), e.shape.iter().product::<usize>());
        }
    }
});
