#!/bin/bash
# 1 vs 2 data-parallel processes (vln_train --nproc), seq2seq_quick on data/synthetic_small,
# ITERS iterations: 1 process at train.threads 1 and at 2 (the one-process use of both cores),
# and 2 processes at train.threads 1 each, validated by rank 0 at the end. Prints the
# training rate between iteration 10 and ITERS (log.jsonl polled every 0.2 s, so validation
# and start-up are left out), the whole wall time and the SRs. Usage:
#   bash eval/run_distributed_speed.sh [build/bin/vln_train] [ITERS=300]
set -u
BIN=${1:-build/bin/vln_train}
ITERS=${2:-300}
OUT=runs/distributed_speed
mkdir -p $OUT
for config in "1 1" "1 2" "2 1"; do
  read -r n threads <<< "$config"
  run=$OUT/nproc${n}_threads$threads
  rm -rf $run
  start=$(date +%s.%N)
  $BIN --recipe recipes/seq2seq_quick.json --no-progress --nproc $n --set train.iters=$ITERS \
    --set train.val_interval=$ITERS --set train.threads=$threads --out $run > $run.out 2>&1 &
  pid=$!
  t10="" tend=""
  while kill -0 $pid 2>/dev/null; do
    c=$(grep -c '"type":"train"' $run/log.jsonl 2>/dev/null)
    [ -z "$t10" ] && [ "${c:-0}" -ge 10 ] && t10=$(date +%s.%N)
    [ -z "$tend" ] && [ "${c:-0}" -ge $ITERS ] && tend=$(date +%s.%N)
    sleep 0.2
  done
  wait $pid
  rc=$?
  end=$(date +%s.%N)
  rate=$(echo "($ITERS - 10) / ($tend - $t10)" | bc -l | cut -c1-5)
  echo "nproc $n threads $threads rc $rc wall $(echo "$end - $start" | bc | cut -c1-6) s it/s(10..$ITERS) $rate" \
    "$(grep -o 'val_[a-z]*: SR [0-9.]*' $run.out | tr '\n' ' ')"
done
