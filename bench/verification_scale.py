"""Verification (EER, VR at 0.1% FAR, the ROC) at FRGC size: the whole ROC against the compact
one, in memory and a block of rows at a time from a chunked matrix store.

For n scans of n / 8 subjects (8 scans a subject, about FRGC v2's 4,007 scans of 466 people),
a random symmetric distance matrix (genuine pairs shifted lower) is written to a matrix store
(`facegeo.io.store.write_matrices`, chunks of ``MATRIX_CHUNK`` rows and columns) and
verified three ways:

- ``whole ROC``: `facegeo.eval.recognition.roc_curve` over every pair (one row per distinct
  score), then the EER and VR read from it;
- ``compact, in memory``: `facegeo.eval.recognition.verification` (the compact ROC: the same
  polyline without the points inside its straight runs);
- ``compact, in chunks``: `facegeo.eval.recognition.verification_in_chunks` on the store's
  matrix opened lazily (`facegeo.io.store.open_matrix`), 1,024 rows at a time.

For each: CPU seconds, peak memory allocated beyond the inputs (tracemalloc, in a second
run; numpy's allocations are traced), the ROC's rows, and the EER and VR (equal across the three to
rounding).

A second table times the workflow's whole recognition step
(`facegeo.eval.recognition.summarise`: identification, verification, and the fusion of two
matrices, ``fitted`` and ``icp``, each in its own store) two ways: ``matrices in memory``
(each store's total read whole, as the step did before) and ``by bands from the stores``
(the stores' arrays opened unread, the fusion computed band by band: what the step does now).
Peak memory here includes reading the matrices; rank-1, EER and VR of the fusion are equal.

    python bench/verification_scale.py [--sizes 1000 2000 4000] [--markdown]
"""

from __future__ import annotations

import sys
import tempfile
import time
import tracemalloc
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from _markdown import provenance, sizes_parser, table
from facegeo.eval.recognition import (equal_error_rate, pair_labels, roc_curve, summarise,
                                      verification, verification_in_chunks, vr_at_far)
from facegeo.io.store import open_matrix, write_matrices


def _matrix(n: int, seed: int = 0) -> tuple[np.ndarray, pd.DataFrame]:
    rng = np.random.default_rng(seed)
    subjects = np.array([f"p{k // 8:04d}" for k in range(n)])
    d = rng.gamma(8.0, 0.5, (n, n)) - 1.5 * np.equal.outer(subjects, subjects)
    d = np.triu(d, 1)
    d = d + d.T
    scans = pd.DataFrame({"scan_id": [f"s{k:05d}" for k in range(n)], "subject": subjects,
                          "expression": ["neutral"] * n})
    return d, scans


def _measure(fn):
    """(result, CPU s of a run untraced, peak MB of a second run under tracemalloc, which
    slows Python's own allocations)."""
    t0 = time.process_time()
    out = fn()
    cpu = time.process_time() - t0
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return out, cpu, peak


def _whole(d, scans):
    scores, genuine = pair_labels(d, scans["subject"].to_numpy())
    roc = roc_curve(scores, genuine)
    return {"roc": roc, "eer": equal_error_rate(roc), "vr_at_far": vr_at_far(roc, 0.001)}


def _recognition(paths, scans, whole: bool):
    """`summarise` of the ``fitted`` and ``icp`` stores and their fusion."""
    matrices = {}
    for method, path in paths.items():
        total, stored = open_matrix(path)
        matrices[method] = (total[...] if whole else total, stored, str(path))
    doc = {"fusion": {"stats": [[4.0, 1.4], [4.0, 1.4]], "weights": [1.0, 1.0]}}
    return summarise(matrices, scans, metric_doc=doc, far_target=0.001)[0]


def main(argv=None) -> int:
    args = sizes_parser(__doc__, [1000, 2000, 4000]).parse_args(argv)
    rows, steps = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            d, scans = _matrix(n)
            path = Path(tmp) / f"m{n}.zarr"
            write_matrices(path, {"total": d}, scans)
            lazy, stored = open_matrix(path)
            runs = {"whole ROC": partial(_whole, d, scans),
                    "compact, in memory": partial(verification, d, scans, 0.001),
                    "compact, in chunks": partial(verification_in_chunks, lazy, stored, 0.001)}
            for name, fn in runs.items():
                out, cpu, peak = _measure(fn)
                rows.append([f"{n:,}", f"{n * (n - 1) // 2:,}", name, f"{cpu:.1f}",
                             f"{peak:.0f}", f"{len(out['roc']):,}", f"{out['eer']:.6f}",
                             f"{out['vr_at_far']:.6f}"])
            icp = Path(tmp) / f"icp{n}.zarr"
            write_matrices(icp, {"total": _matrix(n, seed=1)[0]}, scans)
            paths = {"fitted": path, "icp": icp}
            del d, lazy
            for name, whole in (("matrices in memory", True), ("by bands from the stores", False)):
                s, cpu, peak = _measure(partial(_recognition, paths, scans, whole))
                f = s["fusion"]
                steps.append([f"{n:,}", name, f"{cpu:.1f}", f"{peak:.0f}", f"{f['rank1']:.6f}",
                              f"{f['eer']:.6f}", f"{f['vr_at_far_0.001']:.6f}"])
    if args.markdown:
        print(provenance(argv) + "\n")
    print(table(["n scans", "pairs", "verification", "CPU s", "peak MB", "ROC rows", "EER",
                 "VR@0.1%FAR"], rows, align="lrlrrrrr"))
    print("\nThe recognition step (fitted, icp and their fusion; the fusion's rates):\n")
    print(table(["n scans", "matrices", "CPU s", "peak MB", "rank-1", "EER", "VR@0.1%FAR"],
                steps, align="llrrrrr"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
