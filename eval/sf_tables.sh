#!/usr/bin/env bash
# The Speaker-Follower study's tables (eval/run_speaker_follower_study.sh) from whatever runs
# have results: rows whose results files are missing are left out and named on stderr.
#   bash eval/sf_tables.sh BIN_DIR PRAGMATIC_TAG      (e.g. build/bin pragmatic_state_factored10)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bin=$1 tag=$2
world=data/synthetic_r2r greedy=runs/sf_greedy study=runs/sf_study
p=runs/sf_pipeline pc=runs/sf_pipeline_causal
mkdir -p "$study"
splits="val_seen val_unseen test"
have() {  # every split's results file of a row source (a run dir or a {split} pattern)
  local src split
  IFS=, read -ra srcs <<< "$1"
  for src in "${srcs[@]}"; do
    for split in $splits; do
      local f=$src
      [ -d "$src" ] && f="$src/results_{split}.json"
      [ -f "${f//\{split\}/$split}" ] || { echo "missing: ${f//\{split\}/$split}" >&2; return 1; }
    done
  done
}
rows=()
row() { have "$2" && rows+=(--row "$1=$2") || true; }
seeds() { echo "$greedy/$1_s1,$greedy/$1_s2,$greedy/$1_s3"; }
row "greedy" "$(seeds follower)"
row "greedy + CUM" "$(seeds follower_causal)"
for s in 1 2 3; do
  row "greedy, seed $s" "$greedy/follower_s$s"
  row "greedy + CUM, seed $s" "$greedy/follower_causal_s$s"
done
row "+ augmentation" "$p/follower"
row "+ augmentation + CUM" "$pc/follower"
for r in follower follower_causal; do
  for input in vision language; do
    row "$r seed 1, no $input at test" "$greedy/${r}_s1/results_{split}_no_$input.json"
  done
done
paired=()
[[ " ${rows[*]} " == *"greedy + CUM="* && " ${rows[*]} " == *"greedy="* ]] &&
  paired=(--paired "greedy:greedy + CUM")
"$bin/vln_compare" --data "$world" --splits val_seen,val_unseen,test \
  --metrics ne,osr,sr,spl,tl --spread ci95 \
  --title "Speaker-Follower, synthetic r2r preset (greedy: seeds 1-3 where listed; other rows: seed 1)" \
  "${rows[@]}" "${paired[@]}" --out "$study/table.md"
# Pragmatic rows: lambda was chosen on val_seen, so they are reported on val_unseen and test only.
splits="val_unseen test"
rows=()
row "greedy, seed 1" "$greedy/follower_s1"
row "greedy + CUM, seed 1" "$greedy/follower_causal_s1"
for pair in "pragmatic:$greedy/follower_s1" "pragmatic + CUM:$greedy/follower_causal_s1" \
  "augmentation:$p/follower" "augmentation + CUM:$pc/follower" \
  "augmentation + pragmatic:$p/follower" "augmentation + pragmatic + CUM:$pc/follower"; do
  case "${pair%%:*}" in
    *pragmatic*) row "+ ${pair%%:*}" "${pair#*:}/results_{split}_$tag.json" ;;
    *) row "+ ${pair%%:*}" "${pair#*:}" ;;
  esac
done
"$bin/vln_compare" --data "$world" --splits val_unseen,test --metrics ne,osr,sr,spl,tl \
  --title "Speaker-Follower, pragmatic inference ($tag, lambda chosen on val_seen), seed 1" \
  "${rows[@]}" --out "$study/table_pragmatic.md"
splits="val_seen val_unseen test"
{
  echo "| pair (with - without) | split | n | SR without | SR with | SR difference [95 % CI] | only without / only with succeed | NE difference (m) [95 % CI] |"
  echo "|---|---|---|---|---|---|---|---|"
  for split in val_seen val_unseen test; do
    for seed in 1 2 3; do
      have "$greedy/follower_s$seed,$greedy/follower_causal_s$seed" 2> /dev/null || continue
      python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" \
        "$greedy/follower_s$seed" "$greedy/follower_causal_s$seed" "greedy + CUM - greedy, seed $seed"
    done
  done
} > "$study/paired.md"
{
  echo "| speaker run | split | BLEU | unpenalized BLEU | paths |"
  echo "|---|---|---|---|---|"
  for s in $p $pc; do
    [ -f "$s/speaker/bleu_val_unseen.json" ] || continue
    python3 -c "import json; j=json.load(open('$s/speaker/bleu_val_unseen.json')); print('| $s/speaker | val_unseen | %.2f | %.2f | %d |' % (j['bleu'], j['unpenalized_bleu'], j['paths_scored']))"
  done
} > "$study/bleu.md"
ls "$greedy"/*/results_*.json "$p"/follower/results_*.json "$pc"/follower/results_*.json 2> /dev/null |
  xargs sha256sum > "$study/results_sha256.txt"
cat "$study/table.md" "$study/table_pragmatic.md" "$study/paired.md" "$study/bleu.md"
