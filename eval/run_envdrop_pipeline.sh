#!/usr/bin/env bash
# EnvDrop's pipeline on one world, stage by stage, each stage in its own run directory under
# OUT (default runs/envdrop):
#   world      the synthetic world (with R2R_aug_paths.json) if missing
#   speaker    vln_train recipes/envdrop_speaker.json (selected by BLEU)      -> OUT/speaker
#   bleu       vln_eval --run OUT/speaker --split val_unseen  -> OUT/speaker/bleu_val_unseen.json
#   listener   vln_train recipes/envdrop_il_rl.json (IL + A2C)                -> OUT/listener
#   bt         vln_train recipes/envdrop_bt.json: back-translation with environmental dropout,
#              starting from OUT/listener's best networks, the speaker OUT/speaker -> OUT/bt
#   greedy     vln_eval --run OUT/listener and OUT/bt on val_seen, val_unseen, test
# A stage that finished leaves OUT/.done_<stage> (its command); rerunning the script skips those
# and continues an interrupted training stage with --resume.
#
#   bash eval/run_envdrop_pipeline.sh [OUT]
# Environment: VLN_BUILD_DIR (default build), VLN_ED_DATA (default data/synthetic_r2r),
# VLN_ED_SEED (default 1), VLN_ED_CAUSAL=1 (the _causal recipes), VLN_ED_QUICK=1 (the _quick
# recipes; set VLN_ED_DATA=data/synthetic_small), VLN_ED_SET ("key=value ..." overrides for
# every training stage, e.g. train.iters=4 for a smoke test).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bin="${VLN_BUILD_DIR:-build}/bin"
out="${1:-runs/envdrop}"
world="${VLN_ED_DATA:-data/synthetic_r2r}"
seed="${VLN_ED_SEED:-1}"
suffix=""
[ "${VLN_ED_CAUSAL:-0}" = 1 ] && suffix="_causal"
[ "${VLN_ED_QUICK:-0}" = 1 ] && suffix="${suffix}_quick"
speaker_recipe=recipes/envdrop_speaker${suffix}.json
listener_recipe=recipes/envdrop_il_rl${suffix}.json
bt_recipe=recipes/envdrop_bt${suffix}.json
sets=(--set "train.seed=$seed")
for kv in ${VLN_ED_SET:-}; do sets+=(--set "$kv"); done
export OPENBLAS_NUM_THREADS=1
mkdir -p "$out"

# stage NAME CMD...: run CMD unless NAME is done; mark it done after.
stage() {
  local name=$1
  shift
  if [ -f "$out/.done_$name" ]; then
    echo "[pipeline] $name: done earlier"
    return
  fi
  echo "[pipeline] $name"
  "$@"
  printf '%s\n' "$*" > "$out/.done_$name"
}

# A training stage: resumes a partial run.
train() {
  local recipe=$1 run=$2
  shift 2
  local resume=()
  [ -f "$run/checkpoints/last.pt" ] && resume=(--resume)
  "$bin/vln_train" --recipe "$recipe" --data "$world" "${sets[@]}" "$@" --out "$run" \
    --no-progress "${resume[@]}"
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
  mv "$out/speaker/bleu.tmp" "$out/speaker/bleu_val_unseen.json"
}

greedy() {
  for run in listener bt; do
    for split in val_seen val_unseen test; do
      "$bin/vln_eval" --run "$out/$run" --split "$split" --json > "$out/$run/greedy_$split.json"
    done
  done
}

stage world build_world
stage speaker train "$speaker_recipe" "$out/speaker"
stage bleu bleu
stage listener train "$listener_recipe" "$out/listener"
stage bt train "$bt_recipe" "$out/bt" \
  --set "data.augmentation=\"$world/R2R_aug_paths.json\"" \
  --set "back_translation.speaker_run=\"$out/speaker\"" \
  --set "back_translation.listener_run=\"$out/listener\""
stage greedy greedy
echo "[pipeline] done: $out"
