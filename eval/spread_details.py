#!/usr/bin/env python3
"""Per-seed details of eval/run_rerun_spread.sh (stdlib only): where each emulated machine's
training first diverges from this machine's, which checkpoint each run selected, and each
decoded SR.

    python3 eval/spread_details.py RUNS_DIR > details.md
RUNS_DIR holds native_s<seed>/, portable_s<seed>/ and generic_s<seed>/ runs with decoded/<checkpoint>_<split>.txt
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
    others = [c for c in ("portable", "generic") if (runs / f"{c}_s{seeds[0]}").is_dir()]
    configs = ["native"] + others
    names = " / ".join(configs)
    header = ["seed"] + [f"{c}: losses first differ from native at iter (relative gap)"
                         for c in others] + [f"selected iter {names}"]
    for split in SPLITS:
        header.append(f"{split} SR selected {names}")
        header.append(f"{split} SR last {names}")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for seed in seeds:
        run = {c: runs / f"{c}_s{seed}" for c in configs}
        cells = [str(seed)]
        for c in others:
            it, gap = first_divergence(train_losses(run["native"]), train_losses(run[c]))
            cells.append("never" if it is None else f"{it} ({gap:.1e})")
        cells.append(" / ".join(str(selection(run[c])["selected"]["iteration"]) for c in configs))
        for split in SPLITS:
            for checkpoint in ("best", "last"):
                cells.append(" / ".join(f"{100 * decoded_sr(run[c], checkpoint, split):.1f}"
                                        for c in configs))
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
