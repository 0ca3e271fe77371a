#!/usr/bin/env python3
"""The op fixtures under Python onnxruntime with libdafc_ort.so registered.

Each case is compared with its output.npy at abs <= 1e-5 * max(1, max|ref|) (exact for
ConcatCostVolume) and, when the Rust tests have written them (target/conformance/contract_ref),
with the dafc_ops reference kernel's output. Then the error cases: a wrong input shape at run
time and a bad attribute at load must raise exceptions that name the op, input or attribute.

Usage: .venv/bin/python tests/python/test_ops_ort.py [--lib PATH] [--reference DIR]
Prints one line per test and a final "N passed, N failed"; exits 1 if anything failed.
"""
import argparse
import glob
import json
import os
import sys
import traceback

import numpy as np
import onnx
import onnxruntime as ort

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def tolerance(op, ref):
    if op == "ConcatCostVolume":
        return 0.0
    return 1e-5 * max(1.0, float(np.max(np.abs(ref))) if ref.size else 1.0)


def session(lib, model):
    so = ort.SessionOptions()
    so.register_custom_ops_library(lib)
    src = model if isinstance(model, str) else model.SerializeToString()
    return ort.InferenceSession(src, so, providers=["CPUExecutionProvider"])


def load_inputs(case_dir):
    m = onnx.load(os.path.join(case_dir, "model.onnx"))
    return m, {i.name: np.load(os.path.join(case_dir, f"input_{i.name}.npy")) for i in m.graph.input}


def compare(what, got, want, tol):
    if got.shape != want.shape:
        raise AssertionError(f"{what}: shape {got.shape}, expected {want.shape}")
    err = float(np.max(np.abs(got.astype(np.float64) - want.astype(np.float64)))) if got.size else 0.0
    if not err <= tol:
        raise AssertionError(f"{what}: max |diff| {err:.3e} > {tol:.3e}")
    return err


def op_case(lib, case_dir, contract_dir):
    name = os.path.basename(case_dir)
    meta = json.load(open(os.path.join(case_dir, "meta.json")))
    _, feeds = load_inputs(case_dir)
    (y,) = session(lib, os.path.join(case_dir, "model.onnx")).run(None, feeds)
    ref = np.load(os.path.join(case_dir, "output.npy"))
    tol = tolerance(meta["op"], ref)
    msg = f"{meta['op']:<24} max|Δ| vs output.npy {compare(name, y, ref, tol):.3e}"
    contract = os.path.join(contract_dir, f"{name}.npy")
    if os.path.exists(contract):
        msg += f", vs dafc_ops {compare(name + ' vs dafc_ops', y, np.load(contract), tol):.3e}"
    else:
        msg += " (no dafc_ops reference dumped: run cargo test first)"
    return msg


def expect_error(fn, words):
    try:
        fn()
    except Exception as e:  # onnxruntime raises its own exception classes
        text = str(e)
        missing = [w for w in words if w not in text]
        if missing:
            raise AssertionError(f"error does not mention {missing}: {text}")
        return text.strip().splitlines()[0][:200]
    raise AssertionError("no error was raised")


def run_time_shape_error(lib, ops_dir):
    case_dir = os.path.join(ops_dir, "sga_n1c2d5_13x21")
    m, feeds = load_inputs(case_dir)
    # Every dim symbolic: onnxruntime cannot refuse the input, only the op can.
    for v in list(m.graph.input) + list(m.graph.output):
        for k, d in enumerate(v.type.tensor_type.shape.dim):
            d.dim_param = f"{v.name}_{k}"
    s = session(lib, m)
    bad = dict(feeds)
    bad["G_up"] = np.zeros((1, 2, 5, 12, 21), np.float32)
    text = expect_error(lambda: s.run(None, bad), ["SemiGlobalAggregation", "G_up", "[1,2,5,12,21]"])
    (y,) = s.run(None, feeds)  # the session survives the error
    compare("after the error", y, np.load(os.path.join(case_dir, "output.npy")), 1e-5 * 10)
    return text


