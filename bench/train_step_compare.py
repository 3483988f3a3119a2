#!/usr/bin/python3
"""vln's training step beside PyTorch eager running the same network and step (issue 28).

For each recipe, ROUNDS alternating rounds of: one vln_bench process (BM_TrainStep/<recipe>,
20 timed iterations after 3 warm-up ones) and one bench/python/train_step.py process per eager
style (the same iterations), all with the same thread count. Each process reports the median
seconds per iteration (process CPU time, which a loaded machine inflates least, and wall time);
the table gives the median over rounds and the ratio eager / vln. The Python side is a
re-implementation written here from the digest's architectures and our networks (equal
parameter counts, checked), not the reference code: style "reference" computes the network the
way the reference code bases do (packed nn.LSTM encoders, every attention row projected, the
speaker decoded word by word), style "matched" the way our C++ does.

    /usr/bin/python3 bench/train_step_compare.py [--recipes seq2seq,follower,...]
        [--rounds 3] [--threads 1] [--styles reference,matched] [--bin build/bin]
        [--data data/synthetic_r2r] [--json OUT.json]

Markdown on stdout, progress on stderr. The _r2r_reference recipes run at their sizes on the
synthetic world with random 2048-d features (vln_bench: train scans' viewpoints; Python: the same
dimension)."""
import argparse
import json
import os
import statistics
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SYNTHETIC = ["seq2seq", "follower", "speaker", "envdrop_il_rl", "envdrop_speaker"]
REFERENCE = [r + "_r2r_reference" for r in ("seq2seq", "follower", "speaker")] + [
    "envdrop_r2r_reference", "envdrop_speaker_r2r_reference"]


def log(message):
    print(message, file=sys.stderr, flush=True)


def fail(message):
    log(message)
    sys.exit(2)


def run_vln(args, recipe):
    name = f"BM_TrainStep/{recipe}/threads:{args.threads}/"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", VLN_BENCH_DATA=os.path.abspath(args.data))
    out = subprocess.run([os.path.join(args.bin, "vln_bench"), f"--benchmark_filter={name}",
                          "--benchmark_format=json"], capture_output=True, text=True, env=env)
    try:
        bench = [b for b in json.loads(out.stdout)["benchmarks"] if b["name"].startswith(name)]
        counters = bench[0]
    except (ValueError, KeyError, IndexError):
        fail(f"vln_bench {name}: no result (exit {out.returncode}): {out.stderr[-2000:]}")
    if counters.get("error_occurred"):
        fail(f"vln_bench {name}: {counters.get('error_message')}")
    return {"cpu": counters["median_cpu_s"], "wall": counters["median_s"],
            "params": int(counters["params"]), "rss": counters["peak_rss_mb"],
            "steps": counters.get("steps"), "ms_per_step": counters.get("cpu_ms_per_step")}


