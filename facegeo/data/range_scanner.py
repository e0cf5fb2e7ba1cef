"""A range scanner: what a single-viewpoint 3D camera sees of a posed head.

`apply_scanner` (`facegeo.data.scanner`) perturbs the whole front of the face; a real
scanner (laser triangulation such as the Minolta Vivid of FRGC, structured light as in
Bosphorus, time of flight) sees the head from ONE viewpoint on a regular grid. `range_scan`
simulates that:

1. The face (generator frame: mm, +z out of the face, +y up) gets a neck (a tube lofted
   down from the lower part of its outer boundary, optionally flaring into shoulders) and
   optional occluders placed from its landmarks: a hand over the mouth (a flattened
   ellipsoid palm and a forearm), a glasses frame (two rims, a bridge and two temples) and
   hair over the forehead (a sheet offset from the forehead with a wavy lower edge).
2. Everything is posed in the world: yaw, pitch and roll (degrees, uniform draws) about a
   pivot `pivot_depth` mm behind the nose tip, then a random shift; the frontal nose tip
   lies at the world origin.
3. One ray per grid cell is cast from the sensor at ``(0, 0, sensor_distance)`` through the
   points ``(j * grid_pitch, i * grid_pitch, 0)`` of the plane ``z = 0`` (so the grid
   spacing at the sensor distance is `grid_pitch`; ``sensor_distance = 0`` casts parallel
   rays along ``-z``), with open3d's ``RaycastingScene``. A ray keeps its first hit (where
   the ray meets the plane of the triangle open3d found, in float64), when that triangle faces the sensor within
   `max_incidence` degrees (the inside of the head, seen through its open back, and grazing
   surfaces give nothing, as on real scanners).
4. Per pixel: Gaussian depth noise along the ray, random dropout (single pixels and small
   blobs), spikes (single pixels with a large depth error), and extra dropout and spikes
   on the eyes (specular); openings of the mesh (open eyes, an open mouth) give holes.
5. The range image is triangulated with `facegeo.io.range_image.triangulate_range_grid`
   (neighbouring pixels whose depths agree); a spike far off its neighbours leaves a pin
   hole, a smaller one stays as a spike.

The result is a `RangeScanResult` (a `facegeo.data.scanner.ScanResult`): the mesh in scan
coordinates (the world frame: the sensor on the +z axis, looking along -z, +y up), the pose
(generator frame -> scan), the true nose tip in scan coordinates, the angles drawn and
whether the nose tip is in the scan. Every random number comes from the one generator
passed in, drawn in a fixed order; the per-pixel effects are drawn over the whole field of
view, so that a pixel's noise, dropout and spike do not depend on what else is in the scene
(an occluder changes only the pixels it covers).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from facegeo.core.errors import ConfigError
from facegeo.data.scanner import ScanResult, rotation_matrix
from facegeo.io.range_image import triangulate_range_grid
from facegeo.mesh import topology as _topology
from facegeo.mesh.base import Mesh

#: Part codes of ``RangeScanResult.mesh.vertex_data["part"]``.
PARTS = {"face": 0, "neck": 1, "hand": 2, "glasses": 3, "hair": 4}

#: Landmarks the scanner uses (generator frame, mm), and the offsets from the nose tip used
#: for those a generator does not give (an average adult face: eyes 64 mm apart and 40 mm
#: above the tip, the mouth 35 mm below it).
LANDMARK_OFFSETS = {
    "eye_right": (-32.0, 40.0, -25.0), "eye_left": (32.0, 40.0, -25.0),
    "mouth": (0.0, -35.0, -15.0), "chin": (0.0, -75.0, -25.0),
    "forehead": (0.0, 75.0, -30.0),
}

_RANGES = ("yaw", "pitch", "dropout_blob_radius", "spike_depth")
_FRACTIONS = ("dropout", "spikes", "eye_dropout", "eye_spikes", "hand", "glasses", "hair")
_COUNTS = ("dropout_blobs",)


@dataclass(frozen=True)
class RangeScannerSettings:
    """Amounts of every range-scanner effect; a zero amount switches that effect off.

    Parameters
    ----------
    yaw : (float, float), degrees
        Range of the rotation about the vertical axis (uniform); positive turns the nose
        towards +x. Within [-90, 90].
    pitch : (float, float), degrees
        Range of the rotation about the horizontal axis (uniform); positive tilts the
        nose down. Within [-90, 90].
    max_roll : float, degrees
        Roll (about the viewing axis) uniform in ``[-max_roll, max_roll]``, at most 45.
    max_translation : float, mm
        Each coordinate of the head's shift uniform in ``[-max_translation, max_translation]``.
    pivot_depth : float, mm
        The head turns about a point this far behind the nose tip (about the neck's axis).
    grid_pitch : float, mm
        Spacing of the grid of rays at the sensor distance (FRGC: about 0.6); > 0.
    sensor_distance : float, mm
        Distance from the sensor to the frontal nose tip; 0 casts parallel rays.
    field_of_view : (float, float), mm
        Width and height of the sensor's window at the sensor distance, centred on the
        frontal nose tip; what lies outside is not seen.
    max_incidence : float, degrees
        Largest angle between a ray and the surface normal that still gives a point, in
        (0, 90]; 90 keeps every front-facing hit.
    depth_noise : float, mm
        Standard deviation of the Gaussian error of each depth, along the ray.
    dropout : float in [0, 1]
        Fraction of the pixels missing at random.
    dropout_blobs : int
        Number of small missing blobs, centred on random face pixels.
    dropout_blob_radius : (float, float), mm
        Range of the blob radii (in the grid plane).
    spikes : float in [0, 1]
        Fraction of the pixels with a large depth error.
    spike_depth : (float, float), mm
        Range of the spike errors (either sign, equally likely).
    eye_radius : float, mm
        Radius of the eye regions around the eye landmarks.
    eye_dropout, eye_spikes : float in [0, 1]
        Fractions of the eye pixels missing and spiked (their sum at most 1).
    neck_length : float, mm
        Length of the neck below the face's lower boundary; 0: no neck.
    neck_width, neck_depth : float, mm
        Axes of the neck's elliptic cross-section (> 0 with a neck).
    neck_blend : float, mm
        Height over which the neck blends from the face's boundary into its cross-section.
    shoulders : float, mm
        How far the shoulders flare out beyond the neck at its bottom; 0: none.
    hand, glasses, hair : float in [0, 1]
        Probabilities, per scan, of a hand over the mouth, a glasses frame and hair over
        the forehead.
    hair_thickness : float, mm
        Distance of the hair sheet from the forehead.
    """

    yaw: tuple[float, float] = (-30.0, 30.0)
    pitch: tuple[float, float] = (-15.0, 15.0)
    max_roll: float = 3.0
    max_translation: float = 10.0
    pivot_depth: float = 100.0
    grid_pitch: float = 0.8
    sensor_distance: float = 1000.0
    field_of_view: tuple[float, float] = (320.0, 440.0)
    max_incidence: float = 80.0
    depth_noise: float = 0.1
    dropout: float = 0.002
    dropout_blobs: int = 2
    dropout_blob_radius: tuple[float, float] = (1.5, 4.0)
    spikes: float = 0.0005
    spike_depth: tuple[float, float] = (1.0, 20.0)
    eye_radius: float = 13.0
    eye_dropout: float = 0.3
    eye_spikes: float = 0.02
    neck_length: float = 80.0
    neck_width: float = 110.0
    neck_depth: float = 110.0
    neck_blend: float = 25.0
    shoulders: float = 0.0
    hand: float = 0.0
    glasses: float = 0.0
    hair: float = 0.0
    hair_thickness: float = 6.0

    def __post_init__(self) -> None:
        for f in fields(self):
            if isinstance(getattr(self, f.name), list):       # pairs given as lists
                object.__setattr__(self, f.name, tuple(getattr(self, f.name)))
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if isinstance(value, tuple) and (len(value) != 2 or not value[0] <= value[1]):
                raise ConfigError(f"range scanner setting {f.name}: expected (low, high) with "
                                  f"low <= high, got {value!r}")
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float, np.integer,
                                                             np.floating)):
                    raise ConfigError(f"range scanner setting {f.name}: must be a number, got "
                                      f"{value!r}")
                if not np.isfinite(v):
                    raise ConfigError(f"range scanner setting {f.name}: must be finite, got "
                                      f"{value!r}")
                if f.name not in ("yaw", "pitch") and v < 0:
                    raise ConfigError(f"range scanner setting {f.name}: must be >= 0, got "
                                      f"{value!r}")
        for name in ("yaw", "pitch"):
            if min(getattr(self, name)) < -90 or max(getattr(self, name)) > 90:
                raise ConfigError(f"range scanner setting {name}: must lie in [-90, 90] "
                                  f"degrees, got {getattr(self, name)!r}")
        if self.max_roll > 45:
            raise ConfigError(f"range scanner setting max_roll: must lie in [0, 45] degrees, "
                              f"got {self.max_roll!r}")
        for name in _FRACTIONS:
            if getattr(self, name) > 1:
                raise ConfigError(f"range scanner setting {name}: must lie in [0, 1], got "
                                  f"{getattr(self, name)!r}")
        if self.eye_dropout + self.eye_spikes > 1:
            raise ConfigError(f"range scanner settings eye_dropout + eye_spikes: must be at most "
                              f"1, got {self.eye_dropout!r} + {self.eye_spikes!r}")
        if not 0 < self.max_incidence <= 90:
            raise ConfigError(f"range scanner setting max_incidence: must lie in (0, 90] "
                              f"degrees, got {self.max_incidence!r}")
        if self.grid_pitch <= 0:
            raise ConfigError(f"range scanner setting grid_pitch: must be > 0 mm, got "
                              f"{self.grid_pitch!r}")
        if min(self.field_of_view) <= 0:
            raise ConfigError(f"range scanner setting field_of_view: both sides must be > 0 "
                              f"mm, got {self.field_of_view!r}")
        cells = (self.field_of_view[0] / self.grid_pitch) * (self.field_of_view[1]
                                                             / self.grid_pitch)
        if cells > 2e7:
            raise ConfigError(f"range scanner settings field_of_view / grid_pitch: "
                              f"{cells:.3g} rays, more than 2e7 (a coarser grid_pitch or a "
                              f"smaller field_of_view)")
        if 0 < self.sensor_distance <= self.pivot_depth + 300:
            raise ConfigError(f"range scanner setting sensor_distance: must be 0 (parallel "
                              f"rays) or more than pivot_depth + 300 mm (the head must lie in "
                              f"front of the sensor), got {self.sensor_distance!r}")
        if self.neck_length > 0:
            for name in ("neck_width", "neck_depth"):
                if getattr(self, name) <= 0:
                    raise ConfigError(f"range scanner setting {name}: must be > 0 mm with a "
                                      f"neck (neck_length > 0), got {getattr(self, name)!r}")
        if int(self.dropout_blobs) != self.dropout_blobs or self.dropout_blobs > 10000:
            raise ConfigError(f"range scanner setting dropout_blobs: must be an integer in "
                              f"[0, 10000], got {self.dropout_blobs!r}")

    @classmethod
    def clean(cls, **changes) -> "RangeScannerSettings":
        """Frontal, noiseless settings without dropout, spikes, eye effects, neck or
        occluders (changed by `changes`): the analytic baseline."""
        base = cls(yaw=(0.0, 0.0), pitch=(0.0, 0.0), max_roll=0.0, max_translation=0.0,
                   depth_noise=0.0, dropout=0.0, dropout_blobs=0, spikes=0.0,
                   eye_dropout=0.0, eye_spikes=0.0, neck_length=0.0)
        return replace(base, **changes)

    def with_(self, **changes) -> "RangeScannerSettings":
        """A copy with some fields changed (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    @classmethod
    def from_mapping(cls, values, where: str = "scanner") -> "RangeScannerSettings":
        """Settings from a mapping of field names (lists become pairs).

        Raises
        ------
        ConfigError
            An unknown key (named, with `where`) or a value the settings refuse.
        """
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ConfigError(f"{where}: unknown range scanner key(s) {', '.join(unknown)}; "
                              f"known: {', '.join(sorted(names))}")
        kw = {k: (tuple(v) if isinstance(v, (list, tuple)) else v) for k, v in values.items()}
        try:
            return cls(**kw)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None


@dataclass
class RangeScanResult(ScanResult):
    """A simulated range scan (a `facegeo.data.scanner.ScanResult`).

    Attributes
    ----------
    angles : (3,) float64, degrees
        Yaw, pitch and roll drawn.
    nose_visible : bool
        Whether the scan has a vertex within ``1.5 grid_pitch + 3 depth_noise`` of the
        true nose tip (False when it faces away, is covered or dropped out).
    face_visible : float
        Area of the scan's triangles on the face (all three vertices), divided by the area
        of the clean face.
    occluders : tuple of str
        The occluders placed (``hand``, ``glasses``, ``hair``).
    rays : int
        Rays cast.
    """

    angles: np.ndarray = field(default_factory=lambda: np.zeros(3))
    nose_visible: bool = True
    face_visible: float = 0.0
    occluders: tuple[str, ...] = ()
    rays: int = 0

    def view_row(self) -> dict[str, str]:
        """The row of ``views.csv`` (`VIEW_COLUMNS` but the scan id)."""
        return {"scanner": "range", "yaw": repr(float(self.angles[0])),
                "pitch": repr(float(self.angles[1])), "roll": repr(float(self.angles[2])),
                "nose_visible": str(int(bool(self.nose_visible))),
                "face_visible": repr(float(self.face_visible)),
                "points": str(self.mesh.n_vertices), "occluders": "+".join(self.occluders)}


#: Columns of ``views.csv``, written beside ``poses.csv`` by range-scanned data sets.
VIEW_COLUMNS = ("scan_id", "scanner", "yaw", "pitch", "roll", "nose_visible", "face_visible",
                "points", "occluders")


# --------------------------------------------------------------------------- geometry

def _grid_triangles(rows: int, cols: int, wrap: bool = False) -> np.ndarray:
    """Triangles (m, 3) of a ``rows x cols`` grid of vertices (row-major); `wrap` joins the
    last column to the first."""
    c_end = cols if wrap else cols - 1
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(c_end), indexing="ij")
    a = r * cols + c
    b = r * cols + (c + 1) % cols
    d = (r + 1) * cols + c
    e = (r + 1) * cols + (c + 1) % cols
    return np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                           np.stack([b, e, d], -1).reshape(-1, 3)]).astype(np.int64)


