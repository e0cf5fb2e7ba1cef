"""Facial curves: level curves of the surface distance from the nose tip (docs/method.md sections 1-2).

The mesh is in the canonical frame (nose tip at the origin, symmetry plane ``x = 0``, ``+y`` up,
``+z`` out of the face) and ``distance`` is the surface distance from the tip at every vertex
(`facegeo.mesh.surface_distance`). `extract_curves` returns a `facegeo.geometry.face.Face` with ``K`` levels
``lambda_k = k L / K`` (k = 1..K), each curve resampled to ``N`` points.

Extraction
----------
``"isoline"`` (ours, the default)
    The exact level set of the piecewise-linear interpolant of ``distance``: on every triangle
    edge with one end below ``lambda`` and one at or above it, the crossing point by linear
    interpolation; each crossed triangle holds one segment between its two crossed edges;
    segments are joined through their shared edge ids (a graph on crossed edges; a closed
    level is one cycle, ordered by a depth-first traversal).
``"strip"`` (the paper's)
    The vertices with ``|distance - lambda| <= delta``, ordered by a Euclidean minimum spanning
    tree (`scipy.sparse.csgraph.minimum_spanning_tree` on a k-nearest-neighbour graph). The
    tree of a band-shaped point set is a long path around the band with short side branches:
    its longest path (two tree traversals) runs once round the loop, from one side of the one
    gap the tree leaves to the other. The loop is that path, closed from its last vertex to its
    first; side-branch vertices are dropped. Then ``smoothing_iterations`` rounds of
    ``p_i <- (p_{i-1} + p_i + p_{i+1}) / 3`` on the closed polygon.

Conventions (both methods)
--------------------------
- Orientation: counter-clockwise seen from outside the face, i.e. from ``+z`` looking down the
  outward normal at the tip: the curve's winding number around the ``z`` axis (projection on
  the ``xy`` plane) is ``+1``; a curve found the other way round is reversed. A winding number
  other than ``+-1`` is an error (the curve does not go round the tip).
- Start point ``p``: where the (oriented) curve crosses the symmetry plane ``x = 0`` going in
  the ``-x`` direction with ``y > 0`` (the forehead side); linear interpolation on the polyline.
  With several such crossings, the one with the largest ``y``.
- Uniform arc-length resampling to ``N`` points from ``p``; ``v_i`` = direction of the ``i``-th
  edge of the resampled closed polygon (``q_{i+1} - q_i``, ``q_N = q_0``), ``l`` = that
  polygon's length; ``v`` is projected onto C (`facegeo.geometry.curve_space.project_to_curves`).

Valid levels
------------
The curve at ``lambda`` is the loop of the level set that separates the tip's region
(``distance < lambda``, connected to the tip) from the region beyond it that reaches the outer
rim. The level set may hold other, small loops: islands that the front from the tip has not reached yet, which appear at a saddle of the
distance and vanish at a local maximum. They are real (fronts that flow round the nose meet
behind the alae; on ICT faces the first saddle lies at 23 to 28 mm, in the alar crease) and
are dropped: the paper's curve is the one around the tip. A level is broken when the level set
reaches the mesh boundary (the outer rim or an unfilled hole) or a non-manifold vertex: the
loop around the tip is then not closed, or not the same curve. `critical_level` computes the
first such value ``lambda*`` exactly (PL Morse theory; ``interior=True`` also counts the
interior critical points: saddles, local maxima, extra minima); a `max_level` at or beyond
``lambda*`` raises `LevelCurveError` naming the first broken level, the reason and where it
breaks, with ``suggested_max_level = safety * lambda*`` (`largest_valid_level`);
``max_level="auto"`` uses that value.

Missing levels (the quality filter): with ``min_levels`` set, `extract_curves` does not stop
at a broken level. Every level at or beyond ``lambda*``, and every level from the first one
whose extraction fails, is marked missing in ``Face.valid``; the scan keeps the levels below.
Fewer than ``min_levels`` valid levels raise `LevelCurveError`.

Partial levels (``partial=True``, with ``min_levels``; docs/method.md section 7): one gap in a
level set (an open mouth, an eye, a cheek the pose hid, the scan's edge under the chin) no
longer drops that level and every level beyond it. Each level is taken on its own: where the
level set is one closed loop round the tip, exactly as above; where it is one or more open
arcs that end on the mesh boundary (`partial_isoline`), the arcs are oriented, taken
counter-clockwise round the tip, and each gap is bridged by a curve linear in cylindrical
coordinates round the tip's normal axis (why: `partial_isoline`); the closed polygon is
started, resampled and projected as a closed curve, and the samples whose edges lie on a
bridge are invalid (``Face.sample_valid``). A partial level needs its start point on the level
set (the anchor of the samples' correspondence) and at least ``min_valid_fraction``
(`facegeo.core.tolerances.PARTIAL_MIN_VALID_FRACTION`) of valid samples, else it is missing;
a level beyond the end of the scan everywhere (an empty level set) is missing; levels beyond
a missing one are still tried. The velocity of a partial level is projected onto C with its
bridge, which moves the valid samples by the closure's share as it does on closed levels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import (connected_components, depth_first_order, dijkstra,
                                  minimum_spanning_tree)

from facegeo.mesh import topology as _topology
from facegeo.mesh.topology import MeshTopology
from facegeo.geometry.curve_space import project_to_curves
from facegeo.core.errors import LevelCurveError
from facegeo.core.tolerances import PARTIAL_MIN_VALID_FRACTION
from facegeo.geometry.face import Face, fill_missing
from facegeo.mesh.base import Mesh

#: Extraction methods, the default first.
EXTRACTIONS = ("isoline", "strip")

#: Default number of levels K and samples per curve N.
DEFAULT_N_LEVELS = 20
DEFAULT_N_SAMPLES = 100

#: ``max_level="auto"`` and error messages suggest this fraction of the critical level.
AUTO_LEVEL_SAFETY = 0.95

#: Strip method defaults: half-width as a fraction of the mean edge length, neighbours in the
#: kNN graph, smoothing rounds.
STRIP_HALF_WIDTH_FACTOR = 0.6
STRIP_NEIGHBOURS = 10
STRIP_SMOOTHING_ITERATIONS = 5

#: The vertex nearest the nose tip (smallest distance) lies this close to the origin, mm.
TIP_ORIGIN_TOL = 5.0

#: Triangles within this distance of the tip (mm) tell which side of the mesh is outward.
NEAR_TIP_RADIUS = 15.0

#: A strip piece is the curve when at least this fraction of its vertices lie on the front
#: (tip's region below, rim's region above); a piece round an island has about half.
STRIP_FRONT_FRACTION = 0.9


# --------------------------------------------------------------------------------------------
# inputs


def _check_distance(mesh: Mesh, distance: Any) -> np.ndarray:
    d = np.asarray(distance, dtype=np.float64)
    if d.shape != (mesh.n_vertices,):
        raise LevelCurveError(
            f"{mesh.name}: distance must have shape ({mesh.n_vertices},), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise LevelCurveError(
            f"{mesh.name}: distance has {int((~np.isfinite(d)).sum())} non-finite values "
            f"(a disconnected mesh?)")
    if mesh.n_triangles == 0:
        raise LevelCurveError(f"{mesh.name}: mesh has no triangles")
    return d


# --------------------------------------------------------------------------------------------
# the largest valid level

@dataclass
class CriticalLevel:
    """The first critical value of the distance field and where it occurs.

    Attributes
    ----------
    level : float, mm
        ``lambda*``: every level below it is one closed loop around the tip.
    vertex : int
        The vertex where it occurs.
    kind : str
        ``"outer boundary"``, ``"hole"``, ``"non-manifold vertex"``, ``"local maximum"``,
        ``"saddle"``, ``"local minimum"`` or ``"tip on boundary"``.
    point : (3,) float, mm
    """

    level: float
    vertex: int
    kind: str
    point: np.ndarray

    def describe(self) -> str:
        where = f"({self.point[0]:.1f}, {self.point[1]:.1f}, {self.point[2]:.1f}) mm"
        text = {
            "outer boundary": f"the level set reaches the mesh's outer boundary at {where}",
            "hole": f"the level set reaches the boundary of a hole in the mesh at {where}",
            "non-manifold vertex": f"the level set reaches a non-manifold vertex at {where}",
            "local maximum": (f"the distance has a local maximum at {where}: an extra closed "
                              f"loop appears around it (a bump or fold)"),
            "saddle": (f"the distance has a saddle at {where}: the level set splits or "
                       f"merges into extra loops"),
            "local minimum": (f"the distance has a second local minimum at {where}: an extra "
                              f"loop appears around it"),
            "tip on boundary": f"the nose tip lies on the mesh boundary at {where}",
        }[self.kind]
        return f"{text} (vertex {self.vertex}, distance {self.level:.3f} mm)"


def critical_level(mesh: Mesh, distance: Any, topology: MeshTopology | None = None,
                   interior: bool = False) -> CriticalLevel:
    """The smallest critical value of the piecewise-linear distance field.

    For ``0 < lambda < lambda*`` the level set holds one closed loop around its minimum (the
    tip), plus possibly islands that do not go round it; at ``lambda*`` the level set first
    touches a boundary (the outer rim or an unfilled hole) or a non-manifold vertex. With
    `interior`, PL-critical interior vertices (saddles, local maxima, extra local minima) count
    too: below that value the level set is exactly one loop. Ties between vertex values are
    broken by vertex index (simulation of simplicity).

    Parameters
    ----------
    mesh : Mesh
    distance : (n,) float, mm
        Surface distance from the tip at every vertex.
    topology : MeshTopology, optional
        Precomputed ``MeshTopology.of(mesh)``.
    interior : bool
        Also count interior critical points (where islands appear).

    Returns
    -------
    CriticalLevel
    """
    d = _check_distance(mesh, distance)
    topo = topology or MeshTopology.of(mesh)
    n = mesh.n_vertices
    t = mesh.triangles.astype(np.int64)
    rank = np.empty(n, dtype=np.int64)
    rank[np.lexsort((np.arange(n), d))] = np.arange(n)
    tip = int(np.argmin(rank))
    e = topo.edges
    lower_first = rank[e[:, 0]] < rank[e[:, 1]]
    upper_end = np.where(lower_first, e[:, 1], e[:, 0])
    n_lower = np.bincount(upper_end, minlength=n)
    degree = np.bincount(e.ravel(), minlength=n)
    lower_link_edges = np.zeros(n, dtype=np.int64)
    for j in range(3):
        v, a, b = t[:, j], t[:, (j + 1) % 3], t[:, (j + 2) % 3]
        both = (rank[a] < rank[v]) & (rank[b] < rank[v])
        lower_link_edges += np.bincount(v[both], minlength=n)
    used = degree > 0
    inside = used & ~topo.boundary_vertex & ~topo.nonmanifold_vertex
    kind = np.full(n, "", dtype=object)
    is_min = inside & (n_lower == 0)
    is_max = inside & (n_lower == degree)
    components = n_lower - lower_link_edges
    is_saddle = inside & ~is_min & ~is_max & (components != 1)
    if interior:
        kind[is_min] = "local minimum"
        kind[is_max] = "local maximum"
        kind[is_saddle] = "saddle"
    kind[topo.nonmanifold_vertex & used] = "non-manifold vertex"
    bv = topo.boundary_vertex & ~topo.nonmanifold_vertex
    outer = bv & (topo.boundary_loop == topo.outer_loop)
    kind[outer] = "outer boundary"
    kind[bv & ~outer] = "hole"
    critical = kind != ""
    if kind[tip] == "local minimum" or (not interior and kind[tip] == ""):
        critical[tip] = False
    elif kind[tip] in ("outer boundary", "hole"):
        kind[tip] = "tip on boundary"
    idx = np.flatnonzero(critical)
    if len(idx) == 0:  # cannot happen on a finite mesh (the maximum is critical); be safe
        j = int(np.argmax(rank))
        return CriticalLevel(float(d[j]), j, "local maximum", mesh.vertices[j].copy())
    j = int(idx[np.argmin(rank[idx])])
    return CriticalLevel(float(d[j]), j, str(kind[j]), mesh.vertices[j].copy())


def largest_valid_level(mesh: Mesh, distance: Any, safety: float = AUTO_LEVEL_SAFETY,
                        topology: MeshTopology | None = None) -> float:
    """The largest maximum level ``L`` we suggest: ``safety * lambda*`` (`critical_level`).

    Parameters
    ----------
    mesh : Mesh
    distance : (n,) float, mm
    safety : float in (0, 1]
        Fraction of the critical level (curves right at ``lambda*`` touch the boundary).

    Returns
    -------
    float, mm
    """
    if not 0 < safety <= 1:
        raise LevelCurveError(f"safety must lie in (0, 1], got {safety!r}")
    return safety * critical_level(mesh, distance, topology).level


# --------------------------------------------------------------------------------------------
# one level: the exact isoline

def level_set_graph(mesh: Mesh, topo: MeshTopology, values: np.ndarray, level: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The level set ``{values = level}`` of a PL field as a graph on the crossed edges.

    A triangle is crossed when its corners are not all on one side (``values >= level``);
    it holds one segment between its two crossed edges.

    Parameters
    ----------
    mesh : Mesh
    topo : MeshTopology
    values : (n,) float
        The field at the vertices.
    level : float

    Returns
    -------
    crossed_tri : (s,) int
        The crossed triangles (one segment each; empty when the level set is).
    nodes : (k,) int
        The crossed edges (graph nodes), ids into ``topo.edges``.
    segments : (s, 2) int
        Each crossed triangle's segment as two indices into `nodes`.
    degree : (k,) int
        Crossed triangles on each crossed edge (1: a boundary edge, > 2: non-manifold).
    points : (k, 3) float
        The crossing point on each crossed edge.
    """
    above = values >= level
    a_t = above[mesh.triangles.astype(np.int64)]
    count = a_t.sum(axis=1)
    crossed_tri = np.flatnonzero((count == 1) | (count == 2))
    a_c = a_t[crossed_tri]
    edge_crossed = a_c != np.roll(a_c, -1, axis=1)  # edge j: corners j, j+1
    # exactly two crossed edges per crossed triangle
    seg = topo.triangle_edges[crossed_tri][edge_crossed].reshape(-1, 2)
    nodes, inv = np.unique(seg, return_inverse=True)
    inv = inv.reshape(-1, 2)
    degree = np.bincount(inv.ravel(), minlength=len(nodes))
    e = topo.edges[nodes]
    va, vb = values[e[:, 0]], values[e[:, 1]]
    frac = (level - va) / (vb - va)
    V = mesh.vertices
    points = V[e[:, 0]] + frac[:, None] * (V[e[:, 1]] - V[e[:, 0]])
    return crossed_tri, nodes, inv, degree, points


