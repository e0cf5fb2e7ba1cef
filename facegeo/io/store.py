"""The per-scan Zarr store of facial curves (layout fixed for other tools).

Layout (zarr v3 group, consolidated metadata)::

    levels    (K,)       float64  mm
    start     (K, 3)     float64  mm, canonical frame
    velocity  (K, N, 3)  float64  unit vectors, projected onto C
    length    (K,)       float64  mm
    points    (K, N, 3)  float64  mm, canonical frame (resampled curves)
    valid     (K,)       bool     level present (False: missing, placeholder values);
                                  a store without it reads as all valid
    sample_valid (K, N)  bool     sample present (False: bridged across a gap of a partial
                                  level, docs/method.md section 7); only in stores of faces
                                  with partial levels, a store without it reads as all valid
    attrs: scan_id, subject, expression, source {path, sha256}, nose_tip (3,),
           frame (4 x 4 scan -> canonical), parameters, preprocessing, facegeo_version,
           and with ``sample_valid`` ``bridged_samples`` (K,) (the invalid samples per level)

Stores are written to a temporary folder beside the destination and renamed, so
a store either exists complete or not at all.

`write_matrices` / `read_matrices` handle square matrices over the scans (the distance
stores): one ``(n, n)`` array per matrix, the scan table as attributes.

`write_faces` / `read_faces` handle the gathered store of a whole data set (``faces.zarr``):
the same arrays stacked along a first scan axis (``valid (n, K)`` bool among them, and
``sample_valid (n, K, N)`` when any face has one), plus ``frame (n, 4, 4)`` and
``nose_tip (n, 3)``, with the scan table as attributes.

Radial faces (`facegeo.geometry.radial_face.RadialFace`) have stores of their own, told apart
by the group attribute ``family = "radial"`` (level-curve stores have no ``family``); each
reader refuses the other family's stores, naming the path. Per scan (`write_radial_face` /
`read_radial_face`)::

    angles    (K,)       float64  radians
    points    (K, N, 3)  float64  mm, canonical frame, from the tip outwards
    valid     (K,)       bool     curve present (False: missing, placeholder points)
    attrs: family "radial", max_length (mm), restored (K str: "", "mirror", "pca"),
           facegeo_version, and the face's own attributes

Gathered (`write_radial_faces` / `read_radial_faces`): ``angles (K,)`` (shared),
``points (n, K, N, 3)``, ``valid (n, K)``, ``max_length (n,)``; attributes ``family``,
``scan_id``, ``subject``, ``expression`` (lists in stacking order), ``restored`` (n lists),
``face_attrs`` (each face's attributes) and ``facegeo_version``.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from facegeo import __version__
from facegeo.core.atomic import atomic_output
from facegeo.core.errors import StoreError
from facegeo.geometry.face import Face
from facegeo.geometry.radial_face import FAMILY as RADIAL_FAMILY
from facegeo.geometry.radial_face import RadialFace

if TYPE_CHECKING:
    import pandas as pd

ARRAYS = ("levels", "start", "velocity", "length", "points")
#: Optional boolean per-level mask; absent in older stores (read as all True).
VALID = "valid"
#: Optional boolean per-sample mask (partial levels); absent when every sample is valid.
SAMPLE_VALID = "sample_valid"
REQUIRED_ARRAYS = ("levels", "start", "velocity", "length")


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def jsonable(value: Any) -> Any:
    """Convert numpy scalars and arrays (nested) into plain JSON types."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def _write_group(tmp: Path, arrays: dict[str, np.ndarray], attrs: dict[str, Any]) -> None:
    """Write arrays (float64, or bool for boolean masks; one chunk each, uncompressed) and
    attributes; consolidate."""
    import zarr

    # the attributes with the group, in one metadata write (``attrs.update`` rewrites the
    # group's metadata once per key: a third of a small store's write time); the same bytes
    group = zarr.open_group(str(tmp), mode="w", zarr_format=3, attributes=jsonable(attrs))
    for name, data in arrays.items():
        dtype = "bool" if np.asarray(data).dtype == bool else "float64"
        arr = group.create_array(name, shape=data.shape, dtype=dtype,
                                 chunks=data.shape, compressors=None)
        arr[...] = data
    with warnings.catch_warnings():
        # consolidated metadata is a zarr-python extension to the v3 spec; we want it
        warnings.simplefilter("ignore")
        zarr.consolidate_metadata(str(tmp))


