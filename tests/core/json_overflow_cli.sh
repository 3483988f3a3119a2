#!/usr/bin/env bash
# Every CLI refuses a JSON number beyond double range (1e999) with exit 2 and a message naming the
# file and the key (it used to exit 1 with "internal error ... number overflow", naming nothing).
#   json_overflow_cli.sh FIXTURE_WORLD VLN_EVAL VLN_SIM [VLN_TRAIN]
set -u
world="$1" eval_bin="$2" sim_bin="$3" train_bin="${4:-}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
failures=0

# expect_refusal NAME EXPECTED_TEXT... -- COMMAND...
expect_refusal() {
  local name="$1"
  shift
  local wanted=()
  while [ "$1" != "--" ]; do wanted+=("$1"); shift; done
  shift
  "$@" >"$tmp/out.txt" 2>"$tmp/err.txt"
  local rc=$?
  if [ "$rc" != 2 ]; then
    echo "FAIL $name: exit $rc, expected 2: $(cat "$tmp/err.txt")"
    failures=$((failures + 1))
    return
  fi
  for text in "${wanted[@]}"; do
    if ! grep -qF -- "$text" "$tmp/err.txt"; then
      echo "FAIL $name: message lacks '$text': $(cat "$tmp/err.txt")"
      failures=$((failures + 1))
      return
    fi
  done
  echo "ok   $name: $(cat "$tmp/err.txt")"
}

cp -r "$world" "$tmp/w"
"$eval_bin" --agent shortest --split val_seen --data "$tmp/w" --out "$tmp/results.json" \
  --log-level error >/dev/null || { echo "FAIL: could not make a results file"; exit 1; }

# Results: the first trajectory's first heading.
sed '0,/\("trajectory": \[\["[^"]*", \)[-0-9.e]*/s//\11e999/' "$tmp/results.json" >"$tmp/bad_results.json"
expect_refusal results "$tmp/bad_results.json" "'[0].trajectory[0][1]'" "1e999 overflows" -- \
  "$eval_bin" --results "$tmp/bad_results.json" --split val_seen --data "$tmp/w"

# R2R: the first entry's heading.
cp -r "$tmp/w" "$tmp/r2r"
sed -i '0,/"heading": [-0-9.e]*/s//"heading": 1e999/' "$tmp/r2r/R2R_val_seen.json"
expect_refusal r2r "$tmp/r2r/R2R_val_seen.json" "'[0].heading'" "1e999 overflows" -- \
  "$eval_bin" --agent stop --split val_seen --data "$tmp/r2r"

# Connectivity: the second record's x translation.
cp -r "$tmp/w" "$tmp/conn"
conn="$(ls "$tmp/conn/connectivity/"*_connectivity.json | head -1)"
sed -i '0,/"pose":\[1,0,0,2,/s//"pose":[1,0,0,2e999,/' "$conn"
expect_refusal connectivity "$conn" "'[1].pose[3]'" "2e999 overflows" -- \
  "$eval_bin" --agent stop --split val_seen --data "$tmp/conn"

# vln_sim replay input.
printf '[{"scanId":"line","viewpointId":"vpA","heading":0,"elevation":-1e999,"actions":[]}]' \
  >"$tmp/sim.json"
expect_refusal sim "$tmp/sim.json" "'[0].elevation'" "-1e999 overflows" -- \
  "$sim_bin" replay --connectivity "$tmp/w/connectivity" --input "$tmp/sim.json" \
  --output "$tmp/states.json"

# Recipe (the trainer's own range checks for floats are separate; this is the JSON number itself).
if [ -n "$train_bin" ]; then
  printf '{\n  "train": {\n    "lr": 1e999\n  }\n}\n' >"$tmp/recipe.json"
  expect_refusal recipe "$tmp/recipe.json" "line 3 column 11" "'train.lr'" "1e999 overflows" -- \
    "$train_bin" --recipe "$tmp/recipe.json" --data "$tmp/w" --out "$tmp/run" --no-progress
fi

exit $((failures > 0))
