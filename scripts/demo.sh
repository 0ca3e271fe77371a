#!/usr/bin/env bash
# The main job, end to end on tract (pure Rust, nothing to install): build dafc, export GCNet from
# a real PyTorch training checkpoint (zip format, `module.` prefixed keys, as the reference
# trainer writes it), and run it on the Middlebury Motorcycle pair. Writes out/disparity.pfm and
# out/disparity.png.
#
# The checkpoint holds the reference fixtures' synthetic weights (no trained DAFStereoNets
# weights are published), so the disparity map shows the pipeline, not accuracy.
set -euo pipefail
cd "$(dirname "$0")/.."
REF=${DAFC_REFERENCE:-../shared/reference}
mkdir -p out
cargo build --release -p dafc
DAFC=target/release/dafc
$DAFC export gcnet --weights "$REF/checkpoints/gcnet_none.tar" --dynamic -o out/gcnet.onnx
$DAFC inspect out/gcnet.onnx | head -n 12
$DAFC run out/gcnet.onnx --left "$REF/stereo/motorcycle_left.png" --right "$REF/stereo/motorcycle_right.png" \
  --runtime tract -o out/disparity.pfm --color out/disparity.png
