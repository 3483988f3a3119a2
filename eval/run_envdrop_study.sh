#!/usr/bin/env bash
# EnvDrop with and without the Causal Understanding Module (issue 16) on the synthetic r2r preset;
# checkpoints and alpha selected on val_unseen, every row reported on val_seen, val_unseen and
# test. Runs go to runs/envdrop_study/<name>, the tables to runs/envdrop_study/tables/.
#
# Phases (VLN_ED_PHASES, default all of them, in this order; seeds, il and bt need only
# select's runs, so two drivers may run them side by side with VLN_STUDY_JOBS=1 each):
#   select  IL + RL seed 1 without the module, with it at alpha 1 (the recipe's, the paper's) and
#           at alpha 0.1, and the speaker. The alpha whose run has the higher val_unseen SR
#           (greedy, best checkpoint) is written to alpha.txt and used by every later run.
#   seeds   IL + RL seeds 2 and 3 without / with the module.
#   il      IL (teacher) seed 1 without / with the module.
#   projection  the learned projection variant (model.visual_projection 128), seed 1, without the
#           module (its architecture-only control) and with it on visual_projection at alpha 0.1
#           (the recipe's: the alpha the select phase chose).
#   bt      back-translation with environmental dropout from each seed-1 IL + RL listener (the
#           same speaker for both, so only the listener's module differs).
#   yardsticks  Seq2Seq (recipes/seq2seq.json), seed 1, on the same world and commit, for the
#           literature's ordering Seq2Seq < Speaker-Follower < EnvDrop (the follower's rows are
#           speaker_follower_synthetic_r2r.md's, on this world).
#   decode  beam search (K = VLN_ED_BEAM, default 8) of the seed-1 listeners and the BT runs;
#           test-time unimodal ablations (--ablate vision|language) of the seed-1 IL + RL runs;
#           the speaker's BLEU.
#   tables  vln_compare tables, per-episode paired differences, results hashes.
#
#   bash eval/run_envdrop_study.sh      (from the repository root, after scripts/setup.sh)
# Environment: VLN_BUILD_DIR (default build), VLN_STUDY_JOBS (parallel runs, default 2).
# A run whose results exist is reused; a partial one resumes.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source eval/pre_plateau_recipe.sh
bin="${VLN_BUILD_DIR:-build}/bin"
jobs="${VLN_STUDY_JOBS:-2}"
beam="${VLN_ED_BEAM:-8}"
phases="${VLN_ED_PHASES:-select seeds il projection bt decode yardsticks tables}"
world=data/synthetic_r2r
study=runs/envdrop_study
export OPENBLAS_NUM_THREADS=1
[ -f "$world/R2R_aug_paths.json" ] || "$bin/vln_world" build --preset r2r --seed 1 --out "$world" --force
mkdir -p "$study"

# train NAME RECIPE [--set k=v ...]: train runs/envdrop_study/NAME, then score it greedily.
train() {
  set -euo pipefail
  local name=$1 recipe=$2 out="$study/$1"
  shift 2
  local resume=() timing="$out.time"
  [ -f "$out/checkpoints/last.pt" ] && resume=(--resume) timing="$out.resume.time"
  # A finished run resumes to nothing; a fresh one records its wall and CPU time and peak memory.
  /usr/bin/time -f "%e s wall, %U s user, %S s system, %M KiB peak resident" -o "$timing" \
    "$bin/vln_train" --recipe "$(recipe_file "$recipe")" --data "$world" --out "$out" "$@" \
    --no-progress "${resume[@]}" >> "$out.train.log" 2>&1
  [ "${recipe#envdrop_speaker}" != "$recipe" ] && { echo "done $name"; return; }
  for split in val_seen val_unseen test; do
    [ -f "$out/results_$split.json" ] ||
      "$bin/vln_eval" --split "$split" --run "$out" > "$out.eval_$split.txt" 2>&1
  done
  echo "done $name"
}
export -f train
export bin world study

run_jobs() { xargs -P "$jobs" -I{} bash -c '{}'; }
alpha() { cat "$study/alpha.txt"; }
causal_sets() { echo "--set causal.alpha=$(alpha)"; }
val_unseen_sr() {
  "$bin/vln_eval" --data "$world" --split val_unseen --results "$study/$1/results_val_unseen.json" \
    --json | python3 -c "import json,sys; print(json.load(sys.stdin)['summary']['success_rate'])"
}

