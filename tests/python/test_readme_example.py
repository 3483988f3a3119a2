"""Runs the README's Python example (the code block after the marker naming this file) as
written, from a directory where data/synthetic_small is the given dataset, and checks that it
printed the evaluator's summary.

usage: test_readme_example.py README.md DATASET_DIR
"""
import ast
import os
import subprocess
import sys
import tempfile

from support import check

MARKER = "<!-- executed by tests/python/test_readme_example.py"


def example(readme):
    with open(readme) as f:
        text = f.read()
    start = text.find(MARKER)
    check(start >= 0, "%s has no example marked for this test" % readme)
    start = text.index("```python\n", start) + len("```python\n")
    return text[start:text.index("```", start)]


def main(readme, dataset):
    code = example(readme)
    with tempfile.TemporaryDirectory() as tmp:
        os.makedirs(os.path.join(tmp, "data"))
        os.symlink(os.path.abspath(dataset), os.path.join(tmp, "data", "synthetic_small"))
        script = os.path.join(tmp, "example.py")
        with open(script, "w") as f:
            f.write(code)
        proc = subprocess.run([sys.executable, script], cwd=tmp, capture_output=True, text=True)
    check(proc.returncode == 0, "the README example failed (%d):\n%s" % (proc.returncode,
                                                                        proc.stderr))
    summary = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    check(set(summary) >= {"success_rate", "spl", "nav_error", "ndtw"}, "printed %r" % summary)
    check(0.0 <= summary["success_rate"] <= 1.0, "success rate %r" % summary["success_rate"])
    print("README example (%d lines): %s" % (len(code.splitlines()), summary))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
