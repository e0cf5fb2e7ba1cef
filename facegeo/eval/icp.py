"""The baseline distance a user would otherwise reach for: rigid ICP, then closest points.

For two meshes ``a`` and ``b``:

1. **Coarse initialisation** (`BaselineParams.init`):

   - ``"canonical"`` (default): both meshes are given in the same canonical frame, built from
     landmarks (the workflow's ``frame`` rule: nose tip at the origin, +z out of the face, +y
     up), so ICP starts from the identity, one start per direction.
   - ``"pca"``: meshes in arbitrary poses. Translate the centroids (or the given anchor points,
     e.g. nose tips) onto each other and rotate the principal axes (PCA of the vertices) of
     ``a`` onto those of ``b``. PCA fixes the axes only up to order and sign, so all 24 proper
     rotations that map the one frame's axes onto the other's (signed permutations with
     determinant +1) are scored by the mean closest-point distance of a vertex subsample, and
     the best ``n_starts`` go on to ICP.

   An explicit initial transform given to `align` replaces this step.
2. **ICP**: open3d ``registration_icp`` (point-to-plane by default, or point-to-point) on a
   deterministic subsample of at most ``max_points`` vertices (fixed seed), over a
   coarse-to-fine schedule of correspondence distances (mm).
3. **Distance**: the symmetric mean closest-point distance between the aligned vertex sets
   (scipy ``cKDTree``), ``(mean_{x in a} min_{y in b} |x - y| + mean_{y in b} min_{x in a}
   |x - y|) / 2``, in mm, over every vertex (with `BaselineParams.crop_radius`, every vertex
   within that distance of the nose tip; with `BaselineParams.trim`, each mean leaves out that
   fraction of its largest distances, for scans that see different parts of the face). A
   rigid motion keeps distances, so both halves
   use the trees built once per mesh (`prepare`): the moved source against the target's
   tree, the target moved back by the inverse against the source's tree.

The pair distance runs ICP in both directions (``a`` onto ``b`` and ``b`` onto ``a``); the
result with the smallest subsample estimate of the distance (`sample_score`) gives the
distance, over every vertex. Both argument orders run the same computations, so
``pair_distance(a, b) == pair_distance(b, a)`` exactly, and a poor local minimum in one
direction is repaired by the other. Every choice is deterministic (fixed subsample seed, fixed
candidate order, exact ties settled by the full distance), and ICP runs on one open3d thread,
which makes its result bit-reproducible (with several threads the last bits vary).

Per-mesh work (trees, subsample, normals, open3d point cloud, PCA frame) is done once by
`prepare`; `block_distances` prepares every mesh of a block once.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy.spatial import cKDTree

from facegeo.core.errors import BaselineError
from facegeo.mesh.base import Mesh
from facegeo.mesh.topology import vertex_normals

METHODS = ("point_to_plane", "point_to_point")

#: Coarse initialisations: meshes given in a common canonical frame (start from the identity),
#: or in arbitrary poses (rank the 24 PCA axis-matching rotations).
INITS = ("canonical", "pca")

#: ICP subsample size per initialisation when `BaselineParams.max_points` is None.
DEFAULT_MAX_POINTS = {"canonical": 1000, "pca": 2000}

#: Points of the source subsample used to rank the 24 initial rotations.
SCORE_POINTS = 300


def _proper_signed_permutations() -> np.ndarray:
    """The 24 rotations that permute and flip coordinate axes, (24, 3, 3); identity first."""
    mats = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            m = np.zeros((3, 3))
            m[np.arange(3), perm] = signs
            if np.linalg.det(m) > 0:
                mats.append(m)
    return np.array(mats)


_AXIS_MAPS = _proper_signed_permutations()


@dataclass
class BaselineParams:
    """Parameters of the ICP baseline.

    Parameters
    ----------
    init : {"canonical", "pca"}
        Coarse initialisation. ``"canonical"``: both meshes are given in the same canonical
        frame (e.g. nose tip at the origin, +z out of the face, +y up, as the workflow's
        `frame` rule writes them), so ICP starts from the identity, one run per direction.
        ``"pca"``: meshes in arbitrary poses; the 24 PCA axis-matching rotations are ranked
        and the best `n_starts` refined.
    method : {"point_to_plane", "point_to_point"}
        ICP error metric.
    thresholds : sequence of float, mm
        Maximum correspondence distance of each ICP stage, coarse to fine.
    max_iterations : int
        ICP iterations per stage.
    max_points : int or None
        Vertices used for ICP and for scoring the initial candidates (deterministic subsample);
        the final distance uses every vertex. None: `DEFAULT_MAX_POINTS` of `init` (1000 for
        ``"canonical"``, whose single start needs less; 2000 for ``"pca"``).
    n_starts : int
        How many of the best-scoring PCA candidates are refined by ICP (``init="pca"`` only).
    normal_neighbours : int
        Neighbours used by open3d to estimate normals for point-to-plane ICP, when the mesh
        gives no triangles to compute vertex normals from.
    seed : int
        Seed of the subsample.
    crop_radius : float or None, mm
        Keep only the vertices within this distance of the mesh's anchor (the nose tip given
        to `prepare`, else the origin: the nose tip of a canonical frame): the face, without
        the neck, the ears or the hair a range scanner also sees. None: every vertex.
    trim : float in [0, 0.5)
        The distance leaves out this fraction of each direction's largest closest-point
        distances (a trimmed mean): what one scan sees and the other does not (a cheek
        hidden by the pose, an open mouth) does not count. 0: the plain mean.
    """

    init: str = "canonical"
    method: str = "point_to_plane"
    thresholds: Sequence[float] = (10.0, 5.0, 2.5)
    max_iterations: int = 15
    max_points: int | None = None
    n_starts: int = 2
    normal_neighbours: int = 20
    seed: int = 0
    crop_radius: float | None = None
    trim: float = 0.0

    def __post_init__(self) -> None:
        if self.init not in INITS:
            raise BaselineError(f"baseline.init: {self.init!r} is not one of {INITS}")
        if self.method not in METHODS:
            raise BaselineError(f"baseline.method: {self.method!r} is not one of {METHODS}")
        self.thresholds = tuple(float(t) for t in self.thresholds)
        if not self.thresholds or min(self.thresholds) <= 0:
            raise BaselineError(f"baseline.thresholds: need positive distances, got {self.thresholds}")
        if self.max_points is None:
            self.max_points = DEFAULT_MAX_POINTS[self.init]
        for name in ("max_iterations", "max_points", "n_starts"):
            if int(getattr(self, name)) < 1:
                raise BaselineError(f"baseline.{name}: must be at least 1")
        if self.n_starts > len(_AXIS_MAPS):
            raise BaselineError(f"baseline.n_starts: at most {len(_AXIS_MAPS)}")
        if self.crop_radius is not None and not float(self.crop_radius) > 0:
            raise BaselineError(f"baseline.crop_radius: must be a positive number of mm or "
                                f"null, got {self.crop_radius!r}")
        if not 0.0 <= float(self.trim) < 0.5:
            raise BaselineError(f"baseline.trim: must lie in [0, 0.5), got {self.trim!r}")


@dataclass
class PreparedMesh:
    """A mesh made ready for repeated alignment (tree, subsample, normals, PCA frame)."""

    vertices: np.ndarray            # (n, 3) mm
    tree: cKDTree                   # over `vertices`
    sample: np.ndarray              # (s, 3) mm, subsample for ICP and scoring
    sample_normals: np.ndarray      # (s, 3) unit
    centre: np.ndarray              # (3,) mm: anchor or centroid
    axes: np.ndarray                # (3, 3) columns: principal axes, right-handed
    name: str = "<mesh>"
    trim: float = 0.0               # BaselineParams.trim: the distances' trimmed fraction
    _cloud: Any = field(default=None, repr=False)

    def cloud(self):
        """The open3d point cloud of the subsample, with normals."""
        if self._cloud is None:
            from facegeo.core._open3d import open3d

            o3d = open3d()
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.sample))
            pc.normals = o3d.utility.Vector3dVector(self.sample_normals)
            self._cloud = pc
        return self._cloud


def prepare(mesh: Mesh, params: BaselineParams | None = None,
            anchor: np.ndarray | None = None) -> PreparedMesh:
    """Precompute what aligning `mesh` needs.

    Parameters
    ----------
    mesh : Mesh
        At least 4 vertices (for a degenerate, e.g. planar, vertex set the PCA axes are
        arbitrary but deterministic).
    params : BaselineParams, optional
    anchor : (3,) float, mm, optional
        A landmark (e.g. the nose tip) used as the centre instead of the centroid.
    """
    params = params or BaselineParams()
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if mesh.n_triangles:
        normals = vertex_normals(mesh.vertices, mesh.triangles)
    else:
        normals = None
    if params.crop_radius is not None:
        tip = np.zeros(3) if anchor is None else np.asarray(anchor, dtype=np.float64).reshape(3)
        keep = np.linalg.norm(v - tip, axis=1) <= float(params.crop_radius)
        v = v[keep]
        normals = None if normals is None else normals[keep]
    if len(v) < 4:
        raise BaselineError(f"{mesh.name}: needs at least 4 vertices for ICP, has {len(v)}"
                            + ("" if params.crop_radius is None else
                               f" within crop_radius {params.crop_radius:g} mm"))
    rng = np.random.default_rng(params.seed)
    if len(v) > params.max_points:
        idx = np.sort(rng.choice(len(v), size=params.max_points, replace=False))
    else:
        idx = np.arange(len(v))
    sample = v[idx]
    if normals is None or not np.all(np.linalg.norm(normals[idx], axis=1) > 0):
        from facegeo.core._open3d import open3d

        o3d = open3d()
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sample))
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(params.normal_neighbours))
        sample_normals = np.asarray(pc.normals)
    else:
        sample_normals = normals[idx]
    centroid = v.mean(axis=0)
    centre = centroid if anchor is None else np.asarray(anchor, dtype=np.float64).reshape(3)
    cov = np.cov((v - centroid).T)
    _, vecs = np.linalg.eigh(cov)
    axes = vecs[:, ::-1].copy()  # decreasing variance
    # fix signs deterministically: largest-|component| of each axis positive, right-handed
    for k in range(3):
        j = int(np.argmax(np.abs(axes[:, k])))
        if axes[j, k] < 0:
            axes[:, k] *= -1
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    return PreparedMesh(vertices=v, tree=cKDTree(v), sample=sample,
                        sample_normals=sample_normals, centre=centre, axes=axes,
                        name=mesh.name, trim=float(params.trim))


def _apply(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def _rigid(rotation: np.ndarray, source_centre: np.ndarray, target_centre: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = target_centre - rotation @ source_centre
    return m


def symmetric_closest_point_distance(a: np.ndarray, b: np.ndarray,
                                     tree_a: cKDTree | None = None,
                                     tree_b: cKDTree | None = None) -> float:
    """Symmetric mean closest-point distance between two point sets, mm.

    Parameters
    ----------
    a : (n, 3) float, mm
    b : (m, 3) float, mm
    tree_a, tree_b : cKDTree, optional
        Prebuilt trees over `a` and `b`.

    Returns
    -------
    float
        ``(mean_i min_j |a_i - b_j| + mean_j min_i |a_i - b_j|) / 2``.
    """
    tree_a = tree_a if tree_a is not None else cKDTree(a)
    tree_b = tree_b if tree_b is not None else cKDTree(b)
    ab, _ = tree_b.query(a)
    ba, _ = tree_a.query(b)
    return float(0.5 * (ab.mean() + ba.mean()))


def coarse_candidates(source: PreparedMesh, target: PreparedMesh, n_starts: int) -> list[np.ndarray]:
    """The `n_starts` best PCA initialisations of `source` onto `target`, (4, 4) each.

    Candidates ``R = A_t S A_s^T`` for the 24 axis maps ``S`` are scored by the one-sided mean
    distance from the transformed source subsample to the target vertices; ties keep the
    candidate order (identity map first).
    """
    scores = []
    mats = []
    # a coarse ranking: a few hundred evenly spread sample points suffice
    probe = source.sample[:: max(1, len(source.sample) // SCORE_POINTS)]
    for s in _AXIS_MAPS:
        r = target.axes @ s @ source.axes.T
        m = _rigid(r, source.centre, target.centre)
        d, _ = target.tree.query(_apply(m, probe))
        scores.append(float(d.mean()))
        mats.append(m)
    order = np.argsort(np.asarray(scores), kind="stable")[:n_starts]
    return [mats[i] for i in order]


def icp(source: PreparedMesh, target: PreparedMesh, init: np.ndarray,
        params: BaselineParams | None = None) -> np.ndarray:
    """Refine `init` (4 x 4, source -> target) by coarse-to-fine ICP; returns the transform."""
    from facegeo.core._open3d import open3d

    o3d = open3d()
    params = params or BaselineParams()
    reg = o3d.pipelines.registration
    if params.method == "point_to_plane":
        estimation = reg.TransformationEstimationPointToPlane()
    else:
        estimation = reg.TransformationEstimationPointToPoint()
    criteria = reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6,
                                          max_iteration=int(params.max_iterations))
    current = np.asarray(init, dtype=np.float64)
    # open3d's multi-threaded reductions change the last bits from run to run; one thread
    # makes ICP bit-reproducible (the workflow spreads blocks over cores instead)
    threads = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(1)
    try:
        for threshold in params.thresholds:
            result = reg.registration_icp(source.cloud(), target.cloud(), float(threshold),
                                          current, estimation, criteria)
            if len(result.correspondence_set) >= 3:
                current = np.asarray(result.transformation, dtype=np.float64)
    finally:
        o3d.utility.set_max_threads(threads)
    return current


def _inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a rigid (4, 4) transform."""
    inv = np.eye(4)
    inv[:3, :3] = matrix[:3, :3].T
    inv[:3, 3] = -matrix[:3, :3].T @ matrix[:3, 3]
    return inv


