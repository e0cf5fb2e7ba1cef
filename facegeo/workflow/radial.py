"""The workflow's radial-curve work (config ``radial``): per scan, per block of pairs, and
the training faces of the radial weights.

Per scan, below the combination's root::

    <root>/radial/curves/<scan>.zarr    the radial face (`facegeo.io.store.write_radial_face`)

A scan whose level curves were rejected is passed on as rejected (the radial methods compare
the same accepted scans as the level-curve ones); a scan whose radial curves fail is rejected
here only, its marker naming why.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from facegeo.workflow.jobs import curve_path, frame_paths, outputs_digest, scan_guard

__all__ = ["RADIAL_OUTPUT", "radial_path", "radial_options", "restore_faces",
           "fit_curve_model", "curve_counts", "radial_batch",
           "radial_faces_of", "radial_block", "combine_block", "MISSING_DISTANCE"]

#: Per-scan radial store below the combination's root.
RADIAL_OUTPUT = "radial/curves/{scan}.zarr"
#: The distance given to a pair of faces with no curve valid in both: pi, the largest the
#: elastic distance (an angle on the pre-shape sphere) and its weighted mean can be.
MISSING_DISTANCE = float(np.pi)


def radial_path(root: str | os.PathLike, scan: str) -> str:
    """The radial store of `scan` below the combination's root `root`."""
    return f"{root}/{RADIAL_OUTPUT.format(scan=scan)}"


def radial_options(radial: Mapping[str, Any], max_level: float) -> dict[str, Any]:
    """`facegeo.curves.radial.radial_face_from_canonical` keywords from the config's
    ``radial`` section; ``max_length`` null takes the level curves' L (`max_level`, mm).
    With ``restore: pca`` the curves are extracted unrestored: the model is fitted on the
    training faces afterwards and applied by `restore_faces`."""
    length = radial.get("max_length")
    restore = radial.get("restore")
    return {"n_radial": int(radial["n_radial"]), "n_samples": int(radial["points"]),
            "max_length": float(max_level if length is None else length),
            "smoothing": float(radial.get("smoothing") or 0.0),
            "restore": None if restore == "pca" else restore}


def restore_faces(faces: Sequence, model_path: str | os.PathLike | None) -> list:
    """The faces with their missing curves restored by the PCA model at `model_path`
    (`facegeo.curves.restore.RadialCurveModel.save`); None returns them unchanged."""
    if model_path is None:
        return list(faces)
    from facegeo.curves.restore import RadialCurveModel, restore_face

    model = RadialCurveModel.load(model_path)
    return [restore_face(f, model) for f in faces]


def fit_curve_model(faces: Sequence, path: str | os.PathLike) -> str:
    """Fit the per-angle PCA model of radial curves on training `faces` and save it at
    `path`; a one-line summary."""
    from facegeo.curves.restore import RadialCurveModel

    model = RadialCurveModel.fit(list(faces))
    model.save(path)
    return (f"PCA model of {len(model.angles)} angles x {model.components.shape[1]} "
            f"components on {len(faces)} training faces (valid curves per angle "
            f"{int(model.n_train.min())}-{int(model.n_train.max())})")


def radial_faces_of(mesh_paths: Mapping[str, str], attrs: Mapping[str, Mapping[str, Any]],
                    options: Mapping[str, Any]) -> list:
    """Radial faces of canonical meshes, in the order of `mesh_paths`.

    Parameters
    ----------
    mesh_paths : mapping scan id -> path
        Canonical meshes (PLY, mm).
    attrs : mapping scan id -> dict
        Each face's attributes (``scan_id``, ``subject``, ``expression``, ...).
    options : mapping
        `radial_options`.
    """
    from facegeo.curves.radial import radial_face_from_canonical
    from facegeo.io.meshes import read_mesh

    return [radial_face_from_canonical(read_mesh(path), attrs=dict(attrs[scan]), **options)
            for scan, path in mesh_paths.items()]


