"""The workflow's per-scan work, done for a batch of scans in one process.

A per-scan job costs about 2 s of interpreter start-up (python, numpy, scipy, open3d, the
Snakemake script preamble; this module imports the per-scan pipeline only inside the functions
that use it, so that the jobs that only read faces do not pay for it), as much as the work on a small scan, so the workflow runs the
per-scan stages a batch of scans at a time (``scans_per_job``). Each scan still gets its own
files, written atomically, in the layout a reader expects::

    <frames root>/preprocessed/<scan>.ply, .json     pre-processed mesh, its summary
    <frames root>/canonical/<scan>.ply, .npz, .json  canonical mesh; distance, frame; summary
    <curves root>/curves/<scan>.zarr                 the facial curves (`facegeo.io.store`)

and one scan that fails never stops the batch: with ``on_scan_error: reject`` its outputs
become rejection markers (`facegeo.workflow.rejection`) and the batch goes on; later stages pass the
marker on. Each batch returns a status table that the workflow writes as the job's one
tracked output.
"""

from __future__ import annotations

import contextlib
import json
import os
import traceback
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from facegeo.core.atomic import atomic_output
from facegeo.core.errors import LevelCurveError
from facegeo.core.tolerances import MAX_MESH_BYTES
from facegeo.workflow.rejection import read_rejection, rejection_reason, write_rejected
from facegeo.io.store import save_npz, write_json

__all__ = ["FRAME_OUTPUTS", "CURVE_OUTPUTS", "MEAN_OUTPUTS", "LOO_OUTPUT", "frame_paths",
           "curve_path", "outputs_digest", "mean_paths", "loo_path", "batches", "subject_batches", "blocks",
           "block_ids", "STATUS_COLUMNS", "MEAN_STATUS_COLUMNS", "LOO_STATUS_COLUMNS",
           "ScanGuard", "scan_guard", "frames_batch", "curves_batch", "write_mean",
           "subject_means_batch", "leave_one_out_means", "leave_one_out_batch",
           "max_level_from_summaries", "KERNEL_MODULES", "kernel_sources", "warm_kernels",
           "TRAIN_ROOT", "train_root", "train_statuses", "gather_karcher_tables"]

#: Per-scan outputs of the frames stage: name -> path below the frames root.
FRAME_OUTPUTS = {"preprocessed_mesh": "preprocessed/{scan}.ply",
                 "preprocessed_summary": "preprocessed/{scan}.json",
                 "canonical_mesh": "canonical/{scan}.ply",
                 "canonical_arrays": "canonical/{scan}.npz",
                 "canonical_summary": "canonical/{scan}.json"}
#: Columns of a batch's status table (one row per scan, `ScanGuard.status`); ``digest`` is
#: `outputs_digest` of the scan's outputs, so that the table (the job's one tracked output)
#: changes whenever they do.
STATUS_COLUMNS = ("scan_id", "status", "step", "reason", "digest")
#: Per-scan output of the curves stage, below the curves root.
CURVE_OUTPUTS = {"store": "curves/{scan}.zarr"}
#: Per-subject outputs of the Karcher means (rule mean_subject), below the combination's root.
MEAN_OUTPUTS = {"store": "means/{subject}.zarr", "mesh": "means/{subject}.ply",
                "summary": "means/{subject}.json"}
#: A subject's folder of leave-one-out means (rule mean_loo), below the combination's root.
LOO_OUTPUT = "means/loo/{subject}"
#: Columns of a batch of subject means' status table (one row per subject).
MEAN_STATUS_COLUMNS = ("subject", "n_scans", "iterations", "converged", "digest")
#: Columns of a batch of leave-one-out means' status table (one row per subject).
LOO_STATUS_COLUMNS = ("subject", "n_scans", "n_means", "digest")


def outputs_digest(paths: Sequence[str | os.PathLike]) -> str:
    """A digest (16 hex digits, BLAKE2b) of the contents of `paths`: files, and folders (a
    Zarr store) file by file in sorted order; a missing path counts as empty.

    The status table of a batch is its job's one tracked output; the per-scan files it
    stands for are not tracked. Snakemake skips a job whose inputs were rewritten with the
    same bytes (it compares checksums of small files), so a job downstream of a batch must
    see the table change when the files do, even when every scan's status stays ``ok``.
    """
    import hashlib

    digest = hashlib.blake2b(digest_size=8)
    for path in map(Path, paths):
        files = (sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir()
                 else [path] if path.is_file() else [])
        for f in files:
            digest.update(str(f.relative_to(path.parent)).encode() + b"\0")
            digest.update(f.read_bytes())
    return digest.hexdigest()