def static_shape_error(lib, ops_dir):
    # Declared shapes that do not fit the op: refused when the session is created.
    m, _ = load_inputs(os.path.join(ops_dir, "sga_n2c3d7_9x11_relu"))
    for v in m.graph.input:
        if v.name == "G_left":
            v.type.tensor_type.shape.dim[4].dim_value = 10
    return expect_error(lambda: session(lib, m), ["SemiGlobalAggregation_0", "G_left", "[2,3,5,9,10]"])


def bad_attribute(lib, ops_dir):
    out = []
    for case, attr, value in [("lga_r2_it1_n1d7_13x21", "iterations", 0), ("pac_4d_k5d2_n2_13x21", "kernel_size", 4)]:
        m, _ = load_inputs(os.path.join(ops_dir, case))
        for a in m.graph.node[0].attribute:
            if a.name == attr:
                a.i = value
        out.append(expect_error(lambda: session(lib, m), [m.graph.node[0].op_type, attr, f"= {value}"]))
    return " | ".join(out)


def library_serves_many_sessions(lib, ops_dir):
    case_dir = os.path.join(ops_dir, "ccv_mask0_n2c3_13x21_d8")
    _, feeds = load_inputs(case_dir)
    ref = np.load(os.path.join(case_dir, "output.npy"))
    for _ in range(3):
        (y,) = session(lib, os.path.join(case_dir, "model.onnx")).run(None, feeds)
        compare("repeat", y, ref, 0.0)
    return "3 more sessions share the library"


# Run in a fresh interpreter: one SGA session, then the number of the process's threads. ORT
# itself stays single-threaded (intra/inter-op 1), so what grows is dafc's kernel pool.
THREAD_PROBE = r"""
import os, sys, numpy as np, onnx, onnxruntime as ort
lib, case_dir, entry = sys.argv[1], sys.argv[2], sys.argv[3]
so = ort.SessionOptions()
so.intra_op_num_threads = 1
so.inter_op_num_threads = 1
so.add_session_config_entry("session.intra_op.allow_spinning", "0")
if entry != "-":
    so.add_session_config_entry("dafc.threads", entry)
try:
    so.register_custom_ops_library(lib)
except Exception as e:
    print("ERROR", str(e).replace(chr(10), " "))
    sys.exit(0)
m = onnx.load(os.path.join(case_dir, "model.onnx"))
feeds = {i.name: np.load(os.path.join(case_dir, f"input_{i.name}.npy")) for i in m.graph.input}
before = len(os.listdir("/proc/self/task"))
(y,) = ort.InferenceSession(os.path.join(case_dir, "model.onnx"), so, providers=["CPUExecutionProvider"]).run(None, feeds)
ok = np.array_equal(y, np.load(os.path.join(case_dir, "output.npy")))
print("THREADS", len(os.listdir("/proc/self/task")) - before, "EXACT", ok)
"""


def probe_threads(lib, case_dir, entry, env=None):
    import subprocess
    e = dict(os.environ)
    e.pop("DAFC_THREADS", None)
    e.update(env or {})
    out = subprocess.run([sys.executable, "-c", THREAD_PROBE, lib, case_dir, entry], env=e,
                         capture_output=True, text=True, timeout=120)
    if out.returncode != 0:
        raise AssertionError(f"probe failed: {out.stderr[-2000:]}")
    return out.stdout.strip().splitlines()[-1]


