#!/usr/bin/env bash
# Seq2Seq with and without the Causal Understanding Module on the synthetic r2r preset:
# teacher forcing x 3 seeds each, student forcing x 1 seed each, and the unimodal ablations
# (no vision: features zeroed; no language: empty instruction) of both, teacher and student
# forcing without vision on seeds 2-3 as well (paired with the full models' seeds),
# and the module with alpha 100 and 1000 (its loss is ~1/500 of the imitation loss at alpha 1);
# then the trained full models decoded with vision or language removed at test time only.
# Trains every run (two at a time, one LibTorch thread each), decodes val_seen and val_unseen
# greedily with vln_eval --run, and writes the table eval/seq2seq_synthetic_r2r.md reports
# (runs/study/table.md) with vln_compare.
#
#   bash eval/run_seq2seq_study.sh            (from the repository root, after scripts/setup.sh)
# Environment: VLN_BUILD_DIR (default build), VLN_STUDY_JOBS (parallel runs, default 2).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source eval/pre_plateau_recipe.sh
bin="${VLN_BUILD_DIR:-build}/bin"
jobs="${VLN_STUDY_JOBS:-2}"
world=data/synthetic_r2r
runs=runs/study

[ -f "$world/R2R_train.json" ] || "$bin/vln_world" build --preset r2r --seed 1 --out "$world"
mkdir -p "$runs"

# name|recipe|extra --set overrides
specs=(
  "s2s_tf_s1|seq2seq|train.seed=1"
  "s2s_tf_novision_s1|seq2seq|ablation.zero_vision=true"
  "s2s_tf_s2|seq2seq|train.seed=2"
  "s2s_tf_s3|seq2seq|train.seed=3"
  "cum_tf_s1|seq2seq_causal|train.seed=1"
  "cum_tf_s2|seq2seq_causal|train.seed=2"
  "cum_tf_s3|seq2seq_causal|train.seed=3"
  "s2s_student_s1|seq2seq_student|train.seed=1"
  "cum_student_s1|seq2seq_student_causal|train.seed=1"
  "s2s_tf_nolang_s1|seq2seq|ablation.empty_instruction=true"
  "s2s_student_novision_s1|seq2seq_student|ablation.zero_vision=true"
  "s2s_student_nolang_s1|seq2seq_student|ablation.empty_instruction=true"
  "s2s_student_s2|seq2seq_student|train.seed=2"
  "s2s_student_s3|seq2seq_student|train.seed=3"
  "s2s_student_novision_s2|seq2seq_student|ablation.zero_vision=true train.seed=2"
  "s2s_student_novision_s3|seq2seq_student|ablation.zero_vision=true train.seed=3"
  "s2s_tf_novision_s2|seq2seq|ablation.zero_vision=true train.seed=2"
  "s2s_tf_novision_s3|seq2seq|ablation.zero_vision=true train.seed=3"
  "cum_tf_alpha100_s1|seq2seq_causal|causal.alpha=100"
  "cum_tf_alpha1000_s1|seq2seq_causal|causal.alpha=1000"
)

train_one() {
  IFS='|' read -r name recipe overrides <<<"$1"
  local out="$runs/$name"
  if [ ! -f "$out/results_val_unseen.json" ]; then
    local sets=()
    for kv in $overrides; do sets+=(--set "$kv"); done
    "$bin/vln_train" --recipe "$(recipe_file "$recipe")" --data "$world" --out "$out" "${sets[@]}" \
      --no-progress > "$out.train.log" 2>&1
    for split in val_seen val_unseen; do
      "$bin/vln_eval" --split "$split" --data "$world" --run "$out" > "$out.eval_$split.txt" 2>&1
    done
  fi
  echo "done $name"
}
export -f train_one
export bin world runs
printf '%s\n' "${specs[@]}" | xargs -P "$jobs" -I{} bash -c 'train_one "$@"' _ {}

# Test-time ablations of the trained full models: the same checkpoints decoded with the view
# features zeroed or the instruction emptied (vln_eval --ablate), into results_<split>_no_<x>.json.
for name in s2s_tf_s1 s2s_tf_s2 s2s_tf_s3 s2s_student_s1; do
  for input in vision language; do
    for split in val_seen val_unseen; do
      [ -f "$runs/$name/results_${split}_no_${input}.json" ] ||
        "$bin/vln_eval" --split "$split" --data "$world" --run "$runs/$name" --ablate "$input" \
          > "$runs/$name.eval_${split}_no_${input}.txt" 2>&1
    done
  done