def frame_paths(root: str | os.PathLike, scan: str) -> dict[str, str]:
    """The frames stage's per-scan paths of `scan` below `root` (`FRAME_OUTPUTS`)."""
    return {k: f"{root}/{v.format(scan=scan)}" for k, v in FRAME_OUTPUTS.items()}


def curve_path(root: str | os.PathLike, scan: str) -> str:
    """The curve store of `scan` below the curves root."""
    return f"{root}/{CURVE_OUTPUTS['store'].format(scan=scan)}"


#: The fitted metric's training set below the combination's root: its table, its frames and
#: curves (`frame_paths`, `curve_path` below this root), its faces store and summary.
TRAIN_ROOT = "metric/train"


def train_root(root: str | os.PathLike) -> str:
    """The training set's root below the combination's root `root` (`TRAIN_ROOT`)."""
    return f"{root}/{TRAIN_ROOT}"


def train_statuses(paths: Sequence[str | os.PathLike]) -> tuple[list[str], dict[str, str]]:
    """The training scans that got a frame, and why the others did not, from the status
    tables of their frames batches (rule ``metric_train_frames``).

    Returns
    -------
    framed : list of str
        Scan ids whose frame was made, batch by batch.
    skipped : dict
        Scan id -> ``"<step>: <reason>"`` of each rejected scan.
    """
    from facegeo.io.tables import read_table

    framed, skipped = [], {}
    for path in paths:
        for row in read_table(path, all_text=True).to_dict("records"):
            if row["status"] == "ok":
                framed.append(str(row["scan_id"]))
            else:
                skipped[str(row["scan_id"])] = f"{row['step']}: {row['reason']}"
    return framed, skipped


def mean_paths(root: str | os.PathLike, subject: str) -> dict[str, str]:
    """The Karcher mean files of `subject` below the combination's root (`MEAN_OUTPUTS`)."""
    return {k: f"{root}/{v.format(subject=subject)}" for k, v in MEAN_OUTPUTS.items()}


def loo_path(root: str | os.PathLike, subject: str) -> str:
    """The folder of `subject`'s leave-one-out means below the combination's root."""
    return f"{root}/{LOO_OUTPUT.format(subject=subject)}"


