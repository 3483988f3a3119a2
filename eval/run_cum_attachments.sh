#!/usr/bin/env bash
# Causal Understanding Module v2 (issue 14): one seed of each Seq2Seq attachment on the
# synthetic r2r preset, with and without the module, on the same seed:
#   seq2seq                    no projection, module off    (control of input_feature and
#                                                            attended_context)
#   seq2seq_causal             causal.attach input_feature  (f_t -> f_{t+1}, fixed target)
#   seq2seq_attended_causal    causal.attach attended_context (h~_t -> f_{t+1})
#   seq2seq_projection         g_t = LayerNorm(ReLU(W f_t)), module off (architecture control)
#   seq2seq_projection_causal  causal.attach visual_projection (g_t -> g_{t+1}, detached)
# Each run is trained (two at a time, one LibTorch thread each), its selected checkpoint
# (val_unseen) decoded on val_seen, val_unseen and test with vln_eval --run, and the table
# written to runs/cum_attachments/table.md with vln_compare; the causal diagnostics (R^2,
# R^2 against the copy baseline, gradient ratio) are summarised from log.jsonl by
# eval/cum_diagnostics.py.
#
#   bash eval/run_cum_attachments.sh     (from the repository root, after scripts/setup.sh)
# Environment: VLN_BUILD_DIR (default build), VLN_STUDY_JOBS (parallel runs, default 2).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bin="${VLN_BUILD_DIR:-build}/bin"
jobs="${VLN_STUDY_JOBS:-2}"
world=data/synthetic_r2r
runs=runs/cum_attachments
export OPENBLAS_NUM_THREADS=1

[ -f "$world/R2R_train.json" ] || "$bin/vln_world" build --preset r2r --seed 1 --out "$world"
mkdir -p "$runs"
recipes=(seq2seq seq2seq_causal seq2seq_attended_causal seq2seq_projection
         seq2seq_projection_causal)

train_one() {
  local recipe=$1 out="$runs/$1"
  if [ ! -f "$out/results_test.json" ]; then
    "$bin/vln_train" --recipe "recipes/$recipe.json" --data "$world" --out "$out" \
      --no-progress > "$out.train.log" 2>&1
    for split in val_seen val_unseen test; do
      "$bin/vln_eval" --split "$split" --data "$world" --run "$out" > "$out.eval_$split.txt" 2>&1
    done
  fi
  echo "done $recipe"
}
export -f train_one
export bin world runs
printf '%s\n' "${recipes[@]}" | xargs -P "$jobs" -I{} bash -c 'train_one {}'

rows=()
for r in "${recipes[@]}"; do rows+=(--row "$r=$runs/$r"); done
"$bin/vln_compare" --data "$world" "${rows[@]}" --splits val_seen,val_unseen,test \
  --metrics ne,osr,sr,spl,ndtw --paired seq2seq:seq2seq_causal \
  --paired seq2seq:seq2seq_attended_causal --paired seq2seq_projection:seq2seq_projection_causal \
  --title "Seq2Seq, causal attachments, synthetic r2r preset, seed 1" --out "$runs/table.md"
python3 eval/cum_diagnostics.py "$runs" "${recipes[@]}" > "$runs/diagnostics.md"
{
  echo "| pair (with - without) | split | n | SR without | SR with | SR difference [95 % CI] | only without / only with succeed | NE difference (m) [95 % CI] |"
  echo "|---|---|---|---|---|---|---|---|"
  for split in val_seen val_unseen test; do
    for pair in seq2seq:seq2seq_causal seq2seq:seq2seq_attended_causal \
                seq2seq_projection:seq2seq_projection_causal; do
      python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" "$runs/${pair%%:*}" \
        "$runs/${pair##*:}" "${pair##*:} - ${pair%%:*}"
    done
  done
} > "$runs/paired.md"
sha256sum "$runs"/*/results_*.json > "$runs/results_sha256.txt"
cat "$runs/table.md" "$runs/diagnostics.md" "$runs/paired.md"
