#!/usr/bin/env bash
# Seq2Seq without vision on the real Room-to-Room benchmark (../shared/data: the R2R splits and
# the Matterport3D graphs; no image features are needed): the yardstick for the synthetic
# study's no-vision rows. Teacher forcing at the shipped synthetic recipe's sizes x 3 seeds,
# student forcing x 2 seeds, teacher forcing without the instruction as well, all in no-vision
# mode (data.features = ""), then the reference agents. The published Seq2Seq numbers with
# ResNet-152 features (Anderson et al. 2018) are what these rows are read against.
# Writes runs/r2r_novision/table.md with vln_compare; eval/seq2seq_synthetic_r2r.md reports it.
#
#   bash eval/run_r2r_novision.sh            (from the repository root, after scripts/setup.sh)
# Environment: VLN_BUILD_DIR (default build), VLN_STUDY_JOBS (parallel runs, default 2),
# VLN_R2R_DATA (default ../shared/data), VLN_R2R_REFERENCE=1 also trains the reference-size
# recipe (recipes/seq2seq_r2r_reference.json: hidden 512, batch 100, lr 1e-4) without vision,
# about 2 s an iteration here, for VLN_R2R_REFERENCE_ITERS iterations (default 2500, half the
# reference's 5,000 so that it trains in about 80 minutes; the learning rate is constant, so
# this is the reference run cut short).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bin="${VLN_BUILD_DIR:-build}/bin"
jobs="${VLN_STUDY_JOBS:-2}"
shared="${VLN_R2R_DATA:-../shared/data}"
data="$shared/r2r"
connectivity="$shared/connectivity"
runs=runs/r2r_novision

if [ ! -f "$data/R2R_train.json" ] || [ ! -d "$connectivity" ]; then
  echo "run_r2r_novision.sh: the real R2R data is not at $shared (R2R_train.json under r2r/," \
    "connectivity/); set VLN_R2R_DATA" >&2
  exit 2
fi
mkdir -p "$runs"

# name|recipe|extra --set overrides
specs=(
  "tf_s1|seq2seq|train.seed=1"
  "tf_s2|seq2seq|train.seed=2"
  "tf_s3|seq2seq|train.seed=3"
  "student_s1|seq2seq_student|train.seed=1"
  "student_s2|seq2seq_student|train.seed=2"
  "tf_nolang_s1|seq2seq|ablation.empty_instruction=true"
)
if [ "${VLN_R2R_REFERENCE:-0}" = 1 ]; then
  specs+=("tf_reference|seq2seq_r2r_reference|train.threads=1 train.val_interval=250 train.iters=${VLN_R2R_REFERENCE_ITERS:-2500}")
fi

train_one() {
  IFS='|' read -r name recipe overrides <<<"$1"
  local out="$runs/$name"
  if [ ! -f "$out/results_val_unseen.json" ]; then
    local sets=(--set 'data.features=""')
    for kv in $overrides; do sets+=(--set "$kv"); done
    "$bin/vln_train" --recipe "recipes/$recipe.json" --data "$data" --connectivity "$connectivity" \
      --out "$out" "${sets[@]}" --no-progress > "$out.train.log" 2>&1
    for split in val_seen val_unseen; do
      "$bin/vln_eval" --split "$split" --run "$out" > "$out.eval_$split.txt" 2>&1
    done
  fi
  echo "done $name"
}
export -f train_one
export bin data connectivity runs
printf '%s\n' "${specs[@]}" | xargs -P "$jobs" -I{} bash -c 'train_one "$@"' _ {}

for a in shortest random stop teacher; do
  for split in val_seen val_unseen; do
    "$bin/vln_eval" --agent "$a" --seed 1 --split "$split" --data "$data" \
      --connectivity "$connectivity" --out "$runs/agent_${a}_${split}.json" > /dev/null
  done
done

rows=(
  --row "Shortest=$runs/agent_shortest_{split}.json"
  --row "Random=$runs/agent_random_{split}.json"
  --row "Stop=$runs/agent_stop_{split}.json"
  --row "Teacher (low-level, 20 actions)=$runs/agent_teacher_{split}.json"
  --row "Seq2Seq (teacher forcing), no vision, seeds 1-3=$runs/tf_s1,$runs/tf_s2,$runs/tf_s3"
  --row "Seq2Seq (teacher forcing), no vision, no language (seed 1)=$runs/tf_nolang_s1"
  --row "Seq2Seq (student forcing), no vision, seeds 1-2=$runs/student_s1,$runs/student_s2"
)
[ -f "$runs/tf_reference/results_val_unseen.json" ] &&
  rows+=(--row "Seq2Seq (teacher forcing), no vision, reference sizes=$runs/tf_reference")
"$bin/vln_compare" --data "$data" --connectivity "$connectivity" --splits val_seen,val_unseen \
  --metrics ne,osr,sr,spl --title "Seq2Seq without vision on real R2R" "${rows[@]}" \
  --out "$runs/table.md"
