"""What a 3D scanner does to a clean face mesh.

`apply_scanner` turns a clean face in its generator frame (millimetres, +z out of the
face, +y up) into a realistic scan: irregular vertex density (vertices slid along the
surface, edges split in random patches), a ragged outer boundary, a few small interior
holes, a few stray disconnected fragments, Gaussian noise and a random rigid pose. Both
data-set generators (`facegeo.data.synthetic`, `facegeo.data.morphable`) use it. Every amount is a
field of `ScannerSettings`; every random choice comes from the one generator passed in,
so a seeded generator gives the same scan, bit for bit.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from facegeo.mesh import topology as _topology
from facegeo.core.atomic import write_text
from facegeo.core.errors import ConfigError
from facegeo.mesh.base import Mesh


# --------------------------------------------------------------------------- settings

@dataclass(frozen=True)
class ScannerSettings:
    """Amounts of every scanner effect. A zero amount switches that effect off.

    Parameters
    ----------
    max_rotation : float, degrees
        Pose rotation: angles about x, y and z drawn uniformly from
        ``[-max_rotation, max_rotation]`` (``R = Rz @ Ry @ Rx``).
    max_translation : float, mm
        Pose translation: each coordinate uniform in ``[-max_translation, max_translation]``.
    noise : float, mm
        Standard deviation of the Gaussian noise added to each vertex coordinate.
    surface_jitter : float
        Each vertex slides along the surface, towards a random point of a random incident
        triangle, by a fraction of the way drawn uniformly from ``[0, surface_jitter]``
        (in [0, 0.5]); the vertex stays on the original piecewise-linear surface.
    density_patches : int
        Number of random patches in which edges are split (the scan is denser there).
    density_patch_radius : (float, float), mm
        Range of the patch radii.
    density_rounds : int
        Rounds of edge splitting in the patches (each round splits at most one edge per
        triangle, preferring long edges); each round roughly doubles the local density.
    rim_trim : float, mm
        Maximum depth of the random trimming of the outer boundary (a smooth random
        depth around the face plus finer wiggles).
    holes : int
        Number of small interior holes (discs of triangles removed).
    hole_diameter : (float, float), mm
        Range of the hole diameters.
    rim_touching : float in [0, 1]
        Probability that a hole touches the outer rim at exactly one vertex (a pinched rim,
        as on real scans); such a hole starts at a random rim vertex away from the nose
        tip and reaches inwards. 0 (the default) draws nothing, so other scans stay as they
        were.
    fragments : int
        Number of stray fragments: small patches of the surface copied, tilted and moved
        off the surface, not connected to it.
    fragment_radius : (float, float), mm
        Range of the fragment patch radii.
    fragment_offset : (float, float), mm
        Range of the fragment distance from its source patch, mostly along the normal.
    keep_clear : float, mm
        Holes and fragment sources stay at least this far from the nose tip.
    """

    max_rotation: float = 30.0
    max_translation: float = 50.0
    noise: float = 0.15
    surface_jitter: float = 0.3
    density_patches: int = 6
    density_patch_radius: tuple[float, float] = (10.0, 25.0)
    density_rounds: int = 1
    rim_trim: float = 8.0
    holes: int = 3
    hole_diameter: tuple[float, float] = (3.0, 8.0)
    rim_touching: float = 0.0
    fragments: int = 2
    fragment_radius: tuple[float, float] = (2.0, 5.0)
    fragment_offset: tuple[float, float] = (4.0, 15.0)
    keep_clear: float = 20.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if isinstance(value, tuple):
                if len(value) != 2 or value[0] > value[1]:
                    raise ConfigError(f"scanner setting {f.name}: expected (low, high) with "
                                      f"low <= high, got {value!r}")
            for v in values:
                if not np.isfinite(v) or v < 0:
                    raise ConfigError(f"scanner setting {f.name}: must be finite and >= 0, "
                                      f"got {value!r}")
        if self.rim_touching > 1:
            raise ConfigError(f"scanner setting rim_touching: must lie in [0, 1], got "
                              f"{self.rim_touching!r}")
        if self.surface_jitter > 0.5:
            raise ConfigError(f"scanner setting surface_jitter: must lie in [0, 0.5], got "
                              f"{self.surface_jitter!r}")
        if self.max_rotation > 90:
            raise ConfigError(f"scanner setting max_rotation: must lie in [0, 90] degrees, "
                              f"got {self.max_rotation!r}")
        for name in ("density_patches", "density_rounds", "holes", "fragments"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ConfigError(f"scanner setting {name}: must be an integer, got "
                                  f"{getattr(self, name)!r}")

    @classmethod
    def none(cls) -> "ScannerSettings":
        """Settings that switch every effect off: the clean, frontal mesh comes back."""
        return cls(max_rotation=0.0, max_translation=0.0, noise=0.0, surface_jitter=0.0,
                   density_patches=0, density_rounds=0, rim_trim=0.0, holes=0, fragments=0)

    def with_(self, **changes) -> "ScannerSettings":
        """A copy with some fields changed (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})


