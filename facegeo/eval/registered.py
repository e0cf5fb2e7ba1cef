"""A rigid baseline that scales: register every scan once, then compare fixed-length vectors.

The pairwise ICP baseline (`facegeo.eval.icp`) aligns every pair of scans, O(n^2)
registrations. This module registers each scan ONCE, to one reference surface in the
canonical frame (nose tip at the origin, +z out of the face, +y up), and describes the
registered scan by a **depth grid**: the height z of its surface above the x-y plane of the
canonical frame, sampled at the centres of a regular square grid of `RegisteredParams.spacing`
mm over the disk of `RegisteredParams.radius` mm around the nose tip, with a validity mask
(a cell is valid where a ray cast along -z from above the scan hits its surface). Two
registered scans are compared by the RMS difference of their depths over the cells valid in
both,

``d(a, b) = sqrt(sum_c m_a m_b (z_a - z_b)^2 / sum_c m_a m_b)``
``= sqrt((|a|^2 . m_b + m_a . |b|^2 - 2 (a m_a) . (b m_b)) / (m_a . m_b))``

(``|a|^2`` the squared depths, masked), so all pairs are three matrix products and a fourth
for the counts, computed in blocks: O(n) registrations and O(n^2) vector work.

**The reference surface** (`build_reference`), in the canonical frame:

- by default (``reference = None``) the data set's **mean shape**: the mean depth grid of up to
  `RegisteredParams.reference_scans` of its scans (evenly spaced in the given order), each
  cell averaged over the scans valid there and kept where at least `RegisteredParams.support`
  of them are valid (the face region). The first mean is of the scans in their canonical
  frames; each of `RegisteredParams.iterations` rounds registers those scans to the current
  mean by ICP and averages again (generalised Procrustes on depth grids). A mean is what a
  researcher expects: no scan is privileged, and its face region is where most scans have
  surface;
- or one chosen scan (``reference = "<scan id>"``): its depth grid in its canonical frame.

The reference's valid cells are the face region: every vector has one entry per such cell,
``(G,)``. The surface ICP aligns to is the reference grid triangulated (two triangles per
grid square whose four corners are valid).

**Registering a scan** (`register`): with ``BaselineParams.init == "canonical"`` the scan is
given in its canonical frame and ICP starts from the identity; with ``"pca"`` it is given in
its own pose and the best `BaselineParams.n_starts` of the 24 PCA axis-matching rotations onto
the reference are refined by ICP on the whole scan first. Then the scan's vertices within
``radius + margin`` mm of the z axis (the face region and a rim: no neck or hair pulls the
fit) are aligned to the reference by coarse-to-fine ICP (`facegeo.eval.icp.icp`, one open3d
thread, bit-reproducible), and the whole moved scan is ray cast onto the grid. A scan whose
registered depth grid covers less than `RegisteredParams.min_coverage` of the face region
cannot be registered (`RegistrationError`, naming the scan): with ``min_coverage > 0.5``
every two registered scans share at least one cell, so every distance is defined.

Pairs: `cross_distances` (one block of rows by columns), `pair_matrix` (all pairs of one set,
upper-triangle blocks mirrored: exactly symmetric, zero diagonal). Depths are taken relative
to the reference's depth before the products, which keeps the cancellation in the expanded
square small (residuals of a few mm instead of depths of up to 100 mm).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from facegeo.core.errors import BaselineError, RegistrationError
from facegeo.eval.icp import (BaselineParams, PreparedMesh, coarse_candidates, icp, prepare,
                              sample_score)
from facegeo.mesh.base import Mesh

#: Modes of the baseline: ICP of every pair, or every scan registered once to a reference.
MODES = ("pairwise", "registered")

#: Rows of a block of pair distances (`pair_matrix`, `cross_distances`): (block, G) arrays.
PAIR_BLOCK = 1024


@dataclass
class RegisteredParams:
    """Parameters of the registered baseline (the reference, the grid, the checks).

    Parameters
    ----------
    reference : str or None
        None: the mean shape of the scans (`build_reference`); a scan id: that scan's depth
        grid in its canonical frame.
    reference_scans : int
        At most this many scans make the mean shape (evenly spaced over the scans given).
    iterations : int
        Rounds of registering the reference scans to the mean and averaging again (0: the
        mean of the canonical frames).
    spacing : float, mm
        Grid spacing.
    radius : float, mm
        The grid covers the disk of this radius around the nose tip (the canonical origin).
    support : float
        A cell belongs to the mean's face region when at least this fraction of the reference
        scans are valid there.
    min_coverage : float
        A registered scan must be valid on more than this fraction of the face region
        (greater than 0.5, so that every two scans share a cell).
    margin : float, mm
        ICP aligns the scan's vertices within ``radius + margin`` of the z axis.
    """

    reference: str | None = None
    reference_scans: int = 200
    iterations: int = 2
    spacing: float = 2.0
    radius: float = 90.0
    support: float = 0.5
    min_coverage: float = 0.6
    margin: float = 10.0

    def __post_init__(self) -> None:
        where = "baseline.registered"
        if self.reference is not None and (not isinstance(self.reference, str)
                                           or not self.reference):
            raise BaselineError(f"{where}.reference: a scan id or null, got {self.reference!r}")
        for key in ("reference_scans",):
            if int(getattr(self, key)) < 1:
                raise BaselineError(f"{where}.{key}: must be at least 1")
        if int(self.iterations) < 0:
            raise BaselineError(f"{where}.iterations: must be at least 0")
        for key in ("spacing", "radius"):
            value = float(getattr(self, key))
            if not np.isfinite(value) or value <= 0:
                raise BaselineError(f"{where}.{key}: must be a positive number of mm, got "
                                    f"{getattr(self, key)!r}")
        if self.spacing > self.radius:
            raise BaselineError(f"{where}.spacing: {self.spacing} mm exceeds the radius "
                                f"{self.radius} mm (the grid would have one cell)")
        if not 0 < float(self.support) <= 1:
            raise BaselineError(f"{where}.support: must be in (0, 1], got {self.support!r}")
        if not 0.5 < float(self.min_coverage) <= 1:
            raise BaselineError(f"{where}.min_coverage: must be in (0.5, 1], got "
                                f"{self.min_coverage!r}")
        if not np.isfinite(float(self.margin)) or self.margin < 0:
            raise BaselineError(f"{where}.margin: must be a non-negative number of mm")


def params_from_options(options: dict) -> tuple[BaselineParams, RegisteredParams]:
    """The ICP and registration parameters of a config's ``baseline`` section.

    Parameters
    ----------
    options : dict
        The section: the ICP keys of `BaselineParams`, and ``mode``, ``block_size`` (ignored
        here) and ``registered`` (the keys of `RegisteredParams`, and ``scans_per_job``,
        ignored here).
    """
    options = dict(options)
    registered = dict(options.pop("registered", None) or {})
    registered.pop("scans_per_job", None)  # how the workflow batches the registrations
    for key in ("mode", "block_size"):
        options.pop(key, None)
    return BaselineParams(**options), RegisteredParams(**registered)


# --------------------------------------------------------------------------- the grid


def grid_cells(spacing: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The cells of the square grid of `spacing` centred on the origin within the disk of
    `radius`.

    Returns
    -------
    index : (g, 2) int
        ``(i, j)``: the cell's centre is ``(i spacing, j spacing)``; row-major order.
    xy : (g, 2) float, mm
        The cells' centres.
    """
    k = int(np.floor(radius / spacing + 1e-9))
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    index = np.stack([i.ravel(), j.ravel()], axis=1)
    xy = index * float(spacing)
    inside = (xy ** 2).sum(axis=1) <= radius ** 2 * (1 + 1e-12)
    return index[inside], xy[inside]


