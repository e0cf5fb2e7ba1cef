"""Facial curves: radial curves from the nose tip (Drira, Ben Amor, Srivastava, Daoudi and
Slama, IEEE TPAMI 2013).

The mesh is in the canonical frame (nose tip at the origin, symmetry plane ``x = 0``, ``+y``
up, ``+z`` out of the face; `facegeo.curves.pipeline.canonicalise`). The radial curve at angle
``alpha`` is the section of the surface by the half-plane bounded by the tip's normal axis
(the ``z`` axis of the frame) in the direction

    ``u(alpha) = (-sin alpha, cos alpha, 0)``:

``alpha = 0`` runs up the nose bridge to the forehead, and ``alpha`` grows counter-clockwise
seen from ``+z`` (the level curves' orientation; ``alpha = pi`` runs down to the chin). The
mirror image (``x -> -x``) of the curve at ``alpha`` is the curve at ``-alpha``.

Extraction (`radial_curve`)
---------------------------
- The plane ``{p . n(alpha) = 0}``, ``n(alpha) = (cos alpha, sin alpha, 0)``, cuts the mesh
  exactly: on every triangle edge with one end below the plane (``f < 0``) and one at or above
  it, the crossing point by linear interpolation; each crossed triangle holds one segment
  between its two crossed edges; segments are joined through their shared edges (the graph of
  crossed edges, as for the level curves' isolines).
- The curve starts where that section crosses the tip's normal axis (``g = p . u(alpha)``
  changes sign), at the crossing nearest the tip, and runs along the section in the direction
  of growing ``g``, until its arc length reaches ``L`` (the point at ``L`` interpolated on its
  segment).
- The polyline is resampled to ``N`` points uniformly in arc length: ``N - 1`` segments of
  ``L / (N - 1)`` along it (the points lie on the section, the chords slightly shorter).
- Optionally (``smoothing = sigma > 0``, mm) the section is first smoothed along its arc
  length by a Gaussian of standard deviation sigma (followed `SMOOTHING_REACH` sigma past
  ``L`` where it goes on, extended beyond both ends by point reflection, so that the start
  stays at the tip), then cut at arc length ``L`` and resampled. The exact section has a
  corner at every mesh edge it crosses (the triangulation's, not the face's); the elastic
  metric, which compares tangents, sees them, and a sigma of about the edge length removes
  them.

Quality filter: a curve is *missing* (``valid = False``, with a reason) when its section

- ``"no start"``: does not meet the tip's axis within `START_TOL` of the tip;
- ``"hole"``: reaches the boundary of a hole of the mesh before ``L`` (it would cross it);
- ``"rim"``: reaches the mesh's outer boundary before ``L`` (the scan is too short there);
- ``"non-manifold"``: meets an edge with more than two triangles;
- ``"leaves the half-plane"``: comes back to the tip's axis (a fold, or the surface turning
  under) before ``L``.

A missing curve still holds finite placeholder points (the part that exists, resampled over
its own length, or the start point repeated), so that arrays stay NaN-free; every distance
must use only the curves valid in both faces.

`radial_face_from_canonical` turns a canonical mesh into a
`facegeo.geometry.radial_face.RadialFace` (extraction, optional restoration, provenance
attributes), the radial counterpart of `facegeo.curves.pipeline.face_from_canonical`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from facegeo.core.errors import RadialCurveError
from facegeo.curves.levels import level_set_graph
from facegeo.geometry.elastic import resample_polyline
from facegeo.geometry.radial_face import FAMILY, RadialFace
from facegeo.mesh import topology as _topology
from facegeo.mesh.base import Mesh

__all__ = ["RadialCurves", "RadialCurve", "START_TOL", "radial_angles", "radial_curve",
           "radial_directions", "extract_radial_curves", "mirror_index", "REASONS",
           "RESTORE_METHODS", "radial_face_from_canonical"]

#: Default number of radial curves, samples per curve and length (mm).
DEFAULT_N_RADIAL = 40
DEFAULT_N_SAMPLES = 100
DEFAULT_LENGTH = 80.0

#: The section must meet the tip's axis within this distance of the tip (mm).
START_TOL = 3.0

#: Smoothing reaches this many standard deviations: the section is followed this far past L
#: (where it exists) so that the smoothed curve up to L does not see its cut end.
SMOOTHING_REACH = 3.0

#: Reasons a curve is missing, in the order they are checked along the curve.
REASONS = ("no start", "hole", "rim", "non-manifold", "leaves the half-plane")

#: Restorations `radial_face_from_canonical` can apply by name (a fitted
#: `facegeo.curves.restore.RadialCurveModel` may be passed instead).
RESTORE_METHODS = (None, "mirror")


def radial_angles(n: int) -> np.ndarray:
    """``alpha_k = 2 pi k / n``, k = 0..n-1 (radians)."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise RadialCurveError(f"n_radial must be an integer >= 1, got {n!r}")
    return 2.0 * np.pi * np.arange(n) / n