done

for a in shortest random stop teacher; do
  for split in val_seen val_unseen; do
    "$bin/vln_eval" --agent "$a" --seed 1 --split "$split" --data "$world" \
      --out "$runs/agent_${a}_${split}.json" > /dev/null
  done
done

# r NAME... : the runs' directories, comma-separated (one row, several seeds).
r() { local IFS=,; local dirs=("${@/#/$runs/}"); echo "${dirs[*]}"; }
# ablated INPUT NAME... : the runs' results files decoded with INPUT removed at test time.
ablated() {
  local input=$1 name files=()
  shift
  for name in "$@"; do files+=("$runs/$name/results_{split}_no_$input.json"); done
  local IFS=,
  echo "${files[*]}"
}
"$bin/vln_compare" --data "$world" --splits val_seen,val_unseen --metrics ne,osr,sr,spl \
  --title "Seq2Seq on the synthetic r2r preset (vln_world --preset r2r --seed 1)" \
  --row "Shortest=$runs/agent_shortest_{split}.json" \
  --row "Random=$runs/agent_random_{split}.json" \
  --row "Stop=$runs/agent_stop_{split}.json" \
  --row "Teacher (low-level, 20 actions)=$runs/agent_teacher_{split}.json" \
  --row "Seq2Seq (teacher forcing)=$(r s2s_tf_s1 s2s_tf_s2 s2s_tf_s3)" \
  --row "  + CUM (teacher forcing)=$(r cum_tf_s1 cum_tf_s2 cum_tf_s3)" \
  --paired "Seq2Seq (teacher forcing):  + CUM (teacher forcing)" \
  --row "Seq2Seq (student forcing)=$(r s2s_student_s1)" \
  --row "  + CUM (student forcing)=$(r cum_student_s1)" \
  --paired "Seq2Seq (student forcing):  + CUM (student forcing)" \
  --row "Seq2Seq, no vision (seed 1)=$(r s2s_tf_novision_s1)" \
  --row "Seq2Seq, no language (seed 1)=$(r s2s_tf_nolang_s1)" \
  --row "Seq2Seq (student forcing), no vision (seed 1)=$(r s2s_student_novision_s1)" \
  --row "Seq2Seq (student forcing), no language (seed 1)=$(r s2s_student_nolang_s1)" \
  --row "Seq2Seq (teacher forcing), no vision, seeds 1-3=$(r s2s_tf_novision_s1 s2s_tf_novision_s2 s2s_tf_novision_s3)" \
  --paired "Seq2Seq (teacher forcing):Seq2Seq (teacher forcing), no vision, seeds 1-3" \
  --row "Seq2Seq (student forcing), seeds 1-3=$(r s2s_student_s1 s2s_student_s2 s2s_student_s3)" \
  --row "Seq2Seq (student forcing), no vision, seeds 1-3=$(r s2s_student_novision_s1 s2s_student_novision_s2 s2s_student_novision_s3)" \
  --paired "Seq2Seq (student forcing), seeds 1-3:Seq2Seq (student forcing), no vision, seeds 1-3" \
  --row "Seq2Seq (teacher forcing), vision removed at test=$(ablated vision s2s_tf_s1 s2s_tf_s2 s2s_tf_s3)" \
  --row "Seq2Seq (teacher forcing), language removed at test=$(ablated language s2s_tf_s1 s2s_tf_s2 s2s_tf_s3)" \
  --row "Seq2Seq (student forcing), vision removed at test=$(ablated vision s2s_student_s1)" \
  --row "Seq2Seq (student forcing), language removed at test=$(ablated language s2s_student_s1)" \
  --row "Seq2Seq (teacher forcing, seed 1)=$(r s2s_tf_s1)" \
  --row "  + CUM, alpha 100 (seed 1)=$(r cum_tf_alpha100_s1)" \
  --row "  + CUM, alpha 1000 (seed 1)=$(r cum_tf_alpha1000_s1)" \
  --out "$runs/table.md"
