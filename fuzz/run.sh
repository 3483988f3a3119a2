#!/usr/bin/env bash
# Runs every libFuzzer target of a -DVLN_FUZZ=ON build for a bounded time and fails if any of
# them finds a crash, a leak-free abort, a timeout (> 10 s on one input) or an out-of-memory.
#   bash fuzz/run.sh <fuzz-build-dir> [seconds per target, default 25] [targets at once, default 2]
# Each target starts from a fresh corpus: its seeds (fuzz/build manifest.txt: checked-in seeds,
# fixtures, fuzz/regressions/<name>/, and what vln_fuzz_make_seeds writes). What a target finds
# is left in <fuzz-build-dir>/fuzz/artifacts/ (crash-*, timeout-*, oom-*): copy such an input
# into fuzz/regressions/<name>/ once the parser is fixed, so CTest replays it from then on.
set -euo pipefail
build="${1:?usage: bash fuzz/run.sh <fuzz-build-dir> [seconds] [parallel]}"
seconds="${2:-25}"
parallel="${3:-2}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="$build/fuzz"
manifest="$work/manifest.txt"
[ -f "$manifest" ] || { echo "fuzz/run.sh: no $manifest (configure with -DVLN_FUZZ=ON)" >&2; exit 2; }
rm -rf "$work/corpus" "$work/artifacts" "$work/logs" "$work/generated_seeds"
mkdir -p "$work/corpus" "$work/artifacts" "$work/logs"
"$work/vln_fuzz_make_seeds" "$here/tests/fixtures/data/features_tiny.tsv" "$work/generated_seeds"

# Fresh corpus per target, seeded from files and directories (flattened; names kept unique).
while read -r name seeds; do
  corpus="$work/corpus/$name"
  mkdir -p "$corpus"
  for seed in $seeds; do
    if [ -d "$seed" ]; then
      find "$seed" -type f -print0 | while IFS= read -r -d '' f; do
        cp "$f" "$corpus/$(basename "$(dirname "$f")")_$(basename "$f")"
      done
    elif [ -f "$seed" ]; then
      cp "$seed" "$corpus/"
    fi
  done
done < "$manifest"

run_one() {
  local name="$1" work="$2" seconds="$3"
  local start=$SECONDS
  if ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS="suppressions=$here/fuzz/lsan.supp" \
    UBSAN_OPTIONS=print_stacktrace=1 \
    "$work/fuzz_$name" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$work/artifacts/$name-" "$work/corpus/$name" \
    > "$work/logs/$name.log" 2>&1; then
    echo "[fuzz] $name: ok, $(grep -ao 'stat::number_of_executed_units: *[0-9]*' \
      "$work/logs/$name.log" | grep -o '[0-9]*$') inputs in $((SECONDS - start)) s"
  else
    echo "[fuzz] $name: FAILED (log $work/logs/$name.log, input in $work/artifacts/)"
    tail -n 40 "$work/logs/$name.log"
    return 1
  fi
}
export -f run_one
export here
cut -d' ' -f1 "$manifest" | xargs -P "$parallel" -I{} bash -c 'run_one "$@"' _ {} "$work" "$seconds"
