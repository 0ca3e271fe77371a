//! Any bytes through the restricted unpickler alone (deeper than via a container), then the
//! state_dict lookup on what it accepts.
#![no_main]
use dafc_formats::torch::{checkpoint::named_tensors, pickle::unpickle, tensor::OutputBudget};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok((p, used)) = unpickle(data, 0, "fuzz.pkl") {
        assert!(used <= data.len());
        let _ = named_tensors(&p, &mut OutputBudget::for_file(data.len()), "fuzz.pkl");
    }
});
