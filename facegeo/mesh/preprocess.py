"""Pre-processing of a facial scan (docs/method.md section 2, step 1; paper section 2.1).

`preprocess` turns a raw triangulated scan into the surface `S` that the rest of the pipeline
expects: one connected, edge-manifold, consistently oriented surface whose only boundary is
the outer rim of the face, with regular edge lengths. The steps, each switched by a field of
`PreprocessOptions`, run in this order:

1. ``clean``: remove duplicated vertices and triangles, degenerate (repeated-index or
   zero-area) triangles, non-manifold edges and unreferenced vertices (open3d), and orient the
   triangles consistently.
2. ``keep_main_component``: keep the edge-connected component of largest area
   (`facegeo.mesh.topology.triangle_components`), drop the fragments.

   The target edge length `l` is then chosen: `target_edge_length`, or the median edge of
   the input but at least `min_edge_length`. A scan much denser than that (median edge below
   ``PREPROCESS_DECIMATE_BELOW l``: a range scan at 0.6 mm) is first decimated: edges
   shorter than ``4/5 l`` collapse, shortest first, one at a time (compiled:
   `facegeo.mesh._kernels.decimate`; link condition, boundary kept on the boundary, no new
   edge longer than ``4/3 l``, no normal turned by more than
   ``PREPROCESS_COLLAPSE_MAX_NORMAL_TURN``), so that the later steps, and everything after
   pre-processing, work at about `l` whatever the scanner's density.
3. ``fill_holes``: every boundary loop except the outer one (the longest, in mm) is closed by
   a fan of triangles around its centroid; the patch is refined (longest-edge bisection of its
   interior edges down to the target edge length) and faired (its vertices solve the
   bi-Laplace equation with the surrounding surface fixed), so that it joins the surface
   smoothly. This closes the eye and mouth openings of the ICT faces topologically whatever
   the shape of the lip boundary (open3d's ``fill_holes`` leaves folded mouths partly open).
4. ``remesh``: isotropic remeshing towards the target edge length `l` (Botsch and Kobbelt
   2004): split edges longer than ``4/3 l``, collapse edges shorter than ``4/5 l`` (link
   condition, no normal flips, no new long edges, boundary kept on the boundary), flip edges
   to even out valences, tangential relaxation, projection back onto the surface before
   remeshing (open3d ray-casting scene). Every pass is vectorised over edges (independent sets
   of operations chosen by local minima of a priority), so it is deterministic.
5. ``refine_levels``: optional midpoint subdivision (each level halves the edge lengths).
6. ``smooth``: light Taubin smoothing (uniform weights; the outer boundary is smoothed as a
   curve, along itself).

The summary dict records what each step did, in plain JSON-serialisable types.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from facegeo.core._open3d import open3d
from facegeo.mesh import topology as _topology
from facegeo.core.errors import PreprocessError
from facegeo.mesh.base import Mesh
from facegeo.core.tolerances import (MIN_SURFACE_VERTICES, PREPROCESS_COLLAPSE_MAX_NORMAL_TURN,
                                     PREPROCESS_DECIMATE_BELOW, PREPROCESS_FLIP_MAX_NORMAL_TURN,
                                     PREPROCESS_ZERO_AREA_FACTOR)

__all__ = ["PreprocessOptions", "preprocess", "edge_length_stats"]


@dataclass(frozen=True)
class PreprocessOptions:
    """Which pre-processing steps run, and their parameters.

    Parameters
    ----------
    clean : bool
        Remove duplicated, degenerate, non-manifold and unreferenced elements and orient the
        triangles consistently.
    keep_main_component : bool
        Keep only the connected component with the largest area.
    fill_holes : bool
        Close every boundary loop except the outer (longest) one.
    remesh : bool
        Isotropic remeshing to `target_edge_length`.
    target_edge_length : float or None, mm
        Target edge length; None uses the median edge length of the cleaned input, but at
        least `min_edge_length`.
    min_edge_length : float or None, mm
        Floor on the target edge length when `target_edge_length` is None (None: no floor,
        the input's density is kept). The default, 2 mm, is finer than anything the curves
        resolve: K = 20 level curves up to L = 80 mm lie 4 mm apart, and N = 100 samples on
        the longest (about 500 mm round) lie about 5 mm apart, so a 2 mm mesh has at least
        two edges between neighbouring levels and between neighbouring samples; level-set
        points on a 2 mm mesh of a curved face are within a few hundredths of a mm of the
        smooth surface (chord error ``l^2 / 8 R``, R >= 10 mm). Scans at 2-4 mm (the
        synthetic, smoke and morphable-model data sets) are kept at their own density; a
        range scan at 0.6 mm is brought to 2 mm (decimated first, see the module docstring).
        The floor is at most a 50th of the diagonal of the scan's bounding box (a face: 150
        mm or more), so a scan too small to hold a face is not collapsed to nothing.
    remesh_iterations : int
        Rounds of split / collapse / flip / relax.
    refine_levels : int
        Midpoint subdivisions after remeshing (each halves the edge lengths).
    smooth : bool
        Light Taubin smoothing at the end.
    smooth_iterations : int
        Taubin passes (each one shrink step and one inflate step).
    smooth_lambda, smooth_mu : float
        Taubin step sizes (``0 < lambda < -mu``).
    """

    clean: bool = True
    keep_main_component: bool = True
    fill_holes: bool = True
    remesh: bool = True
    target_edge_length: float | None = None
    min_edge_length: float | None = 2.0
    remesh_iterations: int = 5
    refine_levels: int = 0
    smooth: bool = True
    smooth_iterations: int = 3
    smooth_lambda: float = 0.5
    smooth_mu: float = -0.53

    def validate(self, name: str = "PreprocessOptions") -> None:
        """Raise `PreprocessError` on out-of-range values."""
        if self.target_edge_length is not None and not (
                np.isfinite(self.target_edge_length) and self.target_edge_length > 0):
            raise PreprocessError(
                f"{name}: target_edge_length must be a positive number of mm, "
                f"got {self.target_edge_length!r}")
        if self.min_edge_length is not None and not (
                np.isfinite(self.min_edge_length) and self.min_edge_length > 0):
            raise PreprocessError(
                f"{name}: min_edge_length must be a positive number of mm or None, "
                f"got {self.min_edge_length!r}")
        for key in ("remesh_iterations", "refine_levels", "smooth_iterations"):
            value = getattr(self, key)
            if int(value) != value or value < 0:
                raise PreprocessError(f"{name}: {key} must be a non-negative integer, got {value!r}")
        if not (0 < self.smooth_lambda < -self.smooth_mu):
            raise PreprocessError(
                f"{name}: Taubin smoothing needs 0 < smooth_lambda < -smooth_mu, got "
                f"lambda={self.smooth_lambda}, mu={self.smooth_mu}")


# --------------------------------------------------------------------------- topology helpers


class _LazyKernels:
    """`facegeo.mesh._kernels`, imported on first use (numba costs about a second to import;
    a job that only reads this module's options does not pay it)."""

    def __getattr__(self, name):
        from facegeo.mesh import _kernels as _mesh_kernels

        return getattr(_mesh_kernels, name)


_mk = _LazyKernels()


#: The last triangle array `_edge_table` saw and its table. The passes of a remeshing round
#: often ask again for the table of an array that did not change (the split after the
#: relaxation, the relaxation after a flip pass that flipped nothing): that array object is
#: held here and its table returned. Nothing in this module writes triangles in place (the
#: flip pass copies first). Cleared when `preprocess` returns.
_last_table: list = [None, None, None]


def _edge_table(F: np.ndarray, n: int):
    """``(E, he2e, count)`` of `facegeo.mesh.topology.edge_table` (half-edge ``3 t + k``); the
    arrays are shared with later callers for the same `F`, so treat them as read-only."""
    if _last_table[0] is F and _last_table[1] == n:
        return _last_table[2]
    t = _topology.edge_table(F, n)
    _last_table[:] = [F, n, (t.edges, t.he2e, t.count)]
    return _last_table[2]


def edge_length_stats(mesh: Mesh) -> dict[str, float]:
    """Edge-length statistics of `mesh`, mm (plain floats).

    Returns
    -------
    dict
        ``count``, ``mean``, ``median``, ``min``, ``max``, ``p5``, ``p95``, ``cv``
        (standard deviation over mean) and ``spread_5_95`` (``(p95 - p5) / median``).
    """
    L = mesh.edge_lengths()
    if len(L) == 0:
        return {"count": 0}
    p5, med, p95 = np.percentile(L, [5, 50, 95])
    return {"count": int(len(L)), "mean": float(L.mean()), "median": float(med),
            "min": float(L.min()), "max": float(L.max()), "p5": float(p5), "p95": float(p95),
            "cv": float(L.std() / L.mean()), "spread_5_95": float((p95 - p5) / med)}


# --------------------------------------------------------------------------- cleaning


def _has_duplicated_triangles(F: np.ndarray, n: int) -> bool:
    """Whether two triangles of `F` (m, 3) share their three vertices, in any order (what
    open3d's ``remove_duplicated_triangles`` removes; its pass costs about 1 us a triangle
    where there is nothing to remove)."""
    if len(F) < 2:
        return False
    S = np.sort(np.asarray(F, dtype=np.int64), axis=1)
    keys = (S[:, 0] * n + S[:, 1]) * n + S[:, 2] if n < 2 ** 20 else None
    if keys is None:   # keys would overflow int64: compare the sorted rows
        return len(np.unique(S, axis=0)) < len(S)
    keys.sort()
    return bool((keys[1:] == keys[:-1]).any())


def _clean(V: np.ndarray, F: np.ndarray, name: str):
    o3d = open3d()
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V),
                                  o3d.utility.Vector3iVector(F.astype(np.int32)))
    report: dict[str, int] = {}
    nv, nt = len(m.vertices), len(m.triangles)
    m.remove_duplicated_vertices()
    report["duplicated_vertices"] = nv - len(m.vertices)
    nt1 = len(m.triangles)
    if _has_duplicated_triangles(np.asarray(m.triangles), len(m.vertices)):
        m.remove_duplicated_triangles()
    report["duplicated_triangles"] = nt1 - len(m.triangles)
    nt1 = len(m.triangles)
    m.remove_degenerate_triangles()
    V = np.asarray(m.vertices)
    F = np.asarray(m.triangles).astype(np.int64)
    if len(F):
        area2 = np.linalg.norm(_topology.triangle_normals(V, F), axis=1)
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        scale = np.median(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)) ** 2
        F = F[area2 > PREPROCESS_ZERO_AREA_FACTOR * scale]
    report["degenerate_triangles"] = nt1 - len(F)
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V),
                                  o3d.utility.Vector3iVector(F.astype(np.int32)))
    nt1 = len(m.triangles)
    # open3d's pass costs about 7 us a triangle even where no edge holds three triangles (the
    # usual scan): run it only where the edge table finds one
    if len(F) and _topology.edge_table(F, len(V)).count.max() > 2:
        m.remove_non_manifold_edges()
    report["non_manifold_triangles"] = nt1 - len(m.triangles)
    nv1 = len(m.vertices)
    m.remove_unreferenced_vertices()
    report["unreferenced_vertices"] = nv1 - len(m.vertices)
    V = np.asarray(m.vertices).copy()
    F = np.asarray(m.triangles).astype(np.int64)
    if len(F) == 0:
        raise PreprocessError(f"{name}: no triangles left after removing degenerate, "
                              f"duplicated and non-manifold elements (input had {nt})")
    # consistent orientation: every interior edge must carry two opposite half-edges
    a = F.reshape(-1)
    b = np.roll(F, -1, axis=1).reshape(-1)
    directed = np.unique(a * len(V) + b, return_counts=True)[1]
    report["reoriented"] = 0
    if (directed > 1).any():
        m.orient_triangles()
        F = np.asarray(m.triangles).astype(np.int64)
        report["reoriented"] = 1
    return V, F, report