def radial_directions(alpha) -> tuple[np.ndarray, np.ndarray]:
    """The in-plane direction ``u(alpha) = (-sin, cos, 0)`` and the plane normal
    ``n(alpha) = (cos, sin, 0)``, each (..., 3)."""
    a = np.asarray(alpha, dtype=np.float64)
    z = np.zeros_like(a)
    u = np.stack([-np.sin(a), np.cos(a), z], axis=-1)
    n = np.stack([np.cos(a), np.sin(a), z], axis=-1)
    return u, n


def mirror_index(n: int) -> np.ndarray:
    """For ``n`` equally spaced angles, the index of each curve's mirror image (``-alpha``)."""
    return (-np.arange(n)) % n


@dataclass
class RadialCurve:
    """One radial curve (see the module docstring).

    Attributes
    ----------
    points : (N, 3) float, mm
    valid : bool
    reason : str
        ``""`` when valid, else one of `REASONS`.
    available : float, mm
        Arc length of the section from the start to where the curve stops (``L`` when
        valid, less where it breaks off).
    where : (3,) float, mm
        The point where it stops (its end at ``L``, or where it breaks off).
    """

    points: np.ndarray
    valid: bool
    reason: str
    available: float
    where: np.ndarray


@dataclass
class RadialCurves:
    """The radial curves of a face.

    Attributes
    ----------
    angles : (K,) float, radians
    points : (K, N, 3) float, mm
        Curve ``k`` from the tip outwards (placeholders where missing).
    valid : (K,) bool
    reasons : list of str
        ``""`` for valid curves, else one of `REASONS`.
    available : (K,) float, mm
        Arc length reached by each section (``max_length`` when valid).
    max_length : float, mm
        ``L``.
    restored : list of str
        ``""`` for curves as extracted; ``"mirror"`` or ``"pca"`` for missing curves filled in
        by `facegeo.curves.restore` (their `valid` is then True, their `reasons` kept).
    """

    angles: np.ndarray
    points: np.ndarray
    valid: np.ndarray
    reasons: list[str]
    available: np.ndarray
    max_length: float
    restored: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.restored:
            self.restored = [""] * len(self.angles)

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())

    def describe(self) -> dict[str, Any]:
        """Counts of the missing curves by reason (JSON types)."""
        out: dict[str, Any] = {"n_radial": int(len(self.angles)), "n_valid": self.n_valid}
        for r in REASONS:
            out[r] = int(sum(1 for x in self.reasons if x == r))
        for r in ("mirror", "pca"):
            out[f"restored ({r})"] = int(sum(1 for x in self.restored if x == r))
        return out


# --------------------------------------------------------------------------------------------
# the plane section

def _check_mesh(mesh: Mesh) -> None:
    if not isinstance(mesh, Mesh):
        raise RadialCurveError(f"radial curves need a Mesh, got {type(mesh).__name__}")
    if mesh.n_triangles == 0:
        raise RadialCurveError(f"{mesh.name}: mesh has no triangles")


def _check_lengths(mesh: Mesh, max_length, n_samples) -> tuple[float, int]:
    try:
        L = float(max_length)
    except (TypeError, ValueError):
        raise RadialCurveError(f"{mesh.name}: max_length must be a number (mm), "
                               f"got {max_length!r}") from None
    if not (np.isfinite(L) and L > 0):
        raise RadialCurveError(f"{mesh.name}: max_length must be finite and > 0 mm, got {L!r}")
    if not (isinstance(n_samples, (int, np.integer)) and n_samples >= 2):
        raise RadialCurveError(f"{mesh.name}: n_samples must be an integer >= 2, "
                               f"got {n_samples!r}")
    return L, int(n_samples)


def _check_smoothing(mesh: Mesh, smoothing) -> float:
    try:
        sigma = float(smoothing)
    except (TypeError, ValueError):
        raise RadialCurveError(f"{mesh.name}: smoothing must be a number (mm), "
                               f"got {smoothing!r}") from None
    if not (np.isfinite(sigma) and sigma >= 0):
        raise RadialCurveError(f"{mesh.name}: smoothing must be finite and >= 0 mm, "
                               f"got {sigma!r}")
    return sigma


