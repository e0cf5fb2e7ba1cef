"""Synthetic parametric faces.

A face is a smooth surface over a parameter rectangle ``(u, y)``: ``u`` is the angle
around a vertical axis through the head (radians, ``|u| <= U_MAX``), ``y`` the height
(mm, ``Y_MIN <= y <= Y_MAX``, the nominal nose tip at ``y = 0``). The generator frame is
like ICT-FaceKit's: origin inside the head, +z out of the face, +y up, x across; the face
is mirror-symmetric about ``x = 0`` and the nose tip is its most protruding point
(largest z), on the symmetry plane.

Surface. A base elliptic cylinder of half-width ``A(y)`` and depth ``B(y)``,
``E(u, y) = (A sin u, y, B cos u)``, displaced along its horizontal outward normal ``n``
by a height field ``h`` made of smooth bumps and grooves placed from the identity
parameters (lateral positions in mm along ``xi = A0 u``): a forehead that slopes back,
brow ridge, eye sockets (concavities, with a closed-eyelid bulge), nose (dorsum from the
bridge to a rounded tip, columella, alae), cheeks and cheekbones, a protruding mouth
area with upper and lower lips and a mouth crease, nasolabial folds, the groove below
the lower lip, chin, a jaw that narrows and an undercut below the chin, temples. An
expression adds a displacement field ``D = d_t t + d_y e_y + d_n n`` (``t``: unit
tangent across the face, ``e_y``: up, ``n``: outward normal). ``G(x0, y0, sx, sy)`` below
is a Gaussian window in ``(xi, y)``; ``k = +-1`` is the side; ``w`` mouth half-width,
``y_m`` mouth line, ``e`` eye half-spacing, ``y_e`` eye line, ``y_b`` brow line,
``y_c`` cheek centre; amplitudes in mm at intensity 1 (scans draw the intensity from
`INTENSITY_RANGE`):

================  ==============================================================
neutral           no displacement
smile             mouth corners ``G(kw, y_m, 9, 8)``: up 6, outward 4.5, back 1;
                  upper lip up 1.5; cheeks ``G(k40, y_c, 13, 11)``: up 3, out 2.5;
                  nasolabial folds 1.5 deeper; lower eyelids up 1
frown             mouth corners down 4, back 1; chin boss ``G(0, y_m-12, 15, 8)``
                  (mentalis) up 2, out 1.5; inner brows ``G(k14, y_b, 12, 8)`` down 2.5
                  and in 2; glabella ``G(0, y_b-5, 8, 6)`` out 1
angry             brows ``G(k20, y_b, 18, 9)`` down 4, inner brows in 3; glabella out
                  2 with two vertical furrows 1 deep; lips pressed: each lip 1.5 back
                  and 1.5 towards the mouth line; alae up 1.5 and out 1.5 (sneer);
                  lower eyelids up 1.5
squint            lower eyelids/upper cheeks ``G(ke, y_e-8, 11, 5)`` up 3, out 1.5;
                  upper eyelids ``G(ke, y_e+6, 11, 4)`` down 2; crow's-feet bulge
                  ``G(k(e+14), y_e, 6, 6)`` out 1; cheeks up 1.5; brows down 1
scared            brows ``G(0.8ke, y_b, 22, 9)`` up 5, inner brows up 2 more;
                  forehead ``G(0, y_b+20, 45, 20)`` up 2; upper eyelids up 2.5, lower
                  eyelids down 1; jaw (mouth line to below the chin, ``|xi| < ~40``)
                  drops 5 and moves back 1.5;
                  mouth corners out 3 and down 1; mouth crease 3 deeper (open mouth)
================  ==============================================================

Identity parameters (`IDENTITY_PARAMETERS`) are drawn per subject as ``mean + sd * z``,
``z ~ N(0, 1)`` clipped to ``[-2.5, 2.5]``. They move the nose, brows, eye sockets,
forehead, cheeks and the head's width and depth by several millimetres, and the mouth
only a little, so that identity differences are larger than expression differences on
average but a smile moves the mouth region more than two people differ there.

Sampling. Points of a jittered grid over the parameter rectangle, warped to be denser in
the middle of the face and with random smooth density variation, the exact nose tip
inserted, triangulated by Delaunay in the ``(A_REF u, y)`` plane (`sample_parameters`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay

from facegeo.core.errors import ConfigError
from facegeo.mesh.base import Mesh
from facegeo.data.range_scanner import RangeScannerSettings, scan_with
from facegeo.data.scanner import GeneratedScan, ScannerSettings, write_scans

#: The expressions this generator knows, in a fixed order (their index seeds the scans).
EXPRESSIONS = ("neutral", "smile", "frown", "angry", "squint", "scared")

#: Range of the expression intensity drawn per scan (1 = the amplitudes documented above).
INTENSITY_RANGE = (0.8, 1.0)

#: Parameter rectangle: ``|u| <= U_MAX`` (radians), ``Y_MIN <= y <= Y_MAX`` (mm).
U_MAX = math.radians(100.0)
Y_MIN, Y_MAX = -105.0, 130.0
#: Scale (mm per radian) of the ``u`` axis in the triangulation plane.
A_REF = 72.0

#: name -> (mean, standard deviation, meaning). Lengths in mm, angles in degrees.
IDENTITY_PARAMETERS: dict[str, tuple[float, float, str]] = {
    "face_width": (142.0, 9.0, "twice the half-width A0 of the head ellipse, mm"),
    "face_depth": (88.0, 4.0, "depth B0 from the head axis to the face front, mm"),
    "face_height": (1.0, 0.06, "vertical scale of the mouth and chin positions"),
    "forehead_slope": (12.0, 7.0, "backward slope of the forehead, degrees"),
    "brow_ridge": (4.0, 2.0, "height of the brow ridge, mm"),
    "eye_depth": (12.0, 2.5, "depth of the eye sockets, mm"),
    "eye_spacing": (32.0, 2.0, "half the distance between the eye centres, mm"),
    "nose_length": (48.0, 5.0, "height of the nasion above the nose tip, mm"),
    "nose_width": (17.0, 1.5, "half-width across the alae, mm"),
    "nose_projection": (24.0, 4.0, "height of the nose tip above the face, mm"),
    "nose_bridge": (7.0, 2.5, "height of the bridge at the nasion, mm"),
    "cheek_fullness": (5.0, 2.5, "height of the cheeks, mm"),
    "lip_thickness": (5.0, 0.8, "height of the lips, mm"),
    "mouth_width": (25.0, 1.5, "half-width of the mouth, mm"),
    "mouth_height": (30.0, 2.0, "depth of the mouth line below the nose tip, mm"),
    "chin_size": (1.0, 0.12, "scale of the chin"),
    "chin_projection": (8.0, 3.0, "height of the chin, mm"),
    "jaw_taper": (0.22, 0.07, "relative narrowing of the jaw"),
}


@dataclass(frozen=True)
class Identity:
    """Identity parameters of one synthetic subject (see `IDENTITY_PARAMETERS`)."""

    face_width: float = 142.0
    face_depth: float = 88.0
    face_height: float = 1.0
    forehead_slope: float = 12.0
    brow_ridge: float = 4.0
    eye_depth: float = 12.0
    eye_spacing: float = 32.0
    nose_length: float = 48.0
    nose_width: float = 17.0
    nose_projection: float = 24.0
    nose_bridge: float = 7.0
    cheek_fullness: float = 5.0
    lip_thickness: float = 5.0
    mouth_width: float = 25.0
    mouth_height: float = 30.0
    chin_size: float = 1.0
    chin_projection: float = 8.0
    jaw_taper: float = 0.22

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


assert [f.name for f in fields(Identity)] == list(IDENTITY_PARAMETERS)


def sample_identity(rng: np.random.Generator) -> Identity:
    """Draw identity parameters: ``mean + sd * clip(N(0, 1), -2.5, 2.5)`` each."""
    z = np.clip(rng.standard_normal(len(IDENTITY_PARAMETERS)), -2.5, 2.5)
    values = {name: float(mean + sd * zi)
              for (name, (mean, sd, _)), zi in zip(IDENTITY_PARAMETERS.items(), z)}
    return Identity(**values)


def check_expressions(expressions) -> tuple[str, ...]:
    """Validate expression names; raise `ConfigError` naming the known ones."""
    out = tuple(expressions)
    for e in out:
        if e not in EXPRESSIONS:
            raise ConfigError(f"unknown expression {e!r}; known: {', '.join(EXPRESSIONS)}")
    if len(set(out)) != len(out):
        raise ConfigError(f"expressions repeat: {', '.join(out)}")
    if not out:
        raise ConfigError("no expressions given")
    return out


# --------------------------------------------------------------------------- surface

def _g(xi, y, x0, y0, sx, sy):
    return np.exp(-0.5 * (((xi - x0) / sx) ** 2 + ((y - y0) / sy) ** 2))


def _sig(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _softplus(x, k):
    return k * np.logaddexp(0.0, x / k)


def _landmarks(p: Identity) -> dict[str, float]:
    """Positions (xi or y, mm) of the features of identity `p`."""
    y_nasion = p.nose_length
    y_eye = y_nasion - 6.0
    y_mouth = -p.mouth_height * p.face_height
    return {
        "y_nasion": y_nasion, "y_eye": y_eye, "y_brow": y_eye + 16.0,
        "y_sub": -14.0 * p.face_height, "y_mouth": y_mouth,
        "y_chin": y_mouth - 28.0 * p.face_height * p.chin_size,
        "y_menton": y_mouth - 28.0 * p.face_height * p.chin_size - 15.0 * p.chin_size,
        "y_cheek": y_eye - 36.0, "eye": p.eye_spacing, "mouth": p.mouth_width,
    }


def _segment_distance(xi, y, a, b):
    """Distance in the (xi, y) plane from points to the segment a-b."""
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    t = np.clip(((xi - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
    return np.hypot(xi - ax - t * dx, y - ay - t * dy)


def _height(p: Identity, xi, y):
    """Feature height field h (mm) along the outward normal of the base cylinder."""
    L = _landmarks(p)
    ym, yb, ye = L["y_mouth"], L["y_brow"], L["y_eye"]
    w, e = L["mouth"], L["eye"]
    h = np.zeros_like(y)
    # Mouth area protrudes (the dental arch).
    h += 9.0 * _g(xi, y, 0.0, ym + 2.0, 28.0, 22.0)
    # Nose: dorsum from the bridge to the tip, then the columella down to the lip.
    ln = p.nose_length
    ramp = (_softplus(ln - y, 3.0) - _softplus(-y, 3.0)) / ln          # 1 below tip, 0 above nasion
    top = _sig((ln + 10.0 - y) / 4.0)                                   # fades into the glabella
    low = _sig((y - 0.5 * L["y_sub"]) / 3.0)                            # drops below the tip
    profile = (p.nose_bridge * top + (p.nose_projection - 3.0 - p.nose_bridge) * ramp) * low
    width = 6.5 + 3.5 * ramp
    h += profile * np.exp(-0.5 * (xi / width) ** 2)
    h += 3.0 * _g(xi, y, 0.0, -1.0, 6.0, 5.0)                            # rounded tip
    for k in (-1.0, 1.0):
        h += 7.0 * _g(xi, y, k * (p.nose_width - 5.0), L["y_sub"] + 5.0, 5.0, 4.5)   # alae
        # Eye sockets: concavity with the bulge of the closed eyelid inside.
        h += -p.eye_depth * _g(xi, y, k * e, ye, 13.0, 9.0)
        h += 0.3 * p.eye_depth * _g(xi, y, k * e, ye, 6.5, 4.5)
        # Cheeks and cheekbones.
        h += p.cheek_fullness * _g(xi, y, k * 42.0, L["y_cheek"], 16.0, 14.0)
        h += 0.6 * p.cheek_fullness * _g(xi, y, k * 52.0, ye - 15.0, 12.0, 9.0)
        # Temples.
        h += -3.0 * _g(xi, y, k * 62.0, yb + 5.0, 12.0, 15.0)
        # Nasolabial folds.
        d = _segment_distance(xi, y, (k * (p.nose_width + 2.0), L["y_sub"] + 4.0),
                              (k * (w + 6.0), ym - 4.0))
        h += -1.0 * np.exp(-0.5 * (d / 2.5) ** 2)
    # Brow ridge.
    h += p.brow_ridge * np.exp(-0.5 * ((y - yb) / 7.0) ** 2 - (xi / 45.0) ** 4)
    # Lips and the mouth crease.
    h += p.lip_thickness * np.exp(-0.5 * (xi / (0.8 * w)) ** 4 - 0.5 * ((y - ym - 4.5) / 4.0) ** 2)
    h += 1.1 * p.lip_thickness * np.exp(-0.5 * (xi / (0.75 * w)) ** 4
                                        - 0.5 * ((y - ym + 5.0) / 4.5) ** 2)
    h += -2.5 * np.exp(-0.5 * (xi / w) ** 6 - 0.5 * ((y - ym) / 1.8) ** 2)
    # Groove below the lower lip, chin.
    h += -2.0 * _g(xi, y, 0.0, ym - 13.0, 14.0, 3.5)
    h += p.chin_projection * _g(xi, y, 0.0, L["y_chin"], 14.0 * p.chin_size, 9.0 * p.chin_size)
    return h


def _base(p: Identity, u, y):
    """Base elliptic cylinder: points, unit outward normals and unit tangents (n, 3)."""
    L = _landmarks(p)
    a0, b0 = 0.5 * p.face_width, p.face_depth
    a = a0 * (1.0 - p.jaw_taper * _sig((L["y_mouth"] - y) / 14.0)) \
        * (1.0 - 0.08 * _sig((y - 80.0) / 20.0))
    yb = L["y_brow"]
    slope = math.tan(math.radians(p.forehead_slope))
    above = _softplus(y - yb, 10.0)
    b = b0 - slope * above - 0.0015 * above ** 2 - 1.3 * _softplus(L["y_menton"] - y, 6.0)
    su, cu = np.sin(u), np.cos(u)
    points = np.stack([a * su, y, b * cu], axis=1)
    normal = np.stack([b * su, np.zeros_like(u), a * cu], axis=1)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    tangent = np.stack([a * cu, np.zeros_like(u), -b * su], axis=1)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    return points, normal, tangent


def expression_components(p: Identity, expression: str, xi, y, intensity: float = 1.0):
    """The expression's displacement in the local frame: (d_t, d_y, d_n), each (n,), mm.

    ``d_t`` is along the tangent ``t`` (towards +x at the front), ``d_y`` up, ``d_n``
    along the outward normal. See the module docstring for the definitions.
    """
    check_expressions([expression])
    L = _landmarks(p)
    ym, yb, ye, yc = L["y_mouth"], L["y_brow"], L["y_eye"], L["y_cheek"]
    w, e = L["mouth"], L["eye"]
    dt, dy, dn = np.zeros_like(y), np.zeros_like(y), np.zeros_like(y)

    def fold(k):
        d = _segment_distance(xi, y, (k * (p.nose_width + 2.0), L["y_sub"] + 4.0),
                              (k * (w + 6.0), ym - 4.0))
        return np.exp(-0.5 * (d / 2.5) ** 2)

    upper_lip = np.exp(-0.5 * (xi / (0.8 * w)) ** 4 - 0.5 * ((y - ym - 4.5) / 4.0) ** 2)
    lower_lip = np.exp(-0.5 * (xi / (0.75 * w)) ** 4 - 0.5 * ((y - ym + 5.0) / 4.5) ** 2)
    if expression == "smile":
        dy += 1.5 * _g(xi, y, 0.0, ym + 4.0, 1.2 * w, 5.0)
        for k in (-1.0, 1.0):
            c = _g(xi, y, k * w, ym, 9.0, 8.0)
            dt += k * 4.5 * c
            dy += 6.0 * c
            dn += -1.0 * c
            ch = _g(xi, y, k * 40.0, yc, 13.0, 11.0)
            dy += 3.0 * ch
            dn += 2.5 * ch
            dn += -1.5 * fold(k)
            dy += 1.0 * _g(xi, y, k * e, ye - 9.0, 10.0, 4.0)
    elif expression == "frown":
        chin = _g(xi, y, 0.0, ym - 12.0, 15.0, 8.0)
        dy += 2.0 * chin
        dn += 1.5 * chin
        dn += 1.0 * _g(xi, y, 0.0, yb - 5.0, 8.0, 6.0)
        for k in (-1.0, 1.0):
            c = _g(xi, y, k * w, ym, 9.0, 8.0)
            dy += -4.0 * c
            dn += -1.0 * c
            br = _g(xi, y, k * 14.0, yb, 12.0, 8.0)
            dy += -2.5 * br
            dt += -k * 2.0 * br
    elif expression == "angry":
        dn += 2.0 * _g(xi, y, 0.0, yb - 6.0, 8.0, 6.0)
        dn += -1.5 * (upper_lip + lower_lip)
        dy += -1.5 * upper_lip + 1.5 * lower_lip
        for k in (-1.0, 1.0):
            dy += -4.0 * _g(xi, y, k * 20.0, yb, 18.0, 9.0)
            dt += -k * 3.0 * _g(xi, y, k * 12.0, yb, 10.0, 8.0)
            dn += -1.0 * _g(xi, y, k * 6.0, yb - 6.0, 2.5, 6.0)
            al = _g(xi, y, k * (p.nose_width - 5.0), L["y_sub"] + 5.0, 6.0, 6.0)
            dy += 1.5 * al
            dt += k * 1.5 * al
            dy += 1.5 * _g(xi, y, k * e, ye - 8.0, 11.0, 5.0)
    elif expression == "squint":
        for k in (-1.0, 1.0):
            lo = _g(xi, y, k * e, ye - 8.0, 11.0, 5.0)
            dy += 3.0 * lo
            dn += 1.5 * lo
            dy += -2.0 * _g(xi, y, k * e, ye + 6.0, 11.0, 4.0)
            dn += 1.0 * _g(xi, y, k * (e + 14.0), ye, 6.0, 6.0)
            dy += 1.5 * _g(xi, y, k * 40.0, yc, 13.0, 11.0)
            dy += -1.0 * _g(xi, y, k * e, yb, 15.0, 8.0)
    elif expression == "scared":
        dy += 2.0 * _g(xi, y, 0.0, yb + 20.0, 45.0, 20.0)
        jaw = _sig((ym - y) / 2.5) * _sig((y - L["y_menton"] + 10.0) / 6.0) \
            * np.exp(-0.5 * (xi / 38.0) ** 4)
        dy += -5.0 * jaw
        dn += -1.5 * jaw
        dn += -3.0 * np.exp(-0.5 * (xi / w) ** 6 - 0.5 * ((y - ym) / 2.5) ** 2)
        for k in (-1.0, 1.0):
            dy += 5.0 * _g(xi, y, 0.8 * k * e, yb, 22.0, 9.0)
            dy += 2.0 * _g(xi, y, k * 10.0, yb, 10.0, 8.0)
            dy += 2.5 * _g(xi, y, k * e, ye + 6.0, 11.0, 4.0)
            dy += -1.0 * _g(xi, y, k * e, ye - 7.0, 11.0, 4.0)
            c = _g(xi, y, k * w, ym, 9.0, 8.0)
            dt += k * 3.0 * c
            dy += -1.0 * c
    s = float(intensity)
    return s * dt, s * dy, s * dn


def face_points(identity: Identity, uy: np.ndarray, expression: str = "neutral",
                intensity: float = 1.0) -> np.ndarray:
    """Points of the face surface at parameters `uy`.

    Parameters
    ----------
    identity : Identity
    uy : (n, 2) float
        Parameters ``(u, y)``: angle (radians) and height (mm).
    expression : str
        One of `EXPRESSIONS`.
    intensity : float
        Scale of the expression's displacement field.

    Returns
    -------
    (n, 3) float64, mm
        Points in the generator frame.
    """
    uy = np.asarray(uy, dtype=np.float64)
    u, y = uy[:, 0], uy[:, 1]
    xi = 0.5 * identity.face_width * u
    base, normal, tangent = _base(identity, u, y)
    points = base + _height(identity, xi, y)[:, None] * normal
    if expression != "neutral":
        dt, dy, dn = expression_components(identity, expression, xi, y, intensity)
        points += dt[:, None] * tangent + dn[:, None] * normal
        points[:, 1] += dy
    return points


def nose_tip_height(identity: Identity, expression: str = "neutral",
                    intensity: float = 1.0) -> float:
    """Parameter ``y`` (mm) of the nose tip: the point of largest z on ``u = 0``."""
    y = np.linspace(-25.0, 25.0, 1001)
    uy = np.stack([np.zeros_like(y), y], axis=1)
    z = face_points(identity, uy, expression, intensity)[:, 2]
    i = int(np.argmax(z))
    lo, hi = y[max(i - 1, 0)], y[min(i + 1, len(y) - 1)]
    for _ in range(40):                                  # golden-section refinement
        m1, m2 = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        z1, z2 = face_points(identity, np.array([[0.0, m1], [0.0, m2]]), expression, intensity)[:, 2]
        if z1 > z2:
            hi = m2
        else:
            lo = m1
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------- sampling

def sample_parameters(n_vertices: int, rng: np.random.Generator, *, jitter: float = 0.35,
                      density_variation: float = 0.25, centre_density: float = 0.25,
                      nose_tip_y: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Irregular sample of the parameter rectangle and its triangulation.

    A ``na x nb`` grid (``na * nb ~ n_vertices``) over ``[-1, 1]^2``, each interior node
    jittered by up to ``jitter`` grid steps (boundary nodes only along the boundary),
    warped by ``x -> (1 - c) x + c x^3`` per axis (``c = centre_density``: denser in the
    middle of the face) and by a random smooth warp of relative strength
    ``density_variation``, mapped to ``u in [-U_MAX, U_MAX]``, ``y in [Y_MIN, Y_MAX]``.
    The node nearest ``(0, nose_tip_y)`` is moved onto it. Triangulated by Delaunay in
    the ``(A_REF u, y)`` plane, triangles oriented so that the surface normal points out
    of the face.

    Returns
    -------
    uy : (n, 2) float64
        Parameters ``(u, y)``, radians and mm.
    triangles : (m, 3) int32
    """
    if n_vertices < 100:
        raise ConfigError(f"n_vertices must be at least 100, got {n_vertices}")
    if not 0 <= jitter < 0.5:
        raise ConfigError(f"jitter must lie in [0, 0.5), got {jitter}")
    if not 0 <= density_variation < 0.5:
        raise ConfigError(f"density_variation must lie in [0, 0.5), got {density_variation}")
    if not 0 <= centre_density < 0.5:
        raise ConfigError(f"centre_density must lie in [0, 0.5), got {centre_density}")
    width, height = 2 * U_MAX * A_REF, Y_MAX - Y_MIN
    na = max(int(round(math.sqrt(n_vertices * width / height))), 4)
    nb = max(int(round(n_vertices / na)), 4)
    a, b = np.meshgrid(np.linspace(-1, 1, na), np.linspace(-1, 1, nb), indexing="ij")
    a, b = a.ravel(), b.ravel()
    ja = rng.uniform(-jitter, jitter, a.shape) * (2.0 / (na - 1))
    jb = rng.uniform(-jitter, jitter, b.shape) * (2.0 / (nb - 1))
    a = a + np.where(np.abs(a) < 1, ja, 0.0)
    b = b + np.where(np.abs(b) < 1, jb, 0.0)
    # Random smooth warp that keeps the rectangle's sides in place.
    modes = rng.integers(1, 4, size=(2, 2))
    phases = rng.uniform(0, 2 * np.pi, size=(2, 2))
    signs = rng.choice([-1.0, 1.0], size=(2, 2))
    eps = 0.5 * density_variation
    da = np.zeros_like(a)
    db = np.zeros_like(b)
    for j in range(2):
        m, mb = modes[0, j], modes[1, j]
        da += signs[0, j] * eps / (np.pi * m / 2) * np.sin(np.pi * m * (a + 1) / 2) \
            * np.cos(np.pi * b / 2 + phases[0, j]) / 2
        db += signs[1, j] * eps / (np.pi * mb / 2) * np.sin(np.pi * mb * (b + 1) / 2) \
            * np.cos(np.pi * a / 2 + phases[1, j]) / 2
    a, b = a + da, b + db
    c = centre_density
    u = U_MAX * ((1 - c) * a + c * a ** 3)
    y = 0.5 * (Y_MIN + Y_MAX) + 0.5 * (Y_MAX - Y_MIN) * ((1 - c) * b + c * b ** 3)
    plane = np.stack([A_REF * u, y], axis=1)
    if nose_tip_y is not None:
        target = np.array([0.0, float(nose_tip_y)])
        i = int(np.argmin(np.linalg.norm(plane - target, axis=1)))
        plane[i] = target
        u[i], y[i] = 0.0, float(nose_tip_y)
    tri = Delaunay(plane).simplices.astype(np.int64)
    p = plane[tri]
    area = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
            - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    tri = tri[np.abs(area) > 1e-9]
    area = area[np.abs(area) > 1e-9]
    tri[area < 0] = tri[area < 0][:, [0, 2, 1]]
    # Sort triangles so the output does not depend on Qhull's internal order.
    tri = tri[np.lexsort((tri[:, 2], tri[:, 1], tri[:, 0]))]
    return np.stack([u, y], axis=1), tri.astype(np.int32)


