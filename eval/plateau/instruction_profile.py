#!/usr/bin/python3
"""How complete the instructions are (issue 27: "instructions as incomplete as R2R's"), measured
alike on real R2R and on a synthetic world: words per instruction, vocabulary, the path's
turns (heading changes over 55 degrees at a viewpoint, and the start's turn from the given
heading to the first hop) against the turn words an instruction uses ("left", "right",
"around"), and how often it names a stop. Markdown on stdout.
    /usr/bin/python3 eval/plateau/instruction_profile.py [--split train]
        [--r2r ../shared/data/r2r --r2r-connectivity ../shared/data/connectivity]
        [--synthetic data/synthetic_r2r [--synthetic data/synthetic_r2r_terse ...]]
Each --synthetic world is a column, headed by its directory's name."""
import argparse
import collections
import json
import math
import os
import statistics
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "../../bench/python"))
import step_env as se  # noqa: E402  (its tokenizer and connectivity graphs)

TURN_DEGREES = 55.0
TURN_WORDS = ("left", "right", "around")


def hop_heading(g, a, b):
    """MatterSim heading of the hop a -> b: clockwise from +y, in degrees."""
    d = g.pos[g.index[b]] - g.pos[g.index[a]]
    return math.degrees(math.atan2(d[0], d[1]))


def turn(a, b):
    return abs((b - a + 180.0) % 360.0 - 180.0)


def path_turns(g, item):
    path = item["path"]
    headings = [hop_heading(g, a, b) for a, b in zip(path, path[1:])]
    turns = int(turn(math.degrees(item["heading"]), headings[0]) > TURN_DEGREES)
    return turns + sum(turn(a, b) > TURN_DEGREES for a, b in zip(headings, headings[1:]))


def profile(split_file, connectivity):
    items = json.load(open(split_file))
    graphs = {}
    words, turn_words, turns, stops, vocabulary = [], [], [], 0, collections.Counter()
    for item in items:
        if item["scan"] not in graphs:
            path = os.path.join(connectivity, f"{item['scan']}_connectivity.json")
            graphs[item["scan"]] = se.ScanGraph(item["scan"], json.load(open(path)), path)
        t = path_turns(graphs[item["scan"]], item)
        for instruction in item["instructions"]:
            tokens = [w.lower() for w in se.split_sentence(instruction) if w.isalpha()]
            vocabulary.update(tokens)
            words.append(len(tokens))
            turn_words.append(sum(tokens.count(w) for w in TURN_WORDS))
            turns.append(t)
            stops += any(w in ("stop", "wait") for w in tokens)
    n = len(words)
    return {
        "instructions": f"{n:,}",
        "words": f"{statistics.mean(words):.1f} (median {statistics.median(words):.0f})",
        "vocabulary": f"{len(vocabulary):,} ({sum(c >= 5 for c in vocabulary.values()):,} seen 5+ times)",
        "path turns over 55 degrees": f"{statistics.mean(turns):.2f}",
        "turn words per instruction": f"{statistics.mean(turn_words):.2f}",
        "turn words per path turn": f"{sum(turn_words) / max(1, sum(turns)):.2f}",
        "instructions naming a stop": f"{100.0 * stops / n:.0f} %",
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", default="train")
    parser.add_argument("--r2r", default="../shared/data/r2r")
    parser.add_argument("--r2r-connectivity", default="../shared/data/connectivity")
    parser.add_argument("--synthetic", action="append",
                        help="a synthetic world directory (repeatable; default data/synthetic_r2r)")
    args = parser.parse_args()
    worlds = args.synthetic or ["data/synthetic_r2r"]
    sources = [("R2R", args.r2r, args.r2r_connectivity)]
    sources += [(os.path.basename(os.path.normpath(w)), w, os.path.join(w, "connectivity"))
                for w in worlds]
    columns = {}
    for name, split_dir, connectivity in sources:
        split_file = os.path.join(split_dir, f"R2R_{args.split}.json")
        if not os.path.isfile(split_file):
            print(f"{split_file}: not found", file=sys.stderr)
            sys.exit(2)
        columns[name] = profile(split_file, connectivity)
    print(f"| {args.split} | " + " | ".join(columns) + " |")
    print("|---|" + "---|" * len(columns))
    for key in next(iter(columns.values())):
        print(f"| {key} | " + " | ".join(c[key] for c in columns.values()) + " |")


if __name__ == "__main__":
    main()