def kernel_threads_follow_the_session(lib, ops_dir):
    """`dafc.threads` (else DAFC_THREADS) sets the kernels' thread count: with 1 no thread is
    started, with 3 a pool of exactly 3; the output is the fixture's either way; a bad value is
    refused at registration, naming the entry."""
    case_dir = os.path.join(ops_dir, "sga_n2c3d7_9x11_relu")
    got = {k: probe_threads(lib, case_dir, k) for k in ["1", "3"]}
    got["env 3"] = probe_threads(lib, case_dir, "-", {"DAFC_THREADS": "3"})
    got["entry 1 over env 3"] = probe_threads(lib, case_dir, "1", {"DAFC_THREADS": "3"})
    want = {"1": 0, "3": 3, "env 3": 3, "entry 1 over env 3": 0}
    for k, n in want.items():
        if got[k] != f"THREADS {n} EXACT True":
            raise AssertionError(f"dafc.threads {k}: {got[k]!r}, expected {n} new threads, exact output")
    bad = probe_threads(lib, case_dir, "many")
    if not (bad.startswith("ERROR") and "dafc.threads" in bad and '"many"' in bad):
        raise AssertionError(f"a bad dafc.threads was not refused: {bad!r}")
    bad_env = probe_threads(lib, case_dir, "-", {"DAFC_THREADS": "two"})
    if not (bad_env.startswith("ERROR") and "DAFC_THREADS" in bad_env):
        raise AssertionError(f"a bad DAFC_THREADS was not refused: {bad_env!r}")
    # sessions of different counts side by side in one process (one pair of domains per count)
    _, feeds = load_inputs(case_dir)
    ref = np.load(os.path.join(case_dir, "output.npy"))
    sessions = []
    for t in ["1", "3", "2", "1"]:
        so = ort.SessionOptions()
        so.add_session_config_entry("dafc.threads", t)
        so.register_custom_ops_library(lib)
        sessions.append(ort.InferenceSession(os.path.join(case_dir, "model.onnx"), so,
                                             providers=["CPUExecutionProvider"]))
    for s in sessions + sessions[::-1]:
        (y,) = s.run(None, feeds)
        compare("mixed thread counts", y, ref, 0.0)
    return f"{got} | {bad[:120]}"


def python_pipeline(lib, dafc, reference):
    """scripts/dafc_stereo.py (its command line: Pillow reads the PNGs) on the Motorcycle pair
    with a dynamic GCNet export gives `dafc run --runtime ort --no-rewrite`'s disparity (the
    same onnxruntime ops on bit-identical inputs: any preprocessing difference shows), and its
    standardisation and padding agree with an independent float64 formula."""
    import subprocess
    import tempfile
    stereo = os.path.join(reference, "stereo")
    left, right = (os.path.join(stereo, f"motorcycle_{s}.png") for s in ("left", "right"))
    with tempfile.TemporaryDirectory() as tmp:
        model = os.path.join(tmp, "gcnet.onnx")
        ours, theirs = os.path.join(tmp, "py.npy"), os.path.join(tmp, "dafc.npy")
        env = dict(os.environ)
        for cmd in ([dafc, "export", "gcnet", "--dynamic", "-o", model],
                    [sys.executable, os.path.join(ROOT, "scripts", "dafc_stereo.py"), model, left, right,
                     "-o", ours, "--lib", lib],
                    [dafc, "run", model, "--left", left, "--right", right, "--runtime", "ort",
                     "--no-rewrite", "-o", theirs]):
            r = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if r.returncode != 0:
                raise AssertionError(f"{' '.join(cmd[:3])} failed: {r.stderr[-2000:]}")
        got, want = np.load(ours), np.load(theirs)
        if got.shape != (500, 741) or want.shape != got.shape:
            raise AssertionError(f"shapes {got.shape} and {want.shape}, expected (500, 741)")
        err = compare("dafc_stereo.py vs dafc run", got, want, 1e-5)
    # the preprocessing alone, against an independent float64 formula
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    import dafc_stereo
    img = dafc_stereo.read_rgb(left)
    x = dafc_stereo.prepare(img, 512, 768)
    f = img.astype(np.float64)
    z = (f - f.mean(axis=(0, 1))) / f.std(axis=(0, 1))
    if np.any(x[0, :, :12, :] != 0) or np.any(x[0, :, :, :27] != 0):
        raise AssertionError("the padding is not zero at the top and left")
    compare("standardisation", x[0, :, 12:, 27:].transpose(1, 2, 0), z, 1e-6)
    return f"500x741 via Pillow; max |dafc_stereo.py - dafc run| {err:.1e} px"


