#!/usr/bin/python3
"""How far val_unseen and test SR of one run may differ by the draw of houses alone (issue 27's
"test within 3 points of val_unseen"). Per split: SR over the official instructions
(<path_id>_0..2, success = goal within 3 m along the graph, as vln_eval), and a 95 % bootstrap
interval over houses (scans resampled with replacement, seed 1); then test - val_unseen with
the interval of that difference (the two splits' houses resampled independently).
    /usr/bin/python3 eval/plateau/house_bootstrap.py RUN... [--data data/synthetic_r2r]"""
import argparse
import json
import os
import random
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../bench/python"))
import step_env as se  # noqa: E402  (its connectivity graphs and Dijkstra)

RESAMPLES = 2000


def successes_by_house(world, run, split):
    path = os.path.join(world.data_dir, f"R2R_{split}.json")
    episodes = {f"{e['path_id']}_{k}": e for e in json.load(open(path)) for k in range(3)}
    houses = {}
    for r in json.load(open(os.path.join(run, f"results_{split}.json"))):
        e = episodes.get(r["instr_id"])
        if e is None:
            continue
        g = world.graph(e["scan"])
        d = g.distance(g.index[r["trajectory"][-1][0]], g.index[e["path"][-1]])
        houses.setdefault(e["scan"], []).append(d < 3.0)
    return houses


def sr(houses, keys):
    values = [x for k in keys for x in houses[k]]
    return 100.0 * sum(values) / len(values)


def interval(values):
    """The 2.5 % and 97.5 % points of the bootstrap draws."""
    v = sorted(values)
    return f"[{v[int(0.025 * len(v))]:.1f}, {v[int(0.975 * len(v)) - 1]:.1f}]"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--data", default="data/synthetic_r2r")
    args = parser.parse_args()
    world = se.World(args.data, feature_dim=1)
    print("| run | val_unseen SR [95 %] (houses) | test SR [95 %] (houses) | test - val_unseen [95 %] |")
    print("|---|---|---|---|")
    for run in args.runs:
        by_split = {s: successes_by_house(world, run, s) for s in ("val_unseen", "test")}
        rng = random.Random(1)
        draws = {s: [] for s in by_split}
        diffs = []
        for _ in range(RESAMPLES):
            one = {s: sr(h, [rng.choice(list(h)) for _ in h]) for s, h in by_split.items()}
            for s in one:
                draws[s].append(one[s])
            diffs.append(one["test"] - one["val_unseen"])
        cells = [f"{sr(h, list(h)):.1f} {interval(draws[s])} ({len(h)})" for s, h in by_split.items()]
        point = sr(by_split["test"], list(by_split["test"])) - sr(by_split["val_unseen"],
                                                                     list(by_split["val_unseen"]))
        print(f"| {os.path.basename(run.rstrip('/'))} | {cells[0]} | {cells[1]} | "
              f"{point:+.1f} {interval(diffs)} |")


if __name__ == "__main__":
    main()
