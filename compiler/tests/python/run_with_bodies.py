#!/usr/bin/env python3
"""Run a model under STOCK onnxruntime (no dafc kernels registered), so that every ai.dafstereo
node executes through its model-local function body.

usage: run_with_bodies.py [--kernels LIB.so] MODEL.onnx OUT.npy NAME=INPUT.npy [NAME=INPUT.npy ...]

With --kernels, dafc's kernel library is registered instead (the bodies are then overridden):
the comparison run for a whole exported network.

First `onnx.checker.check_model(model, full_check=True)` (which includes strict shape
inference through the function bodies), then one session run; the first output is saved to
OUT.npy. The exit status is non-zero on any failure, with the reason on stderr.
"""
import sys

import numpy as np
import onnx
import onnxruntime as ort


def main(argv):
    kernels = None
    if argv[:1] == ["--kernels"]:
        kernels, argv = argv[1], argv[2:]
    if len(argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    model_path, out_path = argv[0], argv[1]
    feeds = {}
    for arg in argv[2:]:
        name, _, path = arg.partition("=")
        feeds[name] = np.load(path)
    model = onnx.load(model_path)
    onnx.checker.check_model(model, full_check=True)
    # Without --kernels nothing is registered: the function bodies are the only implementation.
    opts = ort.SessionOptions()
    if kernels:
        opts.register_custom_ops_library(kernels)
    opts.log_severity_level = 3
    sess = ort.InferenceSession(model_path, opts, providers=["CPUExecutionProvider"])
    out = sess.run(None, feeds)[0]
    np.save(out_path, np.ascontiguousarray(out, dtype=np.float32))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