def _section(mesh: Mesh, topo: _topology.MeshTopology, normal: np.ndarray):
    """The plane section ``{p . normal = 0}`` as a graph on crossed edges.

    Returns
    -------
    edge_ids : (k,) int
        The crossed edges (graph nodes).
    points : (k, 3) float
        Their crossing points.
    nbr : (k, 2) int
        Up to two neighbours of each node (-1 where absent).
    degree : (k,) int
        Number of crossed triangles on each crossed edge (1: boundary, > 2: non-manifold).
    """
    f = mesh.vertices @ normal
    _, nodes, inv, degree, pts = level_set_graph(mesh, topo, f, 0.0)
    k = len(nodes)
    if k == 0:
        return nodes, pts, np.zeros((0, 2), dtype=np.int64), degree
    nbr = np.full((k, 2), -1, dtype=np.int64)
    # fill the first two neighbours of every node (non-manifold nodes keep two of theirs)
    ends = np.concatenate([inv, inv[:, ::-1]])
    order = np.lexsort((ends[:, 1], ends[:, 0]))
    ends = ends[order]
    first = np.r_[True, ends[1:, 0] != ends[:-1, 0]]
    slot = np.arange(len(ends)) - np.maximum.accumulate(np.where(first, np.arange(len(ends)), 0))
    keep = slot < 2
    nbr[ends[keep, 0], slot[keep]] = ends[keep, 1]
    return nodes, pts, nbr, degree


def radial_curve(mesh: Mesh, alpha: float, max_length: float = DEFAULT_LENGTH,
                 n_samples: int = DEFAULT_N_SAMPLES,
                 topology: _topology.MeshTopology | None = None, *,
                 smoothing: float = 0.0) -> RadialCurve:
    """The radial curve at angle `alpha` of a mesh in the canonical frame.

    Parameters
    ----------
    mesh : Mesh
        In the canonical frame (tip at the origin), mm.
    alpha : float, radians
        Angle of the half-plane (module docstring).
    max_length : float, mm
        ``L``: the curve's arc length.
    n_samples : int
        ``N``: points per curve.
    topology : MeshTopology, optional
        Precomputed ``MeshTopology.of(mesh)``.
    smoothing : float, mm
        Gaussian smoothing of the section along its arc length (standard deviation; 0: the
        exact section). See the module docstring.

    Returns
    -------
    RadialCurve

    Raises
    ------
    RadialCurveError
        On bad arguments (a curve that breaks off is not an error: it is marked missing).
    """
    _check_mesh(mesh)
    L, n = _check_lengths(mesh, max_length, n_samples)
    if not np.isfinite(alpha):
        raise RadialCurveError(f"{mesh.name}: alpha must be finite, got {alpha!r}")
    sigma = _check_smoothing(mesh, smoothing)
    topo = topology or _topology.MeshTopology.of(mesh)
    u, normal = radial_directions(float(alpha))
    nodes, pts, nbr, degree = _section(mesh, topo, normal)

    def missing(reason: str, poly: np.ndarray, length: float) -> RadialCurve:
        points, _ = resample_polyline(poly, n)
        return RadialCurve(points, False, reason, float(length), poly[-1].copy())

    origin = np.zeros((1, 3))
    if len(nodes) == 0:
        return missing("no start", origin, 0.0)
    g = pts @ u
    # the section's crossings of the tip's axis: segments (i, j) whose ends differ in sign of g
    i_idx = np.repeat(np.arange(len(nodes)), 2)
    j_idx = nbr.ravel()
    ok = (j_idx > i_idx) & (j_idx >= 0)
    i_idx, j_idx = i_idx[ok], j_idx[ok]
    gi, gj = g[i_idx], g[j_idx]
    cross = (gi < 0) != (gj < 0)
    if not cross.any():
        return missing("no start", origin, 0.0)
    i_idx, j_idx, gi, gj = i_idx[cross], j_idx[cross], gi[cross], gj[cross]
    w = gi / (gi - gj)
    starts = pts[i_idx] + w[:, None] * (pts[j_idx] - pts[i_idx])
    best = int(np.argmin(np.linalg.norm(starts, axis=1)))
    start = starts[best]
    if np.linalg.norm(start) > START_TOL:
        return missing("no start", start[None], 0.0)
    # walk from the start towards growing g (past L by the smoothing's reach)
    prev, cur = (int(i_idx[best]), int(j_idx[best]))
    if g[cur] < 0:
        prev, cur = cur, prev
    target = L + SMOOTHING_REACH * sigma
    poly, reached, reason = _walk(start, prev, cur, pts, g, u, nbr, degree, nodes, topo, target)
    if reason and reached < L:
        return missing(reason, poly, reached)
    if sigma > 0:
        poly = _cut(_smooth(poly, sigma, L / (n - 1)), L)
    else:
        poly = _cut(poly, L)
    points, _ = resample_polyline(poly, n)
    return RadialCurve(points, True, "", L, poly[-1].copy())


