#!/usr/bin/env bash
# How well a listener follows a speaker's instructions (issue 27: why back-translation loses):
# the listener run LISTENER decoded on SPLIT's paths with the instructions the speaker run
# SPEAKER wrote for them (SPEAKER/R2R_<split>_speaker.json, one per path, from vln_eval --run
# SPEAKER), beside the same listener on the world's own instructions.
#   bash eval/plateau/listener_on_speaker.sh LISTENER SPEAKER [SPLIT]    (runs under runs/plateau)
# The speaker's dataset is a directory of links to the world with that one split file replaced;
# results go to runs/plateau/<LISTENER>.on_<SPEAKER>_<split>.json (never into the run).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
listener="${1:?usage: listener_on_speaker.sh LISTENER SPEAKER [SPLIT]}"
speaker="${2:?speaker run}"
split="${3:-val_unseen}"
bin="${VLN_BUILD_DIR:-build}/bin"
world=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['data']['dir'])" \
  "runs/plateau/$listener/recipe.json")
generated="runs/plateau/$speaker/R2R_${split}_speaker.json"
[ -f "$generated" ] || { echo "$generated: missing (run vln_eval --run runs/plateau/$speaker --split $split)" >&2; exit 2; }
dataset=$(mktemp -d)
trap 'rm -rf "$dataset"' EXIT
for entry in "$(realpath "$world")"/*; do ln -s "$entry" "$dataset/"; done
rm "$dataset/R2R_$split.json"
cp "$generated" "$dataset/R2R_$split.json"
export OPENBLAS_NUM_THREADS=1
"$bin/vln_eval" --run "runs/plateau/$listener" --split "$split" --data "$dataset" \
  --out "runs/plateau/$listener.on_${speaker}_$split.json" 2>&1 | grep -Ev '^decode \['
