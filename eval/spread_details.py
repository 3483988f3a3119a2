#!/usr/bin/env python3
"""Per-seed details of eval/run_rerun_spread.sh (stdlib only): where the two kernel builds'
training first diverges, which checkpoint each run selected, and each decoded SR.

    python3 eval/spread_details.py RUNS_DIR > details.md
RUNS_DIR holds native_s<seed>/ and portable_s<seed>/ runs with decoded/<checkpoint>_<split>.txt
(vln_eval's printed report)."""
import json
import pathlib
import re
import sys

SPLITS = ["val_seen", "val_unseen", "test"]


def train_losses(run):
    losses = {}
    for line in (run / "log.jsonl").read_text().splitlines():
        record = json.loads(line)
        if record.get("type") == "train":
            losses[record["iter"]] = record["loss_total"]
    return losses


def selection(run):
    for line in (run / "log.jsonl").read_text().splitlines():
        record = json.loads(line)
        if record.get("type") == "selection":
            return record
    raise SystemExit(f"{run}/log.jsonl: no selection record (the run did not finish)")


def decoded_sr(run, checkpoint, split):
    text = (run / "decoded" / f"{checkpoint}_{split}.txt").read_text()
    match = re.search(r"^\s*SR\s+([0-9.]+)", text, re.MULTILINE)
    if not match:
        raise SystemExit(f"{run}/decoded/{checkpoint}_{split}.txt: no SR line")
    return float(match.group(1))


def first_divergence(a, b):
    for it in sorted(set(a) & set(b)):
        if a[it] != b[it]:
            return it, abs(a[it] - b[it]) / abs(a[it])
    return None, 0.0


def main():
    runs = pathlib.Path(sys.argv[1])
    seeds = sorted(int(p.name.split("_s")[1]) for p in runs.glob("native_s*") if p.is_dir())
    header = ["seed", "losses first differ at iter (relative gap)",
              "selected iter native / portable"]
    for split in SPLITS:
        header.append(f"{split} SR selected native / portable")
        header.append(f"{split} SR last native / portable")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for seed in seeds:
        native, portable = runs / f"native_s{seed}", runs / f"portable_s{seed}"
        it, gap = first_divergence(train_losses(native), train_losses(portable))
        cells = [str(seed), "never" if it is None else f"{it} ({gap:.1e})",
                 f"{selection(native)['selected']['iteration']} / "
                 f"{selection(portable)['selected']['iteration']}"]
        for split in SPLITS:
            for checkpoint in ("best", "last"):
                cells.append(f"{100 * decoded_sr(native, checkpoint, split):.1f} / "
                             f"{100 * decoded_sr(portable, checkpoint, split):.1f}")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
