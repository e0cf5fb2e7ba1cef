"""From a scan to its facial curves: Algorithm 1 of the paper, end to end.

read -> `facegeo.mesh.preprocess.preprocess` -> `facegeo.mesh.landmarks.canonical_frame` (nose tip,
symmetry plane, up) -> move into the canonical frame -> `facegeo.mesh.surface_distance` from the
tip -> `facegeo.curves.levels.extract_curves` -> a `Face` with full provenance -> `facegeo.io.store`.

Every failure is re-raised as the same `FacegeoError` type with the step named in its
message, and no store is written unless every step succeeded.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from facegeo.curves.levels import (DEFAULT_N_LEVELS, DEFAULT_N_SAMPLES, EXTRACTIONS, CriticalLevel,
                            critical_level, extract_curves)
from facegeo.core.errors import ConfigError, FacegeoError
from facegeo.geometry.face import Face
from facegeo.io.meshes import read_mesh, write_mesh
from facegeo.mesh.landmarks import canonical_frame
from facegeo.mesh.base import Mesh
from facegeo.mesh.preprocess import PreprocessOptions, preprocess
from facegeo.io.store import sha256_file, write_face
from facegeo.mesh.surface_distance import METHODS, SurfaceDistance
from facegeo.mesh.units import resolve_units

__all__ = ["CurveOptions", "CanonicalScan", "ScanResult", "canonicalise", "face_from_canonical",
           "scan_attrs", "scan_to_face", "process_scan", "choose_max_level",
           "default_min_levels"]

#: Default maximum level `L`, mm. Synthetic and ICT faces, after hole filling, allow about
#: 95 to 130 mm (the outer rim); 80 mm covers the nose, eyes, cheeks, mouth and chin.
DEFAULT_MAX_LEVEL = 80.0


#: ``max_level: auto`` takes the largest `L` that at least this fraction of scans reach.
DEFAULT_AUTO_COVERAGE = 0.95


def default_min_levels(n_levels: int) -> int:
    """``curves.min_levels: null``: half of the `K` levels (rounded up)."""
    return max(1, -(-int(n_levels) // 2))


def choose_max_level(per_scan: dict[str, float], requested: float | str,
                     coverage: float = DEFAULT_AUTO_COVERAGE) -> dict[str, Any]:
    """One `L` for a data set, from each scan's largest valid level.

    Parameters
    ----------
    per_scan : dict of scan id to float, mm
        Each scan's largest valid level (``safety`` times its critical level).
    requested : float (mm) or "auto"
        A number is used as given (scans that do not reach it keep fewer levels); ``"auto"``
        takes the largest `L` that at least `coverage` of the scans reach: with the levels
        sorted ascending ``a_0 <= ... <= a_{n-1}``, ``L = a_j`` with ``j = n - ceil(coverage
        n)`` (so one odd scan cannot cut every face short; with ``coverage = 1`` it is the
        minimum, the old rule).
    coverage : float in (0, 1]

    Returns
    -------
    dict
        ``max_level`` (mm, None when there are no scans and `requested` is "auto"),
        ``auto``, ``coverage``, ``rule``, ``n_scans``, ``n_reaching``, ``short_scans`` (ids
        whose largest valid level is below `L`, ascending by level), ``per_scan``.
    """
    if not 0 < coverage <= 1:
        raise ConfigError(f"curves.auto_coverage must lie in (0, 1], got {coverage!r}")
    levels = sorted((float(v), k) for k, v in per_scan.items())
    n = len(levels)
    auto = requested == "auto"
    if auto:
        if n == 0:
            level = None
        else:
            j = n - int(np.ceil(coverage * n - 1e-9))
            level = levels[max(j, 0)][0]
        rule = (f"auto: the largest L that at least {100 * coverage:g}% of the scans reach")
    else:
        level = float(requested)
        rule = "configured"
    short = [k for v, k in levels if level is not None and v < level]
    return {"max_level": level, "auto": auto, "coverage": float(coverage), "rule": rule,
            "n_scans": n, "n_reaching": n - len(short), "short_scans": short,
            "per_scan": dict(per_scan)}


@dataclass(frozen=True)
class CurveOptions:
    """How curves are extracted from a pre-processed, canonical face.

    Parameters
    ----------
    n_levels : int
        `K`, number of levels.
    n_samples : int
        `N`, samples per curve.
    max_level : float (mm) or "auto"
        `L`. A number is the same for every face (so faces are comparable); ``"auto"`` takes
        the largest `L` that this face allows (see `facegeo.curves.levels.largest_valid_level`).
    distance : {"heat", "dijkstra", "exact"}
        Surface-distance method.
    extraction : {"isoline", "strip"}
        Curve-extraction method.
    strip_half_width : float, mm, optional
        Half-width `delta` of the strip method.
    min_levels : int, optional
        ``None`` (strict): every level up to `L` must be a closed curve, else
        `LevelCurveError`. An integer: levels beyond where the scan's curves break (an
        unfillable hole, a scan cut short) are missing (``Face.valid``), and a scan with
        fewer valid levels raises `LevelCurveError`.
    partial_levels : bool
        Keep levels whose level set ends on the mesh boundary in open arcs, their gaps
        bridged and the bridges' samples invalid (``Face.sample_valid``; needs `min_levels`
        and extraction ``"isoline"``; `facegeo.curves.levels.extract_curves` ``partial``).
        Off by default; when off it is left out of the stored parameters, so stores written
        without it are unchanged.
    """

    n_levels: int = DEFAULT_N_LEVELS
    n_samples: int = DEFAULT_N_SAMPLES
    max_level: float | str = DEFAULT_MAX_LEVEL
    distance: str = "heat"
    extraction: str = "isoline"
    strip_half_width: float | None = None
    min_levels: int | None = None
    partial_levels: bool = False

    def validate(self, name: str = "curve options") -> None:
        """Raise `ConfigError` naming the offending option."""
        for key in ("n_levels", "n_samples"):
            value = getattr(self, key)
            if not isinstance(value, (int, np.integer)) or value < (1 if key == "n_levels" else 8):
                raise ConfigError(f"{name}: {key} must be an integer >= "
                                  f"{1 if key == 'n_levels' else 8}, got {value!r}")
        if self.max_level != "auto":
            if not isinstance(self.max_level, (int, float)) or not np.isfinite(self.max_level) \
                    or self.max_level <= 0:
                raise ConfigError(f"{name}: max_level must be a positive number of mm or "
                                  f"'auto', got {self.max_level!r}")
        if self.min_levels is not None and (
                not isinstance(self.min_levels, (int, np.integer)) or isinstance(self.min_levels, bool)
                or not 1 <= self.min_levels <= self.n_levels):
            raise ConfigError(f"{name}: min_levels must be null or an integer in [1, n_levels = "
                              f"{self.n_levels}], got {self.min_levels!r}")
        if not isinstance(self.partial_levels, (bool, np.bool_)):
            raise ConfigError(f"{name}: partial_levels must be true or false, "
                              f"got {self.partial_levels!r}")
        if self.partial_levels and (self.min_levels is None or self.extraction != "isoline"):
            raise ConfigError(f"{name}: partial_levels needs min_levels (missing levels) and "
                              f"extraction 'isoline'")
        if self.distance not in METHODS:
            raise ConfigError(f"{name}: distance must be one of {', '.join(METHODS)}, "
                              f"got {self.distance!r}")
        if self.extraction not in EXTRACTIONS:
            raise ConfigError(f"{name}: extraction must be one of {', '.join(EXTRACTIONS)}, "
                              f"got {self.extraction!r}")


@dataclass
class CanonicalScan:
    """A pre-processed scan moved into the canonical frame, with its distance field.

    Attributes
    ----------
    mesh : Mesh
        The surface in the canonical frame (tip at the origin, symmetry plane x = 0, +y up,
        +z out of the face), mm.
    distance : (n,) float, mm
        Surface distance from the nose tip at every vertex of `mesh`.
    frame : (4, 4) float
        Scan coordinates -> canonical frame.
    nose_tip : (3,) float, mm
        The nose tip in scan coordinates.
    landmarks : dict
        Diagnostics of the frame fit (JSON types): ``symmetry_fitness``, ``symmetry_rmse``,
        ``up_contrast``, ``nose_tip_given``.
    critical : CriticalLevel
        The first level at which level sets stop being closed loops round the tip.
    """

    mesh: Mesh
    distance: np.ndarray
    frame: np.ndarray
    nose_tip: np.ndarray
    landmarks: dict[str, Any]
    critical: CriticalLevel


@dataclass
class ScanResult:
    """Everything `scan_to_face` produced: the `face` (curves with provenance in ``attrs``),
    the `canonical` scan it came from and the pre-processing `summary`."""

    face: Face
    canonical: CanonicalScan
    summary: dict[str, Any]

    @property
    def mesh(self) -> Mesh:
        """The pre-processed surface in the canonical frame."""
        return self.canonical.mesh

    @property
    def frame(self) -> np.ndarray:
        """(4, 4) scan -> canonical frame."""
        return self.canonical.frame


def _step(name: str, step: str, exc: FacegeoError) -> FacegeoError:
    """Prefix `exc`'s message with the scan and the step, keeping its type and attributes."""
    message = str(exc)
    if message.startswith(f"{name}: "):  # most messages already name the mesh
        message = message[len(name) + 2:]
    exc.args = (f"{name}: step {step!r}: {message}",) + tuple(exc.args[1:])
    return exc