def _main_component(V: np.ndarray, F: np.ndarray):
    """The edge-connected component of largest area (the first, in order of its smallest
    triangle, among equal areas: the component open3d's ``cluster_connected_triangles``
    keeps), compacted; and the number of components and triangles removed."""
    labels = _topology.triangle_components(F)
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    count = len(first)
    if count <= 1:
        return V, F, 0, 0
    # components numbered by their smallest triangle
    rank = np.empty(count, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(count)
    ids = rank[inverse.reshape(-1)]
    areas = np.bincount(ids, weights=0.5 * np.linalg.norm(
        _topology.triangle_normals(V, F), axis=1), minlength=count)
    keep = ids == int(np.argmax(areas))
    V, F, _ = _topology.compact(V, F[keep])
    return V, F, int(count - 1), int((~keep).sum())


def _decimate(V, F, target):
    """Collapse edges shorter than ``4/5 target``, shortest first (`_kernels.decimate`), as
    the remesher's collapses would (no new edge longer than ``4/3 target``, no normal turned
    by more than `PREPROCESS_COLLAPSE_MAX_NORMAL_TURN`, boundary vertices stay on the
    boundary); non-manifold vertices stay put. Returns V, F and the number of collapses."""
    n = len(V)
    table = _topology.edge_table(F, n)
    boundary = np.zeros(n, dtype=bool)
    boundary[table.edges[table.count == 1].reshape(-1)] = True
    locked = _topology.nonmanifold_vertices(F, n, table)
    cos_min = float(np.cos(np.radians(PREPROCESS_COLLAPSE_MAX_NORMAL_TURN)))
    V, F, k = _mk.decimate(np.ascontiguousarray(V, dtype=np.float64),
                           np.ascontiguousarray(F, dtype=np.int64),
                           np.ascontiguousarray(table.edges, dtype=np.int64), boundary,
                           locked, 0.8 * target, 4.0 / 3.0 * target, cos_min)
    return V, F, int(k)


# --------------------------------------------------------------------------- remeshing passes


def _split_pass(V, F, max_len, flags=None, patch_only=False):
    """Longest-edge bisection of edges longer than `max_len` (one independent round).

    An edge is split when it is the longest edge (ties broken by edge index) of every
    triangle on it, so that no triangle has two edges split in one round. With `patch_only`,
    only edges with at least one flagged endpoint are considered.
    """
    n = len(V)
    E, he2e, count = _edge_table(F, n)
    L = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    allowed = count <= 2
    if patch_only:
        allowed &= flags[E[:, 0]] | flags[E[:, 1]]
    te = he2e.reshape(-1, 3)
    k = _mk.split_designated(te, L, allowed)
    designated = te[np.arange(len(F)), k]
    votes = np.bincount(designated, minlength=len(E))
    sel = allowed & (L > max_len) & (votes == count)
    if not sel.any():
        return V, F, flags, 0
    new_id = np.full(len(E), -1, dtype=np.int64)
    new_id[sel] = n + np.arange(int(sel.sum()))
    tsel = sel[designated]
    t = F[tsel]
    kk = k[tsel]
    r = np.arange(len(t))
    a, b, c = t[r, kk], t[r, (kk + 1) % 3], t[r, (kk + 2) % 3]
    m = new_id[designated[tsel]]
    Fnew = np.concatenate([F[~tsel], np.stack([a, m, c], 1), np.stack([m, b, c], 1)])
    Vnew = np.concatenate([V, 0.5 * (V[E[sel, 0]] + V[E[sel, 1]])])
    if flags is not None:
        flags = np.concatenate([flags, flags[E[sel, 0]] | flags[E[sel, 1]]])
    return Vnew, Fnew, flags, int(sel.sum())


def _manifold_twins(F, n):
    """The twin (3m,) of every half-edge ``3 t + k`` (-1 on the boundary), or None when an
    edge holds more than two triangles, two triangles on an edge disagree in orientation, or
    a triangle meets itself along an edge (the cases the incremental split kernel does not
    handle)."""
    E, he2e, count = _edge_table(F, n)
    if len(count) and count.max() > 2:
        return None
    first, second = _mk.edge_half_edges(he2e, len(E))
    pair = count == 2
    h1, h2 = first[pair], second[pair]
    src = F.reshape(-1)
    if (src[h1] == src[h2]).any() or (h1 // 3 == h2 // 3).any():
        return None
    twin = np.full(3 * len(F), -1, dtype=np.int64)
    twin[h1] = h2
    twin[h2] = h1
    return twin


def _split_all(V, F, max_len, flags=None, patch_only=False, max_rounds=60):
    """`_split_pass` repeated until nothing splits (at most `max_rounds`): on a manifold,
    consistently oriented mesh by the compiled kernel `split_rounds` (one edge table, then
    twins updated round by round; the same output), else round by round."""
    twin = _manifold_twins(F, len(V))
    if twin is not None:
        f = flags if flags is not None else np.zeros(len(V), dtype=bool)
        V, F, _, f, total = _mk.split_rounds(
            np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64),
            twin, np.ascontiguousarray(f), bool(patch_only), float(max_len), int(max_rounds))
        return V, F, (f if flags is not None else None), int(total)
    total = 0
    for _ in range(max_rounds):
        V, F, flags, k = _split_pass(V, F, max_len, flags, patch_only)
        total += k
        if k == 0:
            break
    return V, F, flags, total


def _split_patches(V, F, first, flags, target):
    """Refine the hole patches ``F[first:]`` (the only triangles with flagged vertices) as
    ``_split_all(..., patch_only=True)`` does on the whole mesh, but on the patches alone:
    the same vertices and triangles (the rest of the mesh stays a prefix, in order), without
    rebuilding the whole mesh's edge table every round."""
    V, Fp, flags, _ = _split_all(V, F[first:], 4.0 / 3.0 * target, flags, patch_only=True)
    return V, np.concatenate([F[:first], Fp]), flags


def _collapse_pass(V, F, min_len, max_len):
    """Collapse an independent set of edges shorter than `min_len` (compiled:
    `facegeo.mesh._kernels.collapse_pass`).

    Candidates: edges on at most two triangles, not an interior edge between two boundary
    vertices; a boundary vertex stays put (the edge collapses onto it), else the midpoint.
    Kept if the ends have exactly the common neighbours of an edge (link condition), no new
    edge is longer than `max_len`, and (on the selected set only: a refused one waits for the
    next pass) no triangle normal turns by more than the allowed angle. The set: closed
    one-rings disjoint, priority by (length, edge index)."""
    E, _, count = _edge_table(F, len(V))
    cos_min = float(np.cos(np.radians(PREPROCESS_COLLAPSE_MAX_NORMAL_TURN)))
    Vn, Fn, k = _mk.collapse_pass(np.ascontiguousarray(V, dtype=np.float64),
                                  np.ascontiguousarray(F, dtype=np.int64), E, count,
                                  float(min_len), float(max_len), cos_min)
    if k == 0:
        return V, F, 0
    return Vn, Fn, int(k)


def _flip_pass(V, F):
    """Flip an independent set of interior edges that bring valences closer to 6 (4 on the
    boundary) without folding the surface (compiled: `facegeo.mesh._kernels.flip_pass`).

    A flip of edge (a, b) to (c, d) needs a valence gain, both ends keeping valence > 3, no
    existing edge (c, d), and the new triangles (a, d, c), (d, b, c) keeping the orientation
    of the old pair within the allowed normal turn. The set: the four vertices of selected
    quads disjoint, priority by gain, then edge order. Returns `F` itself when nothing
    flips."""
    E, he2e, count = _edge_table(F, len(V))
    cos_min = float(np.cos(np.radians(PREPROCESS_FLIP_MAX_NORMAL_TURN)))
    Fn, k = _mk.flip_pass(np.ascontiguousarray(V, dtype=np.float64),
                          np.ascontiguousarray(F, dtype=np.int64), E, he2e, count, cos_min)
    if k == 0:
        return F, 0
    return Fn, int(k)


def _relax(V, F, project=None):
    """Tangential relaxation towards the one-ring centroid; boundary vertices stay."""
    n = len(V)
    E, _, count = _edge_table(F, n)
    A = _topology.adjacency(E, n)
    bvert = np.zeros(n, dtype=bool)
    bvert[E[count == 1].reshape(-1)] = True
    deg = np.asarray(A.sum(axis=1)).ravel()
    centroid = (A @ V) / np.maximum(deg, 1)[:, None]
    N = _topology.vertex_normals(V, F)
    delta = centroid - V
    delta -= np.einsum("ij,ij->i", delta, N)[:, None] * N
    Vn = V + delta
    Vn[bvert] = V[bvert]
    if project is not None:
        inner = ~bvert
        # project the moved vertices back from their new position, with a guard against a
        # projection that jumps to a distant sheet (use it only when it stays close)
        P = project(Vn[inner])
        jump = np.linalg.norm(P - Vn[inner], axis=1)
        tol = 0.5 * np.linalg.norm(delta[inner], axis=1) + 1e-3 + 0.25 * np.median(
            np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1))
        Vi = Vn[inner]
        Vi[jump <= tol] = P[jump <= tol]
        Vn[inner] = Vi
    return Vn


