#!/usr/bin/env bash
# Issue 28: does pragmatic inference beat greedy decoding within the quickstart's budgets? The
# quickstart's follower (recipes/follower_quick.json) decoded greedily, with the follower's own
# beam (K 5), and with pragmatic inference (lambda chosen on val_seen) by the quickstart's
# speaker (recipes/speaker_quick.json, 200 iterations) and by the same speaker trained 1,000
# iterations; beam K 5 (the quickstart plan's search) and state-factored K 10 (vln_eval's
# default). val_unseen of the small world, seed 1, one thread.
#   bash eval/quickstart_pragmatic/run.sh [OUT]     (from the repository root; default
#   runs/quickstart_pragmatic); environment VLN_BUILD_DIR (default build). Writes OUT/*.txt,
#   the pragmatic sidecars (lambda, sweep, sigmas) to eval/quickstart_pragmatic/results/ and the
#   results' hashes to eval/quickstart_pragmatic/results.sha256.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
bin="${VLN_BUILD_DIR:-build}/bin"
world=data/synthetic_small
out="${1:-runs/quickstart_pragmatic}"
export OPENBLAS_NUM_THREADS=1
[ -f "$world/R2R_train.json" ] || "$bin/vln_world" build --preset small --seed 1 --out "$world" --force
mkdir -p "$out"
[ -f "$out/follower/checkpoints/best_val_unseen.pt" ] ||
  "$bin/vln_train" --recipe recipes/follower_quick.json --data "$world" --out "$out/follower" \
    --no-progress > "$out/follower.log" 2>&1
for split in val_seen val_unseen; do
  "$bin/vln_eval" --run "$out/follower" --split "$split" --data "$world" > "$out/greedy_$split.txt" 2>&1
  "$bin/vln_eval" --run "$out/follower" --split "$split" --data "$world" --decode beam --beam 5 \
    > "$out/beam5_$split.txt" 2>&1
done
for iters in 200 1000; do
  [ -f "$out/speaker_$iters/checkpoints/best_val_unseen.pt" ] ||
    "$bin/vln_train" --recipe recipes/speaker_quick.json --data "$world" --out "$out/speaker_$iters" \
      --set train.iters=$iters --set train.val_interval=$((iters / 4)) --no-progress \
      > "$out/speaker_$iters.log" 2>&1
  for search in "beam --beam 5" "state_factored --beam 10"; do
    tag="pragmatic_${search%% *}_speaker$iters"
    # shellcheck disable=SC2086
    "$bin/vln_eval" --run "$out/follower" --split val_unseen --data "$world" --decode pragmatic \
      --speaker "$out/speaker_$iters" --search $search --lambda-split val_seen > "$out/$tag.txt" 2>&1
    mkdir -p eval/quickstart_pragmatic/results
    for f in "$out"/follower/results_val_unseen_pragmatic_*.json*; do
      cp "$f" "eval/quickstart_pragmatic/results/${tag}_$(basename "$f")"
    done
    rm -f "$out"/follower/results_val_unseen_pragmatic_*.json*
  done
done
(cd eval/quickstart_pragmatic/results && sha256sum ./*pragmatic_beam5.json ./*state_factored10.json |
  sed 's| \./| |' > ../results.sha256 && rm -f ./*pragmatic_beam5.json ./*state_factored10.json)
grep -H -E "^\s+(SR|SPL|NE)\s" "$out"/*.txt | sed "s|$out/||"
grep -h "BLEU" "$out"/speaker_*.log | grep -E "selected" || true