def canonicalise(mesh: Mesh, *, nose_tip: np.ndarray | None = None,
                 distance: str = "heat") -> CanonicalScan:
    """Find the canonical frame of a pre-processed scan and the distance from its nose tip.

    Parameters
    ----------
    mesh : Mesh
        Pre-processed scan (`facegeo.mesh.preprocess.preprocess`), any pose, mm.
    nose_tip : (3,) float, mm, optional
        A known nose tip in scan coordinates; detected when absent.
    distance : {"heat", "dijkstra", "exact"}
        Surface-distance method.

    Raises
    ------
    FacegeoError
        `LandmarkError` or `SurfaceDistanceError`, the message naming the mesh and the step.
    """
    step = "landmarks"
    try:
        frame, info = canonical_frame(mesh, nose_tip=nose_tip, details=True)
        canonical = mesh.transformed(frame)
        step = "surface distance"
        field = SurfaceDistance(canonical, method=distance).from_point(np.zeros(3))
        step = "curves"
        critical = critical_level(canonical, field)
    except FacegeoError as exc:
        raise _step(mesh.name, step, exc) from exc
    landmarks = {"symmetry_fitness": float(info["symmetry"]["fitness"]),
                 "symmetry_rmse": float(info["symmetry"]["rmse"]),
                 "up_contrast": float(info["up_contrast"]),
                 "nose_tip_given": nose_tip is not None}
    return CanonicalScan(canonical, field, frame, np.asarray(info["nose_tip"], dtype=np.float64),
                         landmarks, critical)


