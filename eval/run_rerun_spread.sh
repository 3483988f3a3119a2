#!/usr/bin/env bash
# How far a rerun of one recipe on another machine may land. One recipe (default
# recipes/seq2seq.json, teacher forcing, on the synthetic r2r preset), seeds 1-3, trained three times:
# with LibTorch's kernels for this CPU (the default dispatch) and with ATEN_CPU_CAPABILITY=default
# (the portable kernels, as a machine without AVX2 would run them), and a third time with
# OpenBLAS's generic kernels as well (OPENBLAS_CORETYPE=Prescott). Every run's selected
# checkpoint (best_val_unseen, by the recipe's validation and the stated rule of
# docs/recipes.md) and its last checkpoint are then decoded greedily on val_seen, val_unseen and
# test. The table pairs each emulated machine with this one seed by seed, and selected with last.
#
#   bash eval/run_rerun_spread.sh                       seq2seq.json on the r2r preset (~1 h)
#   VLN_SPREAD_RECIPE=seq2seq_quick VLN_SPREAD_PRESET=small bash eval/run_rerun_spread.sh
# (from the repository root, after scripts/setup.sh). Environment: VLN_BUILD_DIR (default
# build), VLN_STUDY_JOBS (parallel runs, default 2). Writes runs/spread_<recipe>/ (runs,
# results, table.md) and eval/artefacts/rerun_spread_<recipe>/ (each run's resolved recipe,
# run.json, log.jsonl and the sha256 of every results file).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source eval/pre_plateau_recipe.sh
bin="${VLN_BUILD_DIR:-build}/bin"
jobs="${VLN_STUDY_JOBS:-2}"
recipe="${VLN_SPREAD_RECIPE:-seq2seq}"
preset="${VLN_SPREAD_PRESET:-r2r}"
world="data/synthetic_$preset"
runs="runs/spread_$recipe"
artefacts="eval/artefacts/rerun_spread_$recipe"
splits=(val_seen val_unseen test)

[ -f "$world/R2R_train.json" ] || "$bin/vln_world" build --preset "$preset" --seed 1 --out "$world"
mkdir -p "$runs" "$artefacts"

# name|environment (space-separated VAR=VALUE; empty = this machine as it is)|seed
#   native:   LibTorch's kernels for this CPU, OpenBLAS's kernels for this CPU
#   portable: ATEN_CPU_CAPABILITY=default (LibTorch's kernels without AVX2)
#   generic:  the portable kernels and OpenBLAS's generic x86-64 (Prescott, SSE3) kernels, the
#             furthest from this machine that one binary can emulate
specs=()
for seed in 1 2 3; do
  specs+=("native_s$seed||$seed" "portable_s$seed|ATEN_CPU_CAPABILITY=default|$seed"
    "generic_s$seed|ATEN_CPU_CAPABILITY=default OPENBLAS_CORETYPE=Prescott|$seed")
done

train_and_decode() {
  IFS='|' read -r name environment seed <<<"$1"
  local out="$runs/$name"
  local env_cap=()
  read -r -a env_cap <<<"$environment"
  # A finished run's log closes with its selection record; an interrupted one is resumed.
  if ! grep -q '"type":"selection"' "$out/log.jsonl" 2>/dev/null; then
    local resume=()
    [ -f "$out/checkpoints/last.pt" ] && resume=(--resume)
    env "${env_cap[@]}" "$bin/vln_train" --recipe "$(recipe_file "$recipe")" --data "$world" \
      --out "$out" --set "train.seed=$seed" --no-progress "${resume[@]}" >> "$out.train.log" 2>&1
  fi
  mkdir -p "$out/decoded"
  for checkpoint in best last; do
    for split in "${splits[@]}"; do
      local file="$out/decoded/${checkpoint}_${split}.json"
      [ -f "$file" ] || env "${env_cap[@]}" "$bin/vln_eval" --run "$out" --checkpoint "$checkpoint" \
        --split "$split" --data "$world" --out "$file" > "$out/decoded/${checkpoint}_${split}.txt" 2>&1
    done
  done
  echo "done $name"
}
export -f train_and_decode
export bin world runs recipe
export splits_list="${splits[*]}"
printf '%s\n' "${specs[@]}" | xargs -P "$jobs" -I{} bash -c \
  'splits=($splits_list); train_and_decode "$@"' _ {}

# files CHECKPOINT NAME... : one row's results files (several seeds), {split} filled by vln_compare.
files() {
  local checkpoint=$1 name list=()
  shift
  for name in "$@"; do list+=("$runs/$name/decoded/${checkpoint}_{split}.json"); done
  local IFS=,
  echo "${list[*]}"
}
native=(native_s1 native_s2 native_s3)
portable=(portable_s1 portable_s2 portable_s3)
generic=(generic_s1 generic_s2 generic_s3)
"$bin/vln_compare" --data "$world" --splits val_seen,val_unseen,test --metrics ne,osr,sr,spl \
  --title "recipes/$recipe.json, seeds 1-3, on three kinds of kernels" --spread ci95 \
  --row "selected, this CPU's kernels=$(files best "${native[@]}")" \
  --row "selected, portable kernels (ATEN_CPU_CAPABILITY default)=$(files best "${portable[@]}")" \
  --paired "selected, this CPU's kernels:selected, portable kernels (ATEN_CPU_CAPABILITY default)" \
  --row "selected, generic kernels (portable + OPENBLAS_CORETYPE Prescott)=$(files best "${generic[@]}")" \
  --paired "selected, this CPU's kernels:selected, generic kernels (portable + OPENBLAS_CORETYPE Prescott)" \
  --row "last, this CPU's kernels=$(files last "${native[@]}")" \
  --row "last, portable kernels (ATEN_CPU_CAPABILITY default)=$(files last "${portable[@]}")" \
  --paired "last, this CPU's kernels:last, portable kernels (ATEN_CPU_CAPABILITY default)" \
  --paired "selected, this CPU's kernels:last, this CPU's kernels" \
  --out "$runs/table.md"

# Artefacts a reviewer can trace the table to (checkpoints stay out of git).
for spec in "${specs[@]}"; do
  name=${spec%%|*}
  mkdir -p "$artefacts/$name"
  cp "$runs/$name/recipe.json" "$runs/$name/run.json" "$runs/$name/log.jsonl" "$artefacts/$name/"
  (cd "$runs/$name/decoded" && sha256sum ./*.json) > "$artefacts/$name/results.sha256"
done
python3 eval/spread_details.py "$runs" > "$runs/details.md"
cp "$runs/table.md" "$runs/details.md" "$artefacts/"
echo "table: $runs/table.md (copied to $artefacts/)"