def run_eager(args, recipe, style):
    command = ["/usr/bin/python3", os.path.join(ROOT, "bench/python/train_step.py"),
               "--recipe", os.path.join(ROOT, "recipes", recipe + ".json"), "--data", args.data,
               "--iters", "20", "--warmup", "3", "--threads", str(args.threads),
               "--set", f'bench.style="{style}"']
    if recipe.endswith("_r2r_reference"):
        command += ["--feature-dim", "2048"]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    out = subprocess.run(command, capture_output=True, text=True, env=env)
    try:
        result = json.loads(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        fail(f"{' '.join(command)}: no result (exit {out.returncode}): {out.stderr[-2000:]}")
    steps = result.get("steps_per_iter") or []
    return {"cpu": result["median_cpu_s"], "wall": result["median_s"],
            "params": int(result["params"]), "rss": result.get("peak_rss_mb"),
            "steps": statistics.mean(steps) if steps else None,
            "ms_per_step": result.get("cpu_ms_per_step")}


def print_per_step(rows, styles):
    """Sampled rollouts end where each side's random policy stops them, so an iteration's work
    differs between the sides; per decoder step (CPU ms over all timed iterations / their
    steps, median over rounds) it does not."""
    stepped = [r for r in rows if all(x["ms_per_step"] for k in ["vln"] + styles
                                      for x in r[3][k])]
    if not stepped:
        return
    print("\nPer decoder step (the rollout's decoder calls), CPU ms; mean steps per iteration "
          "in brackets\n")
    header = "| recipe | vln | " + " | ".join(f"eager ({s}) | speed-up vs {s}"
                                              for s in styles) + " |"
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for recipe, _, _, rounds in stepped:
        ms = {k: statistics.median(x["ms_per_step"] for x in v) for k, v in rounds.items()}
        steps = {k: statistics.mean(x["steps"] for x in v) for k, v in rounds.items()}
        cells = [recipe, f"{ms['vln']:.1f} ({steps['vln']:.1f})"]
        for s in styles:
            cells += [f"{ms[s]:.1f} ({steps[s]:.1f})", f"{ms[s] / ms['vln']:.2f}x"]
        print("| " + " | ".join(cells) + " |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--recipes", default=",".join(SYNTHETIC + REFERENCE))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--styles", default="reference,matched")
    parser.add_argument("--bin", default=os.path.join(ROOT, "build/bin"))
    parser.add_argument("--data", default=os.path.join(ROOT, "data/synthetic_r2r"))
    parser.add_argument("--json", help="also write every round's numbers here")
    args = parser.parse_args()
    if not os.path.exists(os.path.join(args.data, "R2R_train.json")):
        fail(f"{args.data}: no R2R_train.json (vln_world build --preset r2r --seed 1 --out ...)")
    styles = args.styles.split(",")
    rows, everything = [], {}
    for recipe in args.recipes.split(","):
        if not os.path.exists(os.path.join(ROOT, "recipes", recipe + ".json")):
            fail(f"recipes/{recipe}.json: no such recipe (--recipes)")
        rounds = {"vln": [], **{s: [] for s in styles}}
        for r in range(args.rounds):  # alternating, so drifts in load hit every side alike
            log(f"{recipe}: round {r + 1}/{args.rounds}")
            rounds["vln"].append(run_vln(args, recipe))
            for style in styles:
                rounds[style].append(run_eager(args, recipe, style))
        everything[recipe] = rounds
        med = {k: {m: statistics.median(x[m] for x in v) for m in ("cpu", "wall")}
               for k, v in rounds.items()}
        params = {k: v[0]["params"] for k, v in rounds.items()}
        if len(set(params.values())) != 1:
            fail(f"{recipe}: parameter counts differ: {params}")
        rows.append((recipe, params["vln"], med, rounds))
    print(f"Training step, {args.threads} thread(s), median over {args.rounds} alternating "
          "rounds of each process's median CPU seconds per iteration (wall in brackets)\n")
    header = "| recipe | parameters | vln | " + " | ".join(
        f"eager ({s}) | speed-up vs {s}" for s in styles) + " | peak RSS MB vln / eager |"
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for recipe, params, med, rounds in rows:
        cells = [recipe, f"{params:,}", f"{med['vln']['cpu']:.3f} ({med['vln']['wall']:.3f})"]
        for s in styles:
            cells.append(f"{med[s]['cpu']:.3f} ({med[s]['wall']:.3f})")
            cells.append(f"{med[s]['cpu'] / med['vln']['cpu']:.2f}x")
        eager_rss = [x["rss"] for s in styles for x in rounds[s] if x["rss"] is not None]
        cells.append(f"{max(x['rss'] for x in rounds['vln']):.0f} / "
                     + (f"{max(eager_rss):.0f}" if eager_rss else "-"))
        print("| " + " | ".join(cells) + " |")
    print_per_step(rows, styles)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"threads": args.threads, "rounds": everything}, f, indent=1)


if __name__ == "__main__":
    main()