def face_from_canonical(scan: CanonicalScan, options: CurveOptions,
                        max_level: float | str | None = None,
                        preprocessing: dict[str, Any] | None = None,
                        preprocess_options: PreprocessOptions | None = None) -> Face:
    """Extract the curves of a canonical scan and attach the provenance attributes.

    Parameters
    ----------
    scan : CanonicalScan
    options : CurveOptions
    max_level : float (mm) or "auto", optional
        Overrides ``options.max_level`` (e.g. one `L` chosen for a whole data set).
    preprocessing : dict, optional
        The pre-processing summary, stored as the ``preprocessing`` attribute.
    preprocess_options : PreprocessOptions, optional
        Stored with the parameters.

    Returns
    -------
    Face
        ``attrs``: ``nose_tip`` (scan coordinates), ``frame``, ``landmarks``, ``parameters``
        (``curves``, ``preprocess``, ``extraction``), ``preprocessing``.
    """
    level = options.max_level if max_level is None else max_level
    try:
        face = extract_curves(scan.mesh, scan.distance, level, n_levels=options.n_levels,
                              n_samples=options.n_samples, method=options.extraction,
                              strip_half_width=options.strip_half_width,
                              min_levels=options.min_levels,
                              partial=bool(options.partial_levels))
    except FacegeoError as exc:
        raise _step(scan.mesh.name, "curves", exc) from exc
    face.attrs = {
        "nose_tip": scan.nose_tip.tolist(),
        "frame": scan.frame.tolist(),
        "landmarks": dict(scan.landmarks),
        "parameters": {"curves": _curve_parameters(options),
                       "preprocess": (dataclasses.asdict(preprocess_options)
                                      if preprocess_options is not None else None),
                       "extraction": dict(face.attrs)},
        "preprocessing": preprocessing,
    }
    return face