@dataclass
class ScanResult:
    """A simulated scan.

    Attributes
    ----------
    mesh : Mesh
        The scan, in scan coordinates, mm.
    pose : (4, 4) float64
        The rigid motion applied, generator frame -> scan coordinates.
    nose_tip : (3,) float64, mm
        The true nose tip in scan coordinates (the noiseless surface point).
    n_holes : int
        Holes actually cut (fewer than asked when the surface has no room).
    n_fragments : int
        Stray fragments actually added.
    """

    mesh: Mesh
    pose: np.ndarray
    nose_tip: np.ndarray
    n_holes: int = 0
    n_fragments: int = 0


# --------------------------------------------------------------------------- topology

def _largest_edge_component(triangles: np.ndarray) -> np.ndarray:
    """Boolean mask of the triangles in the largest edge-connected component."""
    if len(triangles) == 0:
        return np.zeros(0, dtype=bool)
    labels = _topology.triangle_components(triangles)
    return labels == int(np.argmax(np.bincount(labels)))


def _remove_pinches(triangles: np.ndarray, n_vertices: int, max_iter: int = 10,
                    keep: np.ndarray | None = None) -> np.ndarray:
    """Keep the largest edge-connected component and remove the triangles around pinched
    vertices (more than two boundary edges) until none remain, except the vertices in `keep`
    (pinches made on purpose). Returns kept triangles."""
    tris = triangles
    for _ in range(max_iter):
        tris = tris[_largest_edge_component(tris)]
        table = _topology.edge_table(tris)
        b = table.edges[table.boundary]
        degree = np.bincount(b.ravel(), minlength=n_vertices)
        pinched = degree > 2
        if keep is not None and len(keep):
            pinched[keep] = False
        if not pinched.any():
            return tris
        tris = tris[~pinched[tris].any(axis=1)]
    return tris[_largest_edge_component(tris)]


