#!/usr/bin/python3
"""Times one agent's full training iteration (rollout + backward + clip + optimiser step) in a
PyTorch-eager re-implementation of our C++ agent (bench/python; NOT the reference code).

  /usr/bin/python3 bench/python/train_step.py --recipe recipes/seq2seq.json \
      --data data/synthetic_r2r [--set k=v]... [--iters 20] [--warmup 3] [--threads 1] \
      [--seed 1] [--feature-dim N]

Prints one JSON line on stdout; progress goes to stderr. Bad input exits 2.
"""

import argparse
import importlib
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import torch  # noqa: E402

import step_env as se  # noqa: E402

MODULES = {
    "seq2seq": "seq2seq",
    "follower": "follower",
    "speaker": "speaker",
    "envdrop": "envdrop",
    "envdrop_speaker": "envdrop_speaker",
}


def main(argv=None):
    parser = se.add_common_args(argparse.ArgumentParser(description=__doc__.split("\n")[0]))
    parser.add_argument("--no-preload", action="store_true",
                        help="load graphs and features on first use, inside the timed steps")
    args = parser.parse_args(argv)
    try:
        recipe = se.load_recipe(args.recipe, args.sets)
        kind = se.recipe_get(recipe, "agent.kind")
        if kind not in MODULES:
            raise se.InputError("%s: agent.kind %r is not one of %s"
                                % (args.recipe, kind, ", ".join(MODULES)))
        data_dir = args.data or se.recipe_get(recipe, "data.dir")
        se.init_runtime(args)
        world = se.World(data_dir, args.feature_dim)
        vocab = se.Vocab(world.train, int(se.recipe_get(recipe, "tokenizer.min_count")),
                         int(se.recipe_get(recipe, "tokenizer.max_length")))
        try:
            module = importlib.import_module(MODULES[kind])
        except ImportError as e:
            raise se.InputError("bench/python/%s.py: cannot import the %s re-implementation (%s)"
                                % (MODULES[kind], kind, e))
        se.log("agent %s, vocab %d, feature_dim %d, %d train episodes, threads %d"
               % (kind, vocab.size, world.feature_dim, len(world.train), torch.get_num_threads()))
        if not args.no_preload:
            t0 = time.perf_counter()
            world.preload()
            se.log("preloaded graphs, navigable tables and features in %.1f s"
                   % (time.perf_counter() - t0))
        agent = module.build(recipe, world, vocab, args)
        params = sum(p.numel() for p in agent.parameters())
        se.log("parameters %d" % params)
        result = se.measure(agent.step, args.warmup, args.iters)
    except se.InputError as e:
        print("error: %s" % e, file=sys.stderr)
        return 2
    out = {
        "implementation": "pytorch-eager re-implementation (bench/python), not the reference code",
        "recipe": args.recipe,
        "agent": kind,
        "threads": args.threads,
        "torch": torch.__version__,
        "params": params,
        "vocab_size": vocab.size,
        "feature_dim": world.feature_dim,
        "batch_size": int(se.recipe_get(recipe, "train.batch_size")),
        "iters": args.iters,
        "warmup": args.warmup,
        "seconds_per_iter": result["seconds_per_iter"],
        "median_s": result["median_s"],
        "cpu_seconds_per_iter": result["cpu_seconds_per_iter"],
        "median_cpu_s": result["median_cpu_s"],
        "peak_rss_mb": result["peak_rss_mb"],
        "steps_per_iter": result["steps_per_iter"],
        "cpu_ms_per_step": result["cpu_ms_per_step"],
        "losses": result["losses"],
        "preloaded": not args.no_preload,
        "options": getattr(agent, "options", {}),
    }
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
