#!/usr/bin/env bash
# Idempotent set-up of the Python side of the test suite: a local venv with the pinned
# onnxruntime (its libonnxruntime.so serves the `ort` crate through load-dynamic, and its Python
# API loads libdafc_ort.so), onnx (checker, schemas), numpy (regen_weights.py) and Pillow (the
# PNG reading of scripts/dafc_stereo.py, tested there).
# Writes the path of libonnxruntime.so to .venv/ort_dylib_path.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
want="onnxruntime==1.31.1 onnx==1.23.2 numpy==2.4.6 pillow==13.0.0"
stamp=.venv/.dafc-requirements
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/python -m pip install --disable-pip-version-check -q $want
  echo "$want" > "$stamp"
fi
.venv/bin/python - <<'PYEOF' > .venv/ort_dylib_path
import glob, os, onnxruntime
libs = sorted(glob.glob(os.path.join(os.path.dirname(onnxruntime.__file__), "capi", "libonnxruntime.so*")))
if not libs:
    raise SystemExit("onnxruntime wheel has no libonnxruntime.so")
print(os.path.abspath(libs[0]))
PYEOF
echo "setup: venv ready, libonnxruntime at $(cat .venv/ort_dylib_path)" >&2
