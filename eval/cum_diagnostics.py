#!/usr/bin/env python3
"""Summarise the causal diagnostics of training runs from their log.jsonl (issue 14).

usage: cum_diagnostics.py RUNS_DIR NAME [NAME ...]
For each run RUNS_DIR/NAME: the imitation and causal terms, the causal predictor's R^2
(standardised target) and R^2 against the copy baseline (h_v,t+1 = h_v,t), averaged over the
last 10 % of iterations; the causal/imitation gradient-norm ratio on the parameters both terms
reach (every causal.diagnostic_interval iterations), first and last 10 % means; collapsed
dimensions of the learned representation at the last measurement; the selected checkpoint.
"""
import json
import math
import sys


def mean(values):
    values = [v for v in values if v is not None and not math.isnan(v)]
    return sum(values) / len(values) if values else float("nan")


def tail(records, fraction=0.1):
    n = max(1, int(len(records) * fraction))
    return records[-n:]


def head(records, fraction=0.1):
    n = max(1, int(len(records) * fraction))
    return records[:n]


def fmt(v, digits=3):
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def summarise(run_dir):
    lines = [json.loads(l) for l in open(f"{run_dir}/log.jsonl")]
    train = [l for l in lines if l["type"] == "train"]
    diag = [l for l in train if "causal_grad_ratio" in l]
    selection = [l for l in lines if l["type"] == "selection"]
    last = tail(train)
    row = {
        "il": mean([l["loss_il"] for l in last]),
        "causal": mean([l.get("loss_causal") for l in last]),
        "r2": mean([l.get("causal_r2") for l in last]),
        "r2_copy": mean([l.get("causal_r2_vs_copy") for l in last]),
        "ratio_first": mean([l["causal_grad_ratio"] for l in head(diag)]) if diag else None,
        "ratio_last": mean([l["causal_grad_ratio"] for l in tail(diag)]) if diag else None,
        "shared": diag[-1]["causal_shared_parameters"] if diag else None,
        "collapsed": (f"{diag[-1]['collapsed_dims']}/{diag[-1]['representation_dims']}"
                      if diag and "collapsed_dims" in diag[-1] else "-"),
        "selected": selection[-1]["selected"]["iteration"] if selection else None,
    }
    return row


def main():
    runs, names = sys.argv[1], sys.argv[2:]
    print("| run | loss_il | loss_causal | R^2 | R^2 vs copy | grad ratio (first 10 %) "
          "| grad ratio (last 10 %) | shared params | collapsed dims | selected iter |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        r = summarise(f"{runs}/{name}")
        shared = "-" if r["shared"] is None else str(r["shared"])
        print(f"| {name} | {fmt(r['il'])} | {fmt(r['causal'])} | {fmt(r['r2'])} "
              f"| {fmt(r['r2_copy'])} | {fmt(r['ratio_first'], 4)} | {fmt(r['ratio_last'], 4)} "
              f"| {shared} | {r['collapsed']} | {r['selected']} |")
    print("\nLosses and R^2: means over the last 10 % of iterations (train batches, dropout on);"
          " gradient ratio: ||grad alpha*L_causal|| / ||grad L_il|| on the parameters both"
          " terms reach, measured every causal.diagnostic_interval iterations.")


if __name__ == "__main__":
    main()
