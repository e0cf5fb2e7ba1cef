"""The per-scan Zarr store of facial curves (layout fixed for other tools).

Layout (zarr v3 group, consolidated metadata)::

    levels    (K,)       float64  mm
    start     (K, 3)     float64  mm, canonical frame
    velocity  (K, N, 3)  float64  unit vectors, projected onto C
    length    (K,)       float64  mm
    points    (K, N, 3)  float64  mm, canonical frame (resampled curves)
    attrs: scan_id, subject, expression, source {path, sha256}, nose_tip (3,),
           frame (4 x 4 scan -> canonical), parameters, preprocessing, facegeo_version

Stores are written to a temporary folder beside the destination and renamed, so
a store either exists complete or not at all.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from facegeo import __version__
from facegeo._atomic import atomic_output
from facegeo.errors import StoreError
from facegeo.face import Face

ARRAYS = ("levels", "start", "velocity", "length", "points")
REQUIRED_ARRAYS = ("levels", "start", "velocity", "length")


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def _jsonable(value: Any) -> Any:
    """Convert numpy scalars and arrays (nested) into plain JSON types."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def write_face(path: str | os.PathLike, face: Face, overwrite: bool = True) -> Path:
    """Write `face` to a Zarr store at `path`, atomically.

    Parameters
    ----------
    path : path-like
        Destination folder (conventionally ``<scan_id>.zarr``).
    face : Face
        Its ``attrs`` become the store's attributes; ``facegeo_version`` is added.
    overwrite : bool
        Replace an existing store at `path`.

    Returns
    -------
    Path
        The written store.
    """
    import zarr

    path = Path(path)
    if path.exists() and not overwrite:
        raise StoreError(f"{path}: store already exists")
    with atomic_output(path, directory=True) as tmp:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        arrays = {"levels": face.levels, "start": face.start, "velocity": face.velocity,
                  "length": face.length}
        if face.points is not None:
            arrays["points"] = face.points
        for name, data in arrays.items():
            arr = group.create_array(name, shape=data.shape, dtype="float64",
                                     chunks=data.shape, compressors=None)
            arr[...] = data
        attrs = dict(face.attrs)
        attrs["facegeo_version"] = __version__
        group.attrs.update(_jsonable(attrs))
        with warnings.catch_warnings():
            # consolidated metadata is a zarr-python extension to the v3 spec; we want it
            warnings.simplefilter("ignore")
            zarr.consolidate_metadata(str(tmp))
    return path


def read_face(path: str | os.PathLike) -> Face:
    """Read a store written by `write_face` back into a `Face`.

    Raises
    ------
    StoreError
        When `path` is not a facegeo curve store or lacks a required array.
    """
    import zarr

    path = Path(path)
    if not path.is_dir():
        raise StoreError(f"{path}: no such curve store")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            group = zarr.open_consolidated(str(path), mode="r", zarr_format=3)
            members = set(group.array_keys())
            missing = [name for name in REQUIRED_ARRAYS if name not in members]
            if missing:
                raise StoreError(f"{path}: not a facegeo curve store, missing arrays {missing}")
            data = {name: np.asarray(group[name][...]) for name in ARRAYS if name in members}
            attrs = json.loads(json.dumps(dict(group.attrs)))
    except StoreError:
        raise
    except Exception as exc:  # zarr raises many types for damaged stores
        raise StoreError(f"{path}: cannot read curve store ({type(exc).__name__}: {exc})") from exc
    try:
        return Face(levels=data["levels"], start=data["start"], velocity=data["velocity"],
                    length=data["length"], points=data.get("points"), attrs=attrs)
    except Exception as exc:
        raise StoreError(f"{path}: inconsistent curve store: {exc}") from exc