phase_select() {
  run_jobs << EOF
train il_rl_s1 envdrop_il_rl --set train.seed=1
train il_rl_causal_a1_s1 envdrop_il_rl_causal --set train.seed=1
train il_rl_causal_a0.1_s1 envdrop_il_rl_causal --set train.seed=1 --set causal.alpha=0.1
train speaker_s1 envdrop_speaker --set train.seed=1
EOF
  local sr1 sr01
  sr1=$(val_unseen_sr il_rl_causal_a1_s1)
  sr01=$(val_unseen_sr il_rl_causal_a0.1_s1)
  python3 -c "print('1' if $sr1 >= $sr01 else '0.1')" > "$study/alpha.txt"
  echo "alpha: val_unseen SR $sr1 at alpha 1, $sr01 at alpha 0.1 -> $(alpha)" |
    tee "$study/alpha_selection.txt"
}

phase_seeds() {
  local a
  a=$(alpha)
  run_jobs << EOF
train il_rl_s2 envdrop_il_rl --set train.seed=2
train il_rl_causal_a${a}_s2 envdrop_il_rl_causal --set train.seed=2 $(causal_sets)
train il_rl_s3 envdrop_il_rl --set train.seed=3
train il_rl_causal_a${a}_s3 envdrop_il_rl_causal --set train.seed=3 $(causal_sets)
EOF
}

phase_il() {
  local a
  a=$(alpha)
  run_jobs << EOF
train il_s1 envdrop_il --set train.seed=1
train il_causal_a${a}_s1 envdrop_il_causal --set train.seed=1 $(causal_sets)
EOF
}

phase_projection() {
  run_jobs << EOF
train il_rl_projection_s1 envdrop_il_rl_projection --set train.seed=1
train il_rl_projection_causal_a0.1_s1 envdrop_il_rl_projection_causal --set train.seed=1
EOF
}

# bt NAME RECIPE LISTENER [--set ...]
bt_sets() {
  echo "--set data.augmentation=\"$world/R2R_aug_paths.json\"" \
    "--set back_translation.speaker_run=\"$study/speaker_s1\"" \
    "--set back_translation.listener_run=\"$study/$1\""
}
phase_bt() {
  local a
  a=$(alpha)
  run_jobs << EOF
train bt_s1 envdrop_bt --set train.seed=1 $(bt_sets il_rl_s1)
train bt_causal_a${a}_s1 envdrop_bt_causal --set train.seed=1 $(causal_sets) $(bt_sets il_rl_causal_a${a}_s1)
EOF
}

phase_yardsticks() {
  run_jobs << EOF
train seq2seq_s1 seq2seq --set train.seed=1
EOF
}

decode_beam() {
  set -euo pipefail
  local run="$study/$1" split=$2
  [ -f "$run/results_${split}_beam$beam.json" ] ||
    "$bin/vln_eval" --run "$run" --split "$split" --decode beam --beam "$beam" \
      > "$run.beam$beam.$split.txt" 2>&1
}
ablate() {
  set -euo pipefail
  local run="$study/$1" input=$2 split=$3
  [ -f "$run/results_${split}_no_$input.json" ] ||
    "$bin/vln_eval" --run "$run" --split "$split" --ablate "$input" > /dev/null 2>&1
}
export -f decode_beam ablate
export beam
phase_decode() {
  local a
  a=$(alpha)
  {
    for r in il_rl_s1 "il_rl_causal_a${a}_s1" bt_s1 "bt_causal_a${a}_s1"; do
      for split in val_seen val_unseen test; do echo "decode_beam $r $split"; done
    done
    for r in il_rl_s1 "il_rl_causal_a${a}_s1"; do
      for input in vision language; do
        for split in val_seen val_unseen test; do echo "ablate $r $input $split"; done
      done
    done
  } | run_jobs
  [ -f "$study/speaker_s1/bleu_val_unseen.json" ] ||
    "$bin/vln_eval" --run "$study/speaker_s1" --split val_unseen --json \
      > "$study/speaker_s1/bleu_val_unseen.json"
}