def _remesh(V, F, target, iterations):
    project = _topology.ClosestPoints(V, F)
    hi, lo = 4.0 / 3.0 * target, 4.0 / 5.0 * target
    stats = {"splits": 0, "collapses": 0, "flips": 0}
    for _ in range(iterations):
        V, F, _, k = _split_all(V, F, hi)
        stats["splits"] += k
        for _ in range(4):
            V, F, k = _collapse_pass(V, F, lo, hi)
            stats["collapses"] += k
            if k == 0:
                break
        for _ in range(3):
            F, k = _flip_pass(V, F)
            stats["flips"] += k
            if k == 0:
                break
        V = _relax(V, F, project)
    return V, F, stats


# --------------------------------------------------------------------------- hole filling


def _boundary_cycles(V, F):
    """The simple boundary cycles (loops cut at pinched vertices, `topology.simple_cycles`),
    the index of the outer rim among them (the largest perimeter, mm) and the number of
    pinched boundary vertices (on more than one cycle, or twice on one loop)."""
    loops = _topology.boundary_loops(F, len(V))
    cycles = [c for lp in loops for c in _topology.simple_cycles(lp)]
    cycles.sort(key=lambda c: (int(c.min()), len(c)))  # deterministic: by smallest vertex
    if not cycles:
        return [], -1, 0
    visits = np.bincount(np.concatenate(loops), minlength=len(V))
    lengths = [_topology.loop_length(V, c) for c in cycles]
    return cycles, int(np.argmax(lengths)), int((visits > 1).sum())