def _empty_level(name: str, distance: np.ndarray, level: float, why: str = "") -> LevelCurveError:
    """The error for a level no triangle crosses (every vertex on one side of it)."""
    where = "above" if (distance >= level).all() else "below"
    return LevelCurveError(f"{name}: the level set is empty (all vertices are {where} it){why}",
                           level=level)


def isoline(mesh: Mesh, distance: Any, level: float, topology: MeshTopology | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """The level set ``{distance = level}`` of the PL field, as one ordered closed polygon.

    Parameters
    ----------
    mesh : Mesh
    distance : (n,) float, mm
    level : float, mm
    topology : MeshTopology, optional

    Returns
    -------
    points : (m, 3) float, mm
        Polygon vertices (crossing points on mesh edges), in cyclic order, not repeated.
    triangles : (m,) int
        ``triangles[i]`` holds the segment ``points[i] -> points[(i + 1) % m]``.

    Raises
    ------
    LevelCurveError
        The level set is empty, reaches the mesh boundary, crosses a non-manifold edge, or has
        not exactly one loop between the tip's region and the rim's (module docstring).
        Other loops (islands) are dropped.
    """
    d = _check_distance(mesh, distance)
    topo = topology or MeshTopology.of(mesh)
    lam = float(level)
    name = f"{mesh.name}: level {lam:.3f} mm"
    crossed_tri, nodes, inv, deg, pts = level_set_graph(mesh, topo, d, lam)
    if len(crossed_tri) == 0:
        raise _empty_level(name, d, lam)
    k = len(nodes)
    if (deg > 2).any():
        j = int(np.flatnonzero(deg > 2)[0])
        raise LevelCurveError(
            f"{name}: the level set crosses a non-manifold edge at {_fmt(pts[j])} mm", level=lam)
    graph = sp.coo_matrix((crossed_tri + 1, (inv[:, 0], inv[:, 1])), shape=(k, k)).tocsr()
    graph = graph + graph.T
    n_comp, labels = connected_components(graph, directed=False)
    open_nodes = np.flatnonzero(deg == 1)
    if len(open_nodes):
        j = int(open_nodes[0])
        where = "a hole in the mesh"
        ends = topo.edges[nodes[open_nodes]]
        if topo.outer_loop >= 0 and topo.boundary_loop[ends[0, 0]] == topo.outer_loop:
            where = "the mesh's outer boundary"
        raise LevelCurveError(
            f"{name}: the isoline is not closed: it reaches {where} at {_fmt(pts[j])} mm "
            f"({len(open_nodes)} boundary crossings)", level=lam)
    if n_comp > 1:
        # the curve is the front between the tip's region {d < lambda} and the region beyond
        # it that reaches the rim; other loops bound islands (pockets not reached yet, or
        # regions round other minima)
        tip_side, rim_side = _front_sides(mesh, d, lam, topo)
        ends = topo.edges[nodes]
        lower = np.where(d[ends[:, 0]] < d[ends[:, 1]], ends[:, 0], ends[:, 1])
        upper = np.where(d[ends[:, 0]] < d[ends[:, 1]], ends[:, 1], ends[:, 0])
        front = tip_side[lower] & rim_side[upper]
        around = np.unique(labels[front])
        if len(around) != 1:
            sizes = np.bincount(labels)
            centres = [_fmt(pts[labels == c].mean(axis=0)) for c in np.argsort(-sizes)[:4]]
            raise LevelCurveError(
                f"{name}: the level set has {n_comp} closed loops, of which {len(around)} "
                f"separate the tip from the rim, not one (loops centred at "
                f"{', '.join(centres)} mm): a hole, a bump or a fold", level=lam)
        start = int(np.flatnonzero(labels == around[0])[0])
    else:
        start = 0
    order = depth_first_order(graph, start, directed=False, return_predecessors=False)
    nxt = np.roll(order, -1)
    tri = np.asarray(graph[order, nxt]).ravel() - 1
    return pts[order], tri


def _front_sides(mesh: Mesh, d: np.ndarray, lam: float, topo: MeshTopology
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of the tip's region and of the region beyond the front at level `lam`.

    Returns
    -------
    tip_side : (n,) bool
        Vertices with ``d < lam`` connected (by edges inside that set) to the tip, the
        vertex of smallest `d`.
    rim_side : (n,) bool
        Vertices with ``d >= lam`` connected to the outer boundary (or, on a mesh without
        one, the largest such component).
    """
    n = mesh.n_vertices
    e = topo.edges
    below = d < lam

    def components(mask):
        keep = mask[e[:, 0]] & mask[e[:, 1]]
        g = sp.coo_matrix((np.ones(int(keep.sum())), (e[keep, 0], e[keep, 1])), shape=(n, n))
        return connected_components(g, directed=False)[1]

    low = components(below)
    tip_side = below & (low == low[int(np.argmin(d))])
    high = components(~below)
    rim = (~below) & (topo.boundary_loop == topo.outer_loop) if topo.outer_loop >= 0 else None
    if rim is not None and rim.any():
        rim_side = (~below) & np.isin(high, np.unique(high[rim]))
    else:
        counts = np.bincount(high[~below], minlength=n)
        rim_side = (~below) & (high == int(np.argmax(counts)))
    return tip_side, rim_side


def _fmt(p: np.ndarray) -> str:
    return f"({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f})"


# --------------------------------------------------------------------------------------------
# one level: the paper's strip

def strip_curve(mesh: Mesh, distance: Any, level: float, half_width: float,
                n_neighbours: int = STRIP_NEIGHBOURS,
                smoothing_iterations: int = STRIP_SMOOTHING_ITERATIONS,
                topology: MeshTopology | None = None) -> np.ndarray:
    """The paper's level curve: a vertex strip ordered by a Euclidean MST, smoothed.

    Parameters
    ----------
    mesh : Mesh
    distance : (n,) float, mm
    level : float, mm
    half_width : float, mm
        ``delta``: vertices with ``|distance - level| <= delta`` form the strip.
    n_neighbours : int
        Neighbours per vertex in the kNN graph under the minimum spanning tree.
    smoothing_iterations : int
        Rounds of ``p_i <- (p_{i-1} + p_i + p_{i+1}) / 3``.
    topology : MeshTopology, optional
        Precomputed ``MeshTopology.of(mesh)``.

    Returns
    -------
    (m, 3) float, mm
        The closed polygon in cyclic order (not repeated).

    Raises
    ------
    LevelCurveError
        Too few strip vertices, or the strip falls apart (increase `half_width`).
    """
    d = _check_distance(mesh, distance)
    lam = float(level)
    name = f"{mesh.name}: level {lam:.3f} mm"
    sel = np.flatnonzero(np.abs(d - lam) <= half_width)
    if len(sel) < 4:
        raise LevelCurveError(
            f"{name}: only {len(sel)} vertices lie within {half_width:.3g} mm of the level; "
            f"increase strip_half_width", level=lam)
    x = mesh.vertices[sel]
    kk = min(n_neighbours + 1, len(sel))
    from scipy.spatial import cKDTree  # lazy: scipy.spatial costs ~0.1 s to import

    dist, nb = cKDTree(x).query(x, k=kk)
    rows = np.repeat(np.arange(len(sel)), kk - 1)
    w = dist[:, 1:].ravel()
    cols = nb[:, 1:].ravel()
    w = np.maximum(w, 1e-12)  # coincident points: keep the edge (zero weight means none)
    knn = sp.coo_matrix((w, (rows, cols)), shape=(len(sel), len(sel))).tocsr()
    knn = knn.maximum(knn.T)
    n_comp, labels = connected_components(knn, directed=False)
    # Keep the piece on the front between the tip's region and the rim's (as in `isoline`);
    # a piece round an island has only one side on the front (about half its vertices).
    tip_side, rim_side = _front_sides(mesh, d, lam, topology or MeshTopology.of(mesh))
    on_front = (tip_side[sel] | rim_side[sel]).astype(np.float64)
    score = np.bincount(labels, weights=on_front, minlength=n_comp) / np.bincount(labels)
    keep_label = int(np.argmax(score))
    if score[keep_label] < STRIP_FRONT_FRACTION:
        off = x[(labels == keep_label) & (on_front == 0)].mean(axis=0)
        raise LevelCurveError(
            f"{name}: the vertex strip of half-width {half_width:.3g} mm also covers an island "
            f"of the level set (a pocket the front has not reached yet, near {_fmt(off)} mm), "
            f"which the paper's strip method cannot separate from the curve; use extraction "
            f"'isoline' or a smaller max_level", level=lam)
    if (score >= STRIP_FRONT_FRACTION).sum() > 1:
        raise LevelCurveError(
            f"{name}: the strip of half-width {half_width:.3g} mm falls into {n_comp} pieces in "
            f"the {n_neighbours}-nearest-neighbour graph, more than one on the front round the "
            f"tip; increase strip_half_width", level=lam)
    if n_comp > 1:
        keep = labels == keep_label
        x = x[keep]
        knn = knn[keep][:, keep]
    tree = minimum_spanning_tree(knn)
    tree = tree + tree.T
    d0 = dijkstra(tree, directed=False, indices=0)
    a = int(np.argmax(d0))
    da, pred = dijkstra(tree, directed=False, indices=a, return_predecessors=True)
    b = int(np.argmax(da))
    path = [b]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    p = x[np.array(path[::-1])]
    if len(p) < 4:
        raise LevelCurveError(f"{name}: the strip's spanning tree is too short to form a loop",
                              level=lam)
    gap = np.linalg.norm(p[-1] - p[0])
    span = float(da[b])
    if gap > 0.25 * span:
        raise LevelCurveError(
            f"{name}: the strip's spanning tree does not go round a loop (its ends are "
            f"{gap:.1f} mm apart over a path of {span:.1f} mm)", level=lam)
    for _ in range(int(smoothing_iterations)):
        p = (np.roll(p, 1, axis=0) + p + np.roll(p, -1, axis=0)) / 3.0
    return p


# --------------------------------------------------------------------------------------------
# orientation, start point, resampling

def winding_number(points: np.ndarray) -> int:
    """Winding number of the closed polygon's ``xy`` projection around the ``z`` axis.

    Parameters
    ----------
    points : (m, 3) float
        Closed polygon (not repeated). ``+1``: counter-clockwise seen from ``+z``.
    """
    ang = np.arctan2(points[:, 1], points[:, 0])
    step = np.diff(np.r_[ang, ang[:1]])
    step = (step + np.pi) % (2 * np.pi) - np.pi
    return int(np.rint(step.sum() / (2 * np.pi)))


def outward_sign(mesh: Mesh) -> float:
    """+1 when the triangles' winding makes their normals face ``+z`` near the tip (canonical
    frame), else -1: the mesh-wide part of `isoline_orientation`, computed once per mesh."""
    V, T = mesh.vertices, mesh.triangles.astype(np.int64)
    normals = _topology.triangle_normals(V, T)
    near = np.linalg.norm(V[T].mean(axis=1), axis=1) < NEAR_TIP_RADIUS
    facing = normals[near][:, 2].sum() if near.any() else normals[:, 2].sum()
    return 1.0 if facing >= 0 else -1.0


def isoline_orientation(mesh: Mesh, distance: np.ndarray, points: np.ndarray,
                        triangles: np.ndarray, sign: float | None = None) -> int:
    """+1 when an isoline runs counter-clockwise round the tip seen from outside the face.

    Intrinsic, so it holds where the curve folds under the nose and its ``xy`` projection does
    not wind round the tip: walking along the curve with the outward normal up, the tip's side
    (lower distance) must lie on the left. Outward is the side of the triangle normals that
    faces ``+z`` near the tip (canonical frame).

    Parameters
    ----------
    mesh : Mesh
    distance : (n,) float, mm
    points : (m, 3) float, mm
        The closed polygon from `isoline`.
    triangles : (m,) int
        The triangle of each segment, from `isoline`.

    Returns
    -------
    int
        +1 or -1.
    """
    V, T = mesh.vertices, mesh.triangles.astype(np.int64)
    sign = outward_sign(mesh) if sign is None else float(sign)
    tri = T[triangles]
    normals = _topology.triangle_normals(V, tri) * sign      # the curve's triangles only
    tangent = np.roll(points, -1, axis=0) - points
    mid = points + 0.5 * tangent
    low = tri[np.arange(len(tri)), np.argmin(distance[tri], axis=1)]
    left = np.cross(normals, tangent)
    score = np.einsum("ij,ij->i", left, V[low] - mid)
    return 1 if score.sum() >= 0 else -1


def orient_and_start(points: np.ndarray, name: str = "curve", level: float | None = None,
                     orientation: int | None = None) -> tuple[np.ndarray, int, float]:
    """Orient a closed polygon counter-clockwise (seen from ``+z``) and find its start point.

    Parameters
    ----------
    points : (m, 3) float, mm
        Closed polygon (not repeated), around the ``z`` axis.
    orientation : {+1, -1}, optional
        The polygon's orientation if known (`isoline_orientation`); otherwise from its winding
        number around the ``z`` axis, which must then be +-1.

    Returns
    -------
    points : (m, 3) float
        The polygon, reversed if it ran clockwise.
    segment : int
        The start point lies on segment ``points[segment] -> points[(segment + 1) % m]`` of
        the returned polygon,
    fraction : float
        at this fraction of its length.

    Raises
    ------
    LevelCurveError
        The polygon does not wind once around the ``z`` axis, or never crosses ``x = 0`` with
        ``y > 0``.
    """
    w = winding_number(points) if orientation is None else int(orientation)
    if abs(w) != 1:
        raise LevelCurveError(
            f"{name}: the curve winds {w} times around the nose tip (z axis) seen from +z, not "
            f"once; is the mesh in the canonical frame (tip at the origin, +z out of the face)?",
            level=level)
    if w < 0:
        points = points[::-1]
    x0, x1 = points[:, 0], np.roll(points[:, 0], -1)
    down = (x0 > 0) & (x1 <= 0)  # crossing x = 0 in the -x direction
    idx = np.flatnonzero(down)
    frac = x0[idx] / (x0[idx] - x1[idx])
    y = points[idx, 1] + frac * (np.roll(points[:, 1], -1)[idx] - points[idx, 1])
    ok = y > 0
    if not ok.any():
        raise LevelCurveError(
            f"{name}: the curve does not cross the symmetry plane x = 0 above the nose tip "
            f"(y > 0)", level=level)
    j = int(np.argmax(np.where(ok, y, -np.inf)))
    return points, int(idx[j]), float(frac[j])


def resample_closed(points: np.ndarray, segment: int, fraction: float, n: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Resample a closed polygon uniformly by arc length, starting inside a given segment.

    Parameters
    ----------
    points : (m, 3) float
        Closed polygon (not repeated).
    segment, fraction :
        Start point ``points[segment] + fraction * (points[segment + 1] - points[segment])``.
    n : int
        Number of samples.

    Returns
    -------
    samples : (n, 3) float
        ``samples[0]`` is the start point; arc length ``i * total / n`` along the polygon.
    segments : (n,) int
        The segment of `points` (index as in `points`) each sample lies on.
    """
    m = len(points)
    nxt = np.roll(points, -1, axis=0)
    start = points[segment] + fraction * (nxt[segment] - points[segment])
    ring = (segment + 1 + np.arange(m)) % m
    poly = np.vstack([start[None], points[ring], start[None]])  # m + 2 points, m + 1 segments
    seg_ids = np.r_[segment, ring[:-1], segment]
    lengths = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(lengths)]
    total = cum[-1]
    target = total * np.arange(n) / n
    k = np.clip(np.searchsorted(cum, target, side="right") - 1, 0, len(lengths) - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(lengths[k] > 0, (target - cum[k]) / lengths[k], 0.0)
    samples = poly[k] + f[:, None] * (poly[k + 1] - poly[k])
    return samples, seg_ids[k]


# --------------------------------------------------------------------------------------------
# partial levels: open arcs round the tip, gaps bridged

def _open_path_order(graph, nodes_in: np.ndarray, deg: np.ndarray) -> np.ndarray:
    """The nodes of a path component of the crossed-edge graph in order, end to end."""
    ends = nodes_in[deg[nodes_in] == 1]
    return depth_first_order(graph, int(ends[0]), directed=False, return_predecessors=False)


#: Bridges of `partial_isoline`, the default first.
BRIDGES = ("mirror", "cylinder", "chord")


def partial_isoline(mesh: Mesh, distance: Any, level: float, topology: MeshTopology | None = None,
                    sign: float | None = None, bridges: list[str] | None = None,
                    bridge: str = "mirror") -> tuple[np.ndarray, np.ndarray]:
    """The level set round the tip as a closed polygon whose gaps are bridged.

    The front at `level` (the crossed edges between the tip's region and the region beyond
    it that reaches the rim, as in `isoline`) is one closed loop, or open arcs that end on
    the mesh boundary (the outer rim, a cut, an unfilled hole). Each arc is oriented
    intrinsically (`isoline_orientation`: the tip's side on the left seen from outside), the
    arcs are taken counter-clockwise round the ``z`` axis by the angle of their first point,
    and each gap, from one arc's end to the next arc's start, is bridged by

    - ``"mirror"``: the mirror image (``x -> -x``) of the level curve's arc on the other side
      of the symmetry plane, where an arc of the level set covers the gap's mirrored angles,
      its ends moved onto the gap's ends (a shift that grows linearly along it);
    - ``"cylinder"`` otherwise (a gap across the symmetry plane, such as the chin's, or both
      sides missing): the curve linear in the cylindrical coordinates ``(rho, phi, z)`` round
      the tip's normal axis (``z`` in the canonical frame), ``phi`` turning
      counter-clockwise.

    Why these bridges: samples correspond between faces by their arc-length position from
    the start point (module docstring), so a bridge must be about as long as the arc it
    stands for, or every valid sample after it slides along the curve (and on facial curves,
    which bend sharply round the eyes and the jaw, a slide of a sample or two turns the
    velocities by tens of degrees). The face is nearly mirror-symmetric in the canonical
    frame (the frame is fitted to that symmetry), so the mirrored arc has about the missing
    arc's length and bumps: a cheek the pose hid is bridged by the cheek that was seen. A
    smooth bridge is shorter than a bumpy arc; of the smooth ones the cylindrical curve
    follows the face round its axis, where the straight chord cuts across (shorter by 4%
    over a quarter turn of a circle, 10% over a third, 21% over half a turn). The bridge's
    own samples are invalid whatever it is.

    Parameters
    ----------
    mesh : Mesh
        In the canonical frame.
    distance : (n,) float, mm
    level : float, mm
    topology : MeshTopology, optional
    sign : float, optional
        `outward_sign` of the mesh (computed when not given).
    bridges : list, optional
        Receives the kind of each bridge (``"mirror"``, ``"cylinder"``, ``"chord"``).
    bridge : {"mirror", "cylinder", "chord"}
        ``"mirror"`` (the default): the mirrored arc where there is one, else the cylinder;
        ``"cylinder"`` or ``"chord"`` (the straight segment): always that (for comparisons,
        `bench/partial_levels.py`).

    Returns
    -------
    points : (m, 3) float, mm
        The closed polygon, counter-clockwise seen from ``+z`` (winding number +1 round the
        ``z`` axis), not repeated.
    bridge : (m,) bool
        ``bridge[i]``: the segment ``points[i] -> points[(i + 1) % m]`` lies on a bridge.

    Raises
    ------
    LevelCurveError
        The level set is empty, crosses a non-manifold edge, has no front or more than one
        closed front loop, or its arcs do not go once round the tip.
    """
    d = _check_distance(mesh, distance)
    topo = topology or MeshTopology.of(mesh)
    lam = float(level)
    name = f"{mesh.name}: level {lam:.3f} mm"
    crossed_tri, nodes, inv, deg, pts = level_set_graph(mesh, topo, d, lam)
    if len(crossed_tri) == 0:
        raise _empty_level(name, d, lam, ": the scan ends before this level")
    if (deg > 2).any():
        j = int(np.flatnonzero(deg > 2)[0])
        raise LevelCurveError(
            f"{name}: the level set crosses a non-manifold edge at {_fmt(pts[j])} mm", level=lam)
    k = len(nodes)
    graph = sp.coo_matrix((crossed_tri + 1, (inv[:, 0], inv[:, 1])), shape=(k, k)).tocsr()
    graph = graph + graph.T
    n_comp, labels = connected_components(graph, directed=False)
    tip_side, rim_side = _front_sides(mesh, d, lam, topo)
    ends = topo.edges[nodes]
    lower_first = d[ends[:, 0]] < d[ends[:, 1]]
    lower = np.where(lower_first, ends[:, 0], ends[:, 1])
    upper = np.where(lower_first, ends[:, 1], ends[:, 0])
    front = tip_side[lower] & rim_side[upper]
    comps = np.unique(labels[front])
    if len(comps) == 0:
        raise LevelCurveError(f"{name}: no part of the level set separates the tip from the "
                              f"rim", level=lam)
    closed = [c for c in comps if not (deg[labels == c] == 1).any()]
    if closed:
        if len(comps) > 1:
            raise LevelCurveError(
                f"{name}: the front holds {len(closed)} closed loops and {len(comps) - len(closed)}"
                f" open arcs, not one curve round the tip", level=lam)
        order = depth_first_order(graph, int(np.flatnonzero(labels == closed[0])[0]),
                                  directed=False, return_predecessors=False)
        poly = pts[order]
        w = winding_number(poly)
        if abs(w) != 1:
            raise LevelCurveError(f"{name}: the front's loop winds {w} times round the tip",
                                  level=lam)
        return (poly if w > 0 else poly[::-1]), np.zeros(len(poly), dtype=bool)
    sign = outward_sign(mesh) if sign is None else float(sign)
    V, T = mesh.vertices, mesh.triangles.astype(np.int64)
    arcs = []
    for c in comps:
        order = _open_path_order(graph, np.flatnonzero(labels == c), deg)
        p = pts[order]
        if len(p) < 2:
            continue
        tri = np.asarray(graph[order[:-1], order[1:]]).ravel() - 1
        tv = T[tri]
        normals = _topology.triangle_normals(V, tv) * sign
        tangent = p[1:] - p[:-1]
        mid = p[:-1] + 0.5 * tangent
        low = tv[np.arange(len(tv)), np.argmin(d[tv], axis=1)]
        score = np.einsum("ij,ij->i", np.cross(normals, tangent), V[low] - mid).sum()
        arcs.append(p if score >= 0 else p[::-1])
    if not arcs:
        raise LevelCurveError(f"{name}: the front's arcs are too short", level=lam)
    arcs.sort(key=lambda a: float(np.arctan2(a[0, 1], a[0, 0])))
    spacing = float(np.median(np.concatenate(
        [np.linalg.norm(np.diff(a, axis=0), axis=1) for a in arcs])))
    spacing = spacing if spacing > 0 else 1.0
    pieces, flags, kinds = [], [], []
    for i, arc in enumerate(arcs):
        nxt = arcs[(i + 1) % len(arcs)][0]
        points, kind = _bridge(arc[-1], nxt, arcs, spacing, bridge)
        pieces += [arc, points]
        flags += [np.zeros(len(arc) - 1, dtype=bool), np.ones(len(points) + 1, dtype=bool)]
        kinds.append(kind)
    poly = np.concatenate(pieces)
    bridge_flags = np.concatenate(flags)
    w = winding_number(poly)
    if w != 1:
        raise LevelCurveError(
            f"{name}: the {len(arcs)} arcs of the level set that end on the mesh boundary do "
            f"not go once round the tip (winding number {w} with their gaps bridged)", level=lam)
    if bridges is not None:
        bridges.extend(kinds)
    return poly, bridge_flags


def _bridge(e: np.ndarray, s: np.ndarray, arcs: list[np.ndarray], spacing: float,
            bridge: str = "mirror") -> tuple[np.ndarray, str]:
    """The interior points (b, 3) of the bridge from an arc's end `e` to the next arc's start
    `s`, counter-clockwise round the ``z`` axis, and its kind (``"mirror"``, ``"cylinder"``
    or ``"chord"``; `partial_isoline`)."""
    two_pi = 2.0 * np.pi
    if bridge == "chord":
        n_b = max(1, int(np.ceil(np.linalg.norm(s - e) / spacing)))
        f = np.arange(1, n_b) / n_b
        return e + f[:, None] * (s - e), "chord"
    phi_e, phi_s = np.arctan2(e[1], e[0]), np.arctan2(s[1], s[0])
    turn = (phi_s - phi_e) % two_pi
    # the gap's mirror image about x = 0 runs from angle pi - phi_s to pi - phi_e
    start = (np.pi - phi_s) % two_pi
    for arc in (arcs if bridge == "mirror" else []):
        theta = np.unwrap(np.arctan2(arc[:, 1], arc[:, 0]))
        shift = np.ceil((theta[0] - start) / two_pi) * two_pi
        lo = start + shift                         # the first such angle at or after theta[0]
        if theta.max() < lo + turn:
            continue
        i1 = int(np.argmax(theta >= lo))
        after = np.flatnonzero(theta[i1:] >= lo + turn)
        if not len(after) or (theta[i1:i1 + after[0] + 1] < lo - 0.5 * turn).any():
            continue
        piece = arc[i1:i1 + after[0] + 1][::-1] * [-1.0, 1.0, 1.0]     # mirrored, reversed
        if len(piece) < 2:
            continue
        seg = np.linalg.norm(np.diff(piece, axis=0), axis=1)
        f = np.r_[0.0, np.cumsum(seg)] / max(seg.sum(), 1e-300)
        moved = piece + (1.0 - f)[:, None] * (e - piece[0]) + f[:, None] * (s - piece[-1])
        return moved[1:-1], "mirror"
    rho_e, rho_s = np.hypot(e[0], e[1]), np.hypot(s[0], s[1])
    est = 0.5 * (rho_e + rho_s) * turn + abs(s[2] - e[2]) + abs(rho_s - rho_e)
    n_b = max(1, int(np.ceil(est / spacing)))
    f = np.arange(1, n_b) / n_b
    phi = phi_e + f * turn
    rho = rho_e + f * (rho_s - rho_e)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), e[2] + f * (s[2] - e[2])],
                    axis=-1), "cylinder"