def _walk(start, prev, cur, pts, g, u, nbr, degree, nodes, topo, target):
    """Follow the section from `start` (on segment prev -> cur) until arc length `target`
    or until it breaks off. Returns (polyline (m, 3), length reached, reason or "")."""
    poly = [start]
    length = 0.0
    here = start
    while True:
        p = pts[cur]
        if g[cur] < 0:       # back across the tip's axis: stop where it crosses
            gh = float(here @ u)
            p = here + (gh / (gh - g[cur])) * (p - here)
        step = float(np.linalg.norm(p - here))
        if length + step >= target:
            frac = (target - length) / step if step > 0 else 0.0
            poly.append(here + frac * (p - here))
            return np.asarray(poly), target, ""
        length += step
        poly.append(p)
        here = p
        if g[cur] < 0:
            return np.asarray(poly), length, "leaves the half-plane"
        if degree[cur] > 2:
            return np.asarray(poly), length, "non-manifold"
        if degree[cur] == 1:
            e = topo.edges[nodes[cur]]
            outer = topo.outer_loop >= 0 and topo.boundary_loop[e[0]] == topo.outer_loop
            return np.asarray(poly), length, ("rim" if outer else "hole")
        nxt = nbr[cur, 0] if nbr[cur, 0] != prev else nbr[cur, 1]
        if nxt < 0:           # a node of degree 2 whose neighbours coincide: a pinch
            return np.asarray(poly), length, "non-manifold"
        prev, cur = cur, int(nxt)