def _fill_holes(V, F, target):
    """Close every boundary cycle but the outer rim with a refined, faired patch.

    Boundary loops are first cut into simple cycles at pinched vertices (a hole touching the
    rim at one vertex, two holes sharing one, a rim pinched against itself), so a pinch never
    merges a hole into the rim; the rim is the cycle with the largest perimeter in mm (never
    the one with most edges); every other cycle is filled.

    Returns
    -------
    V, F, hole_sizes (edges of each filled cycle), rim edges, pinched boundary vertices
    """
    cycles, outer, pinched = _boundary_cycles(V, F)
    if not cycles:
        return V, F, [], 0, 0
    holes = [lp for i, lp in enumerate(cycles) if i != outer]
    if not holes:
        return V, F, [], len(cycles[outer]), pinched
    n = len(V)
    centres = np.stack([V[lp].mean(axis=0) for lp in holes])
    new_tris = []
    for i, lp in enumerate(holes):
        c = n + i
        u, v = lp, np.roll(lp, -1)
        new_tris.append(np.stack([v, u, np.full(len(lp), c)], 1))
    V = np.concatenate([V, centres])
    F = np.concatenate([F, *new_tris])
    flags = np.zeros(len(V), dtype=bool)
    flags[n:] = True
    V, F, flags = _split_patches(V, F, len(F) - sum(len(t) for t in new_tris), flags, target)
    # fair the patch: bi-Laplace with the rest of the surface fixed
    Lap = _topology.uniform_laplacian(F, len(V))
    B = (Lap.T @ Lap).tocsr()
    P = np.flatnonzero(flags)
    Q = np.flatnonzero(~flags)
    rhs = -(B[P][:, Q] @ V[Q])
    V = V.copy()
    V[P] = spla.spsolve(B[P][:, P].tocsc(), rhs)
    sizes = [int(len(lp)) for lp in holes]
    return V, F, sizes, int(len(cycles[outer])), pinched


