//! Any bytes: `safetensors::parse` returns Ok or Err, never panics; what it accepts
//! re-encodes to a file that parses to the same names, shapes and values.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(st) = dafc_formats::safetensors::parse(data, "fuzz.safetensors") {
        let bytes = dafc_formats::safetensors::encode(&st.tensors, &st.metadata)
            .expect("a parsed file encodes");
        let again = dafc_formats::safetensors::parse(&bytes, "re").expect("our own encoding parses");
        assert_eq!(again.metadata, st.metadata);
        assert!(again.tensors.names().eq(st.tensors.names()));
        for ((_, a), (_, b)) in again.tensors.iter().zip(st.tensors.iter()) {
            assert_eq!(a.shape, b.shape);
            match (&a.data, &b.data) {
                (dafc_formats::TensorData::F32(x), dafc_formats::TensorData::F32(y)) => {
                    assert!(x.iter().map(|v| v.to_bits()).eq(y.iter().map(|v| v.to_bits())))
                }
                (x, y) => assert_eq!(x, y),
            }
        }
    }
});