def _open_group(path: Path, what: str):
    """Open a consolidated store for reading, or raise `StoreError` naming it."""
    import zarr

    if not path.is_dir():
        raise StoreError(f"{path}: no such {what}")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a Snakemake timestamp file inside the folder
            return zarr.open_consolidated(str(path), mode="r", zarr_format=3)
    except Exception as exc:  # zarr raises many types for damaged stores
        raise StoreError(f"{path}: cannot read {what} ({type(exc).__name__}: {exc})") from exc


def _family(group) -> str:
    """The store's ``family`` attribute: ``"radial"`` for radial-curve stores, ``"level"``
    for the level-curve stores (which have none)."""
    try:
        return str(dict(group.attrs).get("family", "level"))
    except Exception:  # unreadable attributes: the reader's own checks will say so
        return "level"


def _check_family(path: Path, group, radial: bool, reader: str) -> None:
    """Raise `StoreError` when the store is not of the family its reader reads (radial
    curves when `radial`, else level curves), naming the reader that would read it."""
    family = _family(group)
    if (family == RADIAL_FAMILY) == radial:
        return
    if radial:
        what = ("no family attribute" if family == "level"
                else f"family {family!r}, not {RADIAL_FAMILY!r}")
        raise StoreError(f"{path}: a level-curve store ({what}), not a radial-curve store; "
                         f"read it with {reader}")
    raise StoreError(f"{path}: a radial-curve store (family {RADIAL_FAMILY!r}), not a "
                     f"level-curve store; read it with {reader}")