def partial_samples(points: np.ndarray, bridge: np.ndarray, segment: int, fraction: float,
                    n: int) -> tuple[np.ndarray, np.ndarray]:
    """`resample_closed` of a bridged polygon, and which samples are valid.

    Sample ``i`` stands for the edge from sample ``i`` to ``i + 1`` (its velocity); it is
    valid when no part of that edge's stretch of the polygon lies on a bridge.

    Parameters
    ----------
    points : (m, 3) float
    bridge : (m,) bool
        Bridge segments (`partial_isoline`).
    segment, fraction, n :
        As in `resample_closed`.

    Returns
    -------
    samples : (n, 3) float
        Exactly `resample_closed`'s.
    valid : (n,) bool
    """
    samples, _ = resample_closed(points, segment, fraction, n)
    m = len(points)
    ring = (segment + 1 + np.arange(m)) % m
    nxt = np.roll(points, -1, axis=0)
    start = points[segment] + fraction * (nxt[segment] - points[segment])
    poly = np.vstack([start[None], points[ring], start[None]])
    seg_ids = np.r_[segment, ring[:-1], segment]
    lengths = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.r_[0.0, np.cumsum(lengths)]
    on_bridge = np.r_[0.0, np.cumsum(lengths * bridge[seg_ids])]
    t = cum[-1] * np.arange(n + 1) / n
    covered = np.diff(np.interp(t, cum, on_bridge))
    return samples, covered <= 1e-9 * cum[-1] / n


