//! Any bytes: `pfm::parse` returns Ok or Err, never panics; what it accepts round-trips.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(p) = dafc_formats::pfm::parse(data, "fuzz.pfm") {
        assert_eq!(p.data.len(), p.height * p.width * p.channels);
        let bytes = dafc_formats::pfm::encode(p.height, p.width, p.channels, &p.data)
            .expect("a parsed image encodes");
        let q = dafc_formats::pfm::parse(&bytes, "re").expect("our own encoding parses");
        assert_eq!((q.height, q.width, q.channels), (p.height, p.width, p.channels));
        assert!(q.data.iter().map(|v| v.to_bits()).eq(p.data.iter().map(|v| v.to_bits())));
    }
});