# --------------------------------------------------------------------------- smoothing


def _taubin(V, F, iterations, lam, mu):
    n = len(V)
    E, _, count = _edge_table(F, n)
    A = _topology.adjacency(E, n)
    bedge = E[count == 1]
    bvert = np.zeros(n, dtype=bool)
    bvert[bedge.reshape(-1)] = True
    # boundary vertices average over their boundary neighbours only (curve smoothing)
    keep = ~bvert[np.repeat(np.arange(n), np.diff(A.indptr))]
    Ai = sp.csr_matrix((A.data * keep, A.indices, A.indptr), shape=A.shape)
    Ab = _topology.adjacency(bedge, n) if len(bedge) else sp.csr_matrix((n, n))
    W = (Ai + Ab).tocsr()
    deg = np.asarray(W.sum(axis=1)).ravel()
    W = sp.diags(1.0 / np.maximum(deg, 1)) @ W
    for _ in range(iterations):
        V = V + lam * (W @ V - V)
        V = V + mu * (W @ V - V)
    return V


def _midpoint_subdivide(V, F):
    n = len(V)
    E, he2e, _ = _edge_table(F, n)
    mid = n + he2e.reshape(-1, 3)
    a, b, c = F[:, 0], F[:, 1], F[:, 2]
    mab, mbc, mca = mid[:, 0], mid[:, 1], mid[:, 2]
    F = np.concatenate([np.stack([a, mab, mca], 1), np.stack([mab, b, mbc], 1),
                        np.stack([mca, mbc, c], 1), np.stack([mab, mbc, mca], 1)])
    V = np.concatenate([V, 0.5 * (V[E[:, 0]] + V[E[:, 1]])])
    return V, F


