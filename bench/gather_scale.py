"""The gather of a distance matrix's blocks into its store at FRGC size: the matrices whole in
memory, then written, against a band of rows at a time straight into the store.

For n scans, a random symmetric matrix of four parts (``total``, ``start``, ``velocity``,
``length``, as the distance stage writes) is cut into the upper-triangle blocks of 16 row
ranges (the most `facegeo.workflow.sizes` makes) and saved as block files (npz, as the
``distance_block`` jobs write), then gathered into a matrix store two ways:

- ``whole``: every block of every part loaded, each part assembled whole
  (`facegeo.eval.recognition.assemble_symmetric`), then `facegeo.io.store.write_matrices`
  (what the gather job did before);
- ``bands``: `facegeo.io.store.create_matrices` and
  `facegeo.eval.recognition.assemble_symmetric_into`, a band of ``MATRIX_CHUNK`` rows at a
  time, one block file's one part at a time (what the gather job does).

For each: wall and CPU seconds, peak memory allocated (tracemalloc, in a second run; numpy's
allocations are traced), and whether the two stores hold the same matrices.

    python bench/gather_scale.py [--sizes 1000 2000 4000] [--markdown]
"""

from __future__ import annotations

import shutil
import sys
import tempfile
import time
import tracemalloc
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from _markdown import provenance, sizes_parser, table
from facegeo.eval.recognition import assemble_symmetric, assemble_symmetric_into
from facegeo.io.store import create_matrices, read_matrices, write_matrices

PARTS = ("total", "start", "velocity", "length")
RANGES = 16


def _blocks(n: int, folder: Path) -> tuple[list[Path], list[str]]:
    rng = np.random.default_rng(0)
    ids = [f"s{k:05d}" for k in range(n)]
    edges = np.linspace(0, n, RANGES + 1).astype(int)
    parts = {}
    for name in PARTS:
        m = np.triu(rng.uniform(0.5, 2.0, (n, n)), 1)
        parts[name] = m + m.T
    paths = []
    for a in range(RANGES):
        for b in range(a, RANGES):
            r, c = slice(edges[a], edges[a + 1]), slice(edges[b], edges[b + 1])
            path = folder / f"{a}_{b}.npz"
            np.savez(path, rows=np.array(ids[r]), cols=np.array(ids[c]),
                     **{k: parts[k][r, c] for k in PARTS})
            paths.append(path)
    return paths, ids


def _whole(paths, ids, scans, out):
    blocks = {}
    for path in paths:
        with np.load(path) as z:
            for k in PARTS:
                blocks.setdefault(k, []).append((z["rows"].tolist(), z["cols"].tolist(), z[k]))
    matrices = {k: assemble_symmetric(blocks.pop(k), ids) for k in PARTS}
    write_matrices(out, matrices, scans)


def _bands(paths, ids, scans, out):
    def blocks(name):
        for path in paths:
            with np.load(path) as z:
                yield z["rows"].tolist(), z["cols"].tolist(), z[name]

    with create_matrices(out, PARTS, scans) as arrays:
        for name in PARTS:
            assemble_symmetric_into(arrays[name], partial(blocks, name), ids)


def _measure(fn, out: Path):
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    shutil.rmtree(out)
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return wall, cpu, peak


def main(argv=None) -> int:
    args = sizes_parser(__doc__, [1000, 2000, 4000]).parse_args(argv)
    rows = []
    for n in args.sizes:
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            (tmp / "blocks").mkdir()
            paths, ids = _blocks(n, tmp / "blocks")
            scans = pd.DataFrame({"scan_id": ids, "subject": [f"p{k // 8}" for k in range(n)],
                                  "expression": ["neutral"] * n})
            stores = {}
            for name, fn in (("whole", _whole), ("bands", _bands)):
                out = tmp / f"{name}.zarr"
                wall, cpu, peak = _measure(partial(fn, paths, ids, scans, out), out)
                stores[name] = out
                rows.append([f"{n:,}", name, f"{wall:.1f}", f"{cpu:.1f}", f"{peak:.0f}"])
            a, b = (read_matrices(stores[k])[0] for k in ("whole", "bands"))
            same = all(np.array_equal(a[k], b[k]) for k in PARTS)
            rows[-1].append("yes" if same else "NO")
            rows[-2].append("")
    if args.markdown:
        print(provenance(argv) + "\n")
    print(table(["n scans", "gather", "wall s", "CPU s", "peak MB", "same matrices"], rows,
                align="llrrrl"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
