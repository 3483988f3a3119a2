"""Reading a plateau run's vln_eval report (summary.py, profile_chart.py)."""
import os
import re


def score(path):
    """SR x100 or BLEU from a vln_eval report file; None when absent."""
    if not os.path.exists(path):
        return None
    text = open(path).read()
    m = re.search(r"^\s+SR\s+([0-9.]+)", text, re.M)
    if m:
        return 100 * float(m.group(1))
    m = re.search(r"bleu\s+([0-9.]+)", text)
    return float(m.group(1)) if m else None