# --------------------------------------------------------------------------------------------
# the face

def _resolve_max_level(mesh, d, topo, max_level, n_levels, safety, strict=True
                       ) -> tuple[float, CriticalLevel]:
    crit = critical_level(mesh, d, topo)
    suggested = safety * crit.level
    if isinstance(max_level, str):
        if max_level != "auto":
            raise LevelCurveError(f"max_level must be a number (mm) or 'auto', got {max_level!r}")
        if not suggested > 0:
            raise LevelCurveError(
                f"{mesh.name}: no valid level: {crit.describe()}", level=0.0,
                suggested_max_level=suggested)
        return suggested, crit
    try:
        lam_max = float(max_level)
    except (TypeError, ValueError):
        raise LevelCurveError(
            f"max_level must be a number (mm) or 'auto', got {max_level!r}") from None
    if not (np.isfinite(lam_max) and lam_max > 0):
        raise LevelCurveError(f"max_level must be a positive number (mm), got {max_level!r}")
    if strict and lam_max >= crit.level:
        levels = lam_max * np.arange(1, n_levels + 1) / n_levels
        k = int(np.argmax(levels >= crit.level))
        raise LevelCurveError(
            f"{mesh.name}: max_level {lam_max:.3f} mm is too large: level {k + 1} of {n_levels} "
            f"({levels[k]:.3f} mm) and beyond are not single closed loops around the tip: "
            f"{crit.describe()}; use max_level <= {suggested:.3f} mm or max_level='auto'",
            level=float(levels[k]), suggested_max_level=float(suggested))
    return lam_max, crit


