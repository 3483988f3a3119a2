"""vln.score_results equals `vln_eval --json` on the same results (a file, or the same entries
as a list), with and without --all-instructions; a bad results file raises vln.DataError with
the message vln_eval prints.

usage: test_scoring.py VLN_EVAL DATASET_DIR HAND_RESULTS_JSON
"""
import json
import os
import sys
import tempfile

import vln
from support import check, run_cli


def cli_report(vln_eval, results, split, dataset, *flags):
    code, out, err = run_cli([vln_eval, "--results", results, "--split", split, "--data",
                              dataset, "--json", *flags])
    check(code == 0, "vln_eval failed (%d): %s" % (code, err))
    return json.loads(out)


def stop_results(dataset, split):
    """A stop agent's results for every instruction of the split (4 of val_unseen's paths
    have 3 instructions, path 5 a fourth)."""
    with open(os.path.join(dataset, "R2R_%s.json" % split)) as f:
        paths = json.load(f)
    return [{"instr_id": "%s_%d" % (p["path_id"], k),
             "trajectory": [[p["path"][0], p["heading"], 0.0]]}
            for p in paths for k in range(len(p["instructions"]))]


def main(vln_eval, dataset, hand_results):
    report = vln.score_results(hand_results, "val_seen", dataset)
    check(report == cli_report(vln_eval, hand_results, "val_seen", dataset),
          "score_results(file) != vln_eval --json")
    check(report["summary"]["success_rate"] == 2 / 3, "hand results: SR %r, expected 2/3"
          % report["summary"]["success_rate"])
    summary_only = vln.score_results(hand_results, "val_seen", dataset, per_episode=False)
    check("per_episode" not in summary_only and summary_only["summary"] == report["summary"],
          "per_episode=False")
    with tempfile.TemporaryDirectory() as tmp:
        entries = stop_results(dataset, "val_unseen")
        path = os.path.join(tmp, "stop.json")
        with open(path, "w") as f:
            json.dump(entries, f)
        for flags, kwargs in (((), {}), (("--all-instructions",), {"all_instructions": True})):
            cli = cli_report(vln_eval, path, "val_unseen", dataset, *flags)
            check(vln.score_results(entries, "val_unseen", dataset, **kwargs) == cli,
                  "score_results(list, %s) != vln_eval --json %s" % (kwargs, flags))
            check(vln.score_results(path, "val_unseen", dataset, **kwargs) == cli,
                  "score_results(file, %s) != vln_eval --json %s" % (kwargs, flags))
        check(cli["episodes"] == 7, "--all-instructions scored %d episodes" % cli["episodes"])
        entries[0]["trajectory"].append(["vpZZ", 0.0, 0.0])
        with open(path, "w") as f:
            json.dump(entries, f)
        code, _, err = run_cli([vln_eval, "--results", path, "--split", "val_unseen",
                                "--data", dataset])
        check(code == 2, "vln_eval on a bad results file exited %d" % code)
        try:
            vln.score_results(path, "val_unseen", dataset)
            check(False, "a bad results file was scored")
        except vln.DataError as error:
            check(str(error) in err and "vpZZ" in str(error),
                  "DataError %r is not vln_eval's message %r" % (str(error), err))
            check(error.file == path, "DataError.file is %r" % error.file)
    for call, needle in ((lambda: vln.score_results(hand_results, "nosuch", dataset), "nosuch"),
                         (lambda: vln.score_results("/nonexistent.json", "val_seen", dataset),
                          "/nonexistent.json")):
        try:
            call()
            check(False, "expected vln.DataError naming %s" % needle)
        except vln.DataError as error:
            check(needle in str(error), "%r lacks %r" % (str(error), needle))
    print("score_results == vln_eval --json: ok")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