# --------------------------------------------------------------------------- entry point


def preprocess(mesh: Mesh, options: PreprocessOptions | None = None) -> tuple[Mesh, dict[str, Any]]:
    """Pre-process a facial scan into a clean, hole-free, regular surface.

    Parameters
    ----------
    mesh : Mesh
        The scan, vertices in mm.
    options : PreprocessOptions, optional
        Which steps run; the defaults run all but refinement.

    Returns
    -------
    mesh : Mesh
        The pre-processed surface (same `name`; vertex data is dropped, since vertices change).
    summary : dict
        JSON-serialisable record: ``input`` (vertices, triangles, boundary loops),
        ``cleaning`` (counts of removed elements), ``components_removed``,
        ``component_triangles_removed``, ``holes_filled``, ``hole_sizes`` (boundary edges of
        each filled loop), ``outer_boundary_edges``, ``pinched_vertices`` (boundary
        vertices where loops were cut into simple cycles), ``nonmanifold_vertices_split``
        (copies made by `facegeo.mesh.topology.split_nonmanifold_vertices` after filling), ``target_edge_length`` (mm),
        ``decimation`` (collapses before remeshing, vertices after them),
        ``remeshing`` (splits, collapses, flips), ``edge_length_before`` /
        ``edge_length_after`` (see `edge_length_stats`), ``vertices``, ``triangles``,
        ``boundary_loops``, ``options``.

    Raises
    ------
    PreprocessError
        When the mesh has no triangles, nothing is left after cleaning, or options are invalid.
    """
    try:
        return _preprocess(mesh, options)
    finally:
        _last_table[:] = [None, None, None]


