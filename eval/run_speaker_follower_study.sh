#!/usr/bin/env bash
# Speaker-Follower with and without the Causal Understanding Module (issue 15) on the synthetic
# r2r preset, every row reported on val_seen, val_unseen and test (checkpoints selected on
# val_unseen):
#   greedy follower          recipes/follower.json vs follower_causal.json, paired seeds 1 2 3
#                            (runs/sf_greedy/<recipe>_s<seed>), and test-time unimodal
#                            ablations of seed 1 (--ablate vision|language)
#   + augmentation, + pragmatic inference, both: one seed each, by the pipeline script
#                            (eval/run_speaker_follower_pipeline.sh) without and with the module
#                            on both agents (runs/sf_pipeline, runs/sf_pipeline_causal); the
#                            pragmatic rows also rescore the greedy seed-1 followers
# Then runs/sf_study/ gets table.md (vln_compare: greedy mean and 95 % interval over seeds,
# paired differences; the one-seed rows), paired.md (per-episode paired differences per seed,
# eval/paired_episodes.py), bleu.md and results_sha256.txt.
#
#   bash eval/run_speaker_follower_study.sh      (from the repository root, after scripts/setup.sh)
# Environment: VLN_BUILD_DIR (default build), VLN_STUDY_JOBS (parallel runs, default 2),
# VLN_SF_SEARCH (pragmatic candidate search, default "state_factored 10"). Runs that already
# have their results are reused.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source eval/pre_plateau_recipe.sh
bin="${VLN_BUILD_DIR:-build}/bin"
jobs="${VLN_STUDY_JOBS:-2}"
search="${VLN_SF_SEARCH:-state_factored 10}"
read -r mode beam <<< "$search"
tag="pragmatic_${mode}${beam}"
world=data/synthetic_r2r
greedy=runs/sf_greedy
study=runs/sf_study
export OPENBLAS_NUM_THREADS=1
[ -f "$world/R2R_aug_paths.json" ] || "$bin/vln_world" build --preset r2r --seed 1 --out "$world" --force
mkdir -p "$greedy" "$study"

train_greedy() {
  set -euo pipefail
  local recipe=${1%_s*} seed=${1##*_s} out="$greedy/$1"
  local resume=()
  [ -f "$out/checkpoints/last.pt" ] && resume=(--resume)  # a finished run resumes to nothing
  "$bin/vln_train" --recipe "$(recipe_file "$recipe")" --data "$world" --out "$out" \
    --set train.seed="$seed" --no-progress "${resume[@]}" >> "$out.train.log" 2>&1
  for split in val_seen val_unseen test; do
    [ -f "$out/results_$split.json" ] ||
      "$bin/vln_eval" --split "$split" --run "$out" > "$out.eval_$split.txt" 2>&1
  done
  echo "done $1"
}
pipeline() {
  set -euo pipefail
  local causal=$1 out=runs/sf_pipeline$([ "$1" = 1 ] && echo _causal || true)
  VLN_SF_CAUSAL=$causal VLN_SF_SEARCH="$search" VLN_BUILD_DIR="${VLN_BUILD_DIR:-build}" \
    bash eval/run_speaker_follower_pipeline.sh "$out" > "$out.log" 2>&1
  echo "done $out"
}
export -f train_greedy pipeline
export bin world greedy search
{
  for seed in 1 2 3; do for r in follower follower_causal; do echo "train_greedy ${r}_s$seed"; done; done
  echo "pipeline 0"
  echo "pipeline 1"
} | xargs -P "$jobs" -I{} bash -c '{}'

# Pragmatic inference on the greedy seed-1 followers (no augmentation), with each pipeline's
# speaker; lambda chosen on val_seen.
for pair in "follower_s1:runs/sf_pipeline" "follower_causal_s1:runs/sf_pipeline_causal"; do
  run="$greedy/${pair%%:*}" speaker="${pair##*:}/speaker"
  for split in val_unseen test; do
    [ -f "$run/results_${split}_$tag.json" ] && continue
    "$bin/vln_eval" --run "$run" --split "$split" --decode pragmatic --search "$mode" \
      --beam "$beam" --speaker "$speaker" --lambda-split val_seen > "$run.$tag.$split.txt" 2>&1
  done
done
# Test-time unimodal ablations of the seed-1 greedy followers.
for r in follower_s1 follower_causal_s1; do
  for input in vision language; do
    for split in val_seen val_unseen test; do
      [ -f "$greedy/$r/results_${split}_no_$input.json" ] ||
        "$bin/vln_eval" --run "$greedy/$r" --split "$split" --ablate "$input" > /dev/null 2>&1
    done
  done
done

bash eval/sf_tables.sh "$bin" "$tag"
