"""The every-pair table of a distance store (``results/distances.csv``): time and peak memory
of writing it whole against in pieces, at data-set sizes up to FRGC's.

For each n: a random symmetric (n, n) matrix per part (``total``, ``start``, ``velocity``,
``length``, ``levels_used``, as the gather job holds them), n scans of n / 6 subjects, and
the CSV of all n (n - 1) / 2 pairs written

- ``whole``: `facegeo.eval.recognition.pairs_table` then one ``to_csv`` string, written at
  once (how the gather job wrote it before), and
- ``pieces``: `facegeo.eval.recognition.pairs_tables` (a million pairs a piece) into
  `facegeo.io.tables.write_table_pieces` (the gather job now),

each in a fresh process (peak resident memory of that process, less the matrices', which
both hold). The two files are checked to be the same bytes.

    python bench/pairs_table.py --markdown                 # n = 1000 2000 4000
    python bench/pairs_table.py --sizes 500 1000 --markdown
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from _markdown import provenance, table

CHILD = r"""
import hashlib, json, resource, sys, time
import numpy as np, pandas as pd
from facegeo.core.atomic import write_text
from facegeo.eval.recognition import pairs_table, pairs_tables
from facegeo.io.tables import write_table_pieces
n, mode, path = int(sys.argv[1]), sys.argv[2], sys.argv[3]
rng = np.random.default_rng(0)
mats = {}
for name in ("total", "start", "velocity", "length", "levels_used"):
    m = np.triu(rng.uniform(0.0, 10.0, (n, n)), 1)
    mats[name] = m + m.T
scans = pd.DataFrame({"scan_id": [f"scan{k:05d}" for k in range(n)],
                      "subject": [f"subject{k // 6:04d}" for k in range(n)]})
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0, c0 = time.perf_counter(), time.process_time()
if mode == "whole":
    write_text(path, pairs_table(mats, scans).to_csv(index=False, lineterminator="\n"))
else:
    write_table_pieces(path, pairs_tables(mats, scans))
wall, cpu = time.perf_counter() - t0, time.process_time() - c0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
digest = hashlib.sha256(open(path, "rb").read()).hexdigest()
print(json.dumps({"wall_s": wall, "cpu_s": cpu, "extra_mb": (peak - base) / 1024,
                  "matrices_mb": sum(m.nbytes for m in mats.values()) / 2 ** 20,
                  "file_mb": __import__("os").path.getsize(path) / 2 ** 20, "sha256": digest}))
"""


def measure(n: int, mode: str, folder: Path) -> dict:
    out = folder / f"{mode}_{n}.csv"
    proc = subprocess.run([sys.executable, "-c", CHILD, str(n), mode, str(out)],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"n = {n}, {mode}: {proc.stderr[-2000:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    out.unlink()
    return result


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 4000])
    parser.add_argument("--markdown", action="store_true",
                        help="print the table as markdown, after the command and the commit")
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory(prefix="facegeo-pairs-") as tmp:
        for n in args.sizes:
            whole, pieces = (measure(n, mode, Path(tmp)) for mode in ("whole", "pieces"))
            if whole["sha256"] != pieces["sha256"]:
                raise SystemExit(f"n = {n}: the two files differ")
            print(f"n = {n}: whole {whole['wall_s']:.1f} s +{whole['extra_mb']:.0f} MB, "
                  f"pieces {pieces['wall_s']:.1f} s +{pieces['extra_mb']:.0f} MB",
                  file=sys.stderr)
            rows.append([f"{n:,}", f"{n * (n - 1) // 2:,}", f"{whole['file_mb']:.0f}",
                         f"{whole['matrices_mb']:.0f}",
                         f"{whole['wall_s']:.1f} / {whole['cpu_s']:.1f}",
                         f"{whole['extra_mb']:.0f}",
                         f"{pieces['wall_s']:.1f} / {pieces['cpu_s']:.1f}",
                         f"{pieces['extra_mb']:.0f}", "yes"])
    if args.markdown:
        print(provenance())
        print()
    print(table(["n scans", "pairs", "CSV (MB)", "matrices held (MB)",
                 "whole: wall / CPU (s)", "whole: peak beyond the matrices (MB)",
                 "pieces: wall / CPU (s)", "pieces: peak beyond the matrices (MB)",
                 "same bytes"], rows, "rrrrrrrrl"))


if __name__ == "__main__":
    main()
