"""Glue shared by the workflow scripts: logging to the rule's log, naming the failing step,
atomic writes of small outputs. All science lives in the facegeo package."""

from __future__ import annotations

import contextlib
import json
import os
import re
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np
import pandas as pd

ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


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


def _tmp_beside(path: Path, suffix: str) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    return tmp


def _replace(tmp: str, path: Path) -> None:
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def write_csv(path, frame: pd.DataFrame) -> None:
    """Write a DataFrame as CSV (no index), atomically."""
    path = Path(path)
    tmp = _tmp_beside(path, ".csv")
    try:
        frame.to_csv(tmp, index=False, lineterminator="\n")
        _replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_json(path, obj) -> None:
    """Write JSON (sorted keys, numpy scalars converted), atomically."""
    from facegeo.store import _jsonable

    path = Path(path)
    tmp = _tmp_beside(path, ".json")
    try:
        with open(tmp, "w") as fh:
            json.dump(_jsonable(obj), fh, indent=2, sort_keys=False)
            fh.write("\n")
        _replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def save_npz(path, **arrays) -> None:
    """np.savez (uncompressed), atomically."""
    path = Path(path)
    tmp = _tmp_beside(path, ".npz")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
        _replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_scan_table(path, table: pd.DataFrame, source: str) -> None:
    """The workflow's scan table: the manifest's columns with absolute paths.

    Subject labels name files (``results/means/{subject}.zarr``), so they must match the
    scan-id pattern; the error names the manifest and the label.
    """
    bad = [s for s in table["subject"].astype(str).unique() if not ID_PATTERN.fullmatch(s)]
    if bad:
        raise ValueError(f"{source}: subject label {bad[0]!r} is not usable as a file name "
                         f"(allowed: {ID_PATTERN.pattern})")
    write_csv(path, table.reset_index(drop=True))


# ---------------------------------------------------------------------------- faces.zarr

FACE_ARRAYS = ("levels", "start", "velocity", "length", "points")


def write_faces(path, faces, scans: pd.DataFrame) -> None:
    """Every scan's curve arrays stacked along a first axis, plus the scan table, atomically.

    Layout (zarr v3, consolidated): ``levels (n, K)``, ``start (n, K, 3)``,
    ``velocity (n, K, N, 3)``, ``length (n, K)``, ``points (n, K, N, 3)``, ``frame (n, 4, 4)``,
    ``nose_tip (n, 3)``; attributes ``scan_id``, ``subject``, ``expression`` (lists, the
    stacking order) and ``parameters`` (of the first store; all stores share them).
    """
    import shutil
    import warnings

    import zarr

    from facegeo.store import _jsonable

    path = Path(path)
    arrays = {name: np.stack([getattr(f, name) for f in faces]) for name in FACE_ARRAYS
              if all(getattr(f, name) is not None for f in faces)}
    arrays["frame"] = np.stack([np.asarray(f.attrs["frame"], dtype=float) for f in faces])
    arrays["nose_tip"] = np.stack([np.asarray(f.attrs["nose_tip"], dtype=float) for f in faces])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    tmp.chmod(0o755)
    try:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        for name, data in arrays.items():
            arr = group.create_array(name, shape=data.shape, dtype="float64", chunks=data.shape,
                                     compressors=None)
            arr[...] = data
        group.attrs.update(_jsonable({
            "scan_id": scans["scan_id"].tolist(), "subject": scans["subject"].tolist(),
            "expression": scans["expression"].tolist(),
            "parameters": faces[0].attrs.get("parameters", {})}))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            zarr.consolidate_metadata(str(tmp))
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def read_faces(path, ids=None):
    """Faces from ``faces.zarr`` (all, or those with the given scan ids, in that order)."""
    import warnings

    import zarr

    from facegeo.face import Face

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        group = zarr.open_consolidated(str(path), mode="r", zarr_format=3)
        attrs = dict(group.attrs)
        order = attrs["scan_id"]
        pos = {s: k for k, s in enumerate(order)}
        idx = [pos[s] for s in (ids if ids is not None else order)]
        data = {name: np.asarray(group[name][...])[idx] for name in group.array_keys()}
    faces = []
    for j, k in enumerate(idx):
        faces.append(Face(levels=data["levels"][j], start=data["start"][j],
                          velocity=data["velocity"][j], length=data["length"][j],
                          points=data["points"][j] if "points" in data else None,
                          attrs={"scan_id": order[k], "subject": attrs["subject"][k],
                                 "expression": attrs["expression"][k],
                                 "frame": data["frame"][j], "nose_tip": data["nose_tip"][j]}))
    return faces


def geodesic_params(cfg, tol=None):
    """GeodesicParams from the config's `geodesic` section (null keeps the library default);
    `tol` overrides the stopping tolerance (e.g. CURVE_LOG_TOL where paths are wanted)."""
    from facegeo.curve_space import GeodesicParams

    values = {k: v for k, v in dict(cfg).items() if v is not None}
    if tol is not None:
        values["tol"] = tol
    return GeodesicParams.from_mapping(values)


def weights(cfg):
    """(w_p, w_v, w_l) from the config's `distance.weights`."""
    return (float(cfg["start"]), float(cfg["velocity"]), float(cfg["length"]))