def _orient(vertices: np.ndarray, triangles: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Triangles flipped where their normal points against `outward` (m, 3)."""
    n = _topology.triangle_normals(vertices, triangles)
    flip = np.einsum("ij,ij->i", n, outward) < 0
    out = triangles.copy()
    out[flip] = out[flip][:, [0, 2, 1]]
    return out


def _ellipsoid(centre, axes, rotation=None, n=24):
    """A closed ellipsoid, outward-oriented: vertices (k, 3), triangles (m, 3)."""
    th = np.linspace(0.0, np.pi, n + 1)
    ph = np.linspace(0.0, 2 * np.pi, 2 * n, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    unit = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    R = np.eye(3) if rotation is None else rotation
    v = (unit * np.asarray(axes)) @ R.T + np.asarray(centre)
    t = _grid_triangles(n + 1, 2 * n, wrap=True)
    c = v[t].mean(axis=1)
    return v, _orient(v, t, c - np.asarray(centre))


def _tube(p0, p1, radius, n=16, rings=8):
    """An open cylinder from `p0` to `p1`, outward-oriented."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    axis = p1 - p0
    w = axis / np.linalg.norm(axis)
    u = np.cross(w, [0.0, 0.0, 1.0] if abs(w[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v2 = np.cross(w, u)
    s = np.linspace(0.0, 1.0, rings + 1)
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    S, A = np.meshgrid(s, a, indexing="ij")
    pts = (p0 + S[..., None] * axis + radius * (np.cos(A)[..., None] * u
                                               + np.sin(A)[..., None] * v2)).reshape(-1, 3)
    t = _grid_triangles(rings + 1, n, wrap=True)
    c = pts[t].mean(axis=1)
    core = p0 + np.clip((c - p0) @ w, 0, None)[:, None] * w
    return pts, _orient(pts, t, c - core)


def _ring(centre, radius, tube, n=48, m=10):
    """A torus about the z axis through `centre`, outward-oriented."""
    centre = np.asarray(centre, float)
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    b = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    A, B = np.meshgrid(a, b, indexing="ij")
    rad = radius + tube * np.cos(B)
    pts = np.stack([rad * np.cos(A), rad * np.sin(A), tube * np.sin(B)], -1).reshape(-1, 3)
    pts = pts + centre
    t = _grid_triangles(n, m, wrap=True)
    t = np.concatenate([t, _wrap_rows(n, m)])
    c = pts[t].mean(axis=1) - centre
    core = radius * c[:, :2] / np.maximum(np.linalg.norm(c[:, :2], axis=1, keepdims=True), 1e-12)
    return pts, _orient(pts, t, c - np.column_stack([core, np.zeros(len(c))]))


def _wrap_rows(rows: int, cols: int) -> np.ndarray:
    """Triangles joining the last row of a wrapped grid to the first."""
    c = np.arange(cols)
    a, b = (rows - 1) * cols + c, (rows - 1) * cols + (c + 1) % cols
    d, e = c, (c + 1) % cols
    return np.concatenate([np.stack([a, b, d], 1), np.stack([b, e, d], 1)]).astype(np.int64)


def _longest_run(mask: np.ndarray) -> np.ndarray:
    """Indices of the longest cyclic run of True in `mask` (k,), in order."""
    k = len(mask)
    if mask.all():
        return np.arange(k)
    if not mask.any():
        return np.zeros(0, dtype=np.int64)
    start = int(np.flatnonzero(~mask)[0]) + 1          # begin right after a False
    rolled = np.roll(mask, -start)
    best, best_len, i = (0, 0), 0, 0
    while i < k:
        if rolled[i]:
            j = i
            while j < k and rolled[j]:
                j += 1
            if j - i > best_len:
                best, best_len = (i, j), j - i
            i = j
        else:
            i += 1
    return (np.arange(best[0], best[1]) + start) % k


def neck_mesh(vertices: np.ndarray, triangles: np.ndarray, nose_tip: np.ndarray,
              chin: np.ndarray, settings: RangeScannerSettings):
    """A neck below the face, joined to its outer boundary below the chin.

    The columns of the neck start at the vertices of the longest run of the face's outer
    boundary loop below the chin's height, go straight down to `neck_length` mm below the
    lowest of them, and blend (over `neck_blend` mm, smoothly) from the boundary into an
    elliptic cross-section (`neck_width` x `neck_depth`, centred below the nose tip, its
    front at the front of the joined boundary); with `shoulders` the bottom flares out.

    Parameters
    ----------
    vertices : (n, 3) float, mm
        The face, generator frame.
    triangles : (m, 3) int
    nose_tip, chin : (3,) float, mm
    settings : RangeScannerSettings

    Returns
    -------
    (vertices (k, 3), triangles (l, 3)) or None
        Outward-oriented (away from the neck's axis); None when the face has no boundary
        below the chin or the settings have no neck.
    """
    s = settings
    if s.neck_length <= 0:
        return None
    loops = _topology.boundary_loops(triangles, len(vertices))
    if not loops:
        return None
    outer = max(loops, key=lambda lp: _topology.loop_length(vertices, lp))
    arc = outer[_longest_run(vertices[outer, 1] < chin[1])]
    if len(arc) < 3:
        return None
    P = vertices[arc]
    a, b = 0.5 * s.neck_width, 0.5 * s.neck_depth
    cx, cz = float(nose_tip[0]), float(P[:, 2].max()) - b
    phi = np.arctan2((P[:, 0] - cx) / a, (P[:, 2] - cz) / b)
    ex, ez = cx + a * np.sin(phi), cz + b * np.cos(phi)
    y_bottom = float(P[:, 1].min()) - s.neck_length
    step = 2.5
    rows = int(np.ceil((P[:, 1].max() - y_bottom) / step)) + 1
    t = np.linspace(0.0, 1.0, rows)[:, None]
    Y = P[None, :, 1] + t * (y_bottom - P[None, :, 1])
    w = np.clip((P[None, :, 1] - Y) / max(s.neck_blend, 1e-9), 0.0, 1.0)
    w = w * w * (3.0 - 2.0 * w)
    X = P[None, :, 0] + w * (ex - P[:, 0])[None]
    Z = P[None, :, 2] + w * (ez - P[:, 2])[None]
    grid = [np.stack([X, Y, Z], -1)]
    if s.shoulders > 0:
        k = int(np.ceil(0.6 * s.shoulders / step)) + 1
        f = np.linspace(0.0, 1.0, k + 1)[1:, None]
        ys = y_bottom - 0.6 * s.shoulders * f
        gx = cx + (ex - cx)[None] * (1.0 + f * s.shoulders / a)
        gz = cz + (ez - cz)[None] * (1.0 + 0.25 * f * s.shoulders / b)
        grid.append(np.stack([gx, np.broadcast_to(ys, gx.shape), gz], -1))
    G = np.concatenate(grid, axis=0)
    nr, nc = G.shape[:2]
    v = G.reshape(-1, 3)
    tri = _grid_triangles(nr, nc)
    c = v[tri].mean(axis=1)
    out = np.column_stack([c[:, 0] - cx, np.zeros(len(c)), c[:, 2] - cz])
    return v, _orient(v, tri, out)


def _hand(L, jitter):
    """A palm (flattened ellipsoid) over the mouth and a forearm below it."""
    mouth = L["mouth"]
    centre = mouth + np.array([8.0 * (jitter[0] - 0.5), -12.0 + 6.0 * (jitter[1] - 0.5),
                               16.0])
    tilt = rotation_matrix([-10.0, 0.0, 20.0 * (jitter[2] - 0.5)])
    v1, t1 = _ellipsoid(centre, (40.0, 38.0, 9.0), tilt)
    v2, t2 = _tube(centre + np.array([0.0, -30.0, -4.0]),
                   centre + np.array([0.0, -200.0, 40.0]), 28.0)
    return np.concatenate([v1, v2]), np.concatenate([t1, t2 + len(v1)])


def _glasses(L, jitter):
    """A glasses frame: two rims in front of the eyes, a bridge and two temples."""
    er, el = L["eye_right"], L["eye_left"]
    lift = np.array([0.0, 1.0 + 4.0 * (jitter[0] - 0.5), 0.0])
    front = np.array([0.0, 0.0, 16.0])
    radius, tube = 21.0, 1.6
    parts = [_ring(er + front + lift, radius, tube), _ring(el + front + lift, radius, tube)]
    left, right = (el, er) if el[0] > er[0] else (er, el)
    inner_r = right + front + lift + np.array([radius, 0.0, 0.0])
    inner_l = left + front + lift - np.array([radius, 0.0, 0.0])
    parts.append(_tube(inner_r, inner_l, 1.5, n=10, rings=4))
    for eye, other in ((er, el), (el, er)):
        sign = 1.0 if eye[0] > other[0] else -1.0
        outer = eye + front + lift + np.array([sign * radius, 0.0, 0.0])
        parts.append(_tube(outer, outer + np.array([sign * 10.0, 0.0, -110.0]), 1.5, n=10))
    vs, ts, off = [], [], 0
    for v, t in parts:
        vs.append(v)
        ts.append(t + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(ts)


def _hair(vertices, triangles, L, thickness, jitter):
    """A sheet offset `thickness` mm out from the face above a wavy line near the
    forehead landmark."""
    y0 = L["forehead"][1] - 12.0 + 16.0 * jitter[0]
    c = vertices[triangles].mean(axis=1)
    edge = y0 + 6.0 * np.sin(0.12 * c[:, 0] + 2 * np.pi * jitter[1]) \
        + 3.0 * np.sin(0.41 * c[:, 0] + 2 * np.pi * jitter[2])
    keep = c[:, 1] > edge
    if not keep.any():
        return None
    v, t, _ = _topology.compact(vertices, triangles[keep])
    n = _topology.vertex_normals(v, t)
    return v + thickness * n, t


def _landmarks(nose_tip, landmarks):
    tip = np.asarray(nose_tip, dtype=np.float64)
    out = {k: tip + np.asarray(off) for k, off in LANDMARK_OFFSETS.items()}
    for k, value in (landmarks or {}).items():
        if k not in LANDMARK_OFFSETS:
            raise ConfigError(f"range scanner landmark {k!r}: unknown; known: "
                              f"{', '.join(LANDMARK_OFFSETS)}")
        value = np.asarray(value, dtype=np.float64).reshape(-1)
        if value.shape != (3,) or not np.isfinite(value).all():
            raise ConfigError(f"range scanner landmark {k!r}: expected 3 finite coordinates, "
                              f"got {value!r}")
        out[k] = value
    return out


# --------------------------------------------------------------------------- the scan

def _field_grid(s: RangeScannerSettings):
    """Half-sizes (columns, rows) of the field of view in grid cells."""
    return (int(np.floor(0.5 * s.field_of_view[0] / s.grid_pitch)),
            int(np.floor(0.5 * s.field_of_view[1] / s.grid_pitch)))


def range_scan(mesh: Mesh, nose_tip: np.ndarray, rng: np.random.Generator,
               settings: RangeScannerSettings | None = None,
               landmarks: dict[str, np.ndarray] | None = None) -> RangeScanResult:
    """Simulate a range scan of a clean face (see the module docstring).

    Parameters
    ----------
    mesh : Mesh
        Clean face in its generator frame, mm (+z out of the face, +y up); open eyes and
        mouth may be openings of the mesh.
    nose_tip : (3,) float, mm
        True nose tip in the generator frame.
    rng : numpy.random.Generator
        The only source of randomness.
    settings : RangeScannerSettings, optional
        Defaults to ``RangeScannerSettings()``.
    landmarks : dict of str to (3,) float, optional
        Generator-frame positions of ``eye_right``, ``eye_left``, ``mouth``, ``chin``,
        ``forehead`` (`LANDMARK_OFFSETS` from the nose tip for those not given).

    Returns
    -------
    RangeScanResult
        The scan in scan coordinates (``vertex_data``: ``pixel`` (n, 2) int32 row and
        column of the cropped image, ``cell`` (n, 2) int32 grid indices ``(i, j)`` of the
        ray through ``(j grid_pitch, i grid_pitch, 0)``, ``part`` (n,) int8 `PARTS` code;
        the PLY files hold only the points), the pose (generator frame -> scan), the
        true nose tip in scan coordinates, the angles, whether the tip is in the scan.

    Raises
    ------
    MeshError
        Nothing of the scene is in view (no triangle in the range image).
    """
    from facegeo.core._open3d import open3d

    s = RangeScannerSettings() if settings is None else settings
    tip = np.asarray(nose_tip, dtype=np.float64).reshape(3)
    L = _landmarks(tip, landmarks)
    v_face = np.asarray(mesh.vertices, dtype=np.float64)
    t_face = np.asarray(mesh.triangles, dtype=np.int64)
    if len(t_face) and _topology.triangle_normals(v_face, t_face)[:, 2].sum() < 0:
        t_face = t_face[:, [0, 2, 1]]                 # the face's outside is +z

    # every draw, in a fixed order, whatever the settings switch off
    angles = np.array([rng.uniform(*s.yaw), rng.uniform(*s.pitch),
                       rng.uniform(-s.max_roll, s.max_roll)])
    shift = rng.uniform(-s.max_translation, s.max_translation, 3)
    occ_u = rng.random(3)
    occ_jitter = rng.random((3, 3))
    blobs = rng.random((int(s.dropout_blobs), 2))
    hc, hr = _field_grid(s)
    n_field = (2 * hr + 1) * (2 * hc + 1)
    u_drop, u_eye, u_spike, u_mag = rng.random((4, n_field))
    noise = rng.standard_normal(n_field)

    # the scene, generator frame
    parts = [(PARTS["face"], v_face, t_face)]
    neck = neck_mesh(v_face, t_face, tip, L["chin"], s)
    if neck is not None:
        parts.append((PARTS["neck"], *neck))
    occluders = []
    if occ_u[0] < s.hand:
        parts.append((PARTS["hand"], *_hand(L, occ_jitter[0])))
        occluders.append("hand")
    if occ_u[1] < s.glasses:
        parts.append((PARTS["glasses"], *_glasses(L, occ_jitter[1])))
        occluders.append("glasses")
    if occ_u[2] < s.hair:
        hair = _hair(v_face, t_face, L, s.hair_thickness, occ_jitter[2])
        if hair is not None:
            parts.append((PARTS["hair"], *hair))
            occluders.append("hair")
    offsets = np.cumsum([0] + [len(p[1]) for p in parts])
    V_gen = np.concatenate([p[1] for p in parts])
    T = np.concatenate([p[2] + o for p, o in zip(parts, offsets)])
    tri_part = np.concatenate([np.full(len(p[2]), p[0], np.int8) for p in parts])

    # the pose: about a pivot behind the nose tip, the frontal tip at the origin
    yaw, pitch, roll = angles
    R = rotation_matrix([pitch, yaw, roll])
    pivot = tip - np.array([0.0, 0.0, s.pivot_depth])
    pose = np.eye(4)
    pose[:3, :3] = R
    pose[:3, 3] = np.array([0.0, 0.0, -s.pivot_depth]) + shift - R @ pivot
    V = V_gen @ R.T + pose[:3, 3]

    # the rays of the window's cells that can meet the scene
    p, D = s.grid_pitch, s.sensor_distance
    if D > 0:
        if V[:, 2].max() >= D:
            raise ConfigError(f"range scanner setting sensor_distance: {D!r} mm puts the "
                              f"sensor inside the scene (it reaches z = {V[:, 2].max():.1f})")
        proj = V[:, :2] * (D / (D - V[:, 2]))[:, None]
    else:
        proj = V[:, :2]
    j0 = max(-hc, int(np.floor(proj[:, 0].min() / p)) - 1)
    j1 = min(hc, int(np.ceil(proj[:, 0].max() / p)) + 1)
    i0 = max(-hr, int(np.floor(proj[:, 1].min() / p)) - 1)
    i1 = min(hr, int(np.ceil(proj[:, 1].max() / p)) + 1)
    if j1 < j0 or i1 < i0:
        raise ConfigError(f"range scanner setting field_of_view: {s.field_of_view!r} mm sees "
                          "nothing of the posed head")
    ii = np.arange(i1, i0 - 1, -1)                     # rows top (largest y) first
    jj = np.arange(j0, j1 + 1)
    rows, cols = len(ii), len(jj)
    I, J = np.meshgrid(ii, jj, indexing="ij")
    field_index = ((hr - I) * (2 * hc + 1) + (J + hc)).ravel()
    X, Y = (J * p).ravel().astype(np.float64), (I * p).ravel().astype(np.float64)
    n_rays = rows * cols
    if D > 0:
        origin = np.zeros((n_rays, 3))
        origin[:, 2] = D
        direction = np.column_stack([X, Y, np.full(n_rays, -D)])
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    else:
        origin = np.column_stack([X, Y, np.full(n_rays, V[:, 2].max() + 10.0)])
        direction = np.tile([0.0, 0.0, -1.0], (n_rays, 1))

    o3d = open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(V.astype(np.float32)),
                        o3d.core.Tensor(T.astype(np.uint32)))
    rays = np.concatenate([origin, direction], axis=1).astype(np.float32)
    ans = scene.cast_rays(o3d.core.Tensor(rays), nthreads=1)
    hit = np.isfinite(ans["t_hit"].numpy())
    prim = ans["primitive_ids"].numpy().astype(np.int64)

    h = np.flatnonzero(hit)
    tri = T[prim[h]]
    normal = np.cross(V[tri[:, 1]] - V[tri[:, 0]], V[tri[:, 2]] - V[tri[:, 0]])
    length = np.linalg.norm(normal, axis=1)
    along = np.einsum("ij,ij->i", normal, direction[h])
    cos = -along / np.maximum(length, 1e-300)
    seen = (length > 0) & (cos >= np.cos(np.radians(s.max_incidence)) - 1e-12) & (cos > 0)
    part_h = tri_part[prim[h]]
    f = field_index[h]

    # the hit in float64: the ray meets the plane of the triangle open3d found (float32)
    safe = np.where(seen, along, -1.0)
    depth = np.einsum("ij,ij->i", normal, V[tri[:, 0]] - origin[h]) / safe
    point = origin[h] + depth[:, None] * direction[h]
    gen = (point - pose[:3, 3]) @ R                      # generator frame

    # per-pixel effects
    drop = u_drop[f] < s.dropout
    eye_d = np.minimum(np.linalg.norm(gen - L["eye_right"], axis=1),
                       np.linalg.norm(gen - L["eye_left"], axis=1))
    in_eye = (part_h == PARTS["face"]) & (eye_d < s.eye_radius)
    eye_spike = in_eye & (u_eye[f] < s.eye_spikes)
    drop |= in_eye & (u_eye[f] >= s.eye_spikes) & (u_eye[f] < s.eye_spikes + s.eye_dropout)
    spike = (u_spike[f] < s.spikes) | eye_spike
    lo, hi = s.spike_depth
    magnitude = lo + (hi - lo) * np.abs(2.0 * u_mag[f] - 1.0)
    error = s.depth_noise * noise[f] + np.where(spike, np.sign(u_mag[f] - 0.5) * magnitude, 0.0)
    valid_h = seen & ~drop
    if len(blobs):
        face_px = np.flatnonzero(seen & (part_h == PARTS["face"]))
        if len(face_px):
            radius = s.dropout_blob_radius[0] + blobs[:, 1] * (s.dropout_blob_radius[1]
                                                               - s.dropout_blob_radius[0])
            centre = face_px[np.minimum((blobs[:, 0] * len(face_px)).astype(np.int64),
                                        len(face_px) - 1)]
            gx, gy = X[h], Y[h]
            for c, r in zip(centre, radius):
                valid_h &= np.hypot(gx - gx[c], gy - gy[c]) > r
    measured = origin[h] + (depth + error)[:, None] * direction[h]

    points = np.full((n_rays, 3), np.nan)
    points[h] = measured
    valid = np.zeros(n_rays, dtype=bool)
    valid[h] = valid_h
    part = np.full(n_rays, -1, dtype=np.int8)
    part[h] = part_h
    cell = np.stack([I, J], axis=-1).astype(np.int32)
    out = triangulate_range_grid(points.reshape(rows, cols, 3), valid.reshape(rows, cols),
                                 name=mesh.name, grids={"part": part.reshape(rows, cols),
                                                        "cell": cell})

    tip_scan = pose[:3, :3] @ tip + pose[:3, 3]
    tol = 1.5 * p + 3.0 * s.depth_noise
    nose_visible = bool(out.n_vertices and
                        np.linalg.norm(out.vertices - tip_scan, axis=1).min() <= tol)
    on_face = (out.vertex_data["part"][out.triangles] == PARTS["face"]).all(axis=1)
    seen_area = np.linalg.norm(_topology.triangle_normals(out.vertices,
                                                          out.triangles[on_face]), axis=1).sum()
    face_area = np.linalg.norm(_topology.triangle_normals(v_face, t_face), axis=1).sum()
    return RangeScanResult(out, pose, tip_scan, 0, 0, angles=angles, nose_visible=nose_visible,
                           face_visible=float(seen_area / face_area) if face_area > 0 else 0.0,
                           occluders=tuple(occluders), rays=int(n_rays))


def scan_with(mesh: Mesh, nose_tip: np.ndarray, rng: np.random.Generator, scanner=None,
              landmarks: dict[str, np.ndarray] | None = None) -> ScanResult:
    """Scan with either scanner: `range_scan` for `RangeScannerSettings`, else
    `facegeo.data.scanner.apply_scanner` (``None`` or `ScannerSettings`; `landmarks` unused)."""
    if isinstance(scanner, RangeScannerSettings):
        return range_scan(mesh, nose_tip, rng, scanner, landmarks)
    from facegeo.data.scanner import ScannerSettings, apply_scanner

    if scanner is not None and not isinstance(scanner, ScannerSettings):
        raise ConfigError(f"scanner: expected ScannerSettings or RangeScannerSettings, got "
                          f"{type(scanner).__name__}")
    return apply_scanner(mesh, nose_tip, rng, scanner)


def scanner_from_config(section, where: str = "dataset.scanner"):
    """The scanner of a workflow config's ``scanner`` section: None (the mesh scanner's
    defaults) when it is absent or of kind ``mesh``, else `RangeScannerSettings` from the
    other keys.

    Raises
    ------
    ConfigError
        An unknown kind, or keys the range scanner refuses (named with `where`).
    """
    if not section:
        return None
    values = dict(section)
    kind = values.pop("kind", "mesh")
    if kind == "mesh":
        if values:
            raise ConfigError(f"{where}: kind mesh takes no other keys, got "
                              f"{', '.join(sorted(values))}")
        return None
    if kind != "range":
        raise ConfigError(f"{where}.kind: must be mesh or range, got {kind!r}")
    return RangeScannerSettings.from_mapping(values, where)


__all__ = ["LANDMARK_OFFSETS", "PARTS", "RangeScanResult", "RangeScannerSettings",
           "VIEW_COLUMNS", "neck_mesh", "range_scan", "scan_with", "scanner_from_config"]