def rotation_matrix(angles_deg: np.ndarray) -> np.ndarray:
    """``Rz @ Ry @ Rx`` for angles (about x, y, z) in degrees, (3, 3)."""
    ax, ay, az = np.radians(np.asarray(angles_deg, dtype=np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_angles(rotation: np.ndarray) -> np.ndarray:
    """Inverse of `rotation_matrix`: angles (about x, y, z) in degrees, each in
    (-180, 180], the y angle in [-90, 90]."""
    r = np.asarray(rotation, dtype=np.float64)
    ay = np.arcsin(np.clip(-r[2, 0], -1.0, 1.0))
    ax = np.arctan2(r[2, 1], r[2, 2])
    az = np.arctan2(r[1, 0], r[0, 0])
    return np.degrees([ax, ay, az])


# --------------------------------------------------------------------------- effects

def _jitter_along_surface(vertices, triangles, amount, rng):
    """Slide each vertex towards a random point of a random incident triangle."""
    n = len(vertices)
    corners_v = triangles.ravel()
    order = np.argsort(corners_v, kind="stable")
    counts = np.bincount(corners_v, minlength=n)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pick_u = rng.random(n)
    r1, r2 = rng.random(n), rng.random(n)
    frac = rng.uniform(0.0, amount, n)
    used = counts > 0
    pick = start + np.minimum((pick_u * counts).astype(np.int64), np.maximum(counts - 1, 0))
    tri = order[np.where(used, pick, 0)] // 3
    sq = np.sqrt(r1)
    w = np.stack([1 - sq, sq * (1 - r2), sq * r2], axis=1)
    q = np.einsum("nk,nkd->nd", w, vertices[triangles[tri]])
    moved = vertices + np.where(used[:, None], frac[:, None] * (q - vertices), 0.0)
    # Undo the moves of vertices of triangles that flipped or nearly degenerated.
    n0 = _topology.triangle_normals(vertices, triangles)
    for _ in range(5):
        n1 = _topology.triangle_normals(moved, triangles)
        a0 = np.linalg.norm(n0, axis=1)
        bad = np.einsum("ij,ij->i", n0, n1) < 0.2 * a0 * a0
        if not bad.any():
            break
        revert = np.unique(triangles[bad].ravel())
        moved[revert] = vertices[revert]
    return moved


def _split_edges(vertices, triangles, select_edge, rng):
    """One round of edge splitting: each triangle gets at most one split edge, chosen by
    random priority favouring long edges, among the edges where `select_edge` is True
    (a function of the edge midpoints (e, 3) -> (e,) bool)."""
    table = _topology.edge_table(triangles)
    inverse, edges, counts = table.he2e, table.edges, table.count
    m = len(triangles)
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    length = np.linalg.norm(b - a, axis=1)
    candidate = select_edge(0.5 * (a + b)) & (counts <= 2)
    prio = np.where(candidate, length * rng.uniform(0.5, 1.0, len(edges)), -1.0)
    tri_edges = inverse.reshape(m, 3)
    best_local = np.argmax(prio[tri_edges], axis=1)
    best = tri_edges[np.arange(m), best_local]
    best_ok = prio[best] > 0
    # An edge is split when every triangle that uses it chose it.
    chosen_by = np.bincount(best[best_ok], minlength=len(edges))
    split = candidate & (chosen_by == counts)
    if not split.any():
        return vertices, triangles
    split_ids = np.flatnonzero(split)
    tau = rng.uniform(0.4, 0.6, len(split_ids))
    new_vertices = a[split_ids] + tau[:, None] * (b[split_ids] - a[split_ids])
    new_index = np.full(len(edges), -1, dtype=np.int64)
    new_index[split_ids] = len(vertices) + np.arange(len(split_ids))
    tri_split = best_ok & split[best]
    keep = triangles[~tri_split]
    t = triangles[tri_split]
    j = best_local[tri_split]
    rows = np.arange(len(t))
    va, vb, vc = t[rows, j], t[rows, (j + 1) % 3], t[rows, (j + 2) % 3]
    mid = new_index[best[tri_split]]
    out = np.concatenate([keep, np.stack([va, mid, vc], 1), np.stack([mid, vb, vc], 1)])
    return np.concatenate([vertices, new_vertices]), out


def _random_patches(vertices, count, radius_range, rng):
    """Centres (count, 3) and radii (count,) of random patches centred on vertices."""
    centres = vertices[rng.integers(0, len(vertices), count)]
    radii = rng.uniform(radius_range[0], radius_range[1], count)
    return centres, radii


def _trim_rim(vertices, triangles, nose_tip, depth_max, rng):
    """Remove the triangles within a random depth of the outer (longest) boundary loop."""
    loops = _topology.boundary_loops(triangles, len(vertices))
    # Draw the random depth function whether or not there is a boundary (fixed stream).
    k = np.arange(1, 25)
    amp = rng.normal(size=(2, len(k))) / k ** 1.2
    if not loops:
        return triangles
    # Distance from the outer boundary along the edges of the mesh.
    graph, _ = _edge_graph(vertices, triangles)
    nv = len(vertices)
    vdist = dijkstra(graph, directed=False, indices=loops[0], min_only=True,
                     limit=2.0 * depth_max + 1.0)
    dist = vdist[triangles].mean(axis=1)
    centroids = vertices[triangles].mean(axis=1)
    theta = np.arctan2(centroids[:, 1] - nose_tip[1], centroids[:, 0] - nose_tip[0])
    wave = (amp[0][None, :] * np.cos(k[None, :] * theta[:, None])
            + amp[1][None, :] * np.sin(k[None, :] * theta[:, None])).sum(axis=1)
    scale = np.sqrt((amp ** 2).sum() / 2.0)
    depth = depth_max * np.clip(0.5 + 0.35 * wave / scale, 0.0, 1.0)
    remove = dist < depth
    # Remove only pieces that reach the outer boundary (no new interior holes).
    if remove.any():
        labels = _topology.triangle_components(triangles[remove])
        on_rim = np.zeros(nv, dtype=bool)
        on_rim[loops[0]] = True
        touches = np.zeros(labels.max() + 1, dtype=bool)
        np.logical_or.at(touches, labels, on_rim[triangles[remove]].any(axis=1))
        idx = np.flatnonzero(remove)
        remove[idx[~touches[labels]]] = False
    return triangles[~remove]


def _edge_graph(vertices, triangles):
    """Sparse symmetric graph of the mesh edges weighted by length (mm)."""
    e = _topology.edges(triangles)
    length = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    nv = len(vertices)
    return coo_matrix((length, (e[:, 0], e[:, 1])), shape=(nv, nv)).tocsr(), float(np.median(length))


def _geodesic_disc(vertices, triangles, graph, seed, radius):
    """Mask of the triangles within `radius` (mm, along the edges) of the centroid of
    triangle `seed`: one edge-connected patch containing the seed triangle."""
    corners = triangles[seed]
    centre = vertices[corners].mean(axis=0)
    d = dijkstra(graph, directed=False, indices=corners, limit=radius + 1e-9)
    d = (d + np.linalg.norm(vertices[corners] - centre, axis=1)[:, None]).min(axis=0)
    inside = d[triangles].mean(axis=1) <= radius
    inside[seed] = True
    idx = np.flatnonzero(inside)
    labels = _topology.triangle_components(triangles[idx])
    mask = np.zeros(len(triangles), dtype=bool)
    mask[idx[labels == labels[np.searchsorted(idx, seed)]]] = True
    return mask


def _cut_holes(vertices, triangles, nose_tip, settings, rng):
    """Remove small discs of triangles away from the nose tip, the boundary and each other."""
    count = int(settings.holes)
    diam = rng.uniform(settings.hole_diameter[0], settings.hole_diameter[1], count)
    pick = rng.random(count)
    if count == 0:
        return triangles, 0, np.zeros(0, dtype=np.int64)
    centroids = vertices[triangles].mean(axis=1)
    loops = _topology.boundary_loops(triangles, len(vertices))
    if loops:
        bdist, _ = cKDTree(vertices[np.concatenate(loops)]).query(centroids)
    else:
        bdist = np.full(len(centroids), np.inf)
    ndist = np.linalg.norm(centroids - nose_tip, axis=1)
    graph, spacing = _edge_graph(vertices, triangles)
    margin = max(4.0, 3.0 * spacing)
    centres, radii, seeds, hole_of = [], [], [], []
    for j, (d, p) in enumerate(zip(diam, pick)):
        r = 0.5 * d
        ok = (bdist > r + margin) & (ndist > settings.keep_clear + r)
        for c, rc in zip(centres, radii):
            ok &= np.linalg.norm(centroids - c, axis=1) > r + rc + margin
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            continue
        seeds.append(idx[min(int(p * len(idx)), len(idx) - 1)])
        centres.append(centroids[seeds[-1]])
        radii.append(r)
        hole_of.append(j)
    remove = np.zeros(len(triangles), dtype=bool)
    pinches: list[int] = []
    if settings.rim_touching > 0 and loops:
        touch = rng.random(count) < settings.rim_touching
        rim = max(loops, key=lambda lp: _topology.loop_length(vertices, lp))
        # holes drawn to touch the rim are made there instead of inside
        kept = [j for j, h in enumerate(hole_of) if not touch[h]]
        seeds, radii = [seeds[j] for j in kept], [radii[j] for j in kept]
        for d in diam[touch]:
            made = _rim_touching_hole(vertices, triangles, graph, rim, nose_tip, 0.5 * d,
                                      settings.keep_clear, rng)
            if made is not None:
                remove |= made[0]
                pinches.append(made[1])
        # the interior holes drawn above keep clear of these
        if pinches:
            keep_out = np.linalg.norm(centroids[:, None, :] - vertices[pinches][None], axis=2)
            far = (keep_out > diam.max() + margin).all(axis=1)
            seeds_radii = [(sd, r) for sd, r in zip(seeds, radii) if far[sd]]
            seeds = [sd for sd, _ in seeds_radii]
            radii = [r for _, r in seeds_radii]
    if not seeds and not pinches:
        return triangles, 0, np.zeros(0, dtype=np.int64)
    for seed, r in zip(seeds, radii):
        remove |= _geodesic_disc(vertices, triangles, graph, seed, r)
    return triangles[~remove], len(seeds) + len(pinches), np.asarray(pinches, dtype=np.int64)


def _rim_touching_hole(vertices, triangles, graph, rim, nose_tip, radius, keep_clear, rng):
    """Triangles to remove for a hole of about `radius` mm that touches the rim at one
    vertex: a disc of triangles next to a random rim vertex `v` (far from the nose tip),
    none with a corner on the rim, plus the one triangle at `v` with no rim edge between
    them, so that `v` is left with two fans. Returns (mask, v), or None when no rim vertex
    fits."""
    on_rim = np.zeros(len(vertices), dtype=bool)
    on_rim[rim] = True
    far = np.linalg.norm(vertices[rim] - nose_tip, axis=1) > keep_clear + 2 * radius
    order = rng.permutation(np.flatnonzero(far))
    rim_corners = on_rim[triangles].sum(axis=1)
    for k in order[:20]:
        v = int(rim[k])
        ring = np.flatnonzero((triangles == v).any(axis=1) & (rim_corners == 1))
        if len(ring) == 0:
            continue
        # the triangle at v reaching farthest inwards (towards the tip)
        c = vertices[triangles[ring]].mean(axis=1)
        t_pinch = int(ring[np.argmin(np.linalg.norm(c - nose_tip, axis=1))])
        inner = [int(u) for u in triangles[t_pinch] if u != v]
        # the triangle across the pinch triangle's inner edge seeds the disc
        across = np.flatnonzero((triangles == inner[0]).any(axis=1)
                                & (triangles == inner[1]).any(axis=1))
        across = [int(t) for t in across if t != t_pinch and rim_corners[t] == 0]
        if not across:
            continue
        disc = _geodesic_disc(vertices, triangles, graph, across[0], radius)
        disc &= rim_corners == 0
        idx = np.flatnonzero(disc)
        labels = _topology.triangle_components(triangles[idx])
        disc = np.zeros(len(triangles), dtype=bool)
        disc[idx[labels == labels[np.searchsorted(idx, across[0])]]] = True
        disc[t_pinch] = True
        return disc, v
    return None


def _make_fragments(vertices, triangles, nose_tip, settings, rng):
    """Copies of small surface patches, tilted and moved off the surface."""
    count = int(settings.fragments)
    radius = rng.uniform(settings.fragment_radius[0], settings.fragment_radius[1], count)
    offset = rng.uniform(settings.fragment_offset[0], settings.fragment_offset[1], count)
    pick = rng.random(count)
    tilt = rng.uniform(-30.0, 30.0, (count, 3))
    side = rng.normal(size=(count, 3))
    if count == 0:
        return [], []
    centroids = vertices[triangles].mean(axis=1)
    ok = np.flatnonzero(np.linalg.norm(centroids - nose_tip, axis=1) > settings.keep_clear)
    if len(ok) == 0:
        return [], []
    normals = _topology.triangle_normals(vertices, triangles)
    tree = cKDTree(vertices)
    graph, _ = _edge_graph(vertices, triangles)
    frag_v, frag_t = [], []
    for i in range(count):
        seed = ok[min(int(pick[i] * len(ok)), len(ok) - 1)]
        near = _geodesic_disc(vertices, triangles, graph, seed, radius[i])
        v, t, _ = _topology.compact(vertices, triangles[near])
        n = normals[near].sum(axis=0)
        n /= np.linalg.norm(n)
        lateral = side[i] - n * (side[i] @ n)
        shift = offset[i] * n + 0.3 * offset[i] * lateral / max(np.linalg.norm(lateral), 1e-12)
        c = v.mean(axis=0)
        v = (v - c) @ rotation_matrix(tilt[i]).T + c + shift
        # Keep it off the surface: push further out along the normal if needed.
        for _ in range(10):
            gap, _ = tree.query(v)
            if gap.min() > 1.5:
                break
            v = v + 2.0 * n
        frag_v.append(v)
        frag_t.append(t)
    return frag_v, frag_t


def apply_scanner(mesh: Mesh, nose_tip: np.ndarray, rng: np.random.Generator,
                  settings: ScannerSettings | None = None) -> ScanResult:
    """Simulate a scan of a clean face mesh.

    Effects, in this order: irregular density (surface jitter, edge splits in random
    patches), ragged outer boundary, small interior holes (then the largest piece is kept
    and pinched boundary vertices are cleaned away), stray fragments, Gaussian noise,
    random rigid pose.

    Parameters
    ----------
    mesh : Mesh
        Clean face in its generator frame, mm (+z out of the face, +y up).
    nose_tip : (3,) float, mm
        True nose tip in the generator frame.
    rng : numpy.random.Generator
        The only source of randomness.
    settings : ScannerSettings, optional
        Amounts; defaults to ``ScannerSettings()``.

    Returns
    -------
    ScanResult
        The scan, the applied pose (generator frame -> scan) and the true nose tip in scan
        coordinates. With ``ScannerSettings.none()`` the mesh comes back unchanged with the
        identity pose.
    """
    s = ScannerSettings() if settings is None else settings
    nose_tip = np.asarray(nose_tip, dtype=np.float64).reshape(3)
    v = mesh.vertices.copy()
    t = mesh.triangles.astype(np.int64)

    if s.surface_jitter > 0:
        v = _jitter_along_surface(v, t, s.surface_jitter, rng)
    if s.density_patches > 0 and s.density_rounds > 0:
        centres, radii = _random_patches(v, int(s.density_patches), s.density_patch_radius, rng)

        def in_patch(points):
            d = np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2)
            return (d <= radii[None, :]).any(axis=1)

        for _ in range(int(s.density_rounds)):
            v, t = _split_edges(v, t, in_patch, rng)

    changed_topology = False
    if s.rim_trim > 0:
        t = _trim_rim(v, t, nose_tip, s.rim_trim, rng)
        changed_topology = True
    n_holes = 0
    pinches = None
    if s.holes > 0:
        t, n_holes, pinches = _cut_holes(v, t, nose_tip, s, rng)
        changed_topology = True
    if changed_topology:
        t = _remove_pinches(t, len(v), keep=pinches)
        v, t, _ = _topology.compact(v, t)

    frag_v, frag_t = _make_fragments(v, t, nose_tip, s, rng) if s.fragments > 0 else ([], [])
    for fv, ft in zip(frag_v, frag_t):
        t = np.concatenate([t, ft + len(v)])
        v = np.concatenate([v, fv])

    if s.noise > 0:
        v = v + rng.normal(0.0, s.noise, v.shape)

    pose = np.eye(4)
    if s.max_rotation > 0 or s.max_translation > 0:
        angles = rng.uniform(-s.max_rotation, s.max_rotation, 3)
        pose[:3, :3] = rotation_matrix(angles)
        pose[:3, 3] = rng.uniform(-s.max_translation, s.max_translation, 3)
        v = v @ pose[:3, :3].T + pose[:3, 3]
    tip = pose[:3, :3] @ nose_tip + pose[:3, 3]
    out = Mesh(v, t.astype(np.int32), name=mesh.name)
    return ScanResult(out, pose, tip, n_holes, len(frag_v))


# --------------------------------------------------------------------------- output

@dataclass
class GeneratedScan:
    """One generated scan with its place in the data set."""

    scan_id: str
    subject: str
    expression: str
    result: ScanResult
    #: ``open``, ``closed`` or None (not known): the manifest's ``mouth`` column.
    mouth: str | None = None


#: Columns of ``poses.csv``: the pose (generator frame -> scan) as a row-major 3 x 4
#: matrix, then the numbers of holes and fragments actually made.
POSE_COLUMNS = (["scan_id"] + [f"pose_{i}{j}" for i in range(3) for j in range(4)]
                + ["holes", "fragments"])


def _atomic_csv(path: Path, header: list[str], rows: list[list[str]]) -> None:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    write_text(path, buf.getvalue())


def write_scans(out, scans, total: int | None = None, desc: str = "scans",
                show_progress: bool | None = None) -> list[dict[str, str]]:
    """Write generated scans as a data set.

    Writes ``out/scans/<scan_id>.ply`` (binary PLY, `facegeo.io.meshes.write_mesh`), then
    ``out/manifest.csv`` (``scan_id,subject,expression,path``, path relative to the
    manifest, then ``yaw`` for range scans and ``mouth`` where the generator knows it;
    `facegeo.data.manifest.write_manifest`), ``out/truth.csv``
    (``scan_id,nose_x,nose_y,nose_z``: the true nose tip in scan coordinates, mm;
    `facegeo.data.manifest.write_truth`) and ``out/poses.csv`` (`POSE_COLUMNS`: the applied
    pose, generator frame -> scan, and the holes and fragments made). Range scans
    (`facegeo.data.range_scanner.RangeScanResult`) add ``out/views.csv``
    (`facegeo.data.range_scanner.VIEW_COLUMNS`: scanner, yaw, pitch, roll in degrees, whether
    the nose tip is in the scan, the fraction of the face seen, points, occluders); a data
    set of mesh scans has none. Every file is written to a temporary name and renamed; the
    tables are written last, so a data set with tables is complete.

    Parameters
    ----------
    out : path
    scans : iterable of GeneratedScan
    total : int, optional
        Number of scans, for the progress bar.
    desc : str
        Progress-bar label.
    show_progress : bool, optional

    Returns
    -------
    list of dict
        The manifest rows.
    """
    from facegeo.data.manifest import write_manifest, write_truth
    from facegeo.io.meshes import write_mesh
    from facegeo.core.progress import progress

    out = Path(out)
    (out / "scans").mkdir(parents=True, exist_ok=True)
    rows, truth, poses, views = [], [], [], []
    for item in progress(scans, desc=desc, total=total, enabled=show_progress):
        rel = f"scans/{item.scan_id}.ply"
        write_mesh(out / rel, item.result.mesh)
        row = {"scan_id": item.scan_id, "subject": item.subject,
               "expression": item.expression, "path": rel}
        r = item.result
        if getattr(r, "angles", None) is not None:  # a range scan: the yaw it was seen at
            row["yaw"] = float(r.angles[0])
        if item.mouth is not None:
            row["mouth"] = item.mouth
        rows.append(row)
        tip = [float(x) for x in r.nose_tip]
        truth.append({"scan_id": item.scan_id, "nose_x": tip[0], "nose_y": tip[1],
                      "nose_z": tip[2]})
        poses.append([item.scan_id, *(repr(float(x)) for x in r.pose[:3, :4].ravel()),
                      str(int(r.n_holes)), str(int(r.n_fragments))])
        view = getattr(r, "view_row", None)
        views.append(None if view is None else {"scan_id": item.scan_id, **view()})
    write_manifest(out / "manifest.csv", rows)
    write_truth(out / "truth.csv", truth)
    _atomic_csv(out / "poses.csv", POSE_COLUMNS, poses)
    if any(v is not None for v in views):
        from facegeo.data.range_scanner import VIEW_COLUMNS

        blank = dict.fromkeys(VIEW_COLUMNS, "")
        _atomic_csv(out / "views.csv", list(VIEW_COLUMNS),
                    [[{**blank, "scanner": "mesh", **(v or {"scan_id": row["scan_id"]})}[c]
                      for c in VIEW_COLUMNS] for v, row in zip(views, rows)])
    return rows


def read_poses(path) -> dict[str, np.ndarray]:
    """Read ``poses.csv``: scan id -> pose (4, 4), generator frame -> scan."""
    out = {}
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            m = np.eye(4)
            m[:3, :4] = np.array([float(row[c]) for c in POSE_COLUMNS[1:13]]).reshape(3, 4)
            out[row["scan_id"]] = m
    return out
