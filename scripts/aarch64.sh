#!/usr/bin/env bash
# dafc on 64-bit ARM (aarch64-unknown-linux-gnu, e.g. an edge board), checked from an x86-64
# machine: the whole workspace (every target) type-checked for aarch64, then the kernel tests
# (the portable paths against the reference kernels, bit for bit where the contract says so, and
# the Winograd and deconvolution kernels' unit tests) and every op fixture under tract, run under
# qemu-aarch64. With --model, also the demo's GCNet on the Motorcycle pair (about 10 minutes
# under qemu) on tract, scored against the same model's disparity map from the native build (it
# fails above 0.01 px mean or any pixel > 1 px).
#
# Not part of CI: it needs rustup's aarch64 standard library and Debian's cross gcc (tract
# assembles its ARM kernels with it) and qemu-user, which it installs where they are missing.
set -euo pipefail
cd "$(dirname "$0")/.."
T=aarch64-unknown-linux-gnu
REF=${DAFC_REFERENCE:-../shared/reference}

step() { printf '\n==> %s\n' "$*" >&2; }

step "tools: rustup target $T, aarch64-linux-gnu-gcc, qemu-aarch64"
# (grep without -q reads all of rustup's output: no broken pipe under pipefail)
rustup target list --installed | grep -x "$T" >/dev/null || rustup target add "$T"
need=()
command -v aarch64-linux-gnu-gcc >/dev/null || need+=(gcc-aarch64-linux-gnu)
command -v qemu-aarch64 >/dev/null || need+=(qemu-user)
if [ ${#need[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -q
  $sudo apt-get install -y -q "${need[@]}"
fi
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"

step "cargo check --workspace --all-targets --target $T"
cargo check --workspace --all-targets --target "$T"

step "kernel tests and op fixtures on tract, under qemu-aarch64"
cargo test --release --target "$T" -p dafc-runtime \
  --test kernels_properties --test kernels_fixtures --test kernels_scalar
# the Winograd and polyphase-deconvolution kernels' unit tests (their portable paths; the
# library's other unit tests need onnxruntime)
cargo test --release --target "$T" -p dafc-runtime --lib -- winograd deconv
cargo test --release --target "$T" -p dafc-conformance --test ops_tract

if [ "${1:-}" = --model ]; then
  step "GCNet on the Motorcycle pair: aarch64 under qemu against the native build"
  cargo build --release -p dafc
  cargo build --release --target "$T" -p dafc
  out=target/aarch64-check
  mkdir -p "$out"
  native=target/release/dafc
  arm="qemu-aarch64 -L /usr/aarch64-linux-gnu target/$T/release/dafc"
  pair=(--left "$REF/stereo/motorcycle_left.png" --right "$REF/stereo/motorcycle_right.png")
  $native export gcnet --weights "$REF/checkpoints/gcnet_none.tar" --dynamic -o "$out/gcnet.onnx"
  $arm export gcnet --weights "$REF/checkpoints/gcnet_none.tar" --dynamic -o "$out/gcnet_arm.onnx"
  cmp "$out/gcnet.onnx" "$out/gcnet_arm.onnx"
  echo "the aarch64 export is byte for byte the native one"
  $native run "$out/gcnet.onnx" "${pair[@]}" --runtime tract -o "$out/native.pfm"
  # the native map as the "ground truth": the end-point error is the mean |aarch64 − native|;
  # the two runs must agree to 0.01 px on average and nowhere by more than 1 px
  report=$($arm run "$out/gcnet.onnx" "${pair[@]}" --runtime tract -o "$out/arm.pfm" \
    --gt "$out/native.pfm")
  printf '%s\n' "$report"
  score=$(grep 'vs ground truth' <<<"$report")
  epe=$(sed -E 's/.*EPE ([0-9.]+) px.*/\1/' <<<"$score")
  bad1=$(sed -E 's/.*>1 px ([0-9.]+)%.*/\1/' <<<"$score")
  awk -v e="$epe" -v b="$bad1" 'BEGIN { exit !(e <= 0.01 && b == 0) }' || {
    echo "aarch64 and native disparity maps disagree: EPE $epe px, >1 px $bad1%" >&2
    exit 1
  }
fi
echo "aarch64: all checks passed"