def _curve_parameters(options: CurveOptions) -> dict[str, Any]:
    """The curve options as stored: every field, ``partial_levels`` only when on (stores
    written without partial levels keep their parameters as they were)."""
    params = dataclasses.asdict(options)
    if not options.partial_levels:
        params.pop("partial_levels")
    return params


def scan_attrs(source: str | os.PathLike, scan_id: str | None = None,
               subject: str | None = None, expression: str | None = None) -> dict[str, Any]:
    """Identity and provenance attributes of a store: ids and the source file's sha256."""
    source = Path(source)
    return {"scan_id": scan_id if scan_id is not None else source.name.split(".")[0],
            "subject": subject, "expression": expression,
            "source": {"path": str(source.resolve()), "sha256": sha256_file(source)}}


def scan_to_face(mesh: Mesh, *, preprocess_options: PreprocessOptions | None = None,
                 curve_options: CurveOptions | None = None,
                 nose_tip: np.ndarray | None = None) -> ScanResult:
    """Pre-process a scan, find its canonical frame and extract its facial curves.

    Parameters
    ----------
    mesh : Mesh
        The raw scan, mm (any pose).
    preprocess_options : PreprocessOptions, optional
    curve_options : CurveOptions, optional
    nose_tip : (3,) float, mm, optional
        A known nose tip in scan coordinates; detected when absent.

    Returns
    -------
    ScanResult

    Raises
    ------
    FacegeoError
        The subclass of the failing step, its message prefixed with the mesh name and step.
    """
    preprocess_options = preprocess_options or PreprocessOptions()
    curve_options = curve_options or CurveOptions()
    curve_options.validate()
    try:
        clean, summary = preprocess(mesh, preprocess_options)
    except FacegeoError as exc:
        raise _step(mesh.name, "preprocess", exc) from exc
    canonical = canonicalise(clean, nose_tip=nose_tip, distance=curve_options.distance)
    face = face_from_canonical(canonical, curve_options, preprocessing=summary,
                               preprocess_options=preprocess_options)
    return ScanResult(face=face, canonical=canonical, summary=summary)


def process_scan(path: str | os.PathLike, out: str | os.PathLike, *,
                 scan_id: str | None = None, subject: str | None = None,
                 expression: str | None = None, nose_tip: np.ndarray | None = None,
                 preprocess_options: PreprocessOptions | None = None,
                 curve_options: CurveOptions | None = None,
                 mesh_out: str | os.PathLike | None = None, units: str = "mm") -> ScanResult:
    """Read a scan file, extract its curves and write the Zarr store `out` (atomically).

    Parameters
    ----------
    path : path-like
        Any format `facegeo.io.meshes.read_mesh` reads.
    out : path-like
        Destination store, conventionally ``<scan_id>.zarr``.
    scan_id, subject, expression : str, optional
        Stored as attributes; `scan_id` defaults to the file name without extension.
    nose_tip : (3,) float, mm, optional
        Known nose tip in scan coordinates.
    preprocess_options, curve_options : optional
    mesh_out : path-like, optional
        Also write the pre-processed surface in the canonical frame as PLY.
    units : {"mm", "cm", "m", "auto"}
        The scan file's units (`facegeo.mesh.units.resolve_units`); the store's ``units``
        attribute records the factor to mm. `nose_tip` is in the file's units too. The
        ``frame`` attribute maps the scan, converted to mm, to the canonical frame.

    Returns
    -------
    ScanResult
    """
    path = Path(path)
    mesh = read_mesh(path)
    try:
        mesh, unit_info = resolve_units(mesh, units)
    except FacegeoError as exc:
        raise _step(mesh.name, "units", exc) from exc
    if nose_tip is not None:
        nose_tip = np.asarray(nose_tip, dtype=np.float64) * unit_info["factor"]
    result = scan_to_face(mesh, preprocess_options=preprocess_options,
                          curve_options=curve_options, nose_tip=nose_tip)
    attrs = scan_attrs(path, scan_id, subject, expression)
    attrs["units"] = unit_info
    attrs.update(result.face.attrs)
    result.face.attrs = attrs
    if mesh_out is not None:
        write_mesh(mesh_out, result.mesh)
    write_face(out, result.face)
    return result
