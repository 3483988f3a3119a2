#!/usr/bin/env bash
# Causal Understanding Module v2 (issue 14): each Seq2Seq attachment on the synthetic r2r
# preset, with and without the module, on the same seeds (paired):
#   seq2seq                    no projection, module off    (control of input_feature and
#                                                            attended_context)
#   seq2seq_causal             causal.attach input_feature  (f_t -> f_{t+1}, fixed target)
#   seq2seq_attended_causal    causal.attach attended_context (h~_t -> f_{t+1})
#   seq2seq_projection         g_t = LayerNorm(ReLU(W f_t)), module off (architecture control)
#   seq2seq_projection_causal  causal.attach visual_projection (g_t -> g_{t+1}, detached)
# Each run (runs/cum_attachments/<recipe>_s<seed>) is trained (two at a time, one LibTorch
# thread each), its selected checkpoint (val_unseen) decoded on val_seen, val_unseen and test
# with vln_eval --run; then runs/cum_attachments/ gets table.md (vln_compare: mean and 95 %
# interval over seeds, paired differences), diagnostics.md (eval/cum_diagnostics.py: R^2,
# R^2 against the copy baseline, gradient ratio, per run), paired.md (eval/paired_episodes.py:
# per-episode paired SR/NE differences, per seed) and results_sha256.txt.
#
#   bash eval/run_cum_attachments.sh     (from the repository root, after scripts/setup.sh)
# Environment: VLN_BUILD_DIR (default build), VLN_STUDY_JOBS (parallel runs, default 2),
# VLN_STUDY_SEEDS (default "1 2 3"). Runs that already have results_test.json are reused.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source eval/pre_plateau_recipe.sh
bin="${VLN_BUILD_DIR:-build}/bin"
jobs="${VLN_STUDY_JOBS:-2}"
seeds="${VLN_STUDY_SEEDS:-1 2 3}"
world=data/synthetic_r2r
runs=runs/cum_attachments
export OPENBLAS_NUM_THREADS=1

[ -f "$world/R2R_train.json" ] || "$bin/vln_world" build --preset r2r --seed 1 --out "$world"
mkdir -p "$runs"
recipes=(seq2seq seq2seq_causal seq2seq_attended_causal seq2seq_projection
         seq2seq_projection_causal)
pairs=(seq2seq:seq2seq_causal seq2seq:seq2seq_attended_causal
       seq2seq_projection:seq2seq_projection_causal)

train_one() {
  set -euo pipefail
  local recipe=${1%_s*} seed=${1##*_s} out="$runs/$1"
  if [ ! -f "$out/results_test.json" ]; then
    "$bin/vln_train" --recipe "$(recipe_file "$recipe")" --data "$world" --out "$out" \
      --set train.seed="$seed" --no-progress > "$out.train.log" 2>&1
    for split in val_seen val_unseen test; do
      "$bin/vln_eval" --split "$split" --data "$world" --run "$out" > "$out.eval_$split.txt" 2>&1
    done
  fi
  echo "done $1"
}
export -f train_one
export bin world runs
for seed in $seeds; do for r in "${recipes[@]}"; do echo "${r}_s$seed"; done; done |
  xargs -P "$jobs" -I{} bash -c 'train_one {}'

sources() {  # run dirs of one recipe, comma-separated, in seed order
  local out=""
  for seed in $seeds; do out+="${out:+,}$runs/$1_s$seed"; done
  echo "$out"
}
rows=() paired=()
for r in "${recipes[@]}"; do rows+=(--row "$r=$(sources "$r")"); done
for p in "${pairs[@]}"; do paired+=(--paired "$p"); done
"$bin/vln_compare" --data "$world" "${rows[@]}" "${paired[@]}" --spread ci95 \
  --splits val_seen,val_unseen,test --metrics ne,osr,sr,spl,ndtw \
  --title "Seq2Seq, causal attachments, synthetic r2r preset, seeds $seeds" --out "$runs/table.md"
names=()
for seed in $seeds; do for r in "${recipes[@]}"; do names+=("${r}_s$seed"); done; done
python3 eval/cum_diagnostics.py "$runs" "${names[@]}" > "$runs/diagnostics.md"
{
  echo "| pair (with - without) | split | n | SR without | SR with | SR difference [95 % CI] | only without / only with succeed | NE difference (m) [95 % CI] |"
  echo "|---|---|---|---|---|---|---|---|"
  for split in val_seen val_unseen test; do
    for seed in $seeds; do
      for p in "${pairs[@]}"; do
        python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" \
          "$runs/${p%%:*}_s$seed" "$runs/${p##*:}_s$seed" "${p##*:} - ${p%%:*}, seed $seed"
      done
    done
  done
} > "$runs/paired.md"
sha256sum "$runs"/*/results_*.json > "$runs/results_sha256.txt"
cat "$runs/table.md" "$runs/diagnostics.md" "$runs/paired.md"
