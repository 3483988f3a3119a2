#!/usr/bin/env python3
"""The plateau table (issue 27): for every runs/plateau/<recipe>_s<seed>_i<iters> run, its
selected checkpoint's SR (or a speaker's BLEU) on val_seen, val_unseen and test, the budget's
training time, and the gain over half the budget. Markdown on stdout.
    python3 eval/plateau/summary.py [runs/plateau]"""
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from summary_scores import score  # noqa: E402

root = sys.argv[1] if len(sys.argv) > 1 else "runs/plateau"
SPLITS = ("val_seen", "val_unseen", "test")


def seconds(train_log):
    """Training seconds of an uninterrupted run; a resumed run reports only its last segment,
    so it has none (the table says "resumed")."""
    text = open(train_log).read()
    if "resuming " in text:
        return "resumed"
    m = re.search(r"trained \d+ iterations in ([0-9.]+) s", text)
    return float(m.group(1)) if m else None


runs = {}
for name in sorted(os.listdir(root)):
    m = re.fullmatch(r"(.+)_s(\d+)_i(\d+)", name)
    if not m or not os.path.isdir(os.path.join(root, name)):
        continue
    recipe, seed, iters = m.group(1), int(m.group(2)), int(m.group(3))
    row = {s: score(os.path.join(root, f"{name}.eval_{s}.txt")) for s in SPLITS}
    log = os.path.join(root, f"{name}.train.log")
    row["seconds"] = seconds(log) if os.path.exists(log) else None
    runs[(recipe, seed, iters)] = row

print("| recipe | seed | iterations | val_seen | val_unseen | test | val_unseen gain over half "
      "the budget | training time |")
print("|---|---|---|---|---|---|---|---|")
for (recipe, seed, iters), row in sorted(runs.items()):
    def cell(v):
        return "" if v is None else f"{v:.1f}"
    half = runs.get((recipe, seed, iters // 2), {}).get("val_unseen")
    gain = "" if half is None or row["val_unseen"] is None else f"{row['val_unseen'] - half:+.1f}"
    t = row["seconds"] if isinstance(row["seconds"], str) else (
        "" if row["seconds"] is None else f"{row['seconds'] / 60:.0f} min")
    print(f"| {recipe} | {seed} | {iters} | {cell(row['val_seen'])} | {cell(row['val_unseen'])} "
          f"| {cell(row['test'])} | {gain} | {t} |")
