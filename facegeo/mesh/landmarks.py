"""Nose tip, facial symmetry plane and canonical frame (docs/method.md sections 1 and 2, step 2).

Everything here is computed from the surface alone, so it moves with the face: nothing uses
the coordinate axes of the scan.

Nose tip (paper section 2.2, "a combination of the location and the curvature"):

1. Outward vertex normals: the side on which the face bulges (normals point away from the
   area-weighted centroid on average).
2. Curvature at the scale of a nose: the mesh is smoothed by implicit heat diffusion
   (``(M + sigma^2 C) x_s = M x`` with the cotangent Laplacian `C` and lumped mass `M`,
   `sigma` = `NOSE_CAP_SCALE` mm), and ``h = (x - x_s) . n`` is the protrusion of each vertex
   above its smoothed surface, a mean-curvature measure integrated over about `sigma`
   (convex caps and ridges positive). Vertices closer than `NOSE_BOUNDARY_MARGIN` mm to the
   outer boundary are not candidates.
3. Location: the frontal direction `d` of the face is its vector area (area-weighted mean of
   the outward normals, which depends only on the rim of the face), and ``g = (x - c) . d`` is
   the protrusion of each vertex along it. Candidates are the vertices with
   ``h >= NOSE_CAP_FRACTION * max h``; the tip is the candidate of largest `g`, refined to
   the maximum of a quadric fitted to the surface around it (sub-vertex, so repeatable) and
   projected onto the mesh.
4. Prominence: a tip is the most prominent point of the face around it; where more than
   `NOSE_PROMINENCE_AREA` mm^2 within `NOSE_PROMINENCE_RADIUS` mm stands more than
   `NOSE_PROMINENCE_MARGIN` mm beyond the chosen candidate along its frontal direction (a
   chin or a lip that out-scored the nose, as on range scans with the mouth open and the
   head turned), the runner-up is taken when it lies on that surface, scores at least
   ``1 / NOSE_PROMINENCE_MAX_RATIO`` of it and passes the same test; else the scan is
   refused.
5. Failure: a surface without a cap (``max h < NOSE_MIN_CAP_HEIGHT``, e.g. a flat sheet),
   with a second candidate far from the first whose protrusion is within
   `NOSE_AMBIGUITY_MARGIN` mm, or whose candidates all fail the prominence test raises
   `LandmarkError`.

Symmetry plane: the face within `SYMMETRY_RADIUS` mm of the tip is mirrored across candidate
planes through the tip (normals from the principal axes of the face across `d`, and their
diagonals), each mirror is registered to the face by point-to-plane ICP (open3d,
coarse-to-fine), and the best registration (largest fitness, then smallest RMSE) gives the
improper isometry ``S = T R`` that maps the face onto itself; the plane normal is the
eigenvector of ``(I - S_linear) / 2`` with the largest eigenvalue, and the plane passes through
the tip.

Canonical frame: origin at the tip, `+z` the frontal direction `d` made perpendicular to the
plane normal, `+x` the plane normal, `+y = z x x` pointing along the nose bridge: of the two
directions in the plane, the one along which the profile (the plane's section of the
surface, followed from the tip for `UP_PROFILE_LENGTH` mm and resampled every
`UP_PROFILE_STEP` mm) turns least: the bridge runs nearly straight, while the other way turns
round the columella, the subnasale and the upper lip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from facegeo.core._open3d import open3d
from facegeo.mesh import topology as _topology
from facegeo.core.errors import LandmarkError
from facegeo.mesh.base import Mesh
from facegeo.core.tolerances import (FRAME_RADIUS, MIN_SURFACE_VERTICES, NOSE_AMBIGUITY_MARGIN,
                                NOSE_AMBIGUITY_RATIO,
                                NOSE_AMBIGUITY_SEPARATION, NOSE_BOUNDARY_MARGIN,
                                NOSE_BRIDGE_CHECK_RATIO, NOSE_BRIDGE_MIN_CONTRAST,
                                NOSE_CAP_FRACTION, NOSE_CAP_SCALE, NOSE_CURVATURE_RADIUS,
                                NOSE_MIN_CAP_HEIGHT, NOSE_PROMINENCE_AREA,
                                NOSE_PROMINENCE_MARGIN, NOSE_PROMINENCE_MAX_RATIO,
                                NOSE_PROMINENCE_RADIUS,
                                NOSE_REFINE_RADIUS, SYMMETRY_ICP_POINTS,
                                SYMMETRY_RADIUS,
                                UP_MIN_TURNING_CONTRAST, UP_PROFILE_LENGTH,
                                UP_PROFILE_STEP)

__all__ = ["NoseTip", "find_nose_tip", "symmetry_plane", "canonical_frame", "outward_normals"]


@dataclass(frozen=True)
class NoseTip:
    """Diagnostics of a nose-tip detection (see `find_nose_tip(..., details=True)`).

    Attributes
    ----------
    point : (3,) float, mm
        The tip, on the surface.
    vertex : int
        The mesh vertex nearest to `point`.
    frontal : (3,) float
        Unit frontal direction `d` of the face (out of the face).
    cap_height : float, mm
        `h` at the chosen vertex.
    margin : float
        Curvature score of the nose over that of the best candidate farther than
        `NOSE_AMBIGUITY_SEPARATION` mm (inf when there is none; below 1 when the bridge test
        chose a candidate that scores lower, see `NOSE_BRIDGE_CHECK_RATIO`).
    bridge_turning : tuple of float or None
        Radians: the straighter profile side's turning at the nose and at the runner-up, when
        the bridge test ran.
    """

    point: np.ndarray
    vertex: int
    frontal: np.ndarray
    cap_height: float
    margin: float
    bridge_turning: tuple[float, float] | None = None


# --------------------------------------------------------------------------- geometry helpers


def _kd_tree(points):
    """`scipy.spatial.cKDTree` of `points`, imported on first use (scipy.spatial costs about
    0.1 s to import; jobs that only read this module's constants do not pay it)."""
    from scipy.spatial import cKDTree

    return cKDTree(points)


def outward_normals(mesh: Mesh) -> tuple[np.ndarray, bool]:
    """Area-weighted unit vertex normals pointing out of the face.

    The face bulges outwards, so outward normals point away from the area-weighted centroid
    on average; the winding of the triangles does not matter.

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    normals : (n, 3) float
    flipped : bool
        True when the triangles wind inwards (the normals were negated).
    """
    V, F = mesh.vertices, mesh.triangles.astype(np.int64)
    N = _topology.vertex_normals(V, F)
    mass = _topology.lumped_mass(V, F)
    c = (mass[:, None] * V).sum(axis=0) / mass.sum()
    flipped = float(np.sum(mass * np.einsum("ij,ij->i", N, V - c))) < 0
    return (-N if flipped else N), flipped


def _check_mesh(mesh: Mesh) -> None:
    if mesh.n_triangles == 0:
        raise LandmarkError(f"{mesh.name}: mesh has no triangles, cannot find a nose tip")
    if mesh.n_vertices < MIN_SURFACE_VERTICES:
        raise LandmarkError(f"{mesh.name}: the surface has only {mesh.n_vertices} vertices "
                            f"(a face needs at least {MIN_SURFACE_VERTICES})")



# --------------------------------------------------------------------------- nose tip


def find_nose_tip(mesh: Mesh, details: bool = False):
    """Detect the nose tip from curvature and location, independently of pose.

    Parameters
    ----------
    mesh : Mesh
        A pre-processed face (one component, holes filled), mm.
    details : bool
        Return a `NoseTip` with diagnostics instead of the pair.

    Returns
    -------
    point : (3,) float, mm
        The nose tip, a point on the surface (not necessarily a vertex).
    vertex : int
        Index of the mesh vertex nearest to `point`.

    Raises
    ------
    LandmarkError
        When the mesh has no triangles, has no cap-shaped protrusion (a flat sheet), has
        two well separated candidates of similar protrusion, or its candidates have surface
        standing beyond them (the prominence test of the module docstring).
    """
    _check_mesh(mesh)
    V, F = mesh.vertices, mesh.triangles.astype(np.int64)
    name = mesh.name
    N, _ = outward_normals(mesh)
    mass = _topology.lumped_mass(V, F)
    if not mass.sum() > 0:
        raise LandmarkError(f"{name}: the surface has zero area")
    c = (mass[:, None] * V).sum(axis=0) / mass.sum()
    d = (mass[:, None] * N).sum(axis=0)
    if not np.linalg.norm(d) > 1e-9 * mass.sum():
        raise LandmarkError(f"{name}: the surface is closed or has no frontal direction "
                            "(vector area is zero)")
    d = d / np.linalg.norm(d)
    # cap measure at the scale of a nose
    h = _cap_height(V, F, N, mass, name)
    bnd = _topology.boundary_vertices(F, len(V))
    if len(bnd):
        far = _kd_tree(V[bnd]).query(V)[0] > NOSE_BOUNDARY_MARGIN
    else:
        far = np.ones(len(V), dtype=bool)
    if not far.any():
        raise LandmarkError(f"{name}: no vertex lies more than {NOSE_BOUNDARY_MARGIN} mm "
                            "from the boundary; the scan is too small to hold a face")
    h_in = np.where(far, h, -np.inf)
    h_max = float(h_in.max())
    if h_max < NOSE_MIN_CAP_HEIGHT:
        raise LandmarkError(
            f"{name}: no nose found: the surface has no cap-shaped protrusion (largest cap "
            f"height {h_max:.2f} mm at scale {NOSE_CAP_SCALE} mm, a nose needs at least "
            f"{NOSE_MIN_CAP_HEIGHT} mm)")
    cand = np.flatnonzero(h_in >= NOSE_CAP_FRACTION * h_max)
    # the nose: the candidate most curved in its least curved direction (a cap, not a ridge)
    kmin = _min_curvature(V, N, cand, NOSE_CURVATURE_RADIUS)
    score = np.maximum(kmin, 0.0) * h[cand]
    best = int(np.argmax(score))
    j = int(cand[best])
    others = np.flatnonzero(np.linalg.norm(V[cand] - V[j], axis=1) > NOSE_AMBIGUITY_SEPARATION)
    if not score[best] > 0:
        raise LandmarkError(f"{name}: no nose found: no candidate is convex in every direction")
    ratio = float(score[best] / max(score[others].max(), 1e-300)) if len(others) else np.inf
    # the runner-up: the best candidate well away from the nose candidate
    k = int(cand[others[np.argmax(score[others])]]) if len(others) else -1
    bridge = None
    decided = False
    if ratio < NOSE_BRIDGE_CHECK_RATIO:
        # a lip or a chin as prominent as the nose: the nose is the one with a straight bridge
        bridge = (_bridge_turning(mesh, N, mass, j), _bridge_turning(mesh, N, mass, k))
        if np.isfinite(bridge[1]) and bridge[1] + NOSE_BRIDGE_MIN_CONTRAST <= bridge[0]:
            j, k, ratio, bridge = k, j, 1.0 / ratio, bridge[::-1]
        decided = bool(np.isfinite(bridge[0])
                       and bridge[0] + NOSE_BRIDGE_MIN_CONTRAST <= bridge[1])
    # the frontal direction near the nose: smallest principal axis of the face around it
    d = _frontal_direction(V, mass, N, V[j], FRAME_RADIUS)
    g = (V - c) @ d
    if ratio < NOSE_AMBIGUITY_RATIO and not decided:
        if abs(g[j] - g[k]) < NOSE_AMBIGUITY_MARGIN:
            raise LandmarkError(
                f"{name}: nose tip is ambiguous: two cap-shaped candidates "
                f"{np.linalg.norm(V[k] - V[j]):.1f} mm apart (vertices {j} and {k}) have "
                f"curvature scores within a factor {ratio:.3f} and protrusions within "
                f"{abs(g[j] - g[k]):.2f} mm of each other")
    # the tip: climb the protrusion along d from the nose candidate to its local maximum
    j = _hill_climb(F, len(V), g, j)
    margin = ratio
    beyond = _beyond(V, j, d)
    area = float(mass[beyond].sum())
    if area > NOSE_PROMINENCE_AREA:
        # a chin or a lip that out-scored the nose has the nose standing beyond it: the
        # runner-up is the tip when it is that surface and nothing stands beyond it
        ok = k >= 0 and bool(beyond[k]) and ratio <= NOSE_PROMINENCE_MAX_RATIO
        if ok:
            dk = _frontal_direction(V, mass, N, V[k], FRAME_RADIUS)
            gk = (V - c) @ dk
            k = _hill_climb(F, len(V), gk, k)
            ok = not mass[_beyond(V, k, dk)].sum() > NOSE_PROMINENCE_AREA
        if not ok:
            raise LandmarkError(
                f"{name}: no nose found: the best candidate (vertex {j}) has {area:.0f} mm^2 "
                f"of surface within {NOSE_PROMINENCE_RADIUS:g} mm standing more than "
                f"{NOSE_PROMINENCE_MARGIN:g} mm beyond it (a nose tip is the most prominent "
                "point around it), and no other candidate within a factor "
                f"{NOSE_PROMINENCE_MAX_RATIO:g} of its score is that surface's top")
        j, d, margin = k, dk, 1.0 / ratio
    point = _refine_tip(V, F, j, d)
    vertex = int(_kd_tree(V).query(point)[1])
    if details:
        return NoseTip(point, vertex, d, float(h[j]), margin, bridge)
    return point, vertex


def _beyond(V: np.ndarray, vertex: int, d: np.ndarray) -> np.ndarray:
    """(n,) bool: the vertices within `NOSE_PROMINENCE_RADIUS` mm of `vertex` that stand
    more than `NOSE_PROMINENCE_MARGIN` mm beyond it along the frontal direction `d`."""
    X = V - V[vertex]
    near = np.einsum("ij,ij->i", X, X) <= NOSE_PROMINENCE_RADIUS ** 2
    return near & (X @ d > NOSE_PROMINENCE_MARGIN)


def _bridge_turning(mesh: Mesh, N: np.ndarray, mass: np.ndarray, vertex: int) -> float:
    """Turning (radians) of the straighter side of the profile through `vertex`: its section
    by the symmetry plane fitted there, followed `UP_PROFILE_LENGTH` mm each way; inf when no
    plane or no two-sided profile is found (then `vertex` cannot be a nose tip)."""
    V = mesh.vertices
    tip = V[vertex]
    try:
        normal, _ = symmetry_plane(mesh, tip, _frontal_direction(V, mass, N, tip, FRAME_RADIUS),
                                   N)
    except LandmarkError:
        return np.inf
    branches = _profile_branches(V, mesh.triangles.astype(np.int64), tip, normal,
                                 UP_PROFILE_LENGTH)
    if len(branches) < 2:
        return np.inf
    return min(_turning(b, UP_PROFILE_STEP) for b in branches)


def _profile_branches(V, F, tip, normal, length):
    """The section of the surface by the plane through `tip` with `normal`, followed from the
    crossing nearest the tip in both directions for up to `length` mm.

    Returns a list of (k, 3) polylines (0, 1 or 2), each starting at that crossing.
    """
    sd = (V - tip) @ normal
    pos = sd >= 0
    tri_cross = pos[F].sum(axis=1)
    T = F[(tri_cross == 1) | (tri_cross == 2)]
    if len(T) == 0:
        return []
    n = len(V)
    he = np.stack([T, np.roll(T, -1, axis=1)], axis=-1).reshape(-1, 2)
    crossing = pos[he[:, 0]] != pos[he[:, 1]]
    lo, hi = np.minimum(he[:, 0], he[:, 1]), np.maximum(he[:, 0], he[:, 1])
    key = np.where(crossing, lo * n + hi, -1).reshape(-1, 3)
    keys, inv = np.unique(key[key >= 0], return_inverse=True)
    a, b = keys // n, keys % n
    t = sd[a] / (sd[a] - sd[b])
    P = V[a] + t[:, None] * (V[b] - V[a])
    inv = inv.reshape(-1, 2)                       # each crossed triangle links two crossings
    nbr = [[] for _ in range(len(keys))]
    for u, v in inv:
        nbr[u].append(v)
        nbr[v].append(u)
    start = int(np.argmin(np.linalg.norm(P - tip, axis=1)))
    branches = []
    for first in nbr[start][:2]:
        path, prev, cur, arc = [start], start, first, 0.0
        while True:
            arc += float(np.linalg.norm(P[cur] - P[path[-1]]))
            path.append(cur)
            nxt = [w for w in nbr[cur] if w != prev]
            if arc >= length or not nxt or cur == start:
                break
            prev, cur = cur, nxt[0]
        branches.append(P[path])
    return branches


def _turning(polyline, step):
    """Total absolute turning (radians) of `polyline` resampled every `step` mm."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    if s[-1] < 3 * step:
        return 0.0
    q = np.arange(step, s[-1], step)
    R = np.stack([np.interp(q, s, polyline[:, k]) for k in range(3)], axis=1)
    D = np.diff(R, axis=0)
    D /= np.maximum(np.linalg.norm(D, axis=1, keepdims=True), 1e-12)
    return float(np.arccos(np.clip(np.einsum("ij,ij->i", D[:-1], D[1:]), -1, 1)).sum())


def _cap_height(V, F, N, mass, name):
    """``h = (x - x_s) . n`` with ``x_s`` the heat-smoothed surface at `NOSE_CAP_SCALE`, (n,) mm."""
    C = _topology.cotan_laplacian(V, F)
    A = (sp.diags(mass) + NOSE_CAP_SCALE ** 2 * C).tocsc()
    try:
        S = spla.splu(A).solve(mass[:, None] * V)
    except RuntimeError as exc:  # singular system: isolated vertices or degenerate mesh
        raise LandmarkError(f"{name}: cannot smooth the surface ({exc}); pre-process it first")
    return np.einsum("ij,ij->i", V - S, N)


def _min_curvature(V, N, idx, radius):
    """Smaller principal curvature (1/mm, positive on outward caps) of a quadric fitted to
    the surface within `radius` of each vertex in `idx`, (len(idx),) float."""
    tree = _kd_tree(V)
    nbrs = tree.query_ball_point(V[idx], radius)
    lens = np.array([len(x) for x in nbrs])
    owner = np.repeat(np.arange(len(idx)), lens)
    flat = np.concatenate([np.asarray(x, dtype=np.int64) for x in nbrs])
    n = N[idx]
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(n, e1)
    X = V[flat] - V[idx][owner]
    u = np.einsum("ij,ij->i", X, e1[owner])
    v = np.einsum("ij,ij->i", X, e2[owner])
    w = np.einsum("ij,ij->i", X, n[owner])
    A = np.stack([u * u, u * v, v * v, u, v, np.ones_like(u)], axis=1)
    AtA = np.zeros((len(idx), 6, 6))
    Atb = np.zeros((len(idx), 6))
    for p in range(6):
        Atb[:, p] = np.bincount(owner, weights=A[:, p] * w, minlength=len(idx))
        for q in range(p, 6):
            AtA[:, p, q] = AtA[:, q, p] = np.bincount(owner, weights=A[:, p] * A[:, q],
                                                      minlength=len(idx))
    ok = lens >= 6
    coef = np.zeros((len(idx), 6))
    AtA[~ok] = np.eye(6)
    coef = np.linalg.solve(AtA + 1e-9 * np.eye(6), Atb[..., None])[..., 0]
    a, b, c = coef[:, 0], coef[:, 1], coef[:, 2]
    # eigenvalues of the Hessian [[2a, b], [b, 2c]]; outward caps have negative ones
    mean, half = a + c, np.sqrt((a - c) ** 2 + b * b)
    kmin = -(mean + half)
    return np.where(ok, kmin, -np.inf)


def _frontal_direction(V, mass, N, centre, radius):
    """Smallest principal axis of the area-weighted surface within `radius` of `centre`,
    oriented along the outward normals, (3,)."""
    sel = np.linalg.norm(V - centre, axis=1) <= radius
    w = mass[sel]
    X = V[sel] - (w[:, None] * V[sel]).sum(axis=0) / w.sum()
    _, U = np.linalg.eigh((w[:, None] * X).T @ X)
    z = U[:, 0]
    return z if z @ (w[:, None] * N[sel]).sum(axis=0) >= 0 else -z


def _hill_climb(F, n, g, j):
    """Follow the mesh edges from vertex `j` to a local maximum of `g`."""
    A = _topology.adjacency(_topology.edges(F, n), n)
    for _ in range(n):
        nb = A.indices[A.indptr[j]:A.indptr[j + 1]]
        k = int(nb[np.argmax(g[nb])]) if len(nb) else j
        if g[k] <= g[j]:
            return j
        j = k
    return j


def _refine_tip(V, F, j, d):
    """Maximum along `d` of a quadric fitted to the surface around vertex `j`."""
    near = np.flatnonzero(np.linalg.norm(V - V[j], axis=1) <= NOSE_REFINE_RADIUS)
    e1 = np.cross(d, [1.0, 0.0, 0.0])
    if np.linalg.norm(e1) < 0.5:
        e1 = np.cross(d, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    X = V[near] - V[j]
    u, v, w = X @ e1, X @ e2, X @ d
    if len(near) >= 6:
        M = np.stack([u * u, u * v, v * v, u, v, np.ones_like(u)], axis=1)
        coef, *_ = np.linalg.lstsq(M, w, rcond=None)
        a, b, cc, du, dv, f = coef
        H = np.array([[2 * a, b], [b, 2 * cc]])
        if np.all(np.linalg.eigvalsh(H) < 0):
            uv = np.linalg.solve(H, -np.array([du, dv]))
            if np.hypot(*uv) <= NOSE_REFINE_RADIUS:
                ws = a * uv[0] ** 2 + b * uv[0] * uv[1] + cc * uv[1] ** 2 + du * uv[0] + dv * uv[1] + f
                p = V[j] + uv[0] * e1 + uv[1] * e2 + ws * d
                return _topology.closest_points(V, F, p)[0]
    return V[j].copy()


# --------------------------------------------------------------------------- symmetry plane


def symmetry_plane(mesh: Mesh, tip: np.ndarray, frontal: np.ndarray | None = None,
                   normals: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Estimate the facial symmetry plane through `tip` by mirror registration.

    Parameters
    ----------
    mesh : Mesh
    tip : (3,) float, mm
        A point of the plane (the nose tip).
    frontal : (3,) float, optional
        Frontal direction of the face; by default the smallest principal axis of the surface
        within `FRAME_RADIUS` mm of the tip.
    normals : (n, 3) float, optional
        Outward vertex normals; computed when absent.

    Returns
    -------
    normal : (3,) float
        Unit normal of the plane ``{x : (x - tip) . normal = 0}`` (sign arbitrary).
    info : dict
        ``fitness`` (fraction of mirrored points matched within 2 mm), ``rmse`` (mm),
        ``candidates`` (fitness and rmse of every candidate plane tried).

    Raises
    ------
    LandmarkError
        When fewer than 30 vertices lie near the tip, or no mirror registration matches.
    """
    _check_mesh(mesh)
    o3d = open3d()
    reg = o3d.pipelines.registration
    V = mesh.vertices
    tip = np.asarray(tip, dtype=np.float64).reshape(3)
    if normals is None:
        normals, _ = outward_normals(mesh)
    if frontal is None:
        mass = _topology.lumped_mass(V, mesh.triangles.astype(np.int64))
        frontal = _frontal_direction(V, mass, normals, tip, FRAME_RADIUS)
    frontal = np.asarray(frontal, dtype=np.float64) / np.linalg.norm(frontal)
    sel = np.flatnonzero(np.linalg.norm(V - tip, axis=1) <= SYMMETRY_RADIUS)
    if len(sel) < 30:
        raise LandmarkError(f"{mesh.name}: only {len(sel)} vertices within {SYMMETRY_RADIUS} mm "
                            "of the nose tip; cannot estimate the symmetry plane")
    P, Nn = V[sel], normals[sel]
    target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
    target.normals = o3d.utility.Vector3dVector(Nn)
    # candidate plane normals: principal axes across the frontal direction, and diagonals
    X = P - P.mean(axis=0)
    X = X - np.outer(X @ frontal, frontal)
    w, U = np.linalg.eigh(X.T @ X)
    a1, a2 = U[:, 2], U[:, 1]
    a2 = a2 - (a2 @ frontal) * frontal
    a2 /= np.linalg.norm(a2)
    cands = [a1, a2, (a1 + a2) / np.sqrt(2), (a1 - a2) / np.sqrt(2)]
    results = []
    # the mirrored source: every k-th point, at most SYMMETRY_ICP_POINTS (the target keeps
    # them all, so the match is as fine as the mesh; the cost is in the source queries)
    stride = max(1, -(-len(P) // SYMMETRY_ICP_POINTS))
    Ps, Ns = P[::stride], Nn[::stride]
    for m in cands:
        R = np.eye(3) - 2.0 * np.outer(m, m)
        Q = (Ps - tip) @ R.T + tip
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(Q))
        source.normals = o3d.utility.Vector3dVector(Ns @ R.T)
        T = np.eye(4)
        for dist in (10.0, 5.0, 2.0):
            res = reg.registration_icp(
                source, target, dist, T,
                reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=dist)),
                reg.ICPConvergenceCriteria(max_iteration=40, relative_fitness=1e-8,
                                           relative_rmse=1e-8))
            T = np.asarray(res.transformation)
        A = T[:3, :3] @ R
        B = 0.5 * (np.eye(3) - A)
        ev, EV = np.linalg.eigh(0.5 * (B + B.T))
        results.append({"fitness": float(res.fitness), "rmse": float(res.inlier_rmse),
                        "normal": EV[:, 2]})
    best_fit = max(r["fitness"] for r in results)
    if best_fit <= 0.1:
        raise LandmarkError(f"{mesh.name}: no mirror registration matched the face "
                            f"(best fitness {best_fit:.2f}); cannot find the symmetry plane")
    good = [r for r in results if r["fitness"] >= 0.95 * best_fit]
    best = min(good, key=lambda r: r["rmse"])
    info = {"fitness": best["fitness"], "rmse": best["rmse"],
            "candidates": [{"fitness": r["fitness"], "rmse": r["rmse"]} for r in results]}
    return best["normal"] / np.linalg.norm(best["normal"]), info