def aligned_distance(source: PreparedMesh, target: PreparedMesh, transform: np.ndarray) -> float:
    """Symmetric mean closest-point distance between ``transform(source)`` and `target`, mm.

    Uses both meshes' prebuilt trees: a rigid motion preserves distances, so the distance of a
    target vertex to the moved source is its distance, moved back by the inverse, to the
    source's own vertices. No tree is built per pair.

    Parameters
    ----------
    source, target : PreparedMesh
    transform : (4, 4) float
        Rigid transform, source -> target.

    Returns
    -------
    float
        ``(mean_{x in source} min_{y in target} |Tx - y|
        + mean_{y in target} min_{x in source} |Tx - y|) / 2``.
    """
    m = np.asarray(transform, dtype=np.float64)
    st, _ = target.tree.query(_apply(m, source.vertices))
    ts, _ = source.tree.query(_apply(_inverse(m), target.vertices))
    return float(0.5 * (_mean(st, source.trim) + _mean(ts, target.trim)))


def sample_score(source: PreparedMesh, target: PreparedMesh, transform: np.ndarray) -> float:
    """`aligned_distance` estimated from the subsamples, mm: cheap, for choosing a transform.

    ``(mean_{x in source sample} min_{y in target} |Tx - y|
    + mean_{y in target sample} min_{x in source} |Tx - y|) / 2`` (every vertex as the
    closest-point candidate, only the subsample as query points).
    """
    m = np.asarray(transform, dtype=np.float64)
    st, _ = target.tree.query(_apply(m, source.sample))
    ts, _ = source.tree.query(_apply(_inverse(m), target.sample))
    return float(0.5 * (_mean(st, source.trim) + _mean(ts, target.trim)))


