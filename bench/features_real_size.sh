#!/usr/bin/env bash
# The official feature TSV's size (10,567 viewpoints x 36 views x 2048 float32, base64: ~4.2 GB;
# random values, written under --dir, never committed), loaded side by side, one process each:
#   0. vln parse only   (no cache read or written: where the first load's time goes)
#   1. vln first load   (parse + cache write: vln_features_load, no cache beside the TSV;
#      three times, the median is reported)
#   2. vln cached load  (the memory-mapped cache the first load wrote), once with its freshness
#      stamp removed (the TSV re-hashed, as every cached load did before the stamp) and three
#      times with it (the median is reported)
#   3. the reference Python reader (csv.DictReader + base64 + numpy, as EnvDrop's
#      utils.read_img_features / Speaker-Follower's env.py read it; digest 2.3; three times,
#      the median is reported)
# with wall time and peak resident memory (/usr/bin/time -f %M) of each, and the ratios the
# targets are stated in (first >= 5x faster than Python, cached >= 50x, peak <= 1.2x the bytes).
# Every run reads the TSV from the page cache (it was just written), the same for all three.
#   bench/features_real_size.sh [--viewpoints N] [--dir DIR] [--bin BUILD/bin] [--keep]
set -euo pipefail
viewpoints=10567
dir=build/features_real_size
bin=build/bin
keep=0
python=/usr/bin/python3
while [ $# -gt 0 ]; do
  case $1 in
    --viewpoints) viewpoints=$2; shift 2 ;;
    --dir) dir=$2; shift 2 ;;
    --bin) bin=$2; shift 2 ;;
    --keep) keep=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
mkdir -p "$dir"
tsv="$dir/ResNet-152-imagenet-random.tsv"
[ "$keep" = 1 ] || trap 'rm -f "$tsv" "$tsv".cache "$tsv".cache.stamp' EXIT

echo "generating $viewpoints viewpoints x 36 x 2048 float32 into $tsv" >&2
"$python" - "$tsv" "$viewpoints" <<'PY'
import base64, sys
import numpy as np
path, n = sys.argv[1], int(sys.argv[2])
rng = np.random.default_rng(1)
with open(path, "w") as out:
    for i in range(n):
        values = rng.random((36, 2048), dtype=np.float32)
        out.write("scan%04d\t%032x\t640\t480\t60\t%s\n" % (
            i // 100, i, base64.b64encode(values.tobytes()).decode("ascii")))
PY
# Let the generated file's write-back finish: the timed loads should not compete with it.
sync
feature_bytes=$((viewpoints * 36 * 2048 * 4))
tsv_bytes=$(stat -c %s "$tsv")

measure() {  # label command... -> "label seconds peak_kib"
  local label=$1; shift
  local timing
  timing=$( { /usr/bin/time -f '%e %M' "$@" > /dev/null; } 2>&1 | tail -1)
  echo "$label $timing"
}
median() {  # "label seconds peak_kib" lines -> the one with the median seconds
  printf '%s\n' "$@" | sort -k2,2n | sed -n "$(( ($# + 1) / 2 ))p"
}
parse=$(measure parse nice "$bin/vln_features_load" "$tsv" --no-cache)
first_runs=()
for _ in 1 2 3; do
  rm -f "$tsv.cache" "$tsv.cache.stamp"
  first_runs+=("$(measure first nice "$bin/vln_features_load" "$tsv")")
done
first=$(median "${first_runs[@]}")
echo "first loads (label seconds peak_kib): ${first_runs[*]}" >&2
rm -f "$tsv.cache.stamp"
rehash=$(measure rehash nice "$bin/vln_features_load" "$tsv")  # re-hashes the TSV, stamps it
cached_runs=()
for _ in 1 2 3; do cached_runs+=("$(measure cached nice "$bin/vln_features_load" "$tsv")"); done
cached=$(median "${cached_runs[@]}")
echo "cached loads (label seconds peak_kib): ${cached_runs[*]}" >&2
python_reader='
import base64, csv, sys
import numpy as np
csv.field_size_limit(sys.maxsize)
features = {}
with open(sys.argv[1], "r") as tsv_in:
    reader = csv.DictReader(tsv_in, delimiter="\t", fieldnames=[
        "scanId", "viewpointId", "image_w", "image_h", "vfov", "features"])
    for item in reader:
        features[item["scanId"] + "_" + item["viewpointId"]] = np.frombuffer(
            base64.b64decode(item["features"].encode("ascii")), dtype=np.float32).reshape((36, 2048))
print(len(features))
'
python_runs=()
for _ in 1 2 3; do python_runs+=("$(measure python nice "$python" -c "$python_reader" "$tsv")"); done
python_run=$(median "${python_runs[@]}")
echo "Python reader (label seconds peak_kib): ${python_runs[*]}" >&2

"$python" - "$parse" "$first" "$rehash" "$cached" "$python_run" "$feature_bytes" "$tsv_bytes" \
  "$viewpoints" <<'PY'
import sys
rows = {}
for entry in sys.argv[1:6]:
    label, seconds, kib = entry.split()
    rows[label] = (float(seconds), int(kib) * 1024)
feature_bytes, tsv_bytes, n = int(sys.argv[6]), int(sys.argv[7]), sys.argv[8]
py = rows["python"][0]
print("viewpoints %s, TSV %.2f GB, feature bytes %.2f GB" % (n, tsv_bytes / 1e9, feature_bytes / 1e9))
print("| load | seconds | speed-up vs Python | peak RSS (GB) | peak / feature bytes |")
print("|---|---|---|---|---|")
for label, name in (("parse", "vln parse only (no cache; diagnostic)"),
                    ("first", "vln first load (parse + cache write; median of 3)"),
                    ("rehash", "vln cached load, TSV re-hashed (no stamp)"),
                    ("cached", "vln cached load (memory-mapped, stamped; median of 3)"),
                    ("python", "reference Python reader (csv + base64 + numpy; median of 3)")):
    s, peak = rows[label]
    print("| %s | %.2f | %.1fx | %.2f | %.2f |" % (name, s, py / max(s, 1e-3), peak / 1e9,
                                               peak / feature_bytes))
PY
