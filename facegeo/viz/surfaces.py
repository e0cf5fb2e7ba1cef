"""Surfaces through a face's level curves, for figures and the report's 3D views (numpy and
scipy only: no plotting library).

`curve_surface` is a spline surface through closed curves at increasing levels, with several
times the curves' rings and samples; `face_surface` is that surface for a `Face`.
"""

from __future__ import annotations

import numpy as np

from facegeo.core.errors import ReportError

__all__ = ["curve_surface", "face_surface"]


def curve_surface(points: np.ndarray, levels: np.ndarray | None = None, refine: int = 3,
                  tip: np.ndarray | None = None, values: np.ndarray | None = None,
                  tip_value: float = 0.0, valid: np.ndarray | None = None):
    """A smooth triangulated surface through a face's level curves, for drawing.

    Each sample index is interpolated across levels by a cubic spline in ``lambda`` that
    starts at the nose tip (``lambda = 0``), and each curve is interpolated along ``s`` by a
    periodic cubic spline, so the mesh has ``refine`` times the rings and the samples of the
    curves and no long fan triangles round the tip. The curves themselves are vertices of the
    result (rings ``refine, 2 refine, ...``, samples ``0, refine, ...``).

    Parameters
    ----------
    points : (K, N, 3) float, mm
        The closed curves (e.g. ``Face.curve_points()``), canonical frame.
    levels : (K,) float, mm, optional
        Their levels (default ``1 .. K``: equally spaced).
    refine : int >= 1
        Subdivision factor in both directions (1: the curves' own samples, a fan to the tip).
    tip : (3,) float, optional
        The nose tip (default: the origin, as in the canonical frame).
    values : (K, N) float, optional
        A value at each curve sample (e.g. a deformation magnitude), interpolated like the
        points; `tip_value` at the tip.
    valid : (K,) bool, optional
        Levels to use (``Face.valid``); the others (placeholders of missing levels) are left
        out, and K below counts only the valid ones.

    Returns
    -------
    vertices : (1 + refine K x refine N, 3) float, mm
        Vertex 0 is the tip; then ring by ring, outward.
    triangles : (m, 3) int32
        Oriented like `facegeo.geometry.face_space.face_mesh` (normals out of the face).
    vertex_values : (1 + refine K x refine N,) float
        Only when `values` is given.
    """
    from scipy.interpolate import CubicSpline

    from facegeo.geometry.face_space import ring_grid_triangles

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 3 or pts.shape[2] != 3 or pts.shape[0] < 1 or pts.shape[1] < 3:
        raise ReportError(f"curve surface: points must have shape (K, N >= 3, 3), "
                          f"got {pts.shape}")
    refine = int(refine)
    if refine < 1:
        raise ReportError(f"curve surface: refine must be >= 1, got {refine}")
    k_levels, n = pts.shape[:2]
    lam = np.arange(1.0, k_levels + 1) if levels is None else np.asarray(levels, np.float64)
    if valid is not None:
        keep = np.asarray(valid, dtype=bool)
        if keep.shape != (k_levels,) or not keep.any():
            raise ReportError(f"curve surface: valid must be ({k_levels},) bool with at least "
                              "one True")
        if lam.shape != (k_levels,):
            raise ReportError(f"curve surface: levels must be {k_levels} values")
        pts, lam = pts[keep], lam[keep]
        if values is not None:
            values = np.asarray(values, dtype=np.float64)[keep] \
                if np.shape(values)[:1] == (k_levels,) else values
        k_levels = len(lam)
    if lam.shape != (k_levels,) or not np.all(np.diff(np.concatenate([[0.0], lam])) > 0):
        raise ReportError(f"curve surface: levels must be {k_levels} increasing positive "
                          "values")
    tip = np.zeros(3) if tip is None else np.asarray(tip, dtype=np.float64)
    if values is not None:
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (k_levels, n):
            raise ReportError(f"curve surface: values must have shape ({k_levels}, {n}), "
                              f"got {values.shape}")
        pts = np.concatenate([pts, values[..., None]], axis=2)
        tip = np.concatenate([tip, [float(tip_value)]])
    # along s: periodic spline through each curve (closed: the first sample repeated)
    s = np.arange(n + 1, dtype=np.float64)
    closed = np.concatenate([pts, pts[:, :1]], axis=1)                 # (K, N + 1, 3)
    s_fine = np.arange(n * refine, dtype=np.float64) / refine
    along = CubicSpline(s, closed, axis=1, bc_type="periodic")(s_fine)  # (K, rN, 3)
    # across levels: a spline from the tip through every ring, per sample
    lam_all = np.concatenate([[0.0], lam])
    rings = np.concatenate([np.broadcast_to(tip, (1, n * refine, len(tip))), along], axis=0)
    if k_levels >= 2:
        across = CubicSpline(lam_all, rings, axis=0, bc_type="not-a-knot"
                             if k_levels >= 3 else "natural")
    else:
        across = None
    fine = np.concatenate([np.linspace(lam_all[i], lam_all[i + 1], refine + 1)[1:]
                           for i in range(k_levels)])
    if across is None:
        grid = tip + (fine / lam[0])[:, None, None] * (along[0] - tip)[None]
    else:
        grid = across(fine)                                             # (rK, rN, 3)
    grid[refine - 1::refine] = along                                    # the curves exactly
    k_fine, n_fine = grid.shape[:2]
    flat = np.concatenate([tip[None], grid.reshape(-1, grid.shape[2])])
    vertices = np.ascontiguousarray(flat[:, :3])
    triangles = ring_grid_triangles(k_fine, n_fine)
    if values is not None:
        return vertices, triangles, np.ascontiguousarray(flat[:, 3])
    return vertices, triangles


def face_surface(face, refine: int = 3):
    """`curve_surface` of a `Face`: through its curves (``face.curve_points()``) at its
    levels, its valid levels only.

    Returns
    -------
    vertices (n, 3) float mm, triangles (m, 3) int
    """
    return curve_surface(face.curve_points(), face.levels, refine=refine,
                         valid=getattr(face, "valid", None))
