#!/usr/bin/env bash
# Whole-process time of scoring one results file, side by side (median wall time of N runs):
#   vln_eval --results      the scoring binary (no LibTorch, no OpenCV); target <= 0.07 s on
#                           val_unseen (the official tasks/R2R/eval.py takes 0.69 s)
#   vln_eval_full --results the same scoring from the LibTorch-linked binary (what vln_eval
#                           cost before the split)
#   vln_eval --help         process start alone
# vln_bench's BM_EvalValUnseenFromDisk times the same work inside one process.
#
#   bench/eval_process.sh [--bin build/bin] [--runs 21] [--split val_unseen]
#                         [--data DIR [--connectivity DIR]]
# Data: the real R2R files under ../shared/data when present, else data/synthetic_small.
# The results file scored is the random agent's (seed 1), written once into a temp dir.
set -euo pipefail

here="$(cd "$(dirname "$0")/.." && pwd)"
bin="$here/build/bin"
runs=21
split=val_unseen
data=""
connectivity=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --bin) bin="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --split) split="$2"; shift 2 ;;
    --data) data="$2"; shift 2 ;;
    --connectivity) connectivity="$2"; shift 2 ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "eval_process.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
if [[ -z "$data" ]]; then
  if [[ -f "$here/../shared/data/r2r/R2R_$split.json" ]]; then
    data="$here/../shared/data/r2r"
    connectivity="$here/../shared/data/connectivity"
  else
    data="$here/data/synthetic_small"
  fi
fi
for exe in vln_eval vln_eval_full; do
  [[ -x "$bin/$exe" ]] || { echo "eval_process.sh: $bin/$exe not built" >&2; exit 2; }
done
args=(--split "$split" --data "$data")
[[ -n "$connectivity" ]] && args+=(--connectivity "$connectivity")

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
results="$tmp/random_$split.json"
"$bin/vln_eval" --agent random --seed 1 "${args[@]}" --out "$results" --log-level warn > /dev/null

# "WALL CPU": median wall seconds and median CPU seconds (user + sys) of $runs runs of the
# command given. CPU time is the steadier number on a busy machine.
medians() {
  local log="$tmp/times" TIMEFORMAT='%R %U %S'
  : > "$log"
  for ((i = 0; i < runs; i++)); do
    { time "$@" > /dev/null 2>&1; } 2>> "$log"
  done
  local wall cpu
  wall=$(awk '{ print $1 }' "$log" | sort -n | awk -v n="$runs" 'NR == int((n + 1) / 2)')
  cpu=$(awk '{ printf "%.3f\n", $2 + $3 }' "$log" | sort -n | awk -v n="$runs" 'NR == int((n + 1) / 2)')
  echo "$wall $cpu"
}

read -r light light_cpu < <(medians "$bin/vln_eval" --results "$results" "${args[@]}")
read -r full full_cpu < <(medians "$bin/vln_eval_full" --results "$results" "${args[@]}")
read -r help help_cpu < <(medians "$bin/vln_eval" --help)
echo "scoring $split from files ($data): median of $runs runs; $(nproc) cores, load average" \
  "$(cut -d' ' -f1 /proc/loadavg)"
printf '  %-42s %8s %8s\n' "" "wall s" "cpu s" \
  "vln_eval --results" "$light" "$light_cpu" \
  "vln_eval_full --results (LibTorch linked)" "$full" "$full_cpu" \
  "vln_eval --help" "$help" "$help_cpu"
awk -v l="$light" -v f="$full" -v lc="$light_cpu" -v fc="$full_cpu" 'BEGIN {
  printf "  LibTorch-linked / scoring binary: %.1fx wall, %.1fx cpu; target <= 0.07 s wall: %s\n",
    f / l, fc / lc, (l <= 0.07 ? "met" : "not met (see the load average)") }'