def _apply(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def depth_grid(vertices: np.ndarray, triangles: np.ndarray, xy: np.ndarray,
               name: str = "<mesh>") -> tuple[np.ndarray, np.ndarray]:
    """Height of a triangle mesh above the x-y plane at the points `xy`: the first surface
    that a ray cast along -z from above the mesh meets (open3d ``RaycastingScene``, one
    thread).

    Parameters
    ----------
    vertices : (n, 3) float, mm
    triangles : (m, 3) int
    xy : (g, 2) float, mm
    name : str
        The mesh's name, for errors.

    Returns
    -------
    z : (g,) float, mm
        0 where there is no surface.
    valid : (g,) bool
        Where a ray hit the surface.
    """
    from facegeo.core._open3d import open3d

    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles)
    if len(t) == 0 or len(v) < 3:
        raise RegistrationError(f"{name}: has no triangles to sample a depth grid from")
    o3d = open3d()
    # open3d works in float32: coordinates relative to the mesh's centre of the x-y grid
    origin = np.array([0.0, 0.0, float(v[:, 2].max()) + 1.0])
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor((v - origin).astype(np.float32)),
                        o3d.core.Tensor(t.astype(np.uint32)))
    rays = np.zeros((len(xy), 6), dtype=np.float32)
    rays[:, :2] = xy
    rays[:, 5] = -1.0
    hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)["t_hit"].numpy()
    valid = np.isfinite(hit)
    z = np.where(valid, origin[2] - hit.astype(np.float64), 0.0)
    return z, valid


