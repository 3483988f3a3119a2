#!/usr/bin/env bash
# cmake/write_revision.cmake on a scratch git repository: the header names HEAD, "-dirty" once
# tracked code changes (not for other files), and is not rewritten while the revision holds.
#   write_revision.sh CMAKE SCRIPT
set -euo pipefail
cmake_bin=$1 script=$2
command -v git > /dev/null || { echo "skipped: no git"; exit 77; }
repo=$(mktemp -d)
trap 'rm -rf "$repo"' EXIT
out="$repo/build/vln_build_revision.h"
fail() { echo "FAIL: $*" >&2; exit 1; }
write() { "$cmake_bin" -DSOURCE_DIR="$repo" -DOUT="$out" -P "$script"; }
revision() { sed -n 's/^#define VLN_BUILD_REVISION "\(.*\)"$/\1/p' "$out"; }

# Outside git: "unknown".
write
[ "$(revision)" = unknown ] || fail "outside git: '$(revision)'"

git -C "$repo" init -q
git -C "$repo" -c user.name=t -c user.email=t@t commit -q --allow-empty -m first
mkdir -p "$repo/src" && echo 'int x;' > "$repo/src/a.cpp" && echo notes > "$repo/NOTES.md"
git -C "$repo" add src/a.cpp NOTES.md
git -C "$repo" -c user.name=t -c user.email=t@t commit -q -m second
head=$(git -C "$repo" rev-parse HEAD)
write
[ "$(revision)" = "$head" ] || fail "clean: '$(revision)' is not $head"

# Unchanged revision: the file is left alone (no rebuild of what includes it).
before=$(stat -c %Y.%i "$out")
sleep 1
write
[ "$(stat -c %Y.%i "$out")" = "$before" ] || fail "rewritten though the revision did not change"

# A change to a document is not a change to the code; a change to src is.
echo more >> "$repo/NOTES.md"
write
[ "$(revision)" = "$head" ] || fail "docs change marked dirty: '$(revision)'"
echo 'int y;' >> "$repo/src/a.cpp"
write
[ "$(revision)" = "$head-dirty" ] || fail "code change not marked: '$(revision)'"
echo "ok: unknown, $head, unchanged file, $head-dirty"
