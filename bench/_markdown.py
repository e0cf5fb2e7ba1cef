"""Markdown output of the benchmarks, for docs/benchmarks.md and docs/results.md.

With ``--markdown`` every script in bench/ prints its tables as markdown, after one line
that names the command that made them, the commit (``git rev-parse --short HEAD`` when the
script started, marked when the working tree then had uncommitted changes to tracked files)
and the machine's core count (``os.cpu_count()``). Pasted into the docs as printed, a table then says how to reproduce it.
"""

from __future__ import annotations

import argparse

import os
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _commit() -> str:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, check=True,
                              capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=REPO, check=True, capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (" with uncommitted changes" if dirty.strip() else "")


#: the commit when the script started (this module is imported first thing)
_AT_START = _commit()


def commit() -> str:
    """The checkout's short commit hash when the script started, or ``unknown`` outside a git
    checkout."""
    return _AT_START


def command(argv: Sequence[str] | None = None) -> str:
    """The command line of this run: ``python bench/<script>.py ARGS``."""
    script = Path(sys.argv[0]).resolve()
    try:
        name = script.relative_to(REPO).as_posix()
    except ValueError:
        name = script.name
    args = list(sys.argv[1:] if argv is None else argv)
    return "python " + shlex.join([name, *args])


def provenance(argv: Sequence[str] | None = None) -> str:
    """``Command: `...`; commit `abc1234`; N cores.`` (one markdown line)."""
    return f"Command: `{command(argv)}`; commit `{commit()}`; {os.cpu_count()} cores."


def table(header: Sequence[str], rows: Sequence[Sequence[object]],
          align: str | None = None) -> str:
    """A markdown table; `align` has one letter per column, ``l`` or ``r`` (default: the
    first column left, the others right)."""
    align = align or "l" + "r" * (len(header) - 1)
    rule = ["---:" if a == "r" else "---" for a in align]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(rule) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def sizes_parser(doc: str, sizes: Sequence[int]) -> argparse.ArgumentParser:
    """The arguments of a bench over data-set sizes: ``--sizes N ...`` (default `sizes`) and
    ``--markdown``; the description is the first line of `doc`."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=list(sizes))
    ap.add_argument("--markdown", action="store_true",
                    help="print the table as markdown, after the command, the commit and the "
                    "core count")
    return ap
