#!/usr/bin/env python3
"""Prints a vln_compare markdown table with only the named columns (header cells, in order).

usage: compact_table.py TABLE.md "col,col,..." [row-label-substring ...]
Rows whose label contains any of the given substrings are kept (all rows without them).
"""
import sys


def main():
    path, wanted = sys.argv[1], sys.argv[2].split(",")
    keep = sys.argv[3:]
    lines = [l for l in open(path) if l.startswith("|")]
    header = [c.strip() for c in lines[0].strip().strip("|").split("|")]
    index = [0] + [header.index(w) for w in wanted]
    print("| " + " | ".join(header[i] for i in index) + " |")
    print("|" + "---|" * len(index))
    for line in lines[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if keep and not any(k in cells[0] for k in keep):
            continue
        print("| " + " | ".join(cells[i] for i in index) + " |")


if __name__ == "__main__":
    main()