def _mean(d: np.ndarray, trim: float) -> float:
    """Mean of distances `d` (n,), leaving out the largest ``trim`` fraction."""
    if trim <= 0.0:
        return float(d.mean())
    keep = max(1, int(np.ceil((1.0 - trim) * len(d))))
    return float(np.partition(d, keep - 1)[:keep].mean())


def _starts(source: PreparedMesh, target: PreparedMesh, params: BaselineParams) -> list[np.ndarray]:
    if params.init == "canonical":
        return [np.eye(4)]
    return coarse_candidates(source, target, params.n_starts)


def _best(candidates: list[tuple[float, PreparedMesh, PreparedMesh, np.ndarray]]
          ) -> tuple[np.ndarray, float]:
    """The candidate of smallest sample score and its full distance (exact score ties: the
    smallest full distance, so the choice never depends on the candidates' order)."""
    best = min(c[0] for c in candidates)
    finalists = [(aligned_distance(s, t, m), m) for score, s, t, m in candidates if score == best]
    d, m = min(finalists, key=lambda f: f[0])
    return m, d


def align(source: PreparedMesh, target: PreparedMesh, params: BaselineParams | None = None,
          init: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Rigidly align `source` to `target`.

    Each start is refined by `icp`; the result of smallest `sample_score` is kept and its
    full `aligned_distance` returned.

    Parameters
    ----------
    source, target : PreparedMesh
    params : BaselineParams, optional
        ``params.init`` picks the starts: the identity (``"canonical"``) or the best
        ``n_starts`` PCA candidates (``"pca"``).
    init : (4, 4) float, optional
        Initial transform (source -> target); replaces the starts chosen by ``params.init``.

    Returns
    -------
    transform : (4, 4) float
        Source -> target.
    distance : float, mm
        Symmetric mean closest-point distance after alignment, every vertex.
    """
    params = params or BaselineParams()
    starts = [np.asarray(init, dtype=np.float64)] if init is not None else \
        _starts(source, target, params)
    candidates = []
    for start in starts:
        m = icp(source, target, start, params)
        candidates.append((sample_score(source, target, m), source, target, m))
    return _best(candidates)


def pair_distance(a: Mesh | PreparedMesh, b: Mesh | PreparedMesh,
                  params: BaselineParams | None = None) -> float:
    """Baseline distance between two meshes, mm (symmetric: the better of both directions).

    ICP runs in both directions (``a`` onto ``b`` and ``b`` onto ``a``, from every start of
    ``params.init``); of all results, the one with the smallest `sample_score` gives the
    distance, its `aligned_distance` over every vertex. Both orders of the arguments run the
    same computations, so ``pair_distance(a, b) == pair_distance(b, a)`` exactly.

    Parameters
    ----------
    a, b : Mesh or PreparedMesh
        With ``params.init == "canonical"``, both in the same canonical frame.
    params : BaselineParams, optional

    Returns
    -------
    float
        Symmetric mean closest-point distance after rigid ICP alignment, mm.
    """
    params = params or BaselineParams()
    pa = a if isinstance(a, PreparedMesh) else prepare(a, params)
    pb = b if isinstance(b, PreparedMesh) else prepare(b, params)
    candidates = []
    for source, target in ((pa, pb), (pb, pa)):
        for start in _starts(source, target, params):
            m = icp(source, target, start, params)
            candidates.append((sample_score(source, target, m), source, target, m))
    return _best(candidates)[1]


def block_distances(rows: Sequence[Mesh | PreparedMesh], cols: Sequence[Mesh | PreparedMesh],
                    params: BaselineParams | None = None, row_ids: Sequence[str] | None = None,
                    col_ids: Sequence[str] | None = None, progress_desc: str | None = None
                    ) -> np.ndarray:
    """Baseline distances for a block of pairs.

    Parameters
    ----------
    rows : sequence of Mesh or PreparedMesh, length r
    cols : sequence of Mesh or PreparedMesh, length c
    params : BaselineParams, optional
    row_ids, col_ids : sequence of str, optional
        Scan ids. A pair with equal ids is 0 without computation, and a pair that appears in
        both orders inside the block is computed once (the distance is symmetric).
    progress_desc : str, optional
        Label of a progress bar over the pairs.

    Returns
    -------
    (r, c) float, mm
    """
    params = params or BaselineParams()
    pr = [m if isinstance(m, PreparedMesh) else prepare(m, params) for m in rows]
    pc = [m if isinstance(m, PreparedMesh) else prepare(m, params) for m in cols]
    row_ids = list(row_ids) if row_ids is not None else [f"r{i}" for i in range(len(pr))]
    col_ids = list(col_ids) if col_ids is not None else [f"c{j}" for j in range(len(pc))]
    if len(row_ids) != len(pr) or len(col_ids) != len(pc):
        raise BaselineError("block_distances: ids and meshes differ in number")
    out = np.zeros((len(pr), len(pc)))
    done: dict[tuple[str, str], float] = {}
    pairs = [(i, j) for i in range(len(pr)) for j in range(len(pc))]
    if progress_desc:
        from facegeo.core.progress import progress

        # iterate the bar itself, so that it advances as each pair is computed
        pairs = progress(pairs, progress_desc, total=len(pairs))
    for i, j in pairs:
        a, b = row_ids[i], col_ids[j]
        if a == b:
            continue
        key = (a, b) if a < b else (b, a)
        if key not in done:
            done[key] = pair_distance(pr[i], pc[j], params)
        out[i, j] = done[key]
    return out
