//! Any bytes: `npy::parse` returns Ok or Err, never panics; what it accepts re-encodes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(a) = dafc_formats::npy::parse(data, "fuzz.npy") {
        let count: usize = a.shape.iter().product();
        assert_eq!(a.bytes.len(), count * a.dtype.size());
        if let Ok(v) = a.to_f32("fuzz.npy") {
            let again = dafc_formats::npy::parse(&dafc_formats::npy::encode_f32(&a.shape, &v), "re")
                .expect("our own encoding parses");
            assert_eq!(again.shape, a.shape);
        }
    }
});
