"""From a scan to its facial curves: Algorithm 1 of the paper, end to end.

read -> `facegeo.preprocess.preprocess` -> `facegeo.landmarks.canonical_frame` (nose tip,
symmetry plane, up) -> move into the canonical frame -> `facegeo.surface_distance` from the
tip -> `facegeo.curves.extract_curves` -> a `Face` with full provenance -> `facegeo.store`.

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

from facegeo.curves import DEFAULT_N_LEVELS, DEFAULT_N_SAMPLES, EXTRACTIONS, extract_curves
from facegeo.errors import ConfigError, FacegeoError
from facegeo.face import Face
from facegeo.io import read_mesh, write_mesh
from facegeo.landmarks import canonical_frame
from facegeo.mesh import Mesh
from facegeo.preprocess import PreprocessOptions, preprocess
from facegeo.store import sha256_file, write_face
from facegeo.surface_distance import METHODS, SurfaceDistance

__all__ = ["CurveOptions", "ScanResult", "scan_to_face", "process_scan"]

#: Default maximum level `L`, mm. Synthetic and ICT faces, after hole filling, allow about
#: 95 to 130 mm (the outer rim); 80 mm covers the nose, eyes, cheeks, mouth and chin.
DEFAULT_MAX_LEVEL = 80.0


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
        the largest `L` that this face allows (see `facegeo.curves.largest_valid_level`).
    distance : {"heat", "dijkstra", "exact"}
        Surface-distance method.
    extraction : {"isoline", "strip"}
        Curve-extraction method.
    strip_half_width : float, mm, optional
        Half-width `delta` of the strip method.
    """

    n_levels: int = DEFAULT_N_LEVELS
    n_samples: int = DEFAULT_N_SAMPLES
    max_level: float | str = DEFAULT_MAX_LEVEL
    distance: str = "heat"
    extraction: str = "isoline"
    strip_half_width: float | None = None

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
        if self.distance not in METHODS:
            raise ConfigError(f"{name}: distance must be one of {', '.join(METHODS)}, "
                              f"got {self.distance!r}")
        if self.extraction not in EXTRACTIONS:
            raise ConfigError(f"{name}: extraction must be one of {', '.join(EXTRACTIONS)}, "
                              f"got {self.extraction!r}")


@dataclass
class ScanResult:
    """Everything `scan_to_face` produced.

    Attributes
    ----------
    face : Face
        The curves, in the canonical frame, with provenance in ``attrs``.
    mesh : Mesh
        The pre-processed surface in the canonical frame, mm.
    distance : (n,) float, mm
        Surface distance from the nose tip at every vertex of `mesh`.
    frame : (4, 4) float
        Scan coordinates -> canonical frame.
    """

    face: Face
    mesh: Mesh
    distance: np.ndarray
    frame: np.ndarray


def _step(name: str, step: str, exc: FacegeoError) -> FacegeoError:
    """Prefix `exc`'s message with the scan and the step, keeping its type and attributes."""
    message = str(exc)
    exc.args = (f"{name}: step {step!r}: {message}",) + tuple(exc.args[1:])
    return exc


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
    name = mesh.name
    step = "preprocess"
    try:
        clean, summary = preprocess(mesh, preprocess_options)
        step = "landmarks"
        frame, info = canonical_frame(clean, nose_tip=nose_tip, details=True)
        canonical = clean.transformed(frame)
        step = "surface distance"
        solver = SurfaceDistance(canonical, method=curve_options.distance)
        distance = solver.from_point(np.zeros(3))
        step = "curves"
        face = extract_curves(canonical, distance, curve_options.max_level,
                              n_levels=curve_options.n_levels,
                              n_samples=curve_options.n_samples,
                              method=curve_options.extraction,
                              strip_half_width=curve_options.strip_half_width)
    except FacegeoError as exc:
        raise _step(name, step, exc) from exc
    extraction_attrs = dict(face.attrs)
    face.attrs = {
        "nose_tip": np.asarray(info["nose_tip"], dtype=np.float64).tolist(),
        "nose_tip_given": nose_tip is not None,
        "frame": frame.tolist(),
        "landmarks": {"symmetry_fitness": float(info["symmetry"]["fitness"]),
                      "symmetry_rmse": float(info["symmetry"]["rmse"]),
                      "up_contrast": float(info["up_contrast"])},
        "parameters": {"preprocess": dataclasses.asdict(preprocess_options),
                       "curves": dataclasses.asdict(curve_options),
                       "extraction": extraction_attrs},
        "preprocessing": summary,
    }
    return ScanResult(face=face, mesh=canonical, distance=distance, frame=frame)


def process_scan(path: str | os.PathLike, out: str | os.PathLike, *,
                 scan_id: str | None = None, subject: str | None = None,
                 expression: str | None = None, nose_tip: np.ndarray | None = None,
                 preprocess_options: PreprocessOptions | None = None,
                 curve_options: CurveOptions | None = None,
                 mesh_out: str | os.PathLike | None = None) -> ScanResult:
    """Read a scan file, extract its curves and write the Zarr store `out` (atomically).

    Parameters
    ----------
    path : path-like
        Any format `facegeo.io.read_mesh` reads.
    out : path-like
        Destination store, conventionally ``<scan_id>.zarr``.
    scan_id, subject, expression : str, optional
        Stored as attributes; `scan_id` defaults to the file name without extension.
    nose_tip : (3,) float, mm, optional
        Known nose tip in scan coordinates.
    preprocess_options, curve_options : optional
    mesh_out : path-like, optional
        Also write the pre-processed surface in the canonical frame as PLY.

    Returns
    -------
    ScanResult
    """
    path = Path(path)
    mesh = read_mesh(path)
    result = scan_to_face(mesh, preprocess_options=preprocess_options,
                          curve_options=curve_options, nose_tip=nose_tip)
    attrs: dict[str, Any] = {
        "scan_id": scan_id if scan_id is not None else path.name.split(".")[0],
        "subject": subject, "expression": expression,
        "source": {"path": str(path.resolve()), "sha256": sha256_file(path)},
    }
    attrs.update(result.face.attrs)
    result.face.attrs = attrs
    if mesh_out is not None:
        write_mesh(mesh_out, result.mesh)
    write_face(out, result.face)
    return result