def _cut(poly: np.ndarray, length: float) -> np.ndarray:
    """The polyline (m, 3) up to arc length `length` (all of it when shorter)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    if s[-1] <= length:
        return poly
    k = int(np.searchsorted(s, length, side="right"))       # s[k - 1] <= length < s[k]
    w = (length - s[k - 1]) / (s[k] - s[k - 1])
    return np.concatenate([poly[:k], (poly[k - 1] + w * (poly[k] - poly[k - 1]))[None]])


def _smooth(poly: np.ndarray, sigma: float, spacing: float) -> np.ndarray:
    """Gaussian smoothing of a polyline along its arc length (sigma, mm): resampled every
    ``min(sigma, spacing) / 4``, extended at both ends by point reflection (``2 p_0 - p``,
    which keeps the end points where they are and straight ends straight), filtered."""
    from scipy.ndimage import gaussian_filter1d

    step = min(sigma, spacing) / 4.0
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    m = max(2, int(np.ceil(s[-1] / step)) + 1)
    fine, _ = resample_polyline(poly, m)
    pad = min(m - 1, int(np.ceil(SMOOTHING_REACH * sigma / step)))
    head = 2.0 * fine[0] - fine[pad:0:-1]
    tail = 2.0 * fine[-1] - fine[-2:-pad - 2:-1]
    ext = np.concatenate([head, fine, tail])
    out = gaussian_filter1d(ext, sigma / step, axis=0, mode="nearest", truncate=SMOOTHING_REACH)
    return out[pad:pad + m]


def extract_radial_curves(mesh: Mesh, n_radial: int = DEFAULT_N_RADIAL,
                          max_length: float = DEFAULT_LENGTH,
                          n_samples: int = DEFAULT_N_SAMPLES, *, angles=None,
                          topology: _topology.MeshTopology | None = None,
                          smoothing: float = 0.0) -> RadialCurves:
    """The radial curves of a mesh in the canonical frame.

    Parameters
    ----------
    mesh : Mesh
        In the canonical frame, mm.
    n_radial : int
        ``K``: curves at ``alpha_k = 2 pi k / K`` (ignored when `angles` is given).
    max_length : float, mm
        ``L``.
    n_samples : int
        ``N``: points per curve.
    angles : (K,) float, radians, optional
        Explicit angles.
    topology : MeshTopology, optional
    smoothing : float, mm
        Gaussian smoothing of each section along its arc length (0: exact sections).

    Returns
    -------
    RadialCurves
    """
    _check_mesh(mesh)
    L, n = _check_lengths(mesh, max_length, n_samples)
    if angles is None:
        a = radial_angles(n_radial)
    else:
        a = np.asarray(angles, dtype=np.float64).reshape(-1)
        if len(a) == 0 or not np.isfinite(a).all():
            raise RadialCurveError(f"{mesh.name}: angles must be a non-empty array of finite "
                                   f"numbers (radians)")
    topo = topology or _topology.MeshTopology.of(mesh)
    _check_smoothing(mesh, smoothing)
    curves = [radial_curve(mesh, float(x), L, n, topo, smoothing=smoothing) for x in a]
    return RadialCurves(
        angles=a, points=np.stack([c.points for c in curves]),
        valid=np.array([c.valid for c in curves], dtype=bool),
        reasons=[c.reason for c in curves],
        available=np.array([c.available for c in curves]), max_length=L)


def radial_face_from_canonical(mesh_canonical: Mesh, n_radial: int = DEFAULT_N_RADIAL,
                               max_length: float = DEFAULT_LENGTH,
                               n_samples: int = DEFAULT_N_SAMPLES, smoothing: float = 0.0,
                               restore=None, attrs: dict[str, Any] | None = None, *,
                               topology: _topology.MeshTopology | None = None) -> RadialFace:
    """The radial face of a mesh in the canonical frame: `extract_radial_curves`, then
    optionally a restoration of the missing curves.

    Parameters
    ----------
    mesh_canonical : Mesh
        In the canonical frame (tip at the origin), mm.
    n_radial : int
        ``K``: curves at ``alpha_k = 2 pi k / K``.
    max_length : float, mm
        ``L``.
    n_samples : int
        ``N``: points per curve (at least 3, for the elastic metric).
    smoothing : float, mm
        Gaussian smoothing of each section along its arc length (0: exact sections).
    restore : None, "mirror" or RadialCurveModel
        None: missing curves stay missing; ``"mirror"``: `facegeo.curves.restore.restore_mirror`;
        a fitted `facegeo.curves.restore.RadialCurveModel` (same angles, ``N`` and ``L``):
        its `restore` (``"pca"``).
    attrs : dict, optional
        The face's own attributes (``scan_id``, ``subject``, ``expression``, provenance),
        copied; the keys below are added.
    topology : MeshTopology, optional
        Precomputed ``MeshTopology.of(mesh_canonical)``.

    Returns
    -------
    RadialFace
        ``attrs`` adds ``family`` (``"radial"``), ``parameters`` (``n_radial``,
        ``max_length``, ``n_samples``, ``smoothing``, ``restore``), ``missing`` (the count of
        curves missing as extracted, by reason, every one of `REASONS`), ``n_missing``,
        ``n_restored`` (restored curves, by ``"mirror"`` / ``"pca"`` and in all),
        ``reasons`` (per curve, ``""`` for curves extracted whole, even once restored) and
        ``available`` (per curve the arc length its section reached, mm: what
        `facegeo.curves.restore.restore_face` needs to restore the face later).

    Raises
    ------
    RadialCurveError
        Bad arguments, an unknown `restore`, a model that does not fit the curves, or
        attributes that would overwrite the ones added.
    """
    from facegeo.curves import restore as _restore

    if not (isinstance(n_samples, (int, np.integer)) and n_samples >= 3):
        name = getattr(mesh_canonical, "name", "mesh")
        raise RadialCurveError(f"{name}: a radial face needs n_samples >= 3 (the elastic "
                               f"metric's minimum), got {n_samples!r}")
    model = isinstance(restore, _restore.RadialCurveModel)
    if not model and restore not in RESTORE_METHODS:
        raise RadialCurveError(f"restore must be one of {list(RESTORE_METHODS)} or a "
                               f"RadialCurveModel, got {restore!r}")
    added = ("family", "parameters", "missing", "n_missing", "n_restored", "reasons",
             "available")
    base = dict(attrs or {})
    clash = [k for k in added if k in base and not (k == "family" and base[k] == FAMILY)]
    if clash:
        raise RadialCurveError(f"attrs must not hold the keys that radial_face_from_canonical "
                               f"adds: {clash}")
    curves = extract_radial_curves(mesh_canonical, n_radial, max_length, n_samples,
                                   topology=topology, smoothing=smoothing)
    counts = curves.describe()
    missing = {r: counts[r] for r in REASONS}
    base.update({
        "family": FAMILY,
        "parameters": {"n_radial": int(len(curves.angles)), "max_length": float(curves.max_length),
                       "n_samples": int(n_samples), "smoothing": float(smoothing),
                       "restore": None},
        "missing": missing,
        "n_missing": int(sum(missing.values())),
        "n_restored": {"mirror": 0, "pca": 0, "total": 0},
        "reasons": list(curves.reasons),
        "available": [float(a) for a in curves.available],
    })
    face = RadialFace(angles=curves.angles, points=curves.points, valid=curves.valid,
                      max_length=curves.max_length, attrs=base, restored=list(curves.restored))
    return _restore.restore_face(face, restore)