def batches(scan_ids: Sequence[str], scans_per_job: int) -> list[list[str]]:
    """Split scan ids into ``ceil(n / scans_per_job)`` batches dealt round-robin, so that
    batch sizes differ by at most one (9 scans at 8 per job: 5 and 4, not 8 and 1).

    Parameters
    ----------
    scan_ids : sequence of str, length n
    scans_per_job : int >= 1

    Returns
    -------
    list of lists of str
        In scan-table order within each batch; at least one batch (possibly empty).
    """
    size = int(scans_per_job)
    if size < 1:
        raise ValueError(f"scans_per_job must be >= 1, got {scans_per_job}")
    ids = [str(s) for s in scan_ids]
    count = max(1, -(-len(ids) // size))
    return [ids[b::count] for b in range(count)]


def subject_batches(members: Mapping[str, Sequence[str]], subjects_per_job: int,
                    min_scans: int = 1) -> list[list[str]]:
    """Split the subjects with at least `min_scans` scans into batches of the Karcher-mean
    jobs: the subjects in sorted order, dealt round-robin by `batches`.

    Parameters
    ----------
    members : mapping of subject -> sequence of scan ids
    subjects_per_job : int >= 1
    min_scans : int
        Leave out subjects with fewer scans (2 for the leave-one-out means).

    Returns
    -------
    list of lists of str
        Every such subject in exactly one batch, sorted within each; the same for the same
        subjects whatever the order of `members`; at least one batch (possibly empty).
    """
    if int(subjects_per_job) < 1:
        raise ValueError(f"subjects_per_job must be >= 1, got {subjects_per_job}")
    subjects = sorted(str(s) for s, ids in members.items() if len(ids) >= int(min_scans))
    return batches(subjects, subjects_per_job)


def blocks(n: int, block_size: int) -> list[tuple[int, int]]:
    """The blocks ``(row, col)`` of the upper triangle of an (n, n) matrix over scans, cut
    into ``ceil(n / block_size)`` row and column ranges of `block_size` scans (the last one
    shorter): ``row <= col``, row-major; at least the one block ``(0, 0)``.

    Parameters
    ----------
    n : int >= 0
    block_size : int >= 1

    Returns
    -------
    list of (int, int)
        ``k (k + 1) / 2`` blocks for ``k = max(1, ceil(n / block_size))``.
    """
    size = int(block_size)
    if size < 1:
        raise ValueError(f"block_size must be >= 1, got {block_size}")
    count = max(1, -(-int(n) // size))
    return [(r, c) for r in range(count) for c in range(r, count)]


def block_ids(ids: Sequence[str], index: int | str, block_size: int) -> list[str]:
    """The scan ids of row (or column) range `index` of `blocks`: ``ids[index * block_size :
    (index + 1) * block_size]``, in table order."""
    size = int(block_size)
    if size < 1:
        raise ValueError(f"block_size must be >= 1, got {block_size}")
    i = int(index)
    return list(ids[i * size:(i + 1) * size])


class _Upstream(Exception):
    """An input of the scan is a rejection marker: pass it on."""

    def __init__(self, content):
        super().__init__(content["reason"])
        self.content = content


class ScanGuard:
    """The state of one scan's work inside `scan_guard`.

    Attributes
    ----------
    step : str
        The step now running (``read``, ``units``, ``preprocess``, ``frame``, ``curves``):
        recorded as the failing step when the work raises.
    status : dict
        ``{"scan_id", "status": "ok" | "rejected", "step", "reason"}`` once the block ends.
    """

    def __init__(self, scan: str):
        self.scan, self.step = scan, "start"
        self.status = dict(zip(STATUS_COLUMNS, (scan, "ok", "", "", "")))

    def upstream(self, *paths) -> None:
        """Stop here, passing the marker on, when any of `paths` is a rejection marker."""
        for path in paths:
            content = read_rejection(path)
            if content is not None:
                raise _Upstream(content)


@contextlib.contextmanager
def scan_guard(scan: str, outputs: Sequence[str | os.PathLike],
               on_scan_error: str = "reject", log=print) -> Iterator[ScanGuard]:
    """Run one scan's work; on failure reject the scan (every output becomes a rejection
    marker) or, with ``on_scan_error="stop"``, raise.

    Every exception rejects the scan, not only `FacegeoError`: one odd scan must never stop a
    run over thousands; an unexpected exception's type is kept in the reason and its traceback
    goes to the log. The block must hold all of the scan's work, writes included.

    Parameters
    ----------
    scan : str
    outputs : sequence of path-like
        The scan's outputs; those ending in ``.zarr`` are folders.
    on_scan_error : {"reject", "stop"}
    log : callable
        Where messages go (default `print`: the job's log).
    """
    guard = ScanGuard(scan)
    outputs = [str(p) for p in outputs]
    folders = [p for p in outputs if p.endswith(".zarr")]
    files = [p for p in outputs if not p.endswith(".zarr")]
    try:
        yield guard
    except _Upstream as up:
        write_rejected(files, folders, scan, up.content["step"], up.content["reason"])
        guard.status.update(status="rejected", step=up.content["step"],
                            reason=up.content["reason"])
        log(f"scan {scan}: rejected upstream at step {up.content['step']!r}: "
            f"{up.content['reason']}")
    except Exception as exc:
        log(traceback.format_exc().rstrip())
        if on_scan_error == "stop":
            raise RuntimeError(f"scan {scan}: {guard.step} failed: {type(exc).__name__}: "
                               f"{exc}") from exc
        content = write_rejected(files, folders, scan, guard.step, rejection_reason(exc))
        guard.status.update(status="rejected", step=guard.step, reason=content["reason"])
        log(f"scan {scan}: rejected at step {guard.step!r}: {content['reason']}")
    guard.status["digest"] = outputs_digest(outputs)


def frames_batch(rows: Sequence[Mapping[str, Any]], root: str | os.PathLike, *,
                 preprocess: Mapping[str, Any], distance: str, safety: float,
                 on_scan_error: str = "reject", max_bytes: int = MAX_MESH_BYTES,
                 log=print) -> list[dict]:
    """Pre-process each scan, then find its canonical frame and surface distance.

    Parameters
    ----------
    rows : sequence of mappings
        One per scan: ``scan_id``, ``path`` (the scan file), ``units`` (mm, cm, m or auto),
        ``nose_tip`` (3 floats in the file's units, or None to detect it).
    root : path-like
        The frames root: outputs go to `frame_paths(root, scan)`.
    preprocess : mapping
        `facegeo.mesh.preprocess.PreprocessOptions` fields.
    distance : {"heat", "exact", "dijkstra"}
        Surface-distance method (config curves.distance).
    safety : float
        The largest valid level is ``safety`` x the critical level.
    on_scan_error : {"reject", "stop"}
    max_bytes : int
        Largest scan file read, bytes of content (config ``dataset.max_file_mib``); a larger
        one is rejected at the ``read`` step.

    Returns
    -------
    list of dict
        Each scan's status (`ScanGuard.status`), in the order of `rows`.
    """
    from facegeo.io.meshes import read_mesh, write_mesh
    from facegeo.curves.pipeline import canonicalise
    from facegeo.mesh.preprocess import PreprocessOptions, preprocess as run_preprocess
    from facegeo.mesh.units import resolve_units

    options = PreprocessOptions(**dict(preprocess))
    statuses = []
    for row in rows:
        scan = str(row["scan_id"])
        paths = frame_paths(root, scan)
        pre_outputs = [paths["preprocessed_mesh"], paths["preprocessed_summary"]]
        with scan_guard(scan, pre_outputs, on_scan_error, log) as job:
            job.step = "read"
            mesh = read_mesh(row["path"], max_bytes=max_bytes)
            job.step = "units"
            mesh_mm, units = resolve_units(mesh, row["units"])
            job.step = "preprocess"
            clean, summary = run_preprocess(mesh_mm, options)
            summary = {"scan_id": scan, "source": str(row["path"]), "units": units, **summary}
            write_mesh(paths["preprocessed_mesh"], clean)
            write_json(paths["preprocessed_summary"], summary)
            log(f"scan {scan}: {mesh.n_vertices} -> {clean.n_vertices} vertices "
                f"(units {units['unit']}, x{units['factor']:g})")
        frame_outputs = [paths["canonical_mesh"], paths["canonical_arrays"],
                         paths["canonical_summary"]]
        with scan_guard(scan, frame_outputs, on_scan_error, log) as job:
            job.upstream(*pre_outputs)
            job.step = "frame"
            nose_tip = row.get("nose_tip")
            if nose_tip is not None:  # manifest nose tips are in the scan file's units
                nose_tip = np.asarray(nose_tip, dtype=np.float64) * units["factor"]
            canonical = canonicalise(clean, nose_tip=nose_tip, distance=distance)
            crit = canonical.critical
            write_mesh(paths["canonical_mesh"], canonical.mesh)
            save_npz(paths["canonical_arrays"], distance=canonical.distance,
                      frame=canonical.frame, nose_tip=canonical.nose_tip)
            write_json(paths["canonical_summary"], {
                "scan_id": scan, "nose_tip": canonical.nose_tip, "frame": canonical.frame,
                "landmarks": canonical.landmarks, "distance_method": distance,
                "critical_level": float(crit.level), "critical_kind": crit.kind,
                "critical_vertex": int(crit.vertex), "critical_point": crit.point,
                "critical_description": crit.describe(),
                "largest_valid_level": float(safety * crit.level),
            })
            log(f"scan {scan}: critical level {crit.level:.2f} mm ({crit.describe()})")
        job.status["digest"] = outputs_digest(pre_outputs + frame_outputs)
        statuses.append(job.status)
    return statuses


def curves_batch(rows: Sequence[Mapping[str, Any]], frames_root: str | os.PathLike,
                 curves_root: str | os.PathLike, *, max_level: float,
                 curves: Mapping[str, Any], on_scan_error: str = "reject",
                 log=print) -> list[dict]:
    """Extract each scan's K level curves of N samples up to `max_level`.

    Levels beyond where a scan's curves break are missing (`Face.valid`); a scan with fewer
    valid levels than ``curves["min_levels"]``, or whose frame was rejected, is rejected.

    Parameters
    ----------
    rows : sequence of mappings
        ``scan_id``, ``subject``, ``expression``, ``path`` (the source scan) per scan.
    frames_root, curves_root : path-like
        Where the frames stage wrote (`frame_paths`) and where the stores go (`curve_path`).
    max_level : float, mm
        L, the same for every scan (rule max_level).
    curves : mapping
        The config's ``curves`` section (levels, points, max_level, distance, extraction,
        min_levels).
    on_scan_error : {"reject", "stop"}

    Returns
    -------
    list of dict
        Each scan's status, in the order of `rows`.
    """
    from facegeo.curves.levels import CriticalLevel
    from facegeo.io.meshes import read_mesh
    from facegeo.curves.pipeline import (CanonicalScan, CurveOptions, default_min_levels,
                                  face_from_canonical, scan_attrs)
    from facegeo.io.store import write_face

    cfg = dict(curves)
    min_levels = cfg.get("min_levels")
    if min_levels is None:
        min_levels = default_min_levels(int(cfg["levels"]))
    options = CurveOptions(n_levels=int(cfg["levels"]), n_samples=int(cfg["points"]),
                           max_level=cfg["max_level"], distance=cfg["distance"],
                           extraction=cfg["extraction"], min_levels=int(min_levels),
                           partial_levels=bool(cfg.get("partial_levels", False)))
    statuses = []
    for row in rows:
        scan = str(row["scan_id"])
        paths = frame_paths(frames_root, scan)
        store = curve_path(curves_root, scan)
        with scan_guard(scan, [store], on_scan_error, log) as job:
            job.upstream(paths["canonical_summary"], paths["preprocessed_summary"])
            job.step = "curves"
            summary = json.loads(Path(paths["canonical_summary"]).read_text())
            with np.load(paths["canonical_arrays"]) as z:
                canonical = CanonicalScan(
                    mesh=read_mesh(paths["canonical_mesh"]), distance=z["distance"],
                    frame=z["frame"], nose_tip=z["nose_tip"], landmarks=summary["landmarks"],
                    critical=CriticalLevel(summary["critical_level"],
                                           summary["critical_vertex"], summary["critical_kind"],
                                           np.asarray(summary["critical_point"])))
            preprocessing = json.loads(Path(paths["preprocessed_summary"]).read_text())
            face = face_from_canonical(canonical, options, max_level=float(max_level),
                                       preprocessing=preprocessing)
            face.attrs = {**scan_attrs(row["path"], scan, row["subject"], row["expression"]),
                          "units": preprocessing.get("units"), **face.attrs}
            write_face(store, face)
            log(f"scan {scan}: {face.n_valid} of {face.n_levels} levels valid x "
                f"{face.n_samples} points up to {float(max_level):.2f} mm")
        statuses.append(job.status)
    return statuses


def write_mean(folder_or_paths, result, label: str, members: Sequence[str],
               subject: str | None = None) -> None:
    """Write a Karcher mean: its store, a mesh of it and a JSON summary.

    Parameters
    ----------
    folder_or_paths : mapping with ``store``, ``mesh``, ``summary`` paths
    result : facegeo.geometry.karcher.KarcherResult
    label : str
        What the mean is of (e.g. ``subject s01 without s01_smile``).
    members : sequence of str
        The scan ids (or subjects) averaged, in the order of ``result.distances``.
    subject : str, optional
        Recorded in the store's attributes.
    """
    from facegeo.geometry.face_space import face_mesh
    from facegeo.io.meshes import write_mesh
    from facegeo.mesh.base import Mesh
    from facegeo.io.store import write_face

    paths = dict(folder_or_paths)
    mean = result.mean
    mean.attrs.update({"label": label, "members": list(members)})
    if subject is not None:
        mean.attrs["subject"] = subject
    write_face(paths["store"], mean)
    vertices, triangles = face_mesh(mean)
    write_mesh(paths["mesh"], Mesh(vertices, triangles, name=label))
    write_json(paths["summary"], {
        "label": label, "members": list(members), "variance": result.variance,
        "gradient_norm": result.gradient_norm,
        "distances": dict(zip(members, result.distances)), "iterations": result.iterations,
        "converged": result.converged, "step": result.step, "weights": result.weights,
        "metric": result.metric.name})


def _batch_faces(store: str | os.PathLike, subjects: Sequence[tuple[str, Sequence[str]]]):
    """Each subject's faces, in the order of its scan ids, from one read of the faces store."""
    from facegeo.io.store import read_faces

    ids = [s for _subject, scans in subjects for s in scans]
    faces = dict(zip(ids, read_faces(store, ids)))
    return [(str(subject), list(scans), [faces[s] for s in scans])
            for subject, scans in subjects]


def subject_means_batch(store: str | os.PathLike,
                        subjects: Sequence[tuple[str, Sequence[str]]],
                        root: str | os.PathLike, metric_for, *, karcher: Mapping[str, Any],
                        params=None, log=print) -> list[dict]:
    """The Karcher mean of each subject of a batch, written to `mean_paths(root, subject)`.

    Each subject's mean is computed and written as it would be alone: its faces in the order
    of its scan ids, under ``metric_for(faces)``.

    Parameters
    ----------
    store : path-like
        The faces store (`facegeo.io.store.write_faces`).
    subjects : sequence of (subject, scan ids)
        The batch, each subject with its (accepted) scans, at least one.
    root : path-like
        The combination's root.
    metric_for : callable
        Faces -> the FaceMetric or (3,) weights to average them under.
    karcher : mapping
        `facegeo.geometry.karcher.karcher_mean` options: ``tol``, ``max_iter``,
        ``max_halvings``, ``exp_steps``.
    params : GeodesicParams, optional

    Returns
    -------
    list of dict
        Per subject (`MEAN_STATUS_COLUMNS`), in the order of `subjects`.
    """
    from facegeo.geometry.karcher import karcher_mean

    k = dict(karcher)
    statuses = []
    for subject, members, faces in _batch_faces(store, subjects):
        label = f"subject {subject}"
        if not members:
            raise ValueError(f"{label}: no faces to average")
        try:
            result = karcher_mean(faces, metric_for(faces), tol=k["tol"],
                                  max_iter=k["max_iter"], max_halvings=k["max_halvings"],
                                  exp_steps=k["exp_steps"], params=params)
        except Exception as exc:
            log(traceback.format_exc().rstrip())
            raise RuntimeError(f"{label}: Karcher mean failed: {type(exc).__name__}: "
                               f"{exc}") from exc
        write_mean(mean_paths(root, subject), result, label, members, subject=subject)
        log(f"{label}: {len(members)} faces, {result.iterations} iterations, converged "
            f"{result.converged}, variance {result.variance[0]:.4g} -> "
            f"{result.variance[-1]:.4g}")
        statuses.append(dict(zip(MEAN_STATUS_COLUMNS, (
            subject, len(members), int(result.iterations), bool(result.converged),
            outputs_digest(mean_paths(root, subject).values())))))
    return statuses


def leave_one_out_batch(store: str | os.PathLike,
                        subjects: Sequence[tuple[str, Sequence[str]]],
                        root: str | os.PathLike, metric_for, *, karcher: Mapping[str, Any],
                        params=None, log=print) -> list[dict]:
    """`leave_one_out_means` for each subject of a batch, into `loo_path(root, subject)`.

    Parameters
    ----------
    store, subjects, root, metric_for, karcher, params
        As `subject_means_batch`; each subject with 2 or more scans.

    Returns
    -------
    list of dict
        Per subject (`LOO_STATUS_COLUMNS`), in the order of `subjects`.
    """
    statuses = []
    for subject, members, faces in _batch_faces(store, subjects):
        try:
            ids = leave_one_out_means(dict(zip(members, faces)), subject,
                                      loo_path(root, subject), metric_for(faces),
                                      karcher=karcher, params=params, log=log)
        except Exception as exc:
            log(traceback.format_exc().rstrip())
            raise RuntimeError(f"subject {subject}: leave-one-out Karcher means failed: "
                               f"{type(exc).__name__}: {exc}") from exc
        statuses.append(dict(zip(LOO_STATUS_COLUMNS, (
            subject, len(members), len(ids), outputs_digest([loo_path(root, subject)])))))
    return statuses


def leave_one_out_means(faces: Mapping[str, Any], subject: str, out: str | os.PathLike,
                        metric, *, karcher: Mapping[str, Any], params=None,
                        log=print) -> list[str]:
    """For each scan of one subject, the Karcher mean of the subject's other scans, written
    to ``out/<scan>.zarr``, ``.ply``, ``.json`` (one folder per subject, atomically).

    Parameters
    ----------
    faces : mapping of scan id -> Face
        The subject's scans (at least 2).
    subject : str
    out : path-like
        The subject's folder of leave-one-out means.
    metric : FaceMetric or (3,) weights
    karcher : mapping
        `facegeo.geometry.karcher.karcher_mean` options: ``tol``, ``max_iter``, ``max_halvings``,
        ``exp_steps``.
    params : GeodesicParams, optional

    Returns
    -------
    list of str
        The scan ids, in the order written.
    """
    from facegeo.geometry.karcher import karcher_mean

    ids = sorted(faces)
    if len(ids) < 2:
        raise ValueError(f"subject {subject}: a leave-one-out mean needs 2 or more scans, "
                         f"got {len(ids)}")
    k = dict(karcher)
    with atomic_output(out, directory=True) as tmp:
        for scan in ids:
            members = [s for s in ids if s != scan]
            label = f"subject {subject} without {scan}"
            result = karcher_mean([faces[s] for s in members], metric, tol=k["tol"],
                                  max_iter=k["max_iter"], max_halvings=k["max_halvings"],
                                  exp_steps=k["exp_steps"], params=params)
            write_mean({"store": tmp / f"{scan}.zarr", "mesh": tmp / f"{scan}.ply",
                        "summary": tmp / f"{scan}.json"}, result, label, members)
            log(f"{label}: {len(members)} faces, {result.iterations} iterations, converged "
                f"{result.converged}")
    return ids


def max_level_from_summaries(paths, requested: float | str,
                             coverage: float | None = None) -> dict[str, Any]:
    """`choose_max_level` over the frame summaries of a data set (the workflow's
    ``results/canonical/{scan}.json``, one JSON object per scan with ``scan_id`` and
    ``largest_valid_level``, mm).

    Rejected scans (a rejection marker in place of the summary) take no
    part. With ``requested = "auto"`` and every scan rejected (or no paths) there is no `L`
    (``max_level`` None, ``n_scans`` 0); a number is used as given whatever the scans.

    Parameters
    ----------
    paths : iterable of path-like
        Frame summaries (or markers), in scan-table order.
    requested : float (mm) or "auto"
        ``curves.max_level``.
    coverage : float in (0, 1], optional
        ``curves.auto_coverage``; default `facegeo.curves.pipeline.DEFAULT_AUTO_COVERAGE`.

    Returns
    -------
    dict
        As `choose_max_level`; ``per_scan`` holds the accepted scans only.

    Raises
    ------
    LevelCurveError
        A summary that is not a JSON object with a ``scan_id`` and a finite, non-negative
        ``largest_valid_level``, or two summaries of one scan (the message names the file).
    ConfigError
        `coverage` outside (0, 1].
    """
    per_scan: dict[str, float] = {}
    for path in paths:
        if read_rejection(path) is not None:
            continue
        try:
            s = json.loads(Path(path).read_text(encoding="utf-8"))
            scan, level = str(s["scan_id"]), float(s["largest_valid_level"])
        except (OSError, ValueError, TypeError, KeyError) as exc:
            raise LevelCurveError(f"{path}: not a frame summary with scan_id and "
                                  f"largest_valid_level ({type(exc).__name__}: {exc})") from exc
        if not (np.isfinite(level) and level >= 0):
            raise LevelCurveError(f"{path}: largest_valid_level must be a finite, non-negative "
                                  f"number of mm, got {level!r}")
        if scan in per_scan:
            raise LevelCurveError(f"{path}: a second summary of scan {scan!r}")
        per_scan[scan] = level
    from facegeo.curves.pipeline import DEFAULT_AUTO_COVERAGE, choose_max_level

    return choose_max_level(per_scan, requested,
                            DEFAULT_AUTO_COVERAGE if coverage is None else coverage)


# ---------------------------------------------------------------------------- kernels

#: The numba kernel modules `warm_kernels` compiles, in the order the workflow needs them.
KERNEL_MODULES = ("facegeo.mesh._kernels", "facegeo.geometry._curve_kernels",
                  "facegeo.geometry._bound_kernels", "facegeo.geometry._elastic_kernels")


def kernel_sources() -> list[str]:
    """The source files of `KERNEL_MODULES` (found without importing them, or numba)."""
    import importlib.util

    return [importlib.util.find_spec(m).origin for m in KERNEL_MODULES]


def may_be_dense(dataset: Mapping[str, Any] | None) -> bool:
    """Whether a data-set section (``dataset`` or ``metric.train``) may hold scans denser
    than pre-processing's floor (`facegeo.mesh.preprocess.PreprocessOptions.min_edge_length`),
    which are decimated first: a folder of the user's scans, or range scans; the generators'
    mesh scans are coarser."""
    if not dataset:
        return False
    scanner = dataset.get("scanner") or {}
    return dataset.get("kind") == "folder" or scanner.get("kind") == "range"


def warm_kernels(log=print, bounds: bool = True, decimate: bool = True,
                 elastic: bool = True) -> dict:
    """Compile the numba kernels once, before the jobs that use them start, by running the
    real code on two tiny synthetic scans: pre-processing (the remesher's kernels), then
    curves, distances under the paper's and a weighted metric, a Karcher mean and a geodesic
    (path straightening), then the lower bound of ``distance.mode: refine``.

    Each module is compiled under its lock (`facegeo.core.jit.compiling`), so that the jobs
    that import it meanwhile wait and load it from numba's cache instead of compiling it
    again; a module already compiled for its current source is skipped. The tiny results are
    discarded. The workflow runs this as its first job, beside the data set's generation.

    Parameters
    ----------
    log : callable
        Where messages go.
    bounds : bool
        Also compile the lower-bound kernel (``distance.mode: refine``); an exact-mode run
        never uses it.
    decimate : bool
        Also compile the decimation of dense scans (`may_be_dense`), when the mesh module is
        compiled now (about 20 s of CPU); otherwise the first job with a dense scan compiles
        it.
    elastic : bool
        Also compile the elastic metric's kernels (radial curves, config ``radial``); a run
        without radial curves never uses them.

    Returns
    -------
    dict
        ``{"modules": {name: "compiled" | "cached"}, "numba": version, "cpu_s": {name: s}}``.
    """
    import time

    import numba

    from facegeo.core.jit import compiling

    mesh, curves, bound_module, elastic_module = KERNEL_MODULES
    files = dict(zip(KERNEL_MODULES, kernel_sources()))
    out = {"modules": {}, "cpu_s": {}, "numba": numba.__version__}

    def done(module, compiled, t0):
        out["modules"][module] = "compiled" if compiled else "cached"
        out["cpu_s"][module] = round(time.process_time() - t0, 1)
        log(f"{module}: {out['modules'][module]} ({out['cpu_s'][module]} s CPU)")

    t0 = time.process_time()
    with compiling(files[curves]) as need_curves:
        with compiling(files[mesh]) as need_mesh:  # released first: frames need it first
            faces = _warm_faces() if need_mesh or need_curves else None
            if need_mesh and decimate:
                _warm_decimate()
        done(mesh, need_mesh, t0)
        t0 = time.process_time()
        if need_curves:
            _warm_geometry(faces)
        done(curves, need_curves, t0)
    for module, wanted, warm in ((elastic_module, elastic, _warm_elastic),
                                 (bound_module, bounds, _warm_bounds)):
        if not wanted:
            continue
        t0 = time.process_time()
        with compiling(files[module]) as needed:
            if needed:
                warm()
            done(module, needed, t0)
    return out


def _warm_elastic() -> None:
    """The elastic distance of two small open curves, and of two closed ones."""
    from facegeo.geometry import elastic

    s = np.linspace(0.0, 1.0, 12)
    a = np.stack([s, np.sin(3.0 * s), np.zeros_like(s)], axis=-1)
    b = np.stack([s, np.sin(3.0 * s + 0.3), 0.1 * s], axis=-1)
    elastic.distance(a[None], b[None])
    t = np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False)
    ring = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=-1)
    elastic.distance(ring[None], (ring * [1.0, 0.7, 1.0])[None], closed=True)


def _warm_bounds() -> None:
    """The angle bound of distance.mode refine on three tiny faces (shifted circles)."""
    from facegeo.geometry import bounds as bd
    from facegeo.geometry import face_space as fs

    k, n = 2, 8
    s = 2.0 * np.pi * np.arange(n) / n
    vel = np.stack([np.stack([np.stack([-np.sin(s + t), np.cos(s + t), np.zeros(n)], -1)] * k)
                    for t in (0.0, 0.2, 0.5)])
    inp = bd.bound_inputs(np.zeros((3, k, 3)), vel, np.ones((3, k)), np.ones((3, k), bool),
                          1.0, fs.FaceMetric.paper(k))
    bd.angle_bounds(inp)


def _warm_decimate() -> None:
    """A tiny scan decimated before pre-processing (a target edge far above its own)."""
    from facegeo.data.synthetic import synth_scan
    from facegeo.mesh.preprocess import PreprocessOptions, preprocess

    scan, _ = synth_scan(0, 1, "neutral", n_vertices=3000)
    preprocess(scan.mesh, PreprocessOptions(target_edge_length=20.0, remesh_iterations=1))


def _warm_faces():
    """Two tiny simulated scans through pre-processing, frame and curves (4 levels, 16 points)."""
    from facegeo.curves.pipeline import CurveOptions, scan_to_face
    from facegeo.data.synthetic import synth_scan

    options = CurveOptions(n_levels=4, n_samples=16, max_level=30.0, min_levels=1)
    faces = []
    for subject in (1, 2):
        scan, _ = synth_scan(0, subject, "neutral", n_vertices=3000)
        faces.append(scan_to_face(scan.mesh, curve_options=options).face)
    return faces


def _warm_geometry(faces) -> None:
    """Distances, a Karcher mean and a geodesic under the paper's and a weighted metric."""
    from facegeo.geometry import face_space as fs
    from facegeo.geometry.karcher import karcher_mean

    k, n = faces[0].velocity.shape[:2]
    arc = 1.0 + 0.5 * np.cos(np.linspace(0.0, 2.0 * np.pi, n, endpoint=False))
    weighted = fs.FaceMetric(weights=(1.0, 1.0, 1.0), level=np.ones((3, k)),
                             arc=np.tile(arc, (k, 1)), name="warm-up")
    for metric in ((1.0, 1.0, 1.0), weighted):
        fs.pairwise_distances(faces, weights=metric, show_progress=False)
        karcher_mean(faces, weights=metric, max_iter=2)
    fs.geodesic(faces[0], faces[1])


def gather_karcher_tables(tables: Sequence, scan_order: Sequence[str],
                          subjects: Sequence[str]):
    """The karcher_batch tables as one: every row once, in `scan_order`.

    Parameters
    ----------
    tables : sequence of DataFrame
        ``scan_id``, ``subject`` and one column per subject (each scan's distance to every
        subject's mean), read as text so that the values are copied unchanged.
    scan_order : sequence of str
        The accepted scans, in matrix order.
    subjects : sequence of str
        Every subject, the columns of the table when there is no row at all.

    Raises
    ------
    ValueError
        A scan in two tables or not among `scan_order`, or tables of other columns.
    """
    import pandas as pd

    columns = ["scan_id", "subject", *[str(s) for s in subjects]]
    if not tables:
        return pd.DataFrame(columns=columns)
    for t in tables:
        if list(t.columns) != list(tables[0].columns):
            raise ValueError(f"karcher tables of other columns: {list(t.columns)} and "
                             f"{list(tables[0].columns)}")
    table = pd.concat(list(tables), ignore_index=True)
    ids = table["scan_id"].astype(str)
    if ids.duplicated().any():
        raise ValueError(f"scans in two karcher tables: {sorted(set(ids[ids.duplicated()]))}")
    position = {s: i for i, s in enumerate(scan_order)}
    unknown = sorted(set(ids) - set(position))
    if unknown:
        raise ValueError(f"karcher tables hold scans that are not accepted: {unknown}")
    order = np.argsort(ids.map(position).to_numpy(), kind="stable")
    return table.iloc[order].reset_index(drop=True)
