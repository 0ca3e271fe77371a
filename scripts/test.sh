#!/usr/bin/env bash
# The whole test suite, as CI runs it (.ci/run calls exactly this script):
# set-up, formatting, lints, the release build (which writes target/release/libdafc_ort.so),
# the Rust tests (tract, the ort crate, error cases), the Python onnxruntime tests that load
# libdafc_ort.so, the kernels' tests under AddressSanitizer (DAFC_ASAN=0 skips them), then a
# short run of every fuzz target (DAFC_FUZZ_SECS each, default 20; 0 skips it). Stops at the
# first failing step.
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*" >&2; }

step "setup (venv with onnxruntime, onnx, numpy, Pillow)"
scripts/setup.sh

# The ort crate loads onnxruntime at run time from here (load-dynamic).
ORT_DYLIB_PATH="$(cat .venv/ort_dylib_path)"
export ORT_DYLIB_PATH

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy (release, all targets, -D warnings)"
cargo clippy --workspace --all-targets --release -- -D warnings

step "cargo build --release --workspace"
cargo build --release --workspace
test -f target/release/libdafc_ort.so || { echo "target/release/libdafc_ort.so was not built" >&2; exit 1; }

step "cargo test --release --workspace (all test binaries, even after a failure)"
cargo test --release --workspace --no-fail-fast

step "Python onnxruntime with libdafc_ort.so"
# The script prints one line per test and a final "N passed, N failed" line.
.venv/bin/python tests/python/test_ops_ort.py --lib target/release/libdafc_ort.so

fuzz_secs="${DAFC_FUZZ_SECS:-20}"
asan="${DAFC_ASAN:-1}"
if [ "$asan" != 0 ] || [ "$fuzz_secs" != 0 ]; then
  # The tests' exports and weights (target/dafc-test, about 3 GB) are not needed any more: free
  # the space for the ASan builds below (about 1.1 and 2.4 GB). A CI machine ran out of disk
  # here.
  rm -rf target/dafc-test
fi

# A kernel's load or store outside its buffer fails here (DAFC_ASAN=0 skips it).
if [ "$asan" != 0 ]; then
  step "the kernels' tests under AddressSanitizer (target/asan, removed afterwards)"
  scripts/asan.sh
  rm -rf target/asan
fi

# A crash, an allocation past 2 GB or a 10 s hang in any reader fails here. Its own ASan
# build (fuzz/target, not shared with the build above), then ${DAFC_FUZZ_SECS} s per target.
if [ "$fuzz_secs" != 0 ]; then
  step "fuzz smoke: every target of fuzz/ for ${fuzz_secs} s from the committed seeds"
  if ! cargo fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --version 0.13.2 --locked
  fi
  scripts/fuzz.sh --smoke "$fuzz_secs"
fi

printf '\nall tests passed\n' >&2
