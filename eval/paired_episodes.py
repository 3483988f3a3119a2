#!/usr/bin/env python3
"""Paired per-episode comparison of two decoded runs of the same seed (issue 14 study).

usage: paired_episodes.py VLN_EVAL DATA SPLIT BASELINE_RUN OTHER_RUN [LABEL]
Scores both runs' results_<SPLIT>.json with `vln_eval --json` (the official instruction rule)
and prints one markdown row: episodes n, SR of each, the SR difference (other - baseline) with
a 95 % interval from the paired per-episode differences (normal approximation, treating
instructions as independent - the three instructions of a path share it, so the interval is if
anything too narrow), McNemar's discordant counts (only the baseline succeeds / only the other),
and the NE difference with its paired 95 % interval. An interval that contains 0 means no
difference was detected at this n.
"""
import json
import math
import subprocess
import sys


def per_episode(vln_eval, data, split, run):
    out = subprocess.run([vln_eval, "--results", f"{run}/results_{split}.json", "--split", split,
                          "--data", data, "--json"], check=True, capture_output=True, text=True)
    return {e["instr_id"]: e for e in json.loads(out.stdout)["per_episode"]}


def paired(diffs):
    n = len(diffs)
    mean = sum(diffs) / n
    var = sum((d - mean) ** 2 for d in diffs) / (n - 1)
    half = 1.96 * math.sqrt(var / n)
    return mean, mean - half, mean + half


def main():
    vln_eval, data, split, base, other = sys.argv[1:6]
    label = sys.argv[6] if len(sys.argv) > 6 else f"{other} - {base}"
    a, b = per_episode(vln_eval, data, split, base), per_episode(vln_eval, data, split, other)
    ids = sorted(set(a) & set(b))
    assert len(ids) == len(a) == len(b), "the runs scored different episodes"
    sr_a = sum(a[i]["success"] for i in ids) / len(ids)
    sr_b = sum(b[i]["success"] for i in ids) / len(ids)
    d_sr = paired([float(b[i]["success"]) - float(a[i]["success"]) for i in ids])
    d_ne = paired([b[i]["nav_error"] - a[i]["nav_error"] for i in ids])
    only_a = sum(a[i]["success"] and not b[i]["success"] for i in ids)
    only_b = sum(b[i]["success"] and not a[i]["success"] for i in ids)
    print(f"| {label} | {split} | {len(ids)} | {100 * sr_a:.1f} | {100 * sr_b:.1f} "
          f"| {100 * d_sr[0]:+.1f} [{100 * d_sr[1]:+.1f}, {100 * d_sr[2]:+.1f}] "
          f"| {only_a} / {only_b} | {d_ne[0]:+.2f} [{d_ne[1]:+.2f}, {d_ne[2]:+.2f}] |")


if __name__ == "__main__":
    main()