# row LABEL SOURCES: add a table row when every split's results file exists; name what is missing.
have() {
  local src split f
  IFS=, read -ra srcs <<< "$1"
  for src in "${srcs[@]}"; do
    for split in val_seen val_unseen test; do
      f=$src
      [ -d "$src" ] && f="$src/results_{split}.json"
      [ -f "${f//\{split\}/$split}" ] || { echo "missing: ${f//\{split\}/$split}" >&2; return 1; }
    done
  done
}
row() { have "$2" && rows+=(--row "$1=$2") || true; }
compare() {
  "$bin/vln_compare" --data "$world" --splits val_seen,val_unseen,test \
    --metrics ne,osr,sr,spl,tl --spread ci95 "$@"
}
phase_tables() {
  local a s t="$study/tables" causal
  a=$(alpha)
  causal="il_rl_causal_a${a}"
  mkdir -p "$t"
  rows=()
  row "IL + RL" "$study/il_rl_s1,$study/il_rl_s2,$study/il_rl_s3"
  row "IL + RL + CUM" "$study/${causal}_s1,$study/${causal}_s2,$study/${causal}_s3"
  for s in 1 2 3; do
    row "IL + RL, seed $s" "$study/il_rl_s$s"
    row "IL + RL + CUM, seed $s" "$study/${causal}_s$s"
  done
  row "IL + RL + CUM alpha 1, seed 1" "$study/il_rl_causal_a1_s1"
  row "IL + RL + CUM alpha 0.1, seed 1" "$study/il_rl_causal_a0.1_s1"
  compare --title "EnvDrop IL + RL, synthetic r2r preset, greedy (seeds 1-3; alpha $a chosen on val_unseen)" \
    "${rows[@]}" --paired "IL + RL:IL + RL + CUM" --out "$t/il_rl.md"
  rows=()
  row "IL" "$study/il_s1"
  row "IL + CUM" "$study/il_causal_a${a}_s1"
  row "IL + RL" "$study/il_rl_s1"
  row "IL + RL + CUM" "$study/${causal}_s1"
  row "IL + RL, projection 128" "$study/il_rl_projection_s1"
  row "IL + RL, projection 128 + CUM on it (alpha 0.1)" "$study/il_rl_projection_causal_a0.1_s1"
  row "+ BT" "$study/bt_s1"
  row "+ BT + CUM" "$study/bt_causal_a${a}_s1"
  row "Seq2Seq (teacher forcing), seed 1" "$study/seq2seq_s1"
  for r in il_rl_s1 "${causal}_s1" bt_s1 "bt_causal_a${a}_s1"; do
    row "$r, beam $beam" "$study/$r/results_{split}_beam$beam.json"
  done
  for r in il_rl_s1 "${causal}_s1"; do
    for input in vision language; do
      row "$r, no $input at test" "$study/$r/results_{split}_no_$input.json"
    done
  done
  compare --title "EnvDrop stages, seed 1 (greedy unless beam; alpha $a)" "${rows[@]}" \
    --out "$t/stages.md"
  {
    echo "| pair (with - without) | split | n | SR without | SR with | SR difference [95 % CI] | only without / only with succeed | NE difference (m) [95 % CI] |"
    echo "|---|---|---|---|---|---|---|---|"
    for split in val_seen val_unseen test; do
      for s in 1 2 3; do
        have "$study/il_rl_s$s,$study/${causal}_s$s" 2> /dev/null || continue
        python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" \
          "$study/il_rl_s$s" "$study/${causal}_s$s" "IL + RL + CUM - IL + RL, seed $s"
      done
      have "$study/il_s1,$study/il_causal_a${a}_s1" 2> /dev/null &&
        python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" \
          "$study/il_s1" "$study/il_causal_a${a}_s1" "IL + CUM - IL, seed 1"
      have "$study/il_rl_projection_s1,$study/il_rl_projection_causal_a0.1_s1" 2> /dev/null &&
        python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" \
          "$study/il_rl_projection_s1" "$study/il_rl_projection_causal_a0.1_s1" \
          "projection + CUM - projection, seed 1"
      have "$study/bt_s1,$study/bt_causal_a${a}_s1" 2> /dev/null || continue
      python3 eval/paired_episodes.py "$bin/vln_eval" "$world" "$split" \
        "$study/bt_s1" "$study/bt_causal_a${a}_s1" "BT + CUM - BT, seed 1"
    done
  } > "$t/paired.md"
  python3 -c "import json; j=json.load(open('$study/speaker_s1/bleu_val_unseen.json')); print('speaker seed 1, val_unseen: BLEU %.2f (unpenalized %.2f) over %d paths' % (j['bleu'], j['unpenalized_bleu'], j['paths_scored']))" \
    > "$t/bleu.md"
  {
    echo "| run | iterations | trainer's wall s | /usr/bin/time of the run |"
    echo "|---|---|---|---|"
    for log in "$study"/*.train.log; do
      local name line timing=""
      name=$(basename "$log" .train.log)
      line=$(grep -m1 "^trained " "$log" || true)
      [ -f "$study/$name.time" ] && timing=$(cat "$study/$name.time")
      echo "| $name | $(echo "$line" | awk '{print $2}') | $(echo "$line" | awk '{print $5}') | $timing |"
    done
  } > "$t/times.md"
  ls "$study"/*/results_*.json | xargs sha256sum > "$t/results_sha256.txt"
  cat "$t"/il_rl.md "$t"/stages.md "$t"/paired.md "$t"/bleu.md "$t"/times.md
}

for phase in $phases; do
  echo "[study] $phase"
  "phase_$phase"
done
