#!/usr/bin/env bash
# The optimized kernels under AddressSanitizer: dafc-runtime's unit tests and its kernel tests
# (every kernel against its reference kernel on random shapes, at the op fixtures, and the
# portable paths), built with -Zsanitizer=address, so that a SIMD load or store outside its
# buffer fails the run even where the results cannot show it: e.g. the lanes that LGA's row
# ends read from the neighbouring row and blend away must stay inside the volume (a 32-byte
# load there instead of the masked one fails here with a heap-buffer-overflow). Prefetches are
# hints and are not checked. With --models, also the conformance crate's tract and onnxruntime
# tests and all 19 model fixtures (about 20 more minutes on 2 cores; 28.6 minutes in all).
#
#   scripts/asan.sh [--models]
#
# Its own target directory, target/asan (1.1 GB, about 10 minutes on 2 cores from a cold
# cache; 2.1 GB with --models), which CI removes afterwards. Only stable Rust is needed:
# RUSTC_BOOTSTRAP=1 lets it accept the -Z flag, and the sanitizer runtime ships with the x86_64
# Linux standard library. x86_64 Linux only.
set -euo pipefail
cd "$(dirname "$0")/.."
models=0
case "${1:-}" in
  "") ;;
  --models) models=1 ;;
  *) echo "scripts/asan.sh: unknown argument '$1' (usage: scripts/asan.sh [--models])" >&2; exit 2 ;;
esac
# (onnxruntime, for the ort adapter's tests: $ORT_DYLIB_PATH, else the runtime's own fallback
# to .venv/ort_dylib_path, see runtime/src/ort/env.rs)
export RUSTC_BOOTSTRAP=1 RUSTFLAGS="-Zsanitizer=address" CARGO_TARGET_DIR=target/asan
# A one-off build: no incremental cache.
export CARGO_INCREMENTAL=0
# --target keeps the build scripts and proc macros (run by the compiler, not by the tests)
# uninstrumented, as the sanitizer needs.
target=(--release --target x86_64-unknown-linux-gnu)
cargo test "${target[@]}" -p dafc-runtime --lib \
  --test kernels_properties --test kernels_fixtures --test kernels_scalar
if [ $models -eq 1 ]; then
  cargo test "${target[@]}" -p dafc-conformance --no-fail-fast \
    --test ops_tract --test ops_ort --test model_fixtures --test symbolic --test optional_inputs
fi
