#!/usr/bin/env bash
# The Speaker-Follower pipeline (eval/run_speaker_follower_pipeline.sh) on the tiny world, with
# tiny models: interrupted in every stage in turn (VLN_SF_INTERRUPT: a partial, checkpointed
# training run or a stage whose output is not written yet), each rerun resumes, and the end
# products equal those of an uninterrupted pipeline byte for byte.
#   sf_pipeline_resume.sh BUILD_DIR REPO_DIR
set -euo pipefail
build=$1
repo=$2
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$build/bin/vln_world" build --preset tiny --seed 1 --out "$tmp/world" --no-progress > /dev/null
export VLN_BUILD_DIR="$build" VLN_SF_DATA="$tmp/world" VLN_SF_SEARCH="beam 2"
export VLN_SF_SET="train.iters=6 train.val_interval=3 train.batch_size=8 model.hidden=32
  model.word_embedding=16 tokenizer.min_count=1"
export VLN_SF_FOLLOWER_SET="train.pretrain_iters=3"
pipeline="$repo/eval/run_speaker_follower_pipeline.sh"

if ! bash "$pipeline" "$tmp/straight" > "$tmp/straight.log" 2>&1; then
  cat "$tmp/straight.log"
  exit 1
fi
for stage in speaker bleu augment follower greedy pragmatic; do
  set +e
  VLN_SF_INTERRUPT=$stage bash "$pipeline" "$tmp/resumed" > "$tmp/$stage.log" 2>&1
  rc=$?
  set -e
  if [ "$rc" != 3 ]; then
    echo "interrupted in $stage: exit code $rc, expected 3"
    cat "$tmp/$stage.log"
    exit 1
  fi
  if [ -f "$tmp/resumed/.done_$stage" ]; then
    echo "$stage is marked done although it was interrupted"
    exit 1
  fi
done
grep -q "resuming" "$tmp/bleu.log" || { echo "the speaker run was not resumed"; exit 1; }
bash "$pipeline" "$tmp/resumed" > "$tmp/final.log" 2>&1 || { cat "$tmp/final.log"; exit 1; }
for f in speaker/instructions_val_unseen.json augment/R2R_speaker_aug.json \
  follower/results_val_unseen.json follower/results_test.json \
  follower/results_val_unseen_pragmatic_beam2.json follower/results_test_pragmatic_beam2.json; do
  if ! cmp -s "$tmp/straight/$f" "$tmp/resumed/$f"; then
    echo "$f differs between the uninterrupted and the resumed pipeline"
    exit 1
  fi
done
echo "resumed after an interruption in each of 6 stages; outputs equal the uninterrupted run's"
