#!/bin/bash
# usage: run.sh BIN OUT  -- trains every shipped Seq2Seq recipe (quick ones in full, the others
# shortened on the small world) and decodes val_seen/val_unseen/test with the selected checkpoint.
set -e
BIN=$1; OUT=$2; cd /work/main
mkdir -p $OUT
export OPENBLAS_NUM_THREADS=1
run() { name=$1; shift
  rm -rf $OUT/$name
  $BIN/vln_train --recipe recipes/$name.json --out $OUT/$name --no-progress "$@" > $OUT/$name.log 2>&1
  for s in val_seen val_unseen test; do $BIN/vln_eval --run $OUT/$name --split $s >> $OUT/$name.log 2>&1; done
}
SHORT=(--set data.dir='"data/synthetic_small"' --set train.iters=60 --set train.val_interval=30)
run seq2seq_quick &
run seq2seq_causal_quick
wait
run seq2seq "${SHORT[@]}" &
run seq2seq_causal "${SHORT[@]}"
wait
run seq2seq_student "${SHORT[@]}" &
run seq2seq_student_causal "${SHORT[@]}"
wait
echo done