# --------------------------------------------------------------------------- canonical frame


def canonical_frame(mesh: Mesh, nose_tip: np.ndarray | None = None,
                    details: bool = False):
    """Rigid transform from scan coordinates into the canonical frame of docs/method.md.

    Tip at the origin, symmetry plane ``x = 0``, ``+y`` up along the nose bridge, ``+z`` out
    of the face; right-handed.

    Parameters
    ----------
    mesh : Mesh
        A pre-processed face, mm.
    nose_tip : (3,) float, optional
        A known nose tip (scan coordinates, mm); detected with `find_nose_tip` when absent.
    details : bool
        Also return a dict with the tip, its vertex, the plane fit and the frontal direction.

    Returns
    -------
    frame : (4, 4) float
        ``x_canonical = frame[:3, :3] @ x_scan + frame[:3, 3]``; ``det(frame[:3, :3]) = +1``.
    info : dict, only with `details`
        ``nose_tip`` (3,), ``nose_vertex``, ``plane_normal`` (3,), ``symmetry`` (fitness, rmse),
        ``up_contrast`` (radians: how much more the non-bridge side of the profile turns).

    Raises
    ------
    LandmarkError
        When the tip cannot be found, the symmetry plane cannot be fitted, or the up
        direction is undecided.
    """
    _check_mesh(mesh)
    V = mesh.vertices
    N, _ = outward_normals(mesh)
    mass = _topology.lumped_mass(V, mesh.triangles.astype(np.int64))
    if nose_tip is None:
        tip, vertex = find_nose_tip(mesh)
    else:
        tip = np.asarray(nose_tip, dtype=np.float64).reshape(-1)
        if tip.shape != (3,) or not np.isfinite(tip).all():
            raise LandmarkError(f"{mesh.name}: nose_tip must be 3 finite coordinates, "
                                f"got {nose_tip!r}")
        vertex = int(_kd_tree(V).query(tip)[1])
    frontal = _frontal_direction(V, mass, N, tip, FRAME_RADIUS)
    n, sym = symmetry_plane(mesh, tip, frontal, N)
    z = frontal - (frontal @ n) * n
    if np.linalg.norm(z) < 0.5:
        raise LandmarkError(f"{mesh.name}: the symmetry plane is nearly perpendicular to the "
                            "face (frontal direction lies across it)")
    z /= np.linalg.norm(z)
    y = np.cross(z, n)
    # up: follow the profile (the plane's section of the surface) from the tip both ways; the
    # bridge runs nearly straight, the other way turns sharply round the subnasale
    branches = _profile_branches(V, mesh.triangles.astype(np.int64), tip, n, UP_PROFILE_LENGTH)
    if len(branches) < 2:
        raise LandmarkError(f"{mesh.name}: the profile through the nose tip does not run both "
                            "ways; cannot tell up from down")
    turning = [_turning(b, UP_PROFILE_STEP) for b in branches]
    contrast = float(abs(turning[0] - turning[1]))
    if contrast < UP_MIN_TURNING_CONTRAST:
        raise LandmarkError(f"{mesh.name}: cannot tell up from down along the nose bridge "
                            f"(the profile turns {np.degrees(turning[0]):.0f} and "
                            f"{np.degrees(turning[1]):.0f} degrees on the two sides)")
    bridge = branches[int(np.argmin(turning))]
    if (bridge[-1] - tip) @ y < 0:
        y = -y
    x = np.cross(y, z)
    R = np.stack([x, y, z])
    frame = np.eye(4)
    frame[:3, :3] = R
    frame[:3, 3] = -R @ tip
    if details:
        return frame, {"nose_tip": tip, "nose_vertex": vertex, "plane_normal": n,
                       "frontal": frontal, "symmetry": {"fitness": sym["fitness"],
                                                        "rmse": sym["rmse"]},
                       "up_contrast": abs(contrast)}
    return frame
