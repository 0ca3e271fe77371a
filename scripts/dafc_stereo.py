#!/usr/bin/env python3
"""A dafc stereo model from Python onnxruntime with libdafc_ort.so, preprocessed exactly as
`dafc run` does it (the reference test loader's rule, `spec/ops.md` section 9.6): each image
standardised per channel over the whole image (population std, in float64, then float32),
zero-padded at the top and the left to the model's size (a dynamic model: the next size its
size rule allows, read from the model's metadata), the disparity cropped back to the image.
The usual mistake, ImageNet mean/std instead, gives a plausible-looking but wrong map.

    python scripts/dafc_stereo.py model.onnx left.png right.png -o disp.npy \\
        [--lib target/release/libdafc_ort.so] [--threads N]

As a module (numpy arrays [H,W,3], values 0..255):

    s = dafc_stereo.session("model.onnx", "target/release/libdafc_ort.so")
    disp = dafc_stereo.disparity(s, left, right)      # [H,W] float32

For dafc's convolution kernels too, give it the output of `dafc optimize model.onnx -o
model.opt.onnx`. Reading PNG files needs Pillow (the module itself only numpy and onnxruntime).
"""
import argparse
import sys

import numpy as np
import onnxruntime as ort


def session(model, lib, threads=None):
    """An onnxruntime session with dafc's ops registered; `threads` caps onnxruntime's and
    dafc's kernels (default: all cores). Spinning is off, as dafc's own sessions do: idle
    onnxruntime workers would spin on the cores dafc's kernels run on."""
    so = ort.SessionOptions()
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if threads:
        so.intra_op_num_threads = threads
        so.add_session_config_entry("dafc.threads", str(threads))  # before registering
    so.register_custom_ops_library(lib)
    return ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])


def input_size(s, ih, iw):
    """The size the model takes an ih x iw pair at: its own (the images must fit), or for a
    dynamic model the next multiple of its `dafc.size_multiple`, at least `dafc.min_size`."""
    dims = s.get_inputs()[0].shape
    if isinstance(dims[2], int) and isinstance(dims[3], int):
        h, w = dims[2], dims[3]
        if ih > h or iw > w:
            raise ValueError(f"the images are {ih}x{iw} but the model takes {h}x{w}: export it "
                             "at a larger size or with --dynamic")
        return h, w
    meta = s.get_modelmeta().custom_metadata_map
    m = max(1, int(meta.get("dafc.size_multiple", 1)))
    lo = int(meta.get("dafc.min_size", 1))
    up = lambda v: -(-max(v, lo) // m) * m
    return up(ih), up(iw)


def prepare(img, h, w):
    """[H,W,3] image → [1,3,h,w] float32 input, bit for bit as `dafc run` makes it: the sums in
    image order (cumsum is a sequential sum), (v − mean)/std in float64, rounded once."""
    ih, iw = img.shape[:2]
    out = np.zeros((1, 3, h, w), np.float32)
    for c in range(3):
        v = np.ascontiguousarray(img[:, :, c], dtype=np.float64).ravel()
        n = float(v.size)
        mean = np.cumsum(v)[-1] / n
        var = np.cumsum((v - mean) * (v - mean))[-1] / n
        std = max(float(np.sqrt(var)), 1e-12)
        out[0, c, h - ih:, w - iw:] = ((v - mean) / std).reshape(ih, iw).astype(np.float32)
    return out


def disparity(s, left, right):
    """The left image's disparity [H,W] (float32) for a pair of [H,W,3] arrays."""
    if left.shape != right.shape or left.ndim != 3 or left.shape[2] != 3:
        raise ValueError(f"a stereo pair is two [H,W,3] images, got {left.shape} and {right.shape}")
    ih, iw = left.shape[:2]
    h, w = input_size(s, ih, iw)
    names = [i.name for i in s.get_inputs()]
    (d,) = s.run(None, {names[0]: prepare(left, h, w), names[1]: prepare(right, h, w)})
    d = d.reshape(h, w)
    return np.ascontiguousarray(d[h - ih:, w - iw:])


def read_rgb(path):
    from PIL import Image  # only the command line reads files

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("model")
    ap.add_argument("left")
    ap.add_argument("right")
    ap.add_argument("-o", "--output", required=True, help="disparity as float32 [H,W] .npy")
    ap.add_argument("--lib", default="target/release/libdafc_ort.so")
    ap.add_argument("--threads", type=int)
    a = ap.parse_args(argv)
    s = session(a.model, a.lib, a.threads)
    d = disparity(s, read_rgb(a.left), read_rgb(a.right))
    np.save(a.output, d)
    print(f"wrote {a.output}: {d.shape[0]}x{d.shape[1]}, mean {float(np.nanmean(d)):.2f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
