#!/usr/bin/env bash
# Every shipped recipe trained and decoded by one set of binaries, for comparing two commits
# (issue 26: the agent capabilities, the recipe module and the moves must not change a number):
#   bash run_identity.sh BIN OUT        (from the repository root; BIN = a build's bin/)
# On data/synthetic_small: the quick recipes in full, every other recipe shortened (40
# iterations, validation every 20 on 100 episodes); follower_augmented* pre-train on
# instructions written by OUT's speaker_quick (vln_augment), the back-translation recipes start
# from OUT's envdrop_il_rl_quick and envdrop_speaker_quick (the full-size ones from OUT's
# shortened envdrop_il_rl and envdrop_speaker). Each run's selected checkpoint is
# decoded on val_seen, val_unseen and test; the follower and EnvDrop's listener also with beam
# search and with pragmatic inference (their quick speaker). OUT/hashes.txt: SHA-256 of every
# results and instructions file, of every log.jsonl and of the augmentation file (not of
# run.json or *.pragmatic.json, which name OUT's paths and the commit).
set -euo pipefail
bin="$(cd "${1:?BIN}" && pwd)"
out="${2:?OUT}"
world=data/synthetic_small
export OPENBLAS_NUM_THREADS=1
[ -f "$world/R2R_aug_paths.json" ] || "$bin/vln_world" build --preset small --seed 1 --out "$world" --force
mkdir -p "$out"
short=(--set "data.dir=\"$world\"" --set data.features=synthetic --set train.iters=40
       --set train.val_interval=20 --set data.max_val_episodes=100 --set train.pretrain_iters=0)

train() {  # name recipe [--set ...]
  local name=$1 recipe=$2
  shift 2
  rm -rf "$out/$name"
  "$bin/vln_train" --recipe "recipes/$recipe.json" --data "$world" --out "$out/$name" \
    --no-progress "$@" > "$out/$name.log" 2>&1
  for split in val_seen val_unseen test; do
    "$bin/vln_eval" --run "$out/$name" --split "$split" --data "$world" >> "$out/$name.log" 2>&1
  done
}

for r in seq2seq_quick seq2seq_causal_quick seq2seq_projection_quick \
  seq2seq_projection_causal_quick follower_quick follower_causal_quick speaker_quick \
  speaker_causal_quick envdrop_il_quick envdrop_il_causal_quick envdrop_il_rl_quick \
  envdrop_il_rl_causal_quick envdrop_speaker_quick envdrop_speaker_causal_quick; do
  train "$r" "$r"
done
bt=(--set "back_translation.speaker_run=\"$out/envdrop_speaker_quick\""
    --set "back_translation.listener_run=\"$out/envdrop_il_rl_quick\""
    --set "data.augmentation=\"$world/R2R_aug_paths.json\"")
train envdrop_bt_quick envdrop_bt_quick "${bt[@]}"
train envdrop_bt_causal_quick envdrop_bt_causal_quick "${bt[@]}"
"$bin/vln_augment" --speaker "$out/speaker_quick" --paths "$world/R2R_aug_paths.json" \
  --out "$out/R2R_speaker_aug.json" --no-progress > "$out/augment.log" 2>&1
# The full-size back-translation recipes need a listener and a speaker of their own size: they
# come after every other recipe, from OUT's shortened envdrop_il_rl and envdrop_speaker.
bt_full=(--set "back_translation.speaker_run=\"$out/envdrop_speaker\""
         --set "back_translation.listener_run=\"$out/envdrop_il_rl\""
         --set "data.augmentation=\"$world/R2R_aug_paths.json\"")
for pass in others back_translation; do
  for recipe in recipes/*.json; do
    r=$(basename "$recipe" .json)
    case $r in *_quick) continue ;; esac
    extra=()
    case $r in
      envdrop_bt*) [ $pass = back_translation ] || continue; extra=("${bt_full[@]}") ;;
      *) [ $pass = others ] || continue ;;
    esac
    case $r in
      follower_augmented*) extra=(--set "data.augmentation=\"$out/R2R_speaker_aug.json\""
                                  --set train.pretrain_iters=20) ;;
    esac
    train "$r" "$r" "${short[@]}" "${extra[@]}"
  done
done
for pair in follower_quick:speaker_quick envdrop_il_rl_quick:envdrop_speaker_quick; do
  run=$out/${pair%%:*}
  "$bin/vln_eval" --run "$run" --split val_unseen --data "$world" --decode beam --beam 4 \
    >> "$run.log" 2>&1
  "$bin/vln_eval" --run "$run" --split val_unseen --data "$world" --decode pragmatic \
    --speaker "$out/${pair##*:}" --search beam --beam 4 --lambda-split val_seen >> "$run.log" 2>&1
done
(cd "$out" && find . \( -name 'results_*.json' -o -name 'instructions_*.json' -o -name 'log.jsonl' \
  -o -name 'R2R_speaker_aug.json' \) -type f | sort | xargs sha256sum) \
  > "$out/hashes.txt"
echo "$(wc -l < "$out/hashes.txt") files hashed into $out/hashes.txt"
