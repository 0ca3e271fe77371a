#!/usr/bin/env bash
# Fuzz dafc's readers: each target of fuzz/ for SECONDS (default 120), one after the other,
# starting from the committed seeds in fuzz/corpus/<target>/ (read only) and growing a working
# corpus in fuzz/corpus-work/<target>/ (log: fuzz/corpus-work/<target>.log). Crashes land in
# fuzz/artifacts/<target>/. Exits non-zero if any target crashed.
#
#   scripts/fuzz.sh [--smoke] [SECONDS] [TARGET...]
#
# --smoke (CI): a quick `--dev` build (unoptimised, debug assertions on; fuzz/Cargo.toml's
# [profile.dev], about a third of the release build's time), and the working corpora and logs
# go to a temporary directory that is deleted afterwards, so the run starts from the committed
# seeds only and writes nothing into the repository except a crash's input in fuzz/artifacts/.
#
# Needs cargo-fuzz (`cargo install cargo-fuzz --version 0.13.2 --locked`). Only stable Rust is
# installed here: RUSTC_BOOTSTRAP=1 lets it accept the -Z sanitizer flags cargo-fuzz passes.
set -euo pipefail
smoke=0
mode=(-O)
if [ "${1:-}" = "--smoke" ]; then
  smoke=1
  mode=(--dev)
  shift
fi
secs="${1:-120}"
shift || true
cd "$(dirname "$0")/../fuzz"
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo fuzz list)  # all seven, onnx_model included
fi
export RUSTC_BOOTSTRAP=1
if [ $smoke -eq 1 ]; then
  # A one-off build: no incremental cache (170 MB on disk).
  export CARGO_INCREMENTAL=0
  work="$(mktemp -d "${TMPDIR:-/tmp}/dafc-fuzz.XXXXXX")"
  trap 'rm -rf "$work"' EXIT
else
  work=corpus-work
fi
# onnx_model needs the fuzz crate's `onnx` feature (dafc and tract); the format targets alone
# build without it, in a fraction of the time.
features=()
for t in "${targets[@]}"; do
  if [ "$t" = onnx_model ]; then
    features=(--features onnx)
  fi
done
cargo fuzz build "${mode[@]}" "${features[@]}"
status=0
for t in "${targets[@]}"; do
  if [ ! -d "corpus/$t" ]; then
    echo "no committed seeds in fuzz/corpus/$t" >&2
    status=1
    continue
  fi
  mkdir -p "$work/$t"
  log="$work/$t.log"
  echo "== $t: ${secs}s"
  if cargo fuzz run "${mode[@]}" "${features[@]}" "$t" "$work/$t" "corpus/$t" -- \
      -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 >"$log" 2>&1; then
    runs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")"
    rss="$(sed -n 's/^stat::peak_rss_mb: *//p' "$log")"
    took="$(sed -n 's/^Done [0-9]* runs in \([0-9]*\) second.*/\1/p' "$log")"
    echo "$t: ${runs:-?} executions in ${took:-?} s ($(( ${runs:-0} / (${took:-0} > 0 ? ${took:-1} : 1) )) exec/s)," \
      "corpus $(find "$work/$t" -type f | wc -l) inputs, peak RSS ${rss:-?} MB, no crash"
  else
    status=1
    echo "CRASH or error in $t (log: $( [ $smoke -eq 1 ] && echo below || echo "fuzz/$log"), input: fuzz/artifacts/$t/):"
    grep -E "panicked|ERROR|SUMMARY|Test unit written|error" "$log" | head -20 || tail -20 "$log"
  fi
done
exit $status
