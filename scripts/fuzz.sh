#!/usr/bin/env bash
# Fuzz dafc-formats' readers: each target of fuzz/ for SECONDS (default 120), one after the
# other, starting from the committed seeds in fuzz/corpus/<target>/ (read only) and growing a
# working corpus in fuzz/corpus-work/<target>/. Crashes land in fuzz/artifacts/<target>/.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`). Only stable Rust is installed here:
# RUSTC_BOOTSTRAP=1 lets it accept the -Z sanitizer flags cargo-fuzz passes.
set -euo pipefail
secs="${1:-120}"
shift || true
cd "$(dirname "$0")/../fuzz"
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  mapfile -t targets < <(cargo fuzz list)
fi
export RUSTC_BOOTSTRAP=1
cargo fuzz build -O
status=0
for t in "${targets[@]}"; do
  mkdir -p "corpus-work/$t" "corpus/$t"
  log="corpus-work/$t.log"
  echo "== $t: ${secs}s"
  if cargo fuzz run -O "$t" "corpus-work/$t" "corpus/$t" -- \
      -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 >"$log" 2>&1; then
    grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb" "$log" | tr '\n' ' '
    echo "corpus: $(ls "corpus-work/$t" | wc -l) inputs, no crash"
  else
    status=1
    echo "CRASH or error in $t (see fuzz/$log and fuzz/artifacts/$t/):"
    grep -E "panicked|ERROR|SUMMARY|Test unit written" "$log" | head -5
  fi
done
exit $status
