"""Glue shared by the workflow scripts: logging to the rule's log, naming the failing step,
atomic writes of small outputs. All science lives in the facegeo package."""

from __future__ import annotations

import contextlib
import os
import sys
import traceback
from pathlib import Path

from facegeo.core.atomic import write_text
from facegeo.io.store import read_faces, save_npz, write_faces, write_json  # noqa: F401  (used by scripts)
from facegeo.io.tables import read_table  # noqa: F401  (every table a script reads)

# pandas (half a second of every job's start-up) is imported only by the scripts that use it


def log_to(smk) -> None:
    """Send this job's stdout and stderr to its log file (the rule's first log)."""
    if smk.log:
        Path(smk.log[0]).parent.mkdir(parents=True, exist_ok=True)
        fh = open(smk.log[0], "w", buffering=1)
        sys.stdout = sys.stderr = fh
        os.environ.setdefault("TQDM_DISABLE", "1")


@contextlib.contextmanager
def step(name: str, what: str):
    """Re-raise any error inside as ``RuntimeError("<what>: <name> failed: ...")``, logged."""
    try:
        yield
    except Exception as exc:
        traceback.print_exc()
        raise RuntimeError(f"{what}: {name} failed: {type(exc).__name__}: {exc}") from exc


def block_faces(smk, read=read_faces):
    """A block job's row and column scan ids, their faces (each face read once: a scan in
    both is one object, at distance 0 from itself) and the block's name."""
    rows, cols = list(smk.params.rows), list(smk.params.cols)
    ids = sorted(set(rows) | set(cols))
    faces = dict(zip(ids, read(smk.input.faces, ids)))
    return (rows, cols, [faces[s] for s in rows], [faces[s] for s in cols],
            f"block {smk.wildcards.row}_{smk.wildcards.col}")


def save_per_curve_block(smk, rows, cols, per_curve) -> None:
    """Write a block's per-curve distances (R, C, K) with its scan ids."""
    import numpy as np

    save_npz(smk.output.block, rows=np.array(rows), cols=np.array(cols), per_curve=per_curve)


def write_csv(path, frame) -> None:
    """Write a DataFrame as CSV (no index), atomically."""
    write_text(path, frame.to_csv(index=False, lineterminator="\n"))


def write_scan_table(path, table, source: str) -> None:
    """The workflow's scan table: the manifest's columns with absolute paths, once every
    subject label is known to be usable as a file name (`facegeo.data.manifest.check_subjects`).
    """
    from facegeo.data.manifest import check_subjects

    check_subjects(table, source)
    write_csv(path, table.reset_index(drop=True))


def geodesic_params(cfg, tol=None):
    """GeodesicParams from the config's `geodesic` section (null keeps the library default);
    `tol` overrides the stopping tolerance (e.g. CURVE_LOG_TOL where paths are wanted)."""
    from facegeo.geometry.curve_space import GeodesicParams

    values = {k: v for k, v in dict(cfg).items() if v is not None}
    if tol is not None:
        values["tol"] = tol
    return GeodesicParams.from_mapping(values)


def weights(cfg):
    """(w_p, w_v, w_l) from the config's `distance.weights`."""
    return (float(cfg["start"]), float(cfg["velocity"]), float(cfg["length"]))


def metric_or_weights(smk, faces=None):
    """The metric a rule works under: the fitted metric file named by its `metric` input
    (checked against the faces' levels), else the config's three `distance.weights`."""
    files = getattr(smk.input, "metric", [])
    files = [files] if isinstance(files, str) else list(files)
    if not files:
        return weights(smk.params.weights)
    from facegeo.eval.metric_learning import check_levels, read_metric

    metric, levels, _doc = read_metric(files[0])
    if faces:
        check_levels(levels, faces[0], files[0])
    return metric


def refine_transforms(smk, ids):
    """distance.mode refine, fitted matrix: the fusion with ICP the recognition stage reports
    (facegeo.workflow.refinement.fusion_transforms), when the metric file has a fusion rule."""
    if "icp" not in smk.input.keys() or "metric" not in smk.input.keys():
        return {}
    import json

    from facegeo.io.store import read_matrices
    from facegeo.workflow.refinement import fusion_transforms

    doc = json.loads(Path(smk.input.metric).read_text())
    matrices, icp_scans, _ = read_matrices(smk.input.icp)
    return fusion_transforms(doc, matrices["total"], list(icp_scans["scan_id"]), ids)
