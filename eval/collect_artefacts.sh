#!/usr/bin/env bash
# Copies what a report's numbers trace to from a study's run directories into eval/artefacts/:
# per run the resolved recipe, run.json, log.jsonl (xz-compressed) and the SHA-256 of its
# results files; the study's tables as written; the world's split hashes. Checkpoints are
# not copied.
#   bash eval/collect_artefacts.sh RUNS_DIR ARTEFACT_DIR WORLD_DIR
set -euo pipefail
runs=$1 out=$2 world=$3
mkdir -p "$out"
for run in "$runs"/*/; do
  name=$(basename "$run")
  [ -f "$run/run.json" ] || continue
  mkdir -p "$out/$name"
  cp "$run/recipe.json" "$run/run.json" "$out/$name/"
  xz -9 -c "$run/log.jsonl" > "$out/$name/log.jsonl.xz"
  # A speaker has no results files: its instructions are hashed instead.
  (cd "$run" && shopt -s nullglob && files=(results_*.json instructions_*.json) &&
    { [ ${#files[@]} -eq 0 ] || sha256sum "${files[@]}"; }) > "$out/$name/results.sha256"
done
for f in table.md diagnostics.md paired.md results_sha256.txt; do
  [ -f "$runs/$f" ] && cp "$runs/$f" "$out/"
done
sha256sum "$world"/R2R_*.json "$world"/features/*.tsv > "$out/world.sha256"
