#!/usr/bin/env bash
# Open-ended fuzzing for developers (not CI): each target of a -DVLN_FUZZ=ON build mutates its
# seeds for a time from a random seed (printed, so a finding can be reproduced). A finding is
# left in <fuzz-build-dir>/fuzz/artifacts/; once the parser is fixed, copy it into
# fuzz/regressions/<name>/, where CTest and CI's fuzz step (fuzz/run.sh) replay it from then on.
#   bash fuzz/explore.sh <fuzz-build-dir> [seconds per target, default 300] [target...]
set -euo pipefail
build="${1:?usage: bash fuzz/explore.sh <fuzz-build-dir> [seconds] [target...]}"
seconds="${2:-300}"
shift $(( $# >= 2 ? 2 : 1 ))
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
fuzz_setup "$build"
targets=("$@")
[ ${#targets[@]} -gt 0 ] || mapfile -t targets < <(fuzz_targets)
status=0
for name in "${targets[@]}"; do
  seed=$(od -An -N4 -tu4 /dev/urandom | tr -d ' ')
  if fuzz_target "$name" -seed="$seed" -max_total_time="$seconds"; then
    echo "[explore] $name: nothing found in $(fuzz_executed "$name") inputs (seed $seed)"
  else
    fuzz_report_failure "$name"
    status=1
  fi
done
exit $status
