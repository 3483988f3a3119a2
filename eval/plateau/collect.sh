#!/usr/bin/env bash
# Copies what the plateau tables trace to into eval/plateau/artefacts/<run>/, for every finished
# run under runs/plateau (one decoded on test: results_test.json, or a speaker's
# instructions_test.json): the resolved recipe, run.json, log.jsonl (gzip -9 -n, so the same
# log gives the same bytes; an artefact whose log did not change is left as it is), the vln_eval
# reports without their progress bars, and the SHA-256 of the results (or instructions) files.
# Checkpoints are not copied.
#   bash eval/plateau/collect.sh          (from the repository root)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
runs=runs/plateau
out=eval/plateau/artefacts
for run in "$runs"/*/; do
  name=$(basename "$run")
  [ -f "$run/results_test.json" ] || [ -f "$run/instructions_test.json" ] || continue
  mkdir -p "$out/$name"
  cp "$run/recipe.json" "$run/run.json" "$out/$name/"
  if ! { [ -f "$out/$name/log.jsonl.gz" ] && zcat "$out/$name/log.jsonl.gz" | cmp -s - "$run/log.jsonl"; }; then
    gzip -9 -n -c "$run/log.jsonl" > "$out/$name/log.jsonl.gz"
  fi
  for report in "$runs/$name".eval_*.txt; do
    [ -f "$report" ] || continue
    grep -Ev '^(decode|describe) \[' "$report" > "$out/$name/${report##*/$name.}" || true
  done
  (cd "$run" && shopt -s nullglob && sha256sum results_*.json instructions_*.json) \
    > "$out/$name/results.sha256"
done
echo "artefacts of $(ls "$out" | wc -l) runs in $out"
