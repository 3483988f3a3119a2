#!/usr/bin/env python3
"""Self CPU time per operator from a LibTorch profiler trace (vln_bench with
VLN_BENCH_PROFILE=<file>): the time inside each op minus the ops it called, summed by name, and
the share of all op time. Markdown on stdout.
    python3 bench/op_profile.py TRACE.json [--top 25] [--per-iteration N]"""
import argparse
import collections
import json
import sys


def self_times(events):
    """{name: (self microseconds, calls)} from complete ("X") events, nesting by thread."""
    by_thread = collections.defaultdict(list)
    for e in events:
        if e.get("ph") == "X":
            by_thread[e.get("tid")].append(e)
    totals = collections.defaultdict(lambda: [0.0, 0])
    for evs in by_thread.values():
        evs.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack = []  # [end, name, child time]
        for e in evs:
            while stack and e["ts"] >= stack[-1][0]:
                end, name, child = stack.pop()
                totals[name][0] -= child
            if stack:
                stack[-1][2] += e["dur"]
            totals[e["name"]][0] += e["dur"]
            totals[e["name"]][1] += 1
            stack.append([e["ts"] + e["dur"], e["name"], 0.0])
        while stack:
            end, name, child = stack.pop()
            totals[name][0] -= child
    return totals


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trace")
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--per-iteration", type=int, default=20,
                        help="timed iterations the trace covers (vln_bench: 20)")
    args = parser.parse_args()
    try:
        events = json.load(open(args.trace))
    except (OSError, ValueError) as e:
        print(f"{args.trace}: not a readable profiler trace: {e}", file=sys.stderr)
        sys.exit(2)
    totals = self_times(events)
    all_time = sum(t for t, _ in totals.values())
    print(f"all op self time {all_time / 1e6 / args.per_iteration:.3f} s per iteration, "
          f"{sum(c for _, c in totals.values()) / args.per_iteration:.0f} op calls per iteration\n")
    print("| op | self ms / iteration | share | calls / iteration |")
    print("|---|---|---|---|")
    for name, (t, calls) in sorted(totals.items(), key=lambda kv: -kv[1][0])[: args.top]:
        print(f"| {name} | {t / 1e3 / args.per_iteration:.1f} | {100 * t / all_time:.1f} % | "
              f"{calls / args.per_iteration:.0f} |")


if __name__ == "__main__":
    main()
