#!/usr/bin/env python3
"""Benchmark the DAF zoo: every variant exported at its benchmark size, timed by `dafc bench`
on tract and on onnxruntime (with dafc's kernels), one process per (variant, runtime) so each
peak RSS is that model's own. Writes a markdown table and a CSV:

    median seconds per pair, ratio to the plain backbone on the same runtime,
    ratio onnxruntime / tract, ratio to the PyTorch CPU baseline of issue 4.

    scripts/bench_zoo.py [--variants gcnet,gcnet-sga] [--runtimes tract,ort] [--iters 3]
                         [--threads 2] [--size HxW] [--profile] [--direct] [--out target/bench]

dafc's load-time rewrites are on (its default: 3x3x3 convolutions on the Winograd kernel,
transposed convolutions on the polyphase kernel); --direct also times every model with
`--no-rewrite` (the runtime's own convolutions) in the same run and adds the column
"rewrite speed-up" (seconds without / seconds with).

Needs a release build (`cargo build --release`) and, for onnxruntime, the venv of
scripts/setup.sh (ORT_DYLIB_PATH is taken from .venv/ort_dylib_path when unset). Standard
library only. Weights are dafc's synthetic ones: speed does not depend on their values.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DAFC = ROOT / "target" / "release" / "dafc"

BACKBONES = ["dispnetc", "gcnet", "psmnet", "ganet"]
FILTERS = ["", "-sabf", "-dfn", "-pac", "-sga"]
VARIANTS = [b + f for b in BACKBONES for f in FILTERS if not (b == "ganet" and f == "-sga")]

# The benchmark size: 256x512, GANet 288x528 (its size rule: multiples of 48).
SIZE = {b: (256, 512) for b in BACKBONES}
SIZE["ganet"] = (288, 528)

# The reference under PyTorch 2.15 on CPU (2 cores, 2 threads), seconds per pair at the sizes
# above, as issue 4 gives them (about +-30% noise). Not measured here: PyTorch is not installed.
PYTORCH_S = {
    "dispnetc": 0.46, "dispnetc-sabf": 0.55, "dispnetc-dfn": 0.53, "dispnetc-pac": 0.63,
    "dispnetc-sga": 6.05,
    "gcnet": 2.2, "gcnet-sabf": 5.6, "gcnet-dfn": 3.9, "gcnet-pac": 5.4, "gcnet-sga": 8.7,
    "psmnet": 6.1, "psmnet-sabf": 9.8, "psmnet-dfn": 8.6, "psmnet-pac": 9.6, "psmnet-sga": 12.8,
    "ganet": 47.0, "ganet-sabf": 58.0, "ganet-dfn": 53.0, "ganet-pac": 65.0,
}


def backbone_of(v):
    return v.split("-")[0]


def export(variant, h, w, out_dir):
    path = out_dir / f"{variant}_{h}x{w}.onnx"
    if not path.exists():
        cmd = [str(DAFC), "export", variant, "--height", str(h), "--width", str(w),
               "-o", str(path)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return path


def bench(model, runtime, threads, iters, profile, out_dir, direct=False):
    js = out_dir / f"{model.stem}.{runtime}{'.direct' if direct else ''}.json"
    cmd = [str(DAFC), "bench", str(model), "--runtime", runtime, "--threads", str(threads),
           "--iters", str(iters), "--json", str(js)]
    if profile:
        cmd.append("--profile")
    if direct:
        cmd.append("--no-rewrite")
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.stderr.write(r.stdout + r.stderr)
        raise SystemExit(f"dafc bench failed on {model} ({runtime})")
    sys.stdout.write(r.stdout)
    sys.stdout.flush()
    return json.loads(js.read_text())


def ratio(a, b):
    return a / b if a is not None and b else None


def fmt(x, digits=2):
    return "" if x is None else f"{x:.{digits}f}"


def top_ops(result, k=3):
    ops = result.get("profile") or []
    total = sum(o["seconds"] for o in ops) or 1.0
    return ", ".join(f"{o['op_type']} {100 * o['seconds'] / total:.0f}%" for o in ops[:k])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--runtimes", default="tract,ort")
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--size", help="HxW for every variant instead of the benchmark sizes")
    ap.add_argument("--profile", action="store_true", help="time by op type as well")
    ap.add_argument("--direct", action="store_true",
                    help="also time the runtime's own convolutions (--no-rewrite)")
    ap.add_argument("--out", default=str(ROOT / "target" / "bench"))
    a = ap.parse_args()

    if not DAFC.exists():
        raise SystemExit(f"{DAFC} is missing: run `cargo build --release` first")
    venv_ort = ROOT / ".venv" / "ort_dylib_path"
    if "ORT_DYLIB_PATH" not in os.environ and venv_ort.exists():
        os.environ["ORT_DYLIB_PATH"] = venv_ort.read_text().strip()
    variants = [v for v in a.variants.split(",") if v]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"unknown variant(s) {unknown}; known: {VARIANTS}")
    runtimes = [r for r in a.runtimes.split(",") if r]
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)

    results = {}
    t0 = time.time()
    for v in variants:
        h, w = SIZE[backbone_of(v)]
        if a.size:
            h, w = (int(x) for x in a.size.lower().split("x"))
        model = export(v, h, w, out_dir)
        for rt in runtimes:
            results[(v, rt)] = bench(model, rt, a.threads, a.iters, a.profile, out_dir)
            results[(v, rt)]["size"] = f"{h}x{w}"
            if a.direct:
                results[(v, rt, "direct")] = bench(model, rt, a.threads, a.iters, False, out_dir,
                                                   direct=True)

    rows = []
    for v in variants:
        for rt in runtimes:
            r = results[(v, rt)]
            d = results.get((v, rt, "direct"))
            base = results.get((backbone_of(v), rt))
            other = results.get((v, "ort")) if rt == "tract" else None
            pt = PYTORCH_S.get(v) if not a.size else None
            rows.append({
                "variant": v,
                "runtime": rt,
                "size": r["size"],
                "median_s": r["median_seconds"],
                "p90_s": r["p90_seconds"],
                "peak_rss_mib": r["peak_rss_mib"],
                "vs_plain_backbone": ratio(r["median_seconds"], base and base["median_seconds"]),
                "ort_over_tract": ratio(other and other["median_seconds"], r["median_seconds"])
                if other else None,
                "pytorch_s": pt,
                "vs_pytorch": ratio(r["median_seconds"], pt),
                "rewritten": (r.get("winograd_convs") or 0) + (r.get("conv_transposes") or 0),
                "direct_s": d["median_seconds"] if d else None,
                "rewrite_speedup": ratio(d and d["median_seconds"], r["median_seconds"])
                if d else None,
                "top_ops": top_ops(r),
            })

    with open(out_dir / "zoo.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        wr.writeheader()
        wr.writerows(rows)
    lines = [
        f"dafc zoo benchmark, {a.threads} thread(s), median of {a.iters} run(s) after a warm-up, "
        f"{time.strftime('%Y-%m-%d %H:%M')}, {time.time() - t0:.0f} s in all.",
        "",
        "| variant | runtime | size | median s | p90 s | peak RSS MiB | × plain backbone | "
        "ort/tract | PyTorch s | × PyTorch | rewritten nodes | no-rewrite s | rewrite speed-up | "
        "top ops |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['variant']} | {r['runtime']} | {r['size']} | {fmt(r['median_s'], 3)} | "
            f"{fmt(r['p90_s'], 3)} | {fmt(r['peak_rss_mib'], 0)} | {fmt(r['vs_plain_backbone'])} | "
            f"{fmt(r['ort_over_tract'])} | {fmt(r['pytorch_s'])} | {fmt(r['vs_pytorch'])} | "
            f"{r['rewritten']} | "
            f"{fmt(r['direct_s'], 3)} | {fmt(r['rewrite_speedup'])} | {r['top_ops']} |")
    (out_dir / "zoo.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"\nwrote {out_dir / 'zoo.md'} and {out_dir / 'zoo.csv'}")


if __name__ == "__main__":
    main()