def _too_little(name: str, steps: list[tuple[str, int, int]]) -> PreprocessError:
    """The error for a scan that leaves no usable surface, with what each step left."""
    def counts(v: int, t: int) -> str:
        return f"{v} vertices and {t} triangle{'' if t == 1 else 's'}"

    return PreprocessError(
        f"{name}: no usable surface (a face needs at least {MIN_SURFACE_VERTICES} vertices in "
        "triangles): " + "; ".join(f"{what} {counts(v, t)}" for what, v, t in steps))


def _preprocess(mesh: Mesh, options: PreprocessOptions | None) -> tuple[Mesh, dict[str, Any]]:
    options = options or PreprocessOptions()
    name = mesh.name
    options.validate(f"{name}: preprocess options")
    if mesh.n_triangles == 0:
        raise PreprocessError(f"{name}: mesh has no triangles ({mesh.n_vertices} vertices)")
    V = mesh.vertices.copy()
    F = mesh.triangles.astype(np.int64)
    summary: dict[str, Any] = {
        "input": {"vertices": int(len(V)), "triangles": int(len(F)),
                  "boundary_loops": len(_topology.boundary_loops(F, len(V)))},
        "edge_length_before": edge_length_stats(mesh),
    }
    # what each step left (vertices, triangles), for a message that says what was found
    steps = [("the scan has", len(V), len(F))]
    if options.clean:
        V, F, summary["cleaning"] = _clean(V, F, name)
        steps.append(("after removing degenerate, duplicated, non-manifold and unreferenced "
                      "elements", len(V), len(F)))
    else:
        V, F, _ = _topology.compact(V, F)
        steps.append(("after removing vertices in no triangle", len(V), len(F)))
    removed, removed_tris = 0, 0
    if options.keep_main_component:
        V, F, removed, removed_tris = _main_component(V, F)
        if removed:
            steps.append((f"in the largest of {removed + 1} connected pieces", len(V), len(F)))
    summary["components_removed"] = removed
    summary["component_triangles_removed"] = removed_tris
    if len(F) == 0 or len(V) < MIN_SURFACE_VERTICES:
        raise _too_little(name, steps)
    L0 = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1)
    median = float(np.median(np.concatenate([L0, np.linalg.norm(V[F[:, 1]] - V[F[:, 2]],
                                                                 axis=1)])))
    if options.target_edge_length is not None:
        target = float(options.target_edge_length)
    elif options.min_edge_length is not None:
        # never coarser than a 50th of the scan's size: a scan too small for a face (one in
        # metres read as mm) keeps its triangles, for the later steps to say what it is
        extent = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
        target = max(median, min(float(options.min_edge_length), extent / 50.0))
    else:
        target = median
    if not target > 0:
        raise PreprocessError(f"{name}: all edges have zero length after cleaning")
    summary["target_edge_length"] = target
    collapses = 0
    if options.remesh and median < PREPROCESS_DECIMATE_BELOW * target:
        V, F, collapses = _decimate(V, F, target)
        steps.append((f"after decimating to edges of {target:.3g} mm", len(V), len(F)))
        if len(F) == 0 or len(V) < MIN_SURFACE_VERTICES:
            raise _too_little(name, steps)
    summary["decimation"] = {"collapses": collapses, "vertices": int(len(V))}
    sizes, outer, pinched = [], None, None
    if options.fill_holes:
        V, F, sizes, outer, pinched = _fill_holes(V, F, target)
    else:
        pinched = _boundary_cycles(V, F)[2]
    summary["holes_filled"] = len(sizes)
    summary["hole_sizes"] = sizes
    summary["outer_boundary_edges"] = outer
    summary["pinched_vertices"] = pinched
    # a vertex whose triangles still form several fans (the rim pinched where nothing was
    # filled, an interior pinch): one copy per fan, so that every later step sees a manifold
    F, parent = _topology.split_nonmanifold_vertices(F, len(V))
    summary["nonmanifold_vertices_split"] = int(len(parent) - len(V))
    V = V[parent]
    rstats = {"splits": 0, "collapses": 0, "flips": 0}
    if options.remesh and options.remesh_iterations > 0:
        V, F, rstats = _remesh(V, F, target, int(options.remesh_iterations))
        steps.append((f"after remeshing to edges of {target:.3g} mm", len(V), len(F)))
        if len(F) == 0 or len(V) < MIN_SURFACE_VERTICES:
            raise _too_little(name, steps)
    summary["remeshing"] = rstats
    for _ in range(int(options.refine_levels)):
        V, F = _midpoint_subdivide(V, F)
    if options.smooth and options.smooth_iterations > 0:
        V = _taubin(V, F, int(options.smooth_iterations), options.smooth_lambda,
                    options.smooth_mu)
    out = Mesh(V, F.astype(np.int32), {}, name)
    summary["edge_length_after"] = edge_length_stats(out)
    summary["vertices"] = out.n_vertices
    summary["triangles"] = out.n_triangles
    summary["boundary_loops"] = len(_topology.boundary_loops(out))
    summary["options"] = dataclasses.asdict(options)
    return out, summary
