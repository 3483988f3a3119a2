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
  "$bin/vln_train" --recipe "recipes/$recipe.json" --data "$world" --out "$out" \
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

seeds() { echo "$greedy/$1_s1,$greedy/$1_s2,$greedy/$1_s3"; }
p=runs/sf_pipeline pc=runs/sf_pipeline_causal
"$bin/vln_compare" --data "$world" --splits val_seen,val_unseen,test \
  --metrics ne,osr,sr,spl,tl --spread ci95 \
  --title "Speaker-Follower, synthetic r2r preset (greedy: seeds 1-3; other rows: seed 1)" \
  --row "greedy=$(seeds follower)" \
  --row "greedy + CUM=$(seeds follower_causal)" \
  --row "greedy, seed 1=$greedy/follower_s1" \
  --row "greedy + CUM, seed 1=$greedy/follower_causal_s1" \
  --row "+ augmentation=$p/follower" \
  --row "+ augmentation + CUM=$pc/follower" \
  --row "+ pragmatic=$greedy/follower_s1/results_{split}_$tag.json" \
  --row "+ pragmatic + CUM=$greedy/follower_causal_s1/results_{split}_$tag.json" \
  --row "+ augmentation + pragmatic=$p/follower/results_{split}_$tag.json" \
  --row "+ augmentation + pragmatic + CUM=$pc/follower/results_{split}_$tag.json" \
  --row "greedy seed 1, no vision at test=$greedy/follower_s1/results_{split}_no_vision.json" \
  --row "greedy seed 1, no language at test=$greedy/follower_s1/results_{split}_no_language.json" \
  --row "greedy + CUM seed 1, no vision at test=$greedy/follower_causal_s1/results_{split}_no_vision.json" \
  --row "greedy + CUM seed 1, no language at test=$greedy/follower_causal_s1/results_{split}_no_language.json" \
  --paired "greedy:greedy + CUM" --out "$study/table.md"
{
  echo "| pair (with - without) | split | n | SR without | SR with | SR difference [95 % CI] | only without / only with succeed | NE difference (m) [95 % CI] |"
  echo "|---|---|---|---|---|---|---|---|"
  for split in val_seen val_unseen test; do
    for seed in 1 2 3; do
      python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" \
        "$greedy/follower_s$seed" "$greedy/follower_causal_s$seed" "greedy + CUM - greedy, seed $seed"
    done
  done
} > "$study/paired.md"
{
  echo "| speaker | split | BLEU | unpenalized BLEU |"
  echo "|---|---|---|---|"
  for s in $p $pc; do
    python3 -c "import json,sys; j=json.load(open('$s/speaker/bleu_val_unseen.json')); print('| $s/speaker | val_unseen | %.2f | %.2f |' % (j['bleu'], j['unpenalized_bleu']))"
  done
} > "$study/bleu.md"
sha256sum "$greedy"/*/results_*.json "$p"/follower/results_*.json "$pc"/follower/results_*.json \
  > "$study/results_sha256.txt"
cat "$study/table.md" "$study/paired.md" "$study/bleu.md"
