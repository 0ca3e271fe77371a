//! Any bytes through the loader `dafc_formats::load` uses: content detection, then the
//! safetensors, torch zip or torch legacy reader. Ok or Err, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok((sd, _kind)) = dafc_formats::state_dict::load_bytes(data, "fuzz.pt") {
        for (_, e) in sd.iter() {
            assert_eq!(e.numel(), e.shape.iter().product::<usize>());
        }
    }
});
