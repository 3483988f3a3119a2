#!/usr/bin/env bash
# CI's fuzz step (setup.sh --test): every libFuzzer target of a -DVLN_FUZZ=ON build replays its
# seeds and every input that once failed (fuzz/regressions/<name>/), then runs a fixed number of
# mutations from a fixed seed. Nothing depends on the clock, so every run of a commit tries the
# same inputs and gives the same verdict; open-ended fuzzing is fuzz/explore.sh.
#   bash fuzz/run.sh <fuzz-build-dir> [targets at once, default 2]
# Environment: VLN_FUZZ_RUNS scales every target's mutation count (default 1.0).
set -euo pipefail
build="${1:?usage: bash fuzz/run.sh <fuzz-build-dir> [parallel]}"
parallel="${2:-2}"
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
fuzz_setup "$build"

# Mutations per target: about 10 s each on this project's 2-core machine (the targets differ in
# cost per input by two orders of magnitude).
runs_of() {
  local n
  case "$1" in
    features_tsv) n=800 ;;  # each input writes and maps a feature cache
    checkpoint) n=4000 ;;
    torch_pickle) n=8000 ;;
    connectivity) n=25000 ;;
    recipe | feature_cache) n=30000 ;;
    r2r) n=80000 ;;
    *) n=100000 ;;
  esac
  awk -v n="$n" -v s="${VLN_FUZZ_RUNS:-1}" 'BEGIN { printf "%d", n * s }'
}

run_one() {
  local name="$1" start=$SECONDS
  if fuzz_target "$name" -seed=1 -use_cmp=0 -reload=0 -runs="$(runs_of "$name")"; then
    echo "[fuzz] $name: ok, $(fuzz_executed "$name") inputs (seed 1) in $((SECONDS - start)) s"
  else
    fuzz_report_failure "$name"
    return 1
  fi
}
export -f run_one runs_of fuzz_target fuzz_report_failure fuzz_executed
export fuzz_work fuzz_here
fuzz_targets | xargs -P "$parallel" -I{} bash -c 'run_one "$@"' _ {}
