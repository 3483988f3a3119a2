#!/usr/bin/env python3
"""Compares two run_identity.sh outputs (issue 26): every hashed file must be byte-identical,
except (1) Seq2Seq's causal log.jsonl lines, which now carry causal_min_target_std (the one
deliberate change: Seq2Seq logs its causal statistics through add_causal_stats like the other
agents) and must be equal once it is removed, and (2) the *.pragmatic.json sidecars, which name
OUT's paths and must be equal once BEFORE/AFTER are replaced by one name.
    python3 compare.py BEFORE AFTER        (exit 1 on any other difference)"""
import json
import sys

before, after = sys.argv[1], sys.argv[2]


def hashes(root):
    out = {}
    for line in open(f"{root}/hashes.txt"):
        digest, path = line.split(maxsplit=1)
        out[path.strip()] = digest
    return out


a, b = hashes(before), hashes(after)
problems = sorted(set(a) ^ set(b))
explained = []
for path in sorted(set(a) & set(b)):
    if a[path] == b[path]:
        continue
    if path.endswith("log.jsonl") and "seq2seq" in path and "causal" in path:
        old = [json.loads(x) for x in open(f"{before}/{path}")]
        new = [json.loads(x) for x in open(f"{after}/{path}")]
        for record in new:
            record.pop("causal_min_target_std", None)
        (explained if old == new else problems).append(path)
    elif path.endswith(".pragmatic.json"):
        old = json.loads(open(f"{before}/{path}").read().replace(before, "OUT"))
        new = json.loads(open(f"{after}/{path}").read().replace(after, "OUT"))
        (explained if old == new else problems).append(path)
    else:
        problems.append(path)
print(f"{len(a)} files hashed; {len(a) - len(explained) - len(problems)} byte-identical; "
      f"{len(explained)} differ only as expected:")
for path in explained:
    print("  ", path)
if problems:
    print("UNEXPECTED differences:", *problems, sep="\n  ")
    sys.exit(1)