def synth_face(identity: Identity, expression: str = "neutral", *, intensity: float = 1.0,
               n_vertices: int = 20000, rng: np.random.Generator | None = None,
               name: str = "<synth>") -> tuple[Mesh, np.ndarray, np.ndarray]:
    """A clean synthetic face in its generator frame.

    Parameters
    ----------
    identity : Identity
    expression : str
        One of `EXPRESSIONS`.
    intensity : float
        Scale of the expression.
    n_vertices : int
        Approximate number of vertices.
    rng : numpy.random.Generator, optional
        Drives the irregular sampling (default: seed 0).
    name : str
        Name of the mesh.

    Returns
    -------
    mesh : Mesh
        The face, mm; one vertex is exactly the nose tip.
    nose_tip : (3,) float64, mm
        The nose tip (largest z, on the symmetry plane).
    uy : (n, 2) float64
        The parameters of the vertices.
    """
    check_expressions([expression])
    rng = np.random.default_rng(0) if rng is None else rng
    ty = nose_tip_height(identity, expression, intensity)
    uy, tri = sample_parameters(n_vertices, rng, nose_tip_y=ty)
    points = face_points(identity, uy, expression, intensity)
    tip = face_points(identity, np.array([[0.0, ty]]), expression, intensity)[0]
    return Mesh(points, tri, name=name), tip, uy


