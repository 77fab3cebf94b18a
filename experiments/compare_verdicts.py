#!/usr/bin/env python3
"""The claims' verdicts of two generated results blocks side by side.

    git show be797ae:README.md > /tmp/README_old.md
    python experiments/compare_verdicts.py /tmp/README_old.md README.md --labels "Drake 1.51.1,Drake 1.58.0"

Reads the block between ``<!-- results:begin -->`` and ``<!-- results:end -->`` of each file
(experiments/claims_table.py --write-readme writes it) and prints one markdown row a claim of
the second: each sensing and protocol column's verdicts per task (ideal / ideal, paper's
protocol / realistic / realistic, paper's protocol), and whether a verdict of a task both
blocks have changed. Exit codes:
drake_tactile/cli.py.
"""

import argparse
import re
import sys
from pathlib import Path

from drake_tactile.cli import InputError, run

BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
VERDICT = re.compile(r"(\w+): \*\*([a-z ]+)\*\*")


def block_verdicts(text: str, name: str = "the file") -> dict[str, list[str]]:
    """{claim id: one 'task verdict; ...' string per column} of a results block."""
    if BEGIN not in text or END not in text:
        raise InputError(f"{name}: no results block ({BEGIN} ... {END})")
    block = text[text.index(BEGIN):text.index(END)]
    out: dict[str, list[str]] = {}
    for line in block.splitlines():
        if not line.startswith("| C"):
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        out[cells[0].split(":")[0]] = ["; ".join(f"{t} {v}" for t, v in VERDICT.findall(c)) for c in cells[1:]]
    if not out:
        raise InputError(f"{name}: its results block has no claim rows")
    return out


def _by_task(column: str) -> dict[str, str]:
    return dict(entry.split(" ", 1) for entry in column.split("; ") if entry)


def changed(before: list[str], after: list[str]) -> str:
    """'no', 'yes' (a verdict of a task both have differs), or 'no (new: TASKS)' where the
    second adds tasks and agrees on the rest."""
    added: set[str] = set()
    for col_a, col_b in zip(before, after):
        a, b = _by_task(col_a), _by_task(col_b)
        if any(a[t] != b[t] for t in a.keys() & b.keys()) or a.keys() - b.keys():
            return "yes"
        added |= b.keys() - a.keys()
    if len(before) != len(after):
        return "yes"
    return f"no (new: {', '.join(sorted(added))})" if added else "no"


def table(old: dict, new: dict, labels=("first", "second")) -> str:
    rows = [f"| claim | {labels[0]} | {labels[1]} | changed |", "| --- | --- | --- | --- |"]
    show = lambda c: " / ".join(x or "-" for x in c)
    for cid, cols in new.items():
        before = old.get(cid)
        rows.append(f"| {cid} | {show(before) if before else '(not in it)'} | {show(cols)} | "
                    f"{changed(before, cols) if before else 'new claim'} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    return run(_main, argv, tool="compare_verdicts")


def _main(argv) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("first", type=Path)
    p.add_argument("second", type=Path)
    p.add_argument("--labels", default="first,second", help="the two columns' names, comma-separated")
    args = p.parse_args(argv)
    labels = [x.strip() for x in args.labels.split(",")]
    if len(labels) != 2 or not all(labels):
        raise InputError(f"--labels: expected two comma-separated names, got {args.labels!r}")
    blocks = []
    for path in (args.first, args.second):
        if not path.is_file():
            raise InputError(f"{path}: no such file")
        blocks.append(block_verdicts(path.read_text(), str(path)))
    print(table(*blocks, labels=labels))
    return 0


if __name__ == "__main__":
    sys.exit(main())