def extract_curves(mesh: Mesh, distance: Any, max_level: float | str, *,
                   n_levels: int = DEFAULT_N_LEVELS, n_samples: int = DEFAULT_N_SAMPLES,
                   method: str = "isoline", strip_half_width: float | None = None,
                   smoothing_iterations: int = STRIP_SMOOTHING_ITERATIONS,
                   safety: float = AUTO_LEVEL_SAFETY, min_levels: int | None = None,
                   partial: bool = False,
                   min_valid_fraction: float = PARTIAL_MIN_VALID_FRACTION,
                   bridge: str = "mirror") -> Face:
    """Facial curves ``(p, v, l)`` at ``K`` levels up to ``L`` (docs/method.md section 2, steps 4-7).

    Parameters
    ----------
    mesh : Mesh
        In the canonical frame (nose tip at the origin, symmetry plane ``x = 0``, ``+y`` up,
        ``+z`` out of the face), mm.
    distance : (n,) float, mm
        Surface distance from the nose tip at every vertex.
    max_level : float (mm) or "auto"
        ``L``. ``"auto"``: ``safety`` times the critical level (`largest_valid_level`).
    n_levels : int
        ``K``; levels ``lambda_k = k L / K``, ``k = 1..K``.
    n_samples : int
        ``N`` samples per curve.
    method : {"isoline", "strip"}
        Extraction (module docstring).
    strip_half_width : float, mm, optional
        Strip method's ``delta``; default `STRIP_HALF_WIDTH_FACTOR` times the mean edge length.
    smoothing_iterations : int
        Strip method's smoothing rounds.
    safety : float in (0, 1]
        Fraction of the critical level used by ``"auto"`` and suggested in errors.
    min_levels : int, optional
        ``None`` (strict): every level must be a closed loop, else `LevelCurveError`. An
        integer turns on missing levels (the quality filter): levels at or beyond the
        critical level, and every level from the first one whose extraction fails, are
        marked missing (``valid[k] = False``, placeholder values from
        `facegeo.geometry.face.fill_missing`); fewer than `min_levels` valid levels raise
        `LevelCurveError`.
    partial : bool
        Partial levels (needs `min_levels`, extraction ``"isoline"``; module docstring): a
        level whose level set is open arcs ending on the mesh boundary is kept, its gaps
        bridged (`partial_isoline`) and their samples invalid (``Face.sample_valid``), when
        at least `min_valid_fraction` of its samples and its start point are valid; every
        level is tried on its own (a level with gaps is not the end).
    min_valid_fraction : float in (0, 1]
        With `partial`: the least fraction of valid samples of a partial level.
    bridge : {"mirror", "cylinder", "chord"}
        With `partial`: how gaps are bridged (`partial_isoline`).

    Returns
    -------
    Face
        ``levels (K,)``, ``start (K, 3)``, ``velocity (K, N, 3)`` (on C),
        ``length (K,)``, ``points (K, N, 3)`` (the resampled curves), ``valid (K,)``;
        ``attrs`` records the parameters (``extraction``, ``max_level``, ``max_level_auto``,
        ``critical_level``, ``critical_kind``, ``n_levels``, ``n_samples``, ``valid_levels``
        (count), ``min_levels``, ``missing_reason`` (why the first missing level is missing,
        or None), and for the strip ``strip_half_width``, ``smoothing_iterations``; with
        `partial` ``partial_levels`` (count), ``min_valid_fraction``,
        ``missing_levels`` (each missing level and why) and ``bridges`` (the count of each
        kind, `partial_isoline`), and ``sample_valid (K, N)`` on the face when a level is
        partial).

    Raises
    ------
    LevelCurveError
        A level is not one closed loop around the tip (message: which level, why, where;
        ``suggested_max_level`` set), with `min_levels` fewer valid levels than that, or a
        bad parameter.
    """
    if method not in EXTRACTIONS:
        raise LevelCurveError(
            f"unknown extraction method {method!r}; choose one of {', '.join(EXTRACTIONS)}")
    for key, val, lo in (("n_levels", n_levels, 1), ("n_samples", n_samples, 3)):
        if not isinstance(val, (int, np.integer)) or isinstance(val, bool) or val < lo:
            raise LevelCurveError(f"{key} must be an integer >= {lo}, got {val!r}")
    if not 0 < safety <= 1:
        raise LevelCurveError(f"safety must lie in (0, 1], got {safety!r}")
    strict = min_levels is None
    if partial and (strict or method != "isoline"):
        raise LevelCurveError("partial levels need min_levels (missing levels) and extraction "
                              f"'isoline', got min_levels={min_levels!r}, method {method!r}")
    if partial and bridge not in BRIDGES:
        raise LevelCurveError(f"unknown bridge {bridge!r}; choose one of {', '.join(BRIDGES)}")
    if partial and not 0 < min_valid_fraction <= 1:
        raise LevelCurveError(f"min_valid_fraction must lie in (0, 1], got {min_valid_fraction!r}")
    if not strict and (not isinstance(min_levels, (int, np.integer)) or isinstance(min_levels, bool)
                       or not 1 <= min_levels <= n_levels):
        raise LevelCurveError(f"min_levels must be an integer in [1, n_levels = {n_levels}], "
                              f"got {min_levels!r}")
    d = _check_distance(mesh, distance)
    topo = MeshTopology.of(mesh)
    lam_max, crit = _resolve_max_level(mesh, d, topo, max_level, int(n_levels), safety, strict)
    tip = mesh.vertices[int(np.argmin(d))]
    if np.linalg.norm(tip) > TIP_ORIGIN_TOL:
        raise LevelCurveError(
            f"{mesh.name}: the distance is smallest at {_fmt(tip)} mm, not at the origin: the "
            f"mesh is not in the canonical frame (nose tip at the origin)")
    levels = lam_max * np.arange(1, n_levels + 1) / n_levels
    attrs: dict[str, Any] = {
        "extraction": method, "max_level": float(lam_max),
        "max_level_auto": isinstance(max_level, str), "critical_level": crit.level,
        "critical_kind": crit.kind, "n_levels": int(n_levels), "n_samples": int(n_samples)}
    if method == "strip":
        if strip_half_width is None:
            edge = np.linalg.norm(mesh.vertices[topo.edges[:, 0]] - mesh.vertices[topo.edges[:, 1]],
                                  axis=1).mean()
            strip_half_width = STRIP_HALF_WIDTH_FACTOR * float(edge)
        if not (np.isfinite(strip_half_width) and strip_half_width > 0):
            raise LevelCurveError(f"strip_half_width must be positive, got {strip_half_width!r}")
        attrs["strip_half_width"] = float(strip_half_width)
        attrs["smoothing_iterations"] = int(smoothing_iterations)
    samples = np.zeros((n_levels, n_samples, 3))
    valid = np.zeros(n_levels, dtype=bool) if not strict else np.ones(n_levels, dtype=bool)
    sign = outward_sign(mesh) if method == "isoline" else None    # once per mesh
    missing_reason = None
    sample_valid = np.ones((n_levels, n_samples), dtype=bool)
    missing: list[str] = []
    kinds: list[str] = []
    for k, lam in enumerate(levels):
        name = f"{mesh.name}: level {k + 1} of {n_levels} ({lam:.3f} mm)"
        if partial:
            try:
                samples[k], sample_valid[k] = _level_samples(
                    mesh, d, float(lam), topo, sign, n_samples, name, min_valid_fraction,
                    bridge, kinds)
            except LevelCurveError as exc:
                missing.append(f"level {k + 1} ({lam:.3f} mm): {exc}")
                continue
            valid[k] = True
            continue
        if not strict and lam >= crit.level:
            missing_reason = f"level {k + 1} ({lam:.3f} mm) and beyond: {crit.describe()}"
            break
        try:
            if method == "isoline":
                poly, tris = isoline(mesh, d, lam, topo)
                orientation = isoline_orientation(mesh, d, poly, tris, sign)
            else:
                orientation = None
                poly = strip_curve(mesh, d, lam, strip_half_width,
                                   smoothing_iterations=smoothing_iterations, topology=topo)
            poly, seg, frac = orient_and_start(poly, name, float(lam), orientation)
            samples[k], _ = resample_closed(poly, seg, frac, n_samples)
            if not (np.linalg.norm(np.roll(samples[k], -1, axis=0) - samples[k], axis=1)
                    > 0).all():
                raise LevelCurveError(
                    f"{mesh.name}: level {k + 1} ({lam:.3f} mm) is too short to resample to "
                    f"{n_samples} points", level=float(lam))
        except LevelCurveError as exc:
            if strict:
                raise
            missing_reason = f"level {k + 1} ({lam:.3f} mm) and beyond: {exc}"
            break
        valid[k] = True
    n_valid = int(valid.sum())
    if partial:
        missing_reason = missing[0] if missing else None
    attrs.update(valid_levels=n_valid, min_levels=None if strict else int(min_levels),
                 missing_reason=missing_reason)
    is_partial = valid & ~sample_valid.all(axis=1)
    if partial:
        attrs.update(partial_levels=int(is_partial.sum()),
                     min_valid_fraction=float(min_valid_fraction), missing_levels=missing,
                     bridges={kind: kinds.count(kind) for kind in BRIDGES})
    if not strict and n_valid < min_levels:
        first = int(np.flatnonzero(~valid)[0]) if partial else n_valid
        raise LevelCurveError(
            f"{mesh.name}: only {n_valid} of {n_levels} levels up to {lam_max:.3f} mm are "
            f"{'closed or partial' if partial else 'closed'} curves, fewer than min_levels = "
            f"{min_levels} ({missing_reason})",
            level=float(levels[first]), suggested_max_level=float(safety * crit.level))
    if not valid.all():
        (samples,) = fill_missing(valid, samples)
    edges = np.roll(samples, -1, axis=1) - samples
    edge_len = np.linalg.norm(edges, axis=2)
    if (edge_len <= 0).any():
        k = int(np.flatnonzero((edge_len <= 0).any(axis=1))[0])
        raise LevelCurveError(
            f"{mesh.name}: level {k + 1} ({levels[k]:.3f} mm) is too short to resample to "
            f"{n_samples} points", level=float(levels[k]))
    length = edge_len.sum(axis=1)
    velocity = project_to_curves(edges / edge_len[..., None], name="velocity")
    return Face(levels=levels, start=samples[:, 0].copy(), velocity=velocity, length=length,
                points=samples, attrs=attrs, valid=valid,
                sample_valid=np.where(valid[:, None], sample_valid, True)
                if is_partial.any() else None)