# --------------------------------------------------------------------------- data sets

#: Tag mixed into the seeds, so that synth and morph streams differ for the same seed.
_SEED_TAG = 0x5E17


def scan_rng(seed: int, subject: int, expression: str | None, tag: int = _SEED_TAG,
             known: tuple[str, ...] = EXPRESSIONS) -> np.random.Generator:
    """The generator for one subject's identity (`expression` None) or one scan.

    Seeded by ``SeedSequence([tag, seed, subject, k])`` with ``k = 0`` for the identity
    and ``1 + known.index(expression)`` for a scan, so that adding subjects or
    expressions leaves the earlier scans unchanged.
    """
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    k = 0 if expression is None else 1 + known.index(expression)
    return np.random.default_rng(np.random.SeedSequence([tag, int(seed), int(subject), k]))


def subject_ids(n_subjects: int) -> list[str]:
    """``s01, s02, ...`` (wider when there are 100 or more subjects)."""
    if int(n_subjects) != n_subjects or n_subjects < 1:
        raise ConfigError(f"number of subjects must be a positive integer, got {n_subjects!r}")
    width = max(2, len(str(int(n_subjects))))
    return [f"s{i:0{width}d}" for i in range(1, int(n_subjects) + 1)]


def face_landmarks(identity: Identity, expression: str = "neutral",
                   intensity: float = 1.0) -> dict[str, np.ndarray]:
    """The range scanner's landmarks (`facegeo.data.range_scanner.LANDMARK_OFFSETS`) on the
    face surface: the eye centres (``xi = -/+ eye_spacing`` at the eye height), the mouth,
    the chin (menton) and a forehead point 25 mm above the brows, all on ``u``-lines of the
    parametrisation.

    Returns
    -------
    dict of str to (3,) float64, mm
        Generator frame.
    """
    L = _landmarks(identity)
    half = 0.5 * identity.face_width
    uy = np.array([[-L["eye"] / half, L["y_eye"]], [L["eye"] / half, L["y_eye"]],
                   [0.0, L["y_mouth"]], [0.0, max(L["y_menton"], Y_MIN)],
                   [0.0, min(L["y_brow"] + 25.0, Y_MAX)]])
    pts = face_points(identity, uy, expression, intensity)
    return dict(zip(("eye_right", "eye_left", "mouth", "chin", "forehead"), pts))