# --------------------------------------------------------------------------- the reference


@dataclass
class Reference:
    """The reference surface of the registered baseline: a depth grid over the face region.

    Attributes
    ----------
    index : (G, 2) int
        Grid indices ``(i, j)`` of the face region's cells (centres ``(i, j) spacing``).
    z : (G,) float, mm
        The reference's depth at those cells.
    spacing, radius : float, mm
    source : str
        ``"mean"`` or the id of the reference scan.
    scans : list of str
        The scans it was made from.
    history : (iterations,) float, mm
        Per refinement round of the mean: the RMS change of the mean's depth over the cells
        of both rounds (it shrinks as the mean settles).
    """

    index: np.ndarray
    z: np.ndarray
    spacing: float
    radius: float
    source: str
    scans: list[str]
    history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _prepared: Any = field(default=None, repr=False)

    @property
    def xy(self) -> np.ndarray:
        """(G, 2) float, mm: the cells' centres."""
        return self.index * float(self.spacing)

    @property
    def n_cells(self) -> int:
        return len(self.z)

    def surface(self) -> Mesh:
        """The reference as a triangle mesh: a vertex per cell, two triangles (counter-
        clockwise seen from +z) per grid square whose four corners are cells."""
        return grid_surface(self.index, self.z, self.spacing, name=f"reference ({self.source})")

    def prepared(self, params: BaselineParams) -> PreparedMesh:
        """The surface made ready as an ICP target: every vertex in its point cloud."""
        if self._prepared is None:
            mesh = self.surface()
            self._prepared = prepare(mesh, dataclasses.replace(params,
                                                               max_points=mesh.n_vertices))
        return self._prepared

    def arrays(self) -> dict[str, np.ndarray]:
        """The reference as named arrays (for an ``.npz``); `from_arrays` reads them back."""
        return {"index": self.index, "z": self.z, "spacing": np.float64(self.spacing),
                "radius": np.float64(self.radius), "source": np.array(self.source),
                "scans": np.array(self.scans, dtype=str), "history": self.history}

    @classmethod
    def from_arrays(cls, arrays, name: str = "reference") -> "Reference":
        """A reference from `arrays` (a mapping or an open ``.npz``)."""
        try:
            return cls(index=np.asarray(arrays["index"], dtype=np.int64),
                       z=np.asarray(arrays["z"], dtype=np.float64),
                       spacing=float(arrays["spacing"]), radius=float(arrays["radius"]),
                       source=str(arrays["source"]), scans=[str(s) for s in arrays["scans"]],
                       history=np.asarray(arrays["history"], dtype=np.float64))
        except KeyError as exc:
            raise BaselineError(f"{name}: not a reference surface (no {exc.args[0]!r})") from None


def grid_surface(index: np.ndarray, z: np.ndarray, spacing: float, name: str = "grid") -> Mesh:
    """Triangulate a depth grid: vertices ``(i s, j s, z)``, two triangles per grid square
    with four vertices, counter-clockwise seen from +z.

    Parameters
    ----------
    index : (G, 2) int
    z : (G,) float, mm
    spacing : float, mm
    """
    index = np.asarray(index, dtype=np.int64)
    lo = index.min(axis=0)
    shape = index.max(axis=0) - lo + 1
    lookup = np.full(tuple(shape + 1), -1, dtype=np.int64)
    local = index - lo
    lookup[local[:, 0], local[:, 1]] = np.arange(len(index))
    a = lookup[:-1, :-1]
    b, c, d = lookup[1:, :-1], lookup[1:, 1:], lookup[:-1, 1:]
    quad = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    a, b, c, d = a[quad], b[quad], c[quad], d[quad]
    tri = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)
    vertices = np.column_stack([index * float(spacing), np.asarray(z, dtype=np.float64)])
    return Mesh(vertices, tri, name=name)