def optimized_model(lib, dafc, reference, variant="gcnet", op="WinogradConv3d",
                    bounds=(0.05, 0.02, 0.001)):
    """`dafc optimize` output (`op` in ai.dafstereo.runtime) under Python onnxruntime with the
    library, against the real PyTorch output of the variant's fixture, within the README
    section 6 bounds of that backbone (GCNet: max 0.05, p99.9 0.02, mean 0.001 px)."""
    import subprocess
    import tempfile
    fixture = os.path.join(reference, "fixtures", f"{variant}_none")
    with tempfile.TemporaryDirectory() as tmp:
        weights = os.path.join(tmp, f"{variant}.safetensors")
        plain, opt = os.path.join(tmp, f"{variant}.onnx"), os.path.join(tmp, f"{variant}.opt.onnx")
        left = np.load(os.path.join(fixture, "input_left.npy"))
        h, w = left.shape[2:]
        for cmd in ([sys.executable, os.path.join(reference, "regen_weights.py"), fixture,
                     "--safetensors", weights],
                    [dafc, "export", variant, "--weights", weights, "--height", str(h),
                     "--width", str(w), "-o", plain],
                    [dafc, "optimize", plain, "-o", opt]):
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                raise AssertionError(f"{' '.join(cmd[:3])} failed: {r.stderr}")
        n = sum(1 for node in onnx.load(opt).graph.node
                if node.domain == "ai.dafstereo.runtime" and node.op_type == op)
        if n == 0:
            raise AssertionError(f"dafc optimize wrote no {op} node")
        feeds = {"left": left, "right": np.load(os.path.join(fixture, "input_right.npy"))}
        (got,) = session(lib, opt).run(None, feeds)
        want = np.load(os.path.join(fixture, "output.npy"))
        if got.shape != want.shape:
            raise AssertionError(f"shape {got.shape}, expected {want.shape}")
        d = np.abs(got.astype(np.float64) - want.astype(np.float64)).ravel()
        st = (float(d.max()), float(np.percentile(d, 99.9)), float(d.mean()))
        if not all(v <= b for v, b in zip(st, bounds)):
            raise AssertionError(f"max/p99.9/mean {st} px exceed {bounds}")
        return f"{n} {op} nodes; vs PyTorch max {st[0]:.2e} p99.9 {st[1]:.2e} mean {st[2]:.2e} px"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lib", default=os.path.join(ROOT, "target", "release", "libdafc_ort.so"))
    ap.add_argument("--reference", default=os.environ.get("DAFC_REFERENCE", os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "shared", "reference")))
    ap.add_argument("--dafc", default=os.path.join(ROOT, "target", "release", "dafc"))
    ap.add_argument("--contract", default=os.path.join(ROOT, "target", "conformance", "contract_ref"))
    args = ap.parse_args()
    ops_dir = os.path.join(args.reference, "ops")
    if not os.path.exists(args.lib):
        print(f"FAIL library: {args.lib} does not exist (cargo build --release)")
        print("0 passed, 1 failed")
        return 1
    print(f"onnxruntime {ort.__version__}, library {args.lib}")
    tests = [(f"op {os.path.basename(d)}", lambda d=d: op_case(args.lib, d, args.contract))
             for d in sorted(glob.glob(os.path.join(ops_dir, "*"))) if os.path.exists(os.path.join(d, "model.onnx"))]
    if not tests:
        print(f"FAIL fixtures: no op cases under {ops_dir}")
        print("0 passed, 1 failed")
        return 1
    tests += [
        ("error run-time shape", lambda: run_time_shape_error(args.lib, ops_dir)),
        ("error static shape at load", lambda: static_shape_error(args.lib, ops_dir)),
        ("error bad attribute", lambda: bad_attribute(args.lib, ops_dir)),
        ("library many sessions", lambda: library_serves_many_sessions(args.lib, ops_dir)),
        ("library kernel threads", lambda: kernel_threads_follow_the_session(args.lib, ops_dir)),
        ("python pipeline", lambda: python_pipeline(args.lib, args.dafc, args.reference)),
        ("dafc optimize model", lambda: optimized_model(args.lib, args.dafc, args.reference)),
        # GANet-deep's concatenations read in place by the convolution after them
        ("dafc optimize ganet", lambda: optimized_model(args.lib, args.dafc, args.reference, "ganet",
                                                        "ConcatWinogradConv3d", (0.01, 0.01, 0.001))),
    ]
    passed = failed = 0
    for name, fn in tests:
        try:
            print(f"PASS {name}: {fn()}")
            passed += 1
        except Exception as e:
            print(f"FAIL {name}: {e}")
            traceback.print_exc(limit=2)
            failed += 1
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
