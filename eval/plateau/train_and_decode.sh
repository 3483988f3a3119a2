# Sourced by run_budgets.sh and run_bt.sh: one plateau run, trained (resumed when it has a last
# checkpoint) and decoded on val_seen, val_unseen and test; a run that has its test results is
# left as it is. Needs $bin.
#   train_and_decode OUT VLN_TRAIN_ARGS...     (OUT.train.log, OUT.eval_<split>.txt beside OUT)
train_and_decode() {
  local out=$1
  shift
  if [ ! -f "$out/results_test.json" ]; then
    local resume=()
    [ -f "$out/checkpoints/last.pt" ] && resume=(--resume)
    "$bin/vln_train" --out "$out" --no-progress "$@" "${resume[@]}" >> "$out.train.log" 2>&1
    local split
    for split in val_seen val_unseen test; do
      "$bin/vln_eval" --split "$split" --run "$out" > "$out.eval_$split.txt" 2>&1
    done
  fi
  echo "$out done"
}