def _mean_grid(z: np.ndarray, valid: np.ndarray, support: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell mean over the scans valid there, and the cells valid in at least `support`
    of the scans (and at least one). z, valid: (s, g)."""
    count = valid.sum(axis=0)
    keep = (count >= support * len(z)) & (count > 0)
    mean = np.where(valid, z, 0.0).sum(axis=0) / np.maximum(count, 1)
    return np.where(keep, mean, 0.0), keep


def reference_scans(ids: Sequence[str], limit: int) -> list[str]:
    """At most `limit` of `ids`, evenly spaced in their order (all when there are fewer)."""
    ids = list(ids)
    if len(ids) <= limit:
        return ids
    pick = np.unique(np.round(np.linspace(0, len(ids) - 1, limit)).astype(np.int64))
    return [ids[k] for k in pick]


def build_reference(meshes: dict[str, Mesh], params: RegisteredParams | None = None,
                    icp_params: BaselineParams | None = None) -> Reference:
    """The reference surface from scans in their canonical frames.

    Parameters
    ----------
    meshes : dict of str to Mesh
        Scan id to the scan in its canonical frame (mm); with ``params.reference`` None, the
        mean is made of `reference_scans` of them, in the dict's order.
    params : RegisteredParams, optional
    icp_params : BaselineParams, optional
        ICP of the refinement rounds (which always start from the identity: the scans are in
        their canonical frames).

    Returns
    -------
    Reference

    Raises
    ------
    BaselineError
        No scans, the chosen reference scan is not among them, or the face region would have
        fewer than 3 cells.
    """
    params = params or RegisteredParams()
    icp_params = dataclasses.replace(icp_params or BaselineParams(), init="canonical")
    if not meshes:
        raise BaselineError("baseline reference: no scans to build it from")
    index, xy = grid_cells(params.spacing, params.radius)
    history: list[float] = []
    if params.reference is not None:
        if params.reference not in meshes:
            raise BaselineError(f"baseline.registered.reference: scan {params.reference!r} is "
                                f"not among the scans with a canonical frame")
        mesh = meshes[params.reference]
        z, keep = depth_grid(mesh.vertices, mesh.triangles, xy, name=params.reference)
        used = [params.reference]
    else:
        used = reference_scans(list(meshes), int(params.reference_scans))
        grids = [depth_grid(meshes[s].vertices, meshes[s].triangles, xy, name=s) for s in used]
        z, keep = _mean_grid(np.array([g[0] for g in grids]), np.array([g[1] for g in grids]),
                             params.support)
        for _ in range(int(params.iterations)):
            _check_region(keep, params)
            current = Reference(index[keep], z[keep], params.spacing, params.radius, "mean",
                                used)
            target = current.prepared(icp_params)
            grids = []
            for s in used:
                _, part, refine = _register_transform(meshes[s], target, current, icp_params,
                                                      params, s)
                grids.append(depth_grid(_apply(refine, part.vertices), part.triangles, xy,
                                        name=s))
            new_z, new_keep = _mean_grid(np.array([g[0] for g in grids]),
                                         np.array([g[1] for g in grids]), params.support)
            both = keep & new_keep
            history.append(float(np.sqrt(np.mean((new_z[both] - z[both]) ** 2)))
                           if both.any() else float("nan"))
            z, keep = new_z, new_keep
    _check_region(keep, params)
    return Reference(index[keep], z[keep], float(params.spacing), float(params.radius),
                     "mean" if params.reference is None else params.reference, used,
                     np.asarray(history, dtype=np.float64))


def _check_region(keep: np.ndarray, params: RegisteredParams) -> None:
    if int(keep.sum()) < 3:
        raise BaselineError(f"baseline reference: its face region has {int(keep.sum())} cells "
                            f"of {params.spacing} mm within {params.radius} mm of the nose tip; "
                            f"are the scans in their canonical frames?")


# --------------------------------------------------------------------------- registration


@dataclass
class RegisteredScan:
    """A scan registered to the reference.

    Attributes
    ----------
    transform : (4, 4) float
        Scan (as given) -> the reference's frame.
    z : (G,) float, mm
        Depth at the reference's cells (0 where not valid).
    valid : (G,) bool
    """

    transform: np.ndarray
    z: np.ndarray
    valid: np.ndarray

    @property
    def coverage(self) -> float:
        """Fraction of the reference's face region where the scan is valid."""
        return float(self.valid.mean()) if len(self.valid) else 0.0


def _crop(mesh: Mesh, transform: np.ndarray, radius: float) -> Mesh:
    """The moved mesh's part within `radius` of the z axis (triangles with all corners in)."""
    v = _apply(transform, np.asarray(mesh.vertices, dtype=np.float64))
    keep = (v[:, :2] ** 2).sum(axis=1) <= radius ** 2
    new = np.full(len(v), -1, dtype=np.int64)
    new[keep] = np.arange(int(keep.sum()))
    t = np.asarray(mesh.triangles, dtype=np.int64)
    t = new[t[keep[t].all(axis=1)]] if len(t) else np.zeros((0, 3), dtype=np.int64)
    return Mesh(v[keep], t.astype(np.int32), name=mesh.name)


def _register_transform(mesh: Mesh, target: PreparedMesh, reference: Reference,
                        icp_params: BaselineParams, params: RegisteredParams,
                        name: str) -> tuple[np.ndarray, Mesh, np.ndarray]:
    """Scan -> reference transform: PCA starts (init pca) on the whole scan, then ICP of the
    scan's face region. Returns the transform, the face region (moved by the start) and the
    ICP's transform of it."""
    if len(mesh.vertices) < 4:
        raise RegistrationError(f"{name}: cannot be registered to the baseline reference: "
                                f"{len(mesh.vertices)} vertices (at least 4 needed)")
    start = np.eye(4)
    if icp_params.init == "pca":
        whole = prepare(mesh, icp_params)
        candidates = []
        for m in coarse_candidates(whole, target, icp_params.n_starts):
            m = icp(whole, target, m, icp_params)
            candidates.append((sample_score(whole, target, m), len(candidates), m))
        start = min(candidates, key=lambda c: c[:2])[2]
    part = _crop(mesh, start, reference.radius + params.margin)
    if part.n_vertices < 4:
        raise RegistrationError(f"{name}: cannot be registered to the baseline reference: "
                                f"{part.n_vertices} vertices within "
                                f"{reference.radius + params.margin:g} mm of the nose tip's "
                                f"axis (at least 4 needed)")
    refine = icp(prepare(part, icp_params), target, np.eye(4), icp_params)
    return refine @ start, part, refine


def register(mesh: Mesh, reference: Reference, icp_params: BaselineParams | None = None,
             params: RegisteredParams | None = None, name: str | None = None) -> RegisteredScan:
    """Register one scan to the reference and sample its depth grid.

    Parameters
    ----------
    mesh : Mesh
        In its canonical frame (``icp_params.init == "canonical"``) or its own pose
        (``"pca"``), mm.
    reference : Reference
    icp_params : BaselineParams, optional
    params : RegisteredParams, optional
        ``margin`` and ``min_coverage`` are used.
    name : str, optional
        The scan's id for errors (default the mesh's name).

    Returns
    -------
    RegisteredScan

    Raises
    ------
    RegistrationError
        Fewer than 4 vertices (in all, or near the face region), no triangles, or the
        registered scan covers at most ``params.min_coverage`` of the face region.
    """
    icp_params = icp_params or BaselineParams()
    params = params or RegisteredParams()
    name = name or mesh.name
    target = reference.prepared(icp_params)
    m, part, refine = _register_transform(mesh, target, reference, icp_params, params, name)
    # the face region and its rim hold every triangle a ray of the grid can meet
    z, valid = depth_grid(_apply(refine, part.vertices), part.triangles, reference.xy,
                          name=name)
    out = RegisteredScan(m, z, valid)
    if out.coverage <= params.min_coverage:
        raise RegistrationError(
            f"{name}: cannot be registered to the baseline reference: after registration it "
            f"covers {out.coverage:.1%} of the reference's face region ({reference.n_cells} "
            f"cells), more than {params.min_coverage:.0%} needed")
    return out


# --------------------------------------------------------------------------- distances


def _terms(z: np.ndarray, valid: np.ndarray, reference_z: np.ndarray | None):
    valid = np.asarray(valid, dtype=bool)
    z = np.asarray(z, dtype=np.float64)
    if reference_z is not None:
        z = z - np.asarray(reference_z, dtype=np.float64)
    a = np.where(valid, z, 0.0)
    return a, a * a, valid.astype(np.float64)


def _check_vectors(z, valid, name):
    z, valid = np.asarray(z), np.asarray(valid)
    if z.ndim != 2 or z.shape != valid.shape:
        raise BaselineError(f"{name}: depths and masks must be (n, G) arrays of one shape, got "
                            f"{z.shape} and {valid.shape}")
    if not np.isfinite(np.where(valid, z, 0.0)).all():
        raise BaselineError(f"{name}: a depth marked valid is not finite")


def cross_distances(z_rows: np.ndarray, valid_rows: np.ndarray, z_cols: np.ndarray,
                    valid_cols: np.ndarray, reference_z: np.ndarray | None = None,
                    block: int = PAIR_BLOCK) -> np.ndarray:
    """RMS depth difference over the cells valid in both, for every row-column pair, mm.

    Parameters
    ----------
    z_rows : (r, G) float, mm
    valid_rows : (r, G) bool
    z_cols : (c, G) float, mm
    valid_cols : (c, G) bool
    reference_z : (G,) float, mm, optional
        Subtracted from every depth first (the distance is the same; the products cancel
        less).
    block : int
        Rows per matrix product.

    Returns
    -------
    (r, c) float, mm
        ``sqrt((|a|^2 . m_b + m_a . |b|^2 - 2 (a m_a) . (b m_b)) / (m_a . m_b))``.

    Raises
    ------
    BaselineError
        Arrays of different shapes, a non-finite valid depth, or a pair with no common cell.
    """
    _check_vectors(z_rows, valid_rows, "rows")
    _check_vectors(z_cols, valid_cols, "columns")
    if np.shape(z_rows)[1] != np.shape(z_cols)[1]:
        raise BaselineError(f"rows have {np.shape(z_rows)[1]} cells, columns "
                            f"{np.shape(z_cols)[1]}")
    ar, sr, mr = _terms(z_rows, valid_rows, reference_z)
    ac, sc, mc = _terms(z_cols, valid_cols, reference_z)
    out = np.empty((len(ar), len(ac)))
    for lo in range(0, len(ar), block):
        hi = min(lo + block, len(ar))
        out[lo:hi] = _block(ar[lo:hi], sr[lo:hi], mr[lo:hi], ac, sc, mc, lo)
    return out


def _block(ar, sr, mr, ac, sc, mc, offset: int = 0, col_offset: int = 0) -> np.ndarray:
    count = mr @ mc.T
    if (count == 0).any():
        i, j = np.argwhere(count == 0)[0]
        raise BaselineError(f"registered baseline: scans {offset + i} and {col_offset + j} "
                            f"have no valid cell in common")
    num = sr @ mc.T + mr @ sc.T - 2.0 * (ar @ ac.T)
    return np.sqrt(np.maximum(num, 0.0) / count)


def pair_matrix(z: np.ndarray, valid: np.ndarray, reference_z: np.ndarray | None = None,
                block: int = PAIR_BLOCK) -> np.ndarray:
    """`cross_distances` of a set with itself, each unordered pair computed once: blocks of
    the upper triangle, mirrored (exactly symmetric, zero diagonal), mm.

    Parameters
    ----------
    z : (n, G) float, mm
    valid : (n, G) bool
    reference_z : (G,) float, mm, optional
    block : int
        Rows and columns per block.

    Returns
    -------
    (n, n) float, mm
    """
    _check_vectors(z, valid, "scans")
    a, s, m = _terms(z, valid, reference_z)
    n = len(a)
    out = np.zeros((n, n))
    for lo in range(0, n, block):
        hi = min(lo + block, n)
        for clo in range(lo, n, block):
            chi = min(clo + block, n)
            d = _block(a[lo:hi], s[lo:hi], m[lo:hi], a[clo:chi], s[clo:chi], m[clo:chi],
                       lo, clo)
            if clo == lo:
                d = np.triu(d, 1)
                out[lo:hi, clo:chi] = d + d.T
            else:
                out[lo:hi, clo:chi] = d
                out[clo:chi, lo:hi] = d.T
    return out
