#!/usr/bin/env bash
# Where a recipe's training plateaus (issue 27): the same recipe trained at several budgets
# (train.iters), each its own run with its own learning-rate schedule, checkpoints selected on
# val_unseen, every run decoded on val_seen, val_unseen and test. A budget that gains < 1 SR
# point on val_unseen over half of it is at the plateau.
#   bash eval/plateau/run_budgets.sh RECIPE SEED ITERS...     (from the repository root)
# e.g. bash eval/plateau/run_budgets.sh follower 1 2000 4000 8000 16000
# Runs go to runs/plateau/<recipe>_s<seed>_i<iters> (validation every iters/8 iterations); a run
# that has its results is reused (its run.json names the commit it was trained at). One run at a
# time, one thread (the machine's other core stays free). Environment: VLN_BUILD_DIR;
# VLN_PLATEAU_VARIANT=NAME with VLN_PLATEAU_SET="key=value ..." trains a variant of the recipe
# into runs/plateau/<recipe>_<NAME>_s<seed>_i<iters> (e.g. blind: ablation.zero_vision=true);
# VLN_PLATEAU_PRESET=PRESET trains on the world of that preset (seed 1, data/synthetic_PRESET,
# built if missing) into runs/plateau/<recipe>[_<NAME>]_<PRESET>_s<seed>_i<iters> (default r2r:
# data/synthetic_r2r, no suffix).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
recipe="${1:?usage: run_budgets.sh RECIPE SEED ITERS...}"
seed="${2:?seed}"
shift 2
bin="${VLN_BUILD_DIR:-build}/bin"
preset="${VLN_PLATEAU_PRESET:-r2r}"
world="data/synthetic_$preset"
export OPENBLAS_NUM_THREADS=1
[ -f "$world/R2R_aug_paths.json" ] ||
  "$bin/vln_world" build --preset "$preset" --seed 1 --out "$world" --force --no-progress
variant="${VLN_PLATEAU_VARIANT:+_$VLN_PLATEAU_VARIANT}"
[ "$preset" = r2r ] || variant="${variant}_$preset"
overrides=()
for kv in ${VLN_PLATEAU_SET:-}; do overrides+=(--set "$kv"); done
mkdir -p runs/plateau
source eval/plateau/train_and_decode.sh
for iters in "$@"; do
  train_and_decode "runs/plateau/${recipe}${variant}_s${seed}_i${iters}" \
    --recipe "recipes/$recipe.json" --data "$world" --set train.seed="$seed" \
    --set train.iters="$iters" --set train.val_interval="$(( iters / 8 ))" "${overrides[@]}"
done
