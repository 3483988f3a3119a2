#!/usr/bin/python3
"""Speaker BLEU computed with NLTK, independently of the C++ scorer (test_eval_bleu_r2r).

usage: nltk_bleu.py R2R_SPLIT.json GENERATED.json
Prints one JSON line: bleu, unpenalized_bleu (fractions), paths_scored, paths_skipped,
hypothesis_length, reference_length.

The procedure is Speaker-Follower's eval_speaker.py as the reference digest describes it
(sections 2.4 and 5.3): one hypothesis per path (the words of any of its instr_ids),
references = the path's first 3 instructions split by the R2R rules, paths with fewer than 3
instructions skipped; BLEU = nltk corpus_bleu with default weights and no smoothing.
"""
import json
import re
import string
import sys

from nltk.translate.bleu_score import brevity_penalty, closest_ref_length, corpus_bleu

REFERENCES_PER_PATH = 3


def r2r_tokens(sentence):
    """Split on runs of non-word characters (kept), strip and lower-case the pieces, drop empty
    ones; a punctuation-only piece becomes single characters unless it is all full stops."""
    tokens = []
    for piece in re.split(r"(\W+)", sentence.strip()):
        piece = piece.strip().lower()
        if not piece:
            continue
        punctuation_only = all(ch in string.punctuation for ch in piece)
        if punctuation_only and set(piece) != {"."}:
            tokens.extend(piece)
        else:
            tokens.append(piece)
    return tokens


def main(split_file, generated_file):
    with open(split_file, encoding="utf-8") as f:
        split = json.load(f)
    with open(generated_file, encoding="utf-8") as f:
        generated = json.load(f)
    hypothesis_of = {}
    for instr_id, entry in generated.items():
        hypothesis_of.setdefault(int(instr_id.rsplit("_", 1)[0]), entry["words"])
    references, hypotheses, skipped = [], [], 0
    for item in split:
        first = item["instructions"][:REFERENCES_PER_PATH]
        if len(first) < REFERENCES_PER_PATH:
            skipped += 1
            continue
        references.append([r2r_tokens(sentence) for sentence in first])
        hypotheses.append(hypothesis_of[item["path_id"]])
    bleu = corpus_bleu(references, hypotheses)
    c = sum(len(h) for h in hypotheses)
    r = sum(closest_ref_length(refs, len(h)) for refs, h in zip(references, hypotheses))
    print(json.dumps({
        "bleu": bleu,
        "unpenalized_bleu": bleu / brevity_penalty(r, c),
        "paths_scored": len(hypotheses),
        "paths_skipped": skipped,
        "hypothesis_length": c,
        "reference_length": r,
    }))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