def curve_counts(faces: Sequence) -> dict[str, Any]:
    """What became of the radial curves of `faces` (`facegeo.geometry.radial_face.RadialFace`
    as `radial_face_from_canonical` makes them), for summary.json.

    Returns
    -------
    dict
        ``n_faces``, ``n_curves`` (in all), ``missing`` (as extracted, by reason),
        ``restored`` (by method), ``valid`` (after restoration), ``faces_complete`` (faces
        with every curve valid after restoration) and ``fewest_valid`` (over the faces).
    """
    missing: dict[str, int] = {}
    restored = {"mirror": 0, "pca": 0}
    for f in faces:
        for reason, n in (f.attrs.get("missing") or {}).items():
            missing[reason] = missing.get(reason, 0) + int(n)
        for method in restored:
            restored[method] += int((f.attrs.get("n_restored") or {}).get(method, 0))
    return {"n_faces": len(faces), "n_curves": int(sum(f.n_curves for f in faces)),
            "missing": missing, "restored": restored,
            "valid": int(sum(f.n_valid for f in faces)),
            "faces_complete": int(sum(f.n_valid == f.n_curves for f in faces)),
            "fewest_valid": int(min((f.n_valid for f in faces), default=0))}


def radial_batch(rows: Sequence[Mapping[str, Any]], frames_root: str | os.PathLike,
                 curves_root: str | os.PathLike, root: str | os.PathLike, *,
                 options: Mapping[str, Any], on_scan_error: str = "reject",
                 log=print) -> list[dict]:
    """Extract each scan's radial face from its canonical mesh into `radial_path`.

    Parameters
    ----------
    rows : sequence of mappings
        ``scan_id``, ``subject``, ``expression``, ``path`` (the source scan) per scan.
    frames_root, curves_root, root : path-like
        Where the frames and the level curves were written, and the combination's root.
    options : mapping
        `radial_options`.
    on_scan_error : {"reject", "stop"}

    Returns
    -------
    list of dict
        Each scan's status (`facegeo.workflow.jobs.STATUS_COLUMNS`), in the order of `rows`.
    """
    from facegeo.curves.pipeline import scan_attrs
    from facegeo.curves.radial import radial_face_from_canonical
    from facegeo.io.meshes import read_mesh
    from facegeo.io.store import write_radial_face

    statuses = []
    for row in rows:
        scan = str(row["scan_id"])
        store = radial_path(root, scan)
        with scan_guard(scan, [store], on_scan_error, log) as job:
            job.upstream(curve_path(curves_root, scan))
            job.step = "radial"
            mesh = read_mesh(frame_paths(frames_root, scan)["canonical_mesh"])
            attrs = scan_attrs(row["path"], scan, row["subject"], row["expression"])
            face = radial_face_from_canonical(mesh, attrs=attrs, **options)
            write_radial_face(store, face)
            log(f"scan {scan}: {face.n_valid} of {face.n_curves} radial curves valid "
                f"(restored {face.attrs['n_restored']['total']})")
        job.status["digest"] = outputs_digest([store])
        statuses.append(job.status)
    return statuses


def radial_block(faces_rows: Sequence, faces_cols: Sequence) -> np.ndarray:
    """Per-curve elastic distances of a block of pairs, (R, C, K) radians, NaN where a curve
    is not valid in both faces (`facegeo.geometry.radial_face.radial_distance_block`)."""
    from facegeo.geometry.radial_face import radial_distance_block

    return radial_distance_block(list(faces_rows), list(faces_cols), per_curve=True)


def combine_block(per_curve: np.ndarray, metric=None) -> tuple[np.ndarray, np.ndarray]:
    """Face distances of a block from its per-curve distances.

    Returns
    -------
    total : (R, C) float, radians
        `facegeo.geometry.radial_face.combine_curve_distances`; a pair with no curve valid
        in both gets `MISSING_DISTANCE`.
    curves_used : (R, C) float
        How many curves each pair compared.
    """
    from facegeo.geometry.radial_face import combine_curve_distances

    d = np.asarray(per_curve, dtype=np.float64)
    total = combine_curve_distances(d, metric)
    return np.where(np.isfinite(total), total, MISSING_DISTANCE), \
        np.isfinite(d).sum(axis=-1).astype(np.float64)
