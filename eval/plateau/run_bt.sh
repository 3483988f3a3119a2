#!/usr/bin/env bash
# Back-translation with environmental dropout at the plateau (issue 27): the EnvDrop listener
# LISTENER (a run under runs/plateau) continued with back-translated batches from the speaker
# SPEAKER for ITERS iterations (each a real and a back-translated rollout pair, as
# recipes/envdrop_bt.json), checkpoints selected on val_unseen, decoded on val_seen,
# val_unseen and test beside the listener it starts from.
#   bash eval/plateau/run_bt.sh LISTENER SPEAKER ITERS [key=value ...]   (from the repository root)
# e.g. bash eval/plateau/run_bt.sh envdrop_il_rl_s1_i8000 envdrop_speaker_s1_i4000 2000 \
#        train.lr=0.0001 'train.lr_schedule="constant"'
# The run goes to runs/plateau/envdrop_bt_from_i<listener iters>[_<tag>]_s<listener seed>_i<ITERS>,
# where tag names the overrides' values; a run that has its results is reused. One thread. Environment: VLN_BUILD_DIR.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
listener="${1:?usage: run_bt.sh LISTENER SPEAKER ITERS [key=value ...]}"
speaker="${2:?speaker run}"
iters="${3:?iterations}"
shift 3
bin="${VLN_BUILD_DIR:-build}/bin"
world=data/synthetic_r2r
export OPENBLAS_NUM_THREADS=1
overrides=()
tag=""
for kv in "$@"; do
  overrides+=(--set "$kv")
  value="${kv#*=}"
  tag="${tag}_${value//\"/}"
done
# The listener's seed and budget from its name (<recipe>_s<seed>_i<iters>).
[[ "$listener" =~ _s([0-9]+)_i([0-9]+)$ ]] || { echo "run_bt.sh: listener '$listener' is not <recipe>_s<seed>_i<iters>" >&2; exit 2; }
out="runs/plateau/envdrop_bt_from_i${BASH_REMATCH[2]}${tag}_s${BASH_REMATCH[1]}_i${iters}"
source eval/plateau/train_and_decode.sh
train_and_decode "$out" --recipe recipes/envdrop_bt.json --data "$world" \
  --set train.iters="$iters" --set train.val_interval="$(( iters / 8 ))" \
  --set data.augmentation="\"$world/R2R_aug_paths.json\"" \
  --set back_translation.speaker_run="\"runs/plateau/$speaker\"" \
  --set back_translation.listener_run="\"runs/plateau/$listener\"" "${overrides[@]}"