def synth_scan(seed: int, subject: int, expression: str, *, n_vertices: int = 20000,
               scanner: ScannerSettings | RangeScannerSettings | None = None,
               intensity_range: tuple[float, float] = INTENSITY_RANGE,
               name: str = "<synth>"):
    """One simulated scan of synthetic subject number `subject` (1-based), with the mesh
    scanner (`scanner` a `ScannerSettings` or None) or the range scanner
    (`RangeScannerSettings`; landmarks from `face_landmarks`).

    Returns
    -------
    scan : facegeo.data.scanner.ScanResult
    identity : Identity
    """
    check_expressions([expression])
    identity = sample_identity(scan_rng(seed, subject, None))
    rng = scan_rng(seed, subject, expression)
    intensity = 0.0 if expression == "neutral" else float(rng.uniform(*intensity_range))
    mesh, tip, _ = synth_face(identity, expression, intensity=intensity,
                              n_vertices=n_vertices, rng=rng, name=name)
    landmarks = (face_landmarks(identity, expression, intensity)
                 if isinstance(scanner, RangeScannerSettings) else None)
    return scan_with(mesh, tip, rng, scanner, landmarks), identity


def generate_synth(out: str | Path, n_subjects: int, expressions=EXPRESSIONS, seed: int = 0,
                   *, n_vertices: int = 20000,
                   scanner: ScannerSettings | RangeScannerSettings | None = None,
                   intensity_range: tuple[float, float] = INTENSITY_RANGE,
                   show_progress: bool | None = None) -> list[dict[str, str]]:
    """Write a synthetic data set: ``out/scans/<scan_id>.ply``, ``out/manifest.csv``,
    ``out/truth.csv`` (see `facegeo.data.scanner.write_scans`).

    Parameters
    ----------
    out : path
        Output folder (created).
    n_subjects : int
    expressions : sequence of str
        Names from `EXPRESSIONS`.
    seed : int
        The same seed gives byte-identical files.
    n_vertices : int
        Approximate vertex count of each clean face.
    scanner : ScannerSettings or RangeScannerSettings, optional
        Scanner effects (default ``ScannerSettings()``; ``ScannerSettings.none()`` for
        clean frontal faces); `RangeScannerSettings` for the range scanner (which adds
        ``out/views.csv``).
    intensity_range : (float, float)
        Range of the expression intensities.
    show_progress : bool, optional
        Force the progress bar on or off.

    Returns
    -------
    list of dict
        The manifest rows.
    """
    expressions = check_expressions(expressions)
    subjects = subject_ids(n_subjects)
    scan_rng(seed, 1, None)  # validates the seed before anything is written
    if n_vertices < 100:
        raise ConfigError(f"n_vertices must be at least 100, got {n_vertices}")

    def scans():
        for i, sid in enumerate(subjects, start=1):
            for e in expressions:
                scan_id = f"{sid}_{e}"
                scan, _ = synth_scan(seed, i, e, n_vertices=n_vertices, scanner=scanner,
                                     intensity_range=intensity_range, name=scan_id)
                yield GeneratedScan(scan_id, sid, e, scan)

    return write_scans(out, scans(), total=len(subjects) * len(expressions),
                       desc="synth", show_progress=show_progress)


__all__ = ["EXPRESSIONS", "IDENTITY_PARAMETERS", "INTENSITY_RANGE", "Identity", "U_MAX",
           "Y_MAX", "Y_MIN", "A_REF", "check_expressions", "expression_components",
           "face_landmarks", "face_points", "generate_synth", "nose_tip_height", "sample_identity",
           "sample_parameters", "scan_rng", "subject_ids", "synth_face", "synth_scan"]