def bridged_samples(face: Face) -> np.ndarray:
    """(K,) int: the invalid (bridged) samples of each valid level (0 at missing levels)."""
    if face.sample_valid is None:
        return np.zeros(face.n_levels, dtype=np.int64)
    count = (~np.asarray(face.sample_valid, dtype=bool)).sum(axis=1)
    return np.where(np.asarray(face.valid, dtype=bool), count, 0).astype(np.int64)


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write `obj` as indented JSON (numpy scalars and arrays converted, `jsonable`),
    atomically."""
    from facegeo.core.atomic import write_text

    write_text(path, json.dumps(jsonable(obj), indent=2) + "\n")


def save_npz(path: str | os.PathLike, **arrays) -> None:
    """``np.savez`` (uncompressed) of `arrays` at `path`, atomically."""
    with atomic_output(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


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

    path = Path(path)
    if path.exists() and not overwrite:
        raise StoreError(f"{path}: store already exists")
    arrays = {"levels": face.levels, "start": face.start, "velocity": face.velocity,
              "length": face.length}
    if face.points is not None:
        arrays["points"] = face.points
    arrays[VALID] = np.asarray(face.valid, dtype=bool)
    attrs = dict(face.attrs)
    if face.sample_valid is not None:
        arrays[SAMPLE_VALID] = np.asarray(face.sample_valid, dtype=bool)
        attrs["bridged_samples"] = bridged_samples(face).tolist()
    attrs["facegeo_version"] = __version__
    with atomic_output(path, directory=True) as tmp:
        _write_group(tmp, arrays, attrs)
    return path


def read_face(path: str | os.PathLike) -> Face:
    """Read a store written by `write_face` back into a `Face`.

    Raises
    ------
    StoreError
        When `path` is not a facegeo curve store or lacks a required array.
    """
    path = Path(path)
    group = _open_group(path, "curve store")
    _check_family(path, group, False, "read_radial_face")
    try:
        members = set(group.array_keys())
        missing = [name for name in REQUIRED_ARRAYS if name not in members]
        if missing:
            raise StoreError(f"{path}: not a facegeo curve store, missing arrays {missing}")
        data = {name: np.asarray(group[name][...]) for name in (*ARRAYS, VALID, SAMPLE_VALID)
                if name in members}
        attrs = json.loads(json.dumps(dict(group.attrs)))
    except StoreError:
        raise
    except Exception as exc:
        raise StoreError(f"{path}: cannot read curve store ({type(exc).__name__}: {exc})") from exc
    try:
        return Face(levels=data["levels"], start=data["start"], velocity=data["velocity"],
                    length=data["length"], points=data.get("points"), attrs=attrs,
                    valid=data.get(VALID), sample_valid=data.get(SAMPLE_VALID))
    except Exception as exc:
        raise StoreError(f"{path}: inconsistent curve store: {exc}") from exc


#: Per-scan attributes stacked as arrays in the gathered store.
STACKED_ATTRS = ("frame", "nose_tip")


def write_faces(path: str | os.PathLike, faces: list[Face]) -> Path:
    """Stack every face of a data set into one store (``faces.zarr``), atomically.

    Layout (zarr v3, consolidated): ``levels (n, K)``, ``start (n, K, 3)``,
    ``velocity (n, K, N, 3)``, ``length (n, K)``, ``points (n, K, N, 3)`` (when every face
    has points), ``valid (n, K)`` bool, ``sample_valid (n, K, N)`` bool (only when a face has
    a sample mask; faces without one are all valid), ``frame (n, 4, 4)``, ``nose_tip (n, 3)``;
    attributes ``scan_id``, ``subject``, ``expression`` (lists in stacking order),
    ``parameters`` (of the first face), ``facegeo_version`` and, with ``sample_valid``,
    ``bridged_samples`` (n lists of K counts).

    Parameters
    ----------
    path : path-like
    faces : list of Face
        All with the same ``(K, N)``; each with ``scan_id``, ``subject``, ``expression``,
        ``frame`` and ``nose_tip`` attributes (as `facegeo.curves.pipeline` writes them).
    """
    path = Path(path)
    if not faces:
        raise StoreError(f"{path}: no faces to gather")
    shapes = sorted({f.velocity.shape for f in faces})
    if len(shapes) != 1:
        raise StoreError(f"{path}: faces disagree in (K, N, 3): {shapes}")
    for f in faces:
        missing = [k for k in ("scan_id", "subject", "expression", *STACKED_ATTRS)
                   if k not in f.attrs]
        if missing:
            raise StoreError(f"{path}: face {f.attrs.get('scan_id', '?')!r} lacks {missing}")
    arrays = {name: np.stack([getattr(f, name) for f in faces]) for name in ARRAYS
              if all(getattr(f, name) is not None for f in faces)}
    arrays[VALID] = np.stack([np.asarray(f.valid, dtype=bool) for f in faces])
    partial = any(f.sample_valid is not None for f in faces)
    if partial:
        arrays[SAMPLE_VALID] = np.stack(
            [np.ones(f.velocity.shape[:2], dtype=bool) if f.sample_valid is None
             else np.asarray(f.sample_valid, dtype=bool) for f in faces])
    for name in STACKED_ATTRS:
        arrays[name] = np.stack([np.asarray(f.attrs[name], dtype=np.float64) for f in faces])
    attrs = {key: [f.attrs[key] for f in faces] for key in ("scan_id", "subject", "expression")}
    attrs["parameters"] = faces[0].attrs.get("parameters", {})
    if partial:
        attrs["bridged_samples"] = [bridged_samples(f).tolist() for f in faces]
    attrs["facegeo_version"] = __version__
    with atomic_output(path, directory=True) as tmp:
        _write_group(tmp, arrays, attrs)
    return path


def read_faces(path: str | os.PathLike, ids: list[str] | None = None) -> list[Face]:
    """Faces from a store written by `write_faces`: all, or those with `ids`, in that order.

    Each face's ``attrs`` holds ``scan_id``, ``subject``, ``expression``, ``frame`` and
    ``nose_tip``; ``sample_valid`` is read where the store has it (else None: all valid).
    """
    path = Path(path)
    group = _open_group(path, "faces store")
    _check_family(path, group, False, "read_radial_faces")
    attrs = dict(group.attrs)
    try:
        order = list(attrs["scan_id"])
    except KeyError:
        raise StoreError(f"{path}: not a faces store (no scan_id attribute)") from None
    pos = {s: k for k, s in enumerate(order)}
    unknown = [s for s in (ids or []) if s not in pos]
    if unknown:
        raise StoreError(f"{path}: no scans {unknown[:5]} in the store")
    idx = [pos[s] for s in (ids if ids is not None else order)]
    data = {name: np.asarray(group[name][...])[idx] for name in group.array_keys()}
    faces = []
    for j, k in enumerate(idx):
        meta = {"scan_id": order[k], "subject": attrs["subject"][k],
                "expression": attrs["expression"][k]}
        meta.update({name: data[name][j] for name in STACKED_ATTRS if name in data})
        faces.append(Face(levels=data["levels"][j], start=data["start"][j],
                          velocity=data["velocity"][j], length=data["length"][j],
                          points=data["points"][j] if "points" in data else None, attrs=meta,
                          valid=data[VALID][j] if VALID in data else None,
                          sample_valid=(data[SAMPLE_VALID][j] if SAMPLE_VALID in data
                                        else None)))
    return faces


#: Scan-table columns stored as attributes of the gathered stores.
SCAN_COLUMNS = ("scan_id", "subject", "expression")

#: Rows and columns of a distance matrix's chunks in its store: 8 MB of float64 a chunk, so
#: that a matrix too large for memory is read a block of rows at a time
#: (`facegeo.eval.recognition.verification_in_chunks`); a matrix of up to 1,024 scans is one
#: chunk.
MATRIX_CHUNK = 1024


def write_matrices(path: str | os.PathLike, matrices: dict[str, np.ndarray],
                   scans: "pd.DataFrame", attrs: dict[str, Any] | None = None) -> Path:
    """Write named (n, n) matrices and their scan table to a Zarr store, atomically.

    Layout: one float64 array per matrix (e.g. ``total``, ``start``, ``velocity``,
    ``length``), in chunks of `MATRIX_CHUNK` rows and columns; attributes ``scan_id``, ``subject``, ``expression`` (lists of str, the
    matrix order) plus `attrs`; consolidated metadata.
    """
    path = Path(path)
    n = len(scans)
    for name, m in matrices.items():
        if np.shape(m) != (n, n):
            raise StoreError(f"{path}: matrix {name!r} has shape {np.shape(m)}, "
                             f"expected {(n, n)} for {n} scans")
    with create_matrices(path, list(matrices), scans, attrs) as arrays:
        for name, m in matrices.items():
            arrays[name][...] = np.asarray(m, dtype=np.float64)
    return path


@contextlib.contextmanager
def create_matrices(path: str | os.PathLike, names, scans: "pd.DataFrame",
                    attrs: dict[str, Any] | None = None) -> Iterator[dict[str, Any]]:
    """A matrix store (`write_matrices`' layout) filled in place, a part at a time: yields
    ``{name: zarr array}``, each (n, n) float64 in chunks of `MATRIX_CHUNK`, NaN where not
    written, for the caller to write (e.g.
    `facegeo.eval.recognition.assemble_symmetric_into`, a band of rows at a time, so that
    no matrix is ever whole in memory). The store appears at `path` only when the body ends
    without an error (atomic, as every store).
    """
    import zarr

    path = Path(path)
    n = len(scans)
    meta = {c: scans[c].astype(str).tolist() for c in SCAN_COLUMNS}
    meta.update(attrs or {})
    meta["facegeo_version"] = __version__
    chunks = (min(MATRIX_CHUNK, max(n, 1)),) * 2
    with atomic_output(path, directory=True) as tmp:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3, attributes=jsonable(meta))
        yield {name: group.create_array(name, shape=(n, n), dtype="float64", chunks=chunks,
                                        compressors=None, fill_value=np.nan)
               for name in names}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # consolidated metadata: a zarr-python extension
            zarr.consolidate_metadata(str(tmp))


def open_matrix(path: str | os.PathLike, name: str = "total") -> tuple[Any, "pd.DataFrame"]:
    """One matrix of a store written by `write_matrices`, not read: a zarr array that reads
    the chunks a slice touches (``m[r0:r1]``), with the scan table.

    Raises
    ------
    StoreError
        When the store cannot be opened, has no matrix `name`, or lacks the scan columns.
    """
    import pandas as pd

    path = Path(path)
    group = _open_group(path, "matrix store")
    try:
        names = sorted(group.array_keys())
        attrs = dict(group.attrs)
    except Exception as exc:
        raise StoreError(f"{path}: cannot read matrix store ({type(exc).__name__}: {exc})") \
            from exc
    if name not in names:
        raise StoreError(f"{path}: no matrix {name!r} (has {names})")
    missing = [c for c in SCAN_COLUMNS if c not in attrs]
    if missing:
        raise StoreError(f"{path}: matrix store lacks attributes {missing}")
    return group[name], pd.DataFrame({c: list(attrs[c]) for c in SCAN_COLUMNS})


def read_matrices(path: str | os.PathLike
                  ) -> tuple[dict[str, np.ndarray], "pd.DataFrame", dict[str, Any]]:
    """Read a store written by `write_matrices`: (matrices, scan table, other attributes)."""
    import pandas as pd

    path = Path(path)
    group = _open_group(path, "matrix store")
    try:
        matrices = {k: np.asarray(group[k][...]) for k in sorted(group.array_keys())}
        attrs = json.loads(json.dumps(dict(group.attrs)))
    except Exception as exc:
        raise StoreError(f"{path}: cannot read matrix store ({type(exc).__name__}: {exc})") \
            from exc
    missing = [c for c in SCAN_COLUMNS if c not in attrs]
    if missing:
        raise StoreError(f"{path}: matrix store lacks attributes {missing}")
    scans = pd.DataFrame({c: attrs.pop(c) for c in SCAN_COLUMNS})
    return matrices, scans, attrs


# --------------------------------------------------------------------------------------------
# radial-curve stores

#: Group attributes of a per-scan radial store that are not the face's own attributes.
RADIAL_RESERVED = ("max_length", "restored")


def write_radial_face(path: str | os.PathLike, face: RadialFace, overwrite: bool = True) -> Path:
    """Write a radial face to a Zarr store at `path`, atomically (module docstring).

    Parameters
    ----------
    path : path-like
        Destination folder (conventionally ``<scan_id>.zarr``).
    face : RadialFace
        Its ``attrs`` become the store's attributes, with ``max_length``, ``restored`` and
        ``facegeo_version`` added (``family`` is ``"radial"``).
    overwrite : bool
        Replace an existing store at `path`.

    Returns
    -------
    Path
        The written store.

    Raises
    ------
    StoreError
        Not a RadialFace, an existing store without `overwrite`, or attributes that use a
        reserved name (``max_length``, ``restored``).
    """
    path = Path(path)
    if not isinstance(face, RadialFace):
        raise StoreError(f"{path}: write_radial_face needs a RadialFace, got "
                         f"{type(face).__name__}")
    if path.exists() and not overwrite:
        raise StoreError(f"{path}: store already exists")
    clash = [k for k in RADIAL_RESERVED if k in face.attrs]
    if clash:
        raise StoreError(f"{path}: the face's attributes use the store's reserved names {clash}")
    arrays = {"angles": face.angles, "points": face.points,
              VALID: np.asarray(face.valid, dtype=bool)}
    # the store's own keys last, in a fixed order, so that a face read back writes the same
    # bytes
    attrs = {k: v for k, v in face.attrs.items() if k not in ("family", "facegeo_version")}
    attrs.update(family=RADIAL_FAMILY, max_length=float(face.max_length),
                 restored=list(face.restored), facegeo_version=__version__)
    with atomic_output(path, directory=True) as tmp:
        _write_group(tmp, arrays, attrs)
    return path


def read_radial_face(path: str | os.PathLike) -> RadialFace:
    """Read a store written by `write_radial_face` back into a `RadialFace`.

    Raises
    ------
    StoreError
        When `path` is missing or damaged, is a level-curve store, is a gathered radial
        store (`read_radial_faces`), or lacks an array or attribute.
    """
    path = Path(path)
    group = _open_group(path, "radial curve store")
    _check_family(path, group, True, "read_face")
    try:
        members = set(group.array_keys())
        attrs = json.loads(json.dumps(dict(group.attrs)))
        if "max_length" in members:
            raise StoreError(f"{path}: a gathered store of radial faces; read it with "
                             f"read_radial_faces")
        missing = [name for name in ("angles", "points", VALID) if name not in members]
        missing += [name for name in RADIAL_RESERVED if name not in attrs]
        if missing:
            raise StoreError(f"{path}: not a complete radial curve store, missing {missing}")
        data = {name: np.asarray(group[name][...]) for name in ("angles", "points", VALID)}
    except StoreError:
        raise
    except Exception as exc:
        raise StoreError(f"{path}: cannot read radial curve store ({type(exc).__name__}: "
                         f"{exc})") from exc
    max_length = attrs.pop("max_length")
    restored = attrs.pop("restored")
    try:
        return RadialFace(angles=data["angles"], points=data["points"], valid=data[VALID],
                          max_length=max_length, attrs=attrs, restored=restored)
    except Exception as exc:
        raise StoreError(f"{path}: inconsistent radial curve store: {exc}") from exc


def write_radial_faces(path: str | os.PathLike, faces: list[RadialFace]) -> Path:
    """Stack radial faces into one store, atomically (module docstring).

    Parameters
    ----------
    path : path-like
    faces : list of RadialFace
        At least one; all with the same ``(K, N)`` and the same angles (bit for bit); each
        with ``scan_id`` (unique), ``subject`` and ``expression`` attributes.

    Returns
    -------
    Path
        The written store.
    """
    path = Path(path)
    if not faces:
        raise StoreError(f"{path}: no faces to gather")
    bad = [i for i, f in enumerate(faces) if not isinstance(f, RadialFace)]
    if bad:
        raise StoreError(f"{path}: faces {bad[:5]} are not RadialFace")
    shapes = sorted({f.points.shape for f in faces})
    if len(shapes) != 1:
        raise StoreError(f"{path}: faces disagree in (K, N, 3): {shapes}")
    if any(not np.array_equal(f.angles, faces[0].angles) for f in faces):
        raise StoreError(f"{path}: faces disagree in their curve angles")
    for f in faces:
        missing = [k for k in SCAN_COLUMNS if k not in f.attrs]
        if missing:
            raise StoreError(f"{path}: face {f.attrs.get('scan_id', '?')!r} lacks {missing}")
    ids = [f.attrs["scan_id"] for f in faces]
    dup = sorted({str(s) for s in ids if ids.count(s) > 1})
    if dup:
        raise StoreError(f"{path}: scan ids {dup[:5]} occur more than once")
    arrays = {"angles": faces[0].angles,
              "points": np.stack([f.points for f in faces]),
              VALID: np.stack([np.asarray(f.valid, dtype=bool) for f in faces]),
              "max_length": np.array([f.max_length for f in faces], dtype=np.float64)}
    attrs: dict[str, Any] = {key: [f.attrs[key] for f in faces] for key in SCAN_COLUMNS}
    attrs.update(family=RADIAL_FAMILY, restored=[list(f.restored) for f in faces],
                 face_attrs=[dict(f.attrs) for f in faces], facegeo_version=__version__)
    with atomic_output(path, directory=True) as tmp:
        _write_group(tmp, arrays, attrs)
    return path


def read_radial_faces(path: str | os.PathLike, ids: list[str] | None = None) -> list[RadialFace]:
    """Radial faces from a store written by `write_radial_faces`: all, or those with `ids`,
    in that order, each with the attributes it was written with.

    Raises
    ------
    StoreError
        When `path` is missing or damaged, is a level-curve store, is a per-scan radial store
        (`read_radial_face`), lacks an array or attribute, or has no scan of `ids`.
    """
    path = Path(path)
    group = _open_group(path, "radial faces store")
    _check_family(path, group, True, "read_faces")
    try:
        members = set(group.array_keys())
        attrs = json.loads(json.dumps(dict(group.attrs)))
        if "max_length" not in members and "points" in members:
            raise StoreError(f"{path}: a per-scan radial store; read it with read_radial_face")
        missing = [n for n in ("angles", "points", VALID, "max_length") if n not in members]
        missing += [n for n in ("scan_id", "restored", "face_attrs") if n not in attrs]
        if missing:
            raise StoreError(f"{path}: not a complete radial faces store, missing {missing}")
        order = list(attrs["scan_id"])
        pos = {s: k for k, s in enumerate(order)}
        unknown = [s for s in (ids or []) if s not in pos]
        if unknown:
            raise StoreError(f"{path}: no scans {unknown[:5]} in the store")
        idx = [pos[s] for s in (ids if ids is not None else order)]
        angles = np.asarray(group["angles"][...])
        data = {name: np.asarray(group[name][...])[idx] for name in ("points", VALID,
                                                                      "max_length")}
    except StoreError:
        raise
    except Exception as exc:
        raise StoreError(f"{path}: cannot read radial faces store ({type(exc).__name__}: "
                         f"{exc})") from exc
    faces = []
    for j, k in enumerate(idx):
        try:
            faces.append(RadialFace(angles=angles.copy(), points=data["points"][j],
                                    valid=data[VALID][j], max_length=float(data["max_length"][j]),
                                    attrs=attrs["face_attrs"][k], restored=attrs["restored"][k]))
        except Exception as exc:
            raise StoreError(f"{path}: inconsistent radial faces store at scan "
                             f"{order[k]!r}: {exc}") from exc
    return faces
