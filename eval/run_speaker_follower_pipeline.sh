#!/usr/bin/env bash
# Speaker-Follower's whole pipeline on one world, stage by stage, each stage in its own run
# directory under OUT (default runs/speaker_follower):
#   world      the synthetic world (data/synthetic_r2r, with R2R_aug_paths.json) if missing
#   speaker    vln_train recipes/speaker.json                      -> OUT/speaker
#   bleu       vln_eval --run OUT/speaker --split val_unseen       -> OUT/speaker/bleu_val_unseen.json
#   augment    vln_augment: one speaker instruction per aug path   -> OUT/augment/R2R_speaker_aug.json
#   follower   vln_train recipes/follower_augmented.json (pre-train on train + augmentation,
#              fine-tune on train, one optimiser state)            -> OUT/follower
#   greedy     vln_eval --run OUT/follower on val_seen, val_unseen, test
#   pragmatic  vln_eval --run OUT/follower --decode pragmatic --speaker OUT/speaker, lambda chosen
#              on val_seen, reported on val_unseen and test
# A stage that finished leaves OUT/.done_<stage> (its command) and a line "stage, wall seconds, CPU
# seconds" in OUT/stage_times.tsv (CPU = user + system of its processes: on an idle machine
# with one thread per process, about its wall time); rerunning the script skips those
# and continues an interrupted training stage with --resume, so a killed pipeline resumes where it
# stopped. Every run records what it was built from (run.json; the augmentation file's
# provenance names the speaker run and checkpoint).
#
#   bash eval/run_speaker_follower_pipeline.sh [OUT]
# Environment: VLN_BUILD_DIR (default build), VLN_SF_DATA (default data/synthetic_r2r),
# VLN_SF_SEED (default 1), VLN_SF_CAUSAL=1 (both agents with the Causal Understanding Module:
# speaker_causal / follower_augmented_causal), VLN_SF_SET ("key=value ..." recipe overrides
# given to both training stages, e.g. for a short test; VLN_SF_FOLLOWER_SET: to the follower
# stage only, e.g. its train.pretrain_iters), VLN_SF_SEARCH (default
# "state_factored 40": the pragmatic candidate search and its K), VLN_SF_INTERRUPT=<stage>
# (stop with exit code 3 in the middle of that stage, as a kill would: for testing resumption).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source eval/pre_plateau_recipe.sh
bin="${VLN_BUILD_DIR:-build}/bin"
out="${1:-runs/speaker_follower}"
world="${VLN_SF_DATA:-data/synthetic_r2r}"
seed="${VLN_SF_SEED:-1}"
read -r search beam <<< "${VLN_SF_SEARCH:-state_factored 40}"
interrupt="${VLN_SF_INTERRUPT:-}"
speaker_recipe=$(recipe_file speaker)
follower_recipe=recipes/follower_augmented.json
if [ "${VLN_SF_CAUSAL:-0}" = 1 ]; then
  speaker_recipe=$(recipe_file speaker_causal)
  follower_recipe=recipes/follower_augmented_causal.json
fi
sets=(--set "train.seed=$seed")
for kv in ${VLN_SF_SET:-}; do sets+=(--set "$kv"); done
follower_sets=()
for kv in ${VLN_SF_FOLLOWER_SET:-}; do follower_sets+=(--set "$kv"); done
export OPENBLAS_NUM_THREADS=1
mkdir -p "$out"

# CPU seconds (user + system) of this shell's finished children: /proc/<pid>/stat's cutime and
# cstime, in clock ticks.
children_cpu_ticks() {
  local stat
  read -r stat < "/proc/$$/stat"
  local fields=(${stat##*) })
  echo $((fields[13] + fields[14]))
}

# stage NAME CMD...: run CMD unless NAME is done; mark it done after, and append its wall and CPU
# seconds to OUT/stage_times.tsv.
stage() {
  local name=$1
  shift
  if [ -f "$out/.done_$name" ]; then
    echo "[pipeline] $name: done earlier"
    return
  fi
  echo "[pipeline] $name"
  local started=$SECONDS cpu_before
  cpu_before=$(children_cpu_ticks)
  "$@"
  printf '%s\n' "$*" > "$out/.done_$name"
  local ticks=$(($(children_cpu_ticks) - cpu_before)) hz
  hz=$(getconf CLK_TCK)
  printf '%s\t%d\t%d.%02d\n' "$name" $((SECONDS - started)) $((ticks / hz)) $((ticks % hz * 100 / hz)) \
    >> "$out/stage_times.tsv"
}

interrupted() {  # what a kill in the middle of stage $1 leaves behind, for the resume test
  [ "$interrupt" = "$1" ] || return 1
  echo "[pipeline] interrupted in $1 (VLN_SF_INTERRUPT)" >&2
  exit 3
}

# A training stage: resumes a partial run; VLN_SF_INTERRUPT stops it after 2 iterations.
train() {
  local name=$1 recipe=$2 run=$3
  shift 3
  local extra=()
  [ "$interrupt" = "$name" ] && extra=(--stop-after 2)  # a partial, checkpointed run
  if [ -f "$run/checkpoints/last.pt" ]; then
    "$bin/vln_train" --recipe "$recipe" --data "$world" "${sets[@]}" "$@" --out "$run" \
      --resume --no-progress "${extra[@]}"
  else
    "$bin/vln_train" --recipe "$recipe" --data "$world" "${sets[@]}" "$@" --out "$run" \
      --no-progress "${extra[@]}"
  fi
  interrupted "$name" || true
}

build_world() {
  if [ ! -f "$world/R2R_aug_paths.json" ]; then
    local force=()
    [ -d "$world" ] && force=(--force)
    "$bin/vln_world" build --preset r2r --seed 1 --out "$world" "${force[@]}"
  fi
}

bleu() {
  "$bin/vln_eval" --run "$out/speaker" --split val_unseen --json > "$out/speaker/bleu.tmp"
  interrupted bleu || true
  mv "$out/speaker/bleu.tmp" "$out/speaker/bleu_val_unseen.json"
}

augment() {
  mkdir -p "$out/augment"
  interrupted augment || true
  "$bin/vln_augment" --speaker "$out/speaker" --paths "$world/R2R_aug_paths.json" \
    --out "$out/augment/R2R_speaker_aug.json" --overwrite --no-progress
}

greedy() {
  for split in val_seen val_unseen test; do
    "$bin/vln_eval" --run "$out/follower" --split "$split" --json > "$out/follower/greedy_$split.json"
    interrupted greedy || true
  done
}

pragmatic() {
  for split in val_unseen test; do
    "$bin/vln_eval" --run "$out/follower" --split "$split" --decode pragmatic --search "$search" \
      --beam "$beam" --speaker "$out/speaker" --lambda-split val_seen --json \
      > "$out/follower/pragmatic_$split.json"
    interrupted pragmatic || true
  done
}

stage world build_world
stage speaker train speaker "$speaker_recipe" "$out/speaker"
stage bleu bleu
stage augment augment
stage follower train follower "$follower_recipe" "$out/follower" \
  --set "data.augmentation=\"$out/augment/R2R_speaker_aug.json\"" "${follower_sets[@]}"
stage greedy greedy
stage pragmatic pragmatic
echo "[pipeline] done: $out"
