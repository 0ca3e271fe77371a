//! Any bytes as a `.onnx` file, the way `dafc inspect` and `dafc run` meet it: dafc's reader
//! (`parse`: protobuf decoding, then the IR-version, tensor-name, initializer-size and custom-
//! attribute checks), the walks `inspect`/`run` make over an accepted model, then tract's loading
//! of the same bytes through dafc's adapter (`dafc_runtime::tract::read_model`, which
//! `Session::from_bytes` uses). Ok or Err, never a panic; a panic inside tract must come back as
//! an error naming the model.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    use dafc::onnx::read;
    if let Ok(m) = read::parse(data, "fuzz.onnx") {
        let s = read::summary(&m);
        assert!(s.contains("ir_version"));
        for name in read::input_types(&m).keys() {
            let _ = read::input_dims(&m, name);
        }
        let _ = read::metadata(&m, "dafc.size_multiple");
    }
    // `dafc run` gives tract only what the reader accepted; tract is fuzzed on every input
    // anyway, for library users who call Session::from_bytes directly.
    if let Err(e) = dafc_runtime::tract::read_model("fuzz.onnx", data) {
        let msg = format!("{e:#}");
        assert!(msg.contains("fuzz.onnx"), "{msg}");
        // `DAFC_FUZZ_SHOW_TRACT_PANICS=1 cargo fuzz run onnx_model DIR -- -runs=0` lists the
        // inputs of a corpus on which tract panicked (caught, so not a crash of this target).
        if msg.contains("tract panicked")
            && std::env::var_os("DAFC_FUZZ_SHOW_TRACT_PANICS").is_some()
        {
            eprintln!("tract panic caught: {msg}");
        }
    }
});