def _level_samples(mesh: Mesh, d: np.ndarray, lam: float, topo: MeshTopology, sign: float,
                   n_samples: int, name: str, min_valid_fraction: float, kind: str,
                   kinds: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """One level with `extract_curves(partial=True)`: the closed isoline where the level set
    is one loop (exactly as without `partial`), else `partial_isoline` (bridges of `kind`,
    the kinds used appended to `kinds` when the level is kept); the resampled curve (N, 3)
    and its valid samples (N,)."""
    used: list[str] = []
    try:
        poly, tris = isoline(mesh, d, lam, topo)
        orientation = isoline_orientation(mesh, d, poly, tris, sign)
        bridge = None
    except LevelCurveError:
        poly, bridge = partial_isoline(mesh, d, lam, topo, sign, used, kind)
        orientation = 1
    poly, seg, frac = orient_and_start(poly, name, lam, orientation)
    if bridge is None:
        samples, _ = resample_closed(poly, seg, frac, n_samples)
        ok = np.ones(n_samples, dtype=bool)
    else:
        if bridge[seg]:
            raise LevelCurveError(f"{name}: the start point (symmetry plane, forehead side) "
                                  f"lies in a gap of the level set", level=lam)
        samples, ok = partial_samples(poly, bridge, seg, frac, n_samples)
        if ok.mean() < min_valid_fraction:
            raise LevelCurveError(
                f"{name}: only {int(ok.sum())} of {n_samples} samples lie on the level set "
                f"(the rest bridge its gaps), fewer than min_valid_fraction = "
                f"{min_valid_fraction:g}", level=lam)
    if not (np.linalg.norm(np.roll(samples, -1, axis=0) - samples, axis=1) > 0).all():
        raise LevelCurveError(f"{name}: too short to resample to {n_samples} points", level=lam)
    kinds.extend(used)
    return samples, ok


def isoline_samples(mesh: Mesh, distance: Any, level: float, n_samples: int,
                    topology: MeshTopology | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One oriented, started, resampled isoline with the triangle of every sample.

    Parameters
    ----------
    mesh : Mesh
    distance : (n,) float, mm
    level : float, mm
    n_samples : int

    Returns
    -------
    samples : (N, 3) float, mm
        As in `extract_curves` (``samples[0]`` is the start point).
    triangles : (N,) int
        The mesh triangle containing each sample (for barycentric evaluation).
    """
    d = _check_distance(mesh, distance)
    poly, tri = isoline(mesh, d, level, topology)
    m = len(poly)
    # oriented intrinsically, as extract_curves does (`isoline_orientation`)
    w = isoline_orientation(mesh, d, poly, tri)
    if w < 0:  # reverse here, keeping the segment triangles aligned
        poly = poly[::-1]
        tri = tri[(m - 2 - np.arange(m)) % m]
    oriented, seg, frac = orient_and_start(poly, f"{mesh.name}: level {level:.3f} mm", level,
                                           orientation=1)
    samples, segs = resample_closed(oriented, seg, frac, n_samples)
    return samples, tri[segs]
