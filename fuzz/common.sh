# What fuzz/run.sh (CI's deterministic fuzz step) and fuzz/explore.sh (developers' open-ended
# fuzzing) share: the fresh corpus per target and running one libFuzzer target. Sourced.
#   fuzz_setup <fuzz-build-dir>    sets $fuzz_work, $fuzz_manifest; builds the corpora
#   fuzz_target <name> <libFuzzer flags...>   runs it; 0 = nothing found
fuzz_here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

fuzz_setup() {
  fuzz_work="$1/fuzz"
  fuzz_manifest="$fuzz_work/manifest.txt"
  if [ ! -f "$fuzz_manifest" ]; then
    echo "fuzz: no $fuzz_manifest (configure with -DVLN_FUZZ=ON)" >&2
    exit 2
  fi
  rm -rf "$fuzz_work/corpus" "$fuzz_work/artifacts" "$fuzz_work/logs" "$fuzz_work/generated_seeds"
  mkdir -p "$fuzz_work/corpus" "$fuzz_work/artifacts" "$fuzz_work/logs"
  "$fuzz_work/vln_fuzz_make_seeds" "$fuzz_here/tests/fixtures/data/features_tiny.tsv" \
    "$fuzz_work/generated_seeds"
  # Each target's corpus: its seeds and regression inputs, flattened (names kept unique).
  local name seeds seed corpus
  while read -r name seeds; do
    corpus="$fuzz_work/corpus/$name"
    mkdir -p "$corpus"
    for seed in $seeds; do
      if [ -d "$seed" ]; then
        find "$seed" -type f -print0 | sort -z | while IFS= read -r -d '' f; do
          cp "$f" "$corpus/$(basename "$(dirname "$f")")_$(basename "$f")"
        done
      elif [ -f "$seed" ]; then
        cp "$seed" "$corpus/"
      fi
    done
  done < "$fuzz_manifest"
}

fuzz_targets() { cut -d' ' -f1 "$fuzz_manifest"; }

# Leaks, crashes, UB, a timeout (60 s on one input) or more than 2 GiB fail the target; LeakSanitizer
# ignores only what LibTorch's own code allocates (fuzz/lsan.supp). Address-space randomisation
# is off and the scratch file's path fixed: coverage then does not depend on where the heap lands
# (a pointer's hash picks a bucket) or on the process id, and a fixed seed repeats its inputs.
fuzz_target() {
  local name="$1"
  shift
  local scratch="$fuzz_work/scratch/$name"
  rm -rf "$scratch"
  mkdir -p "$scratch"
  VLN_FUZZ_SCRATCH="$scratch" ASAN_OPTIONS=detect_leaks=1 \
    LSAN_OPTIONS="suppressions=$fuzz_here/fuzz/lsan.supp" UBSAN_OPTIONS=print_stacktrace=1 \
    setarch "$(uname -m)" -R \
    "$fuzz_work/fuzz_$name" -timeout=60 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$fuzz_work/artifacts/$name-" "$@" "$fuzz_work/corpus/$name" \
    > "$fuzz_work/logs/$name.log" 2>&1
}

fuzz_report_failure() {
  local name="$1"
  echo "[fuzz] $name: FAILED (log $fuzz_work/logs/$name.log, input in $fuzz_work/artifacts/)"
  tail -n 40 "$fuzz_work/logs/$name.log"
  echo "[fuzz] once fixed, copy the input into fuzz/regressions/$name/ so that CI replays it"
}

fuzz_executed() {
  grep -ao 'stat::number_of_executed_units: *[0-9]*' "$fuzz_work/logs/$1.log" | grep -o '[0-9]*$'
}
