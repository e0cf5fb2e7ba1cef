"""Test helpers shared by the test modules (one home): meshes (`grid_mesh`, `sphere_cap`,
the face-sized height field `face_like` and its rigid motions `moved`) and their analytic
distances (`sphere_distance`), curve stacks and faces (`face_curves`,
`synthetic_face`), scan tables (`scan_table`), scans back in the generator frame (`unposed`,
`symmetric_distance`), and files written independently of the readers under test
(`write_vtk`, range images: `hemisphere_grid`, `write_abs`, `write_bnt`)."""

from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import Delaunay, cKDTree

from facegeo.geometry import curve_space as cs
from facegeo.geometry import face_space as fs
from facegeo.mesh.base import Mesh

#: The repository root (the Snakefile's folder).
ROOT = Path(__file__).resolve().parents[1]

#: Marks the tests that run the workflow for real (set FACEGEO_SLOW=1; CI does).
SLOW = pytest.mark.skipif(not os.environ.get("FACEGEO_SLOW"),
                          reason="slow: set FACEGEO_SLOW=1 (the smoke run is also .ci/smoke)")


def snakemake(workdir, *args, timeout=120) -> subprocess.CompletedProcess:
    """Run this checkout's Snakefile in `workdir` (made if absent) with `args`; output kept."""
    Path(workdir).mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(ROOT / "Snakefile"),
           "--directory", str(workdir), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=workdir,
                          check=False)

TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------- meshes


def grid_mesh(xs, ys, z=None, hole=None, jitter: float = 0.0, seed: int = 0
              ) -> tuple[np.ndarray, np.ndarray]:
    """A counter-clockwise (seen from +z) triangulated grid over coordinates `xs` x `ys`.

    Parameters
    ----------
    xs : (nx,) float, equally spaced when `jitter` is given
    ys : (ny,) float, likewise
    z : callable, optional
        ``z(x, y)`` of the vertex coordinates (n,) arrays (after the jitter); default 0.
    hole : (i0, i1, j0, j1), optional
        Leave out the cells ``i0 <= i < i1, j0 <= j < j1``.
    jitter : float
        Move every vertex off the border in x and y by up to this fraction of the spacing
        (uniform, seeded by `seed`): an irregular mesh of the same square.

    Returns
    -------
    V : (nx ny, 3) float
        Vertex ``i ny + j`` at ``(xs[i], ys[j], z)``.
    F : (2 (nx - 1)(ny - 1), 3) int64
        Cell ``(i, j)`` split along its diagonal from vertex ``(i, j)`` to ``(i + 1, j + 1)``
        into ``[a, b, c]`` and ``[a, c, d]`` (``b = (i + 1, j)``, ``d = (i, j + 1)``); all
        first halves, then all second halves, cells in row-major order.
    """
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    nx, ny = len(xs), len(ys)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    P = np.stack([X.ravel(), Y.ravel()], axis=1)
    if jitter:
        rng = np.random.default_rng(seed)
        inner = (P > P.min(axis=0)).all(axis=1) & (P < P.max(axis=0)).all(axis=1)
        P[inner] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2)) * [xs[1] - xs[0],
                                                                           ys[1] - ys[0]]
    x, y = P[:, 0], P[:, 1]
    V = np.stack([x, y, np.zeros(nx * ny) if z is None else z(x, y)], axis=1)
    idx = np.arange(nx * ny).reshape(nx, ny)
    cells = np.ones((nx - 1, ny - 1), dtype=bool)
    if hole is not None:
        i0, i1, j0, j1 = hole
        cells[i0:i1, j0:j1] = False
    a, b = idx[:-1, :-1][cells], idx[1:, :-1][cells]
    c, d = idx[1:, 1:][cells], idx[:-1, 1:][cells]
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)
    return V, F


def face_like(nose=25.0, cheek=8.0, nx=36, ny=44, seed=0, jitter=0.0):
    """A face-sized height field (mm): an off-centre nose ridge, brow, chin, asymmetric bump."""
    v, t = grid_mesh(np.linspace(-70, 70, nx), np.linspace(-90, 90, ny))
    rng = np.random.default_rng(seed)
    x = v[:, 0] + jitter * rng.uniform(-1, 1, len(v))
    y = v[:, 1] + jitter * rng.uniform(-1, 1, len(v))
    z = (nose * np.exp(-(x ** 2 / 150 + (y + 5) ** 2 / 900))
         + 10 * np.exp(-((y - 45) ** 2) / 200)                       # brow
         + cheek * np.exp(-((x - 35) ** 2 + (y + 20) ** 2) / 400)    # one cheek only
         - 0.004 * x ** 2 - 0.002 * (y + 10) ** 2)
    return Mesh(np.stack([x, y, z], axis=1), t, name="face_like")


def moved(mesh, seed, angle_deg=30.0, shift=40.0):
    """`mesh` moved by a random rigid motion (seeded): rotations up to `angle_deg` about
    each axis, a shift up to `shift` mm along each."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    rot = Rotation.from_euler("xyz", rng.uniform(-angle_deg, angle_deg, 3), degrees=True)
    m = np.eye(4)
    m[:3, :3] = rot.as_matrix()
    m[:3, 3] = rng.uniform(-shift, shift, 3)
    return mesh.transformed(m)


#: Radius of `sphere_cap`'s sphere, mm.
SPHERE_R = 100.0


def sphere_cap(n: int, seed: int = 0, cap_deg: float = 70.0, pole: bool = True) -> Mesh:
    """Random (irregular) triangulation of a sphere cap of radius `SPHERE_R`, pole at the
    origin, +z out; `cap_deg` degrees from the pole.

    Points are uniform in area (the first one on the pole with `pole`), triangulated by
    Delaunay in the azimuthal-equidistant plane.
    """
    rng = np.random.default_rng(seed)
    theta = np.arccos(rng.uniform(np.cos(np.radians(cap_deg)), 1.0, n))
    phi = rng.uniform(0.0, 2 * np.pi, n)
    if pole:
        theta[0] = 0.0
    R = SPHERE_R
    pts = np.c_[R * np.sin(theta) * np.cos(phi), R * np.sin(theta) * np.sin(phi),
                R * np.cos(theta) - R]
    tri = Delaunay(np.c_[theta * np.cos(phi), theta * np.sin(phi)]).simplices
    return Mesh(pts, tri, name="sphere-cap")


def sphere_distance(points: np.ndarray, source=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Great-circle distance (n,) on `sphere_cap`'s sphere (centre ``(0, 0, -SPHERE_R)``)
    from `source` (default the pole), mm."""
    c = np.array([0.0, 0.0, -SPHERE_R])
    a = np.asarray(points, dtype=float) - c
    b = np.asarray(source, dtype=float) - c
    angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), a @ b)
    return SPHERE_R * angle


# --------------------------------------------------------------------------- curves, faces


def face_curves(k=6, n=30, width=1.0, nose=12.0, top=60.0, falloff=400.0):
    """Level curves of a face-like bump: ellipses on z = nose exp(-r^2 / falloff) - 0.01 r^2.

    Returns
    -------
    points : (k, n, 3) float, mm
    levels : (k,) float, mm, from 6 to `top`
    """
    lam = np.linspace(6.0, top, k)
    s = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x = width * 0.8 * lam[:, None] * np.sin(s)
    y = lam[:, None] * np.cos(s)
    r2 = x ** 2 + y ** 2
    z = nose * np.exp(-r2 / falloff) - 0.01 * r2 - nose
    return np.stack([x, y, z], -1), lam


def synthetic_face(seed: int, k_levels: int = 5, n: int = 50, max_level: float = 40.0,
                   amplitude: float = 0.15, name: str | None = None) -> fs.Face:
    """A face-like stack of closed curves: level k is a perturbed ellipse of radius about
    lambda_k around the z axis, sinking back in z, with random low-order bumps; it starts on
    +y and runs counter-clockwise seen from +z."""
    rng = np.random.default_rng(seed)
    levels = max_level * np.arange(1, k_levels + 1) / k_levels
    m = 400
    s = TWO_PI * np.arange(m) / m
    coef = rng.normal(size=(3, 4, 2)) * amplitude
    pts = []
    for lam in levels:
        r = lam * (1.0 + sum(coef[0, j, 0] * np.cos((j + 2) * s) + coef[0, j, 1]
                             * np.sin((j + 1) * s) for j in range(4)) * 0.5)
        ecc = 1.2 + 0.2 * coef[1, 0, 0]
        x = -r * np.sin(s)
        y = ecc * r * np.cos(s)
        z = -0.35 * lam + lam * 0.1 * sum(coef[2, j, 0] * np.cos((j + 1) * s)
                                          + coef[2, j, 1] * np.sin((j + 1) * s)
                                          for j in range(4))
        loop = np.stack([x, y, z], axis=-1)
        # resample by arc length to n points from s = 0
        closed = np.concatenate([loop, loop[:1]])
        seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        t = cum[-1] * np.arange(n) / n
        pts.append(np.stack([np.interp(t, cum, closed[:, d]) for d in range(3)], axis=-1))
    pts = np.array(pts)
    edges = np.roll(pts, -1, axis=1) - pts
    length = np.linalg.norm(edges, axis=-1).sum(axis=1)
    vel = cs.project_to_curves(edges / np.linalg.norm(edges, axis=-1, keepdims=True))
    return fs.Face(levels=levels, start=pts[:, 0], velocity=vel, length=length, points=pts,
                   attrs={"scan_id": name or f"synthetic-{seed}"})


# --------------------------------------------------------------------------- scans


def scan_table(subjects, expressions, ids=None) -> pd.DataFrame:
    """A scan table (scan_id, subject, expression); ids default to ``<subject>_<expression>``."""
    ids = ids or [f"{s}_{e}" for s, e in zip(subjects, expressions)]
    return pd.DataFrame({"scan_id": ids, "subject": subjects, "expression": expressions})


def unposed(scan) -> np.ndarray:
    """The vertices (n, 3) of a generated scan moved back by its pose into the generator
    frame, mm."""
    inv = np.linalg.inv(scan.pose)
    return scan.mesh.vertices @ inv[:3, :3].T + inv[:3, 3]


def symmetric_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Symmetric mean closest-point distance between two point sets, mm."""
    return 0.5 * (cKDTree(q).query(p)[0].mean() + cKDTree(p).query(q)[0].mean())


# --------------------------------------------------------------------------- files


def write_vtk(path, vertices, polys, binary=False, layout="legacy", normals=None,
              scalars=None):
    """Legacy VTK polydata writer used only by the tests (independent of the reader)."""
    n = len(vertices)
    out = bytearray(b"# vtk DataFile Version 3.0\ntest mesh\n")
    out += b"BINARY\n" if binary else b"ASCII\n"
    out += b"DATASET POLYDATA\n"
    out += f"POINTS {n} double\n".encode()
    if binary:
        out += np.asarray(vertices, ">f8").tobytes() + b"\n"
    else:
        out += "".join(f"{float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in vertices).encode()
    conn = [i for p in polys for i in p]
    if layout == "legacy":
        size = len(polys) + len(conn)
        out += f"POLYGONS {len(polys)} {size}\n".encode()
        cells = [v for p in polys for v in (len(p), *p)]
        if binary:
            out += np.asarray(cells, ">i4").tobytes() + b"\n"
        else:
            out += "".join(" ".join(map(str, (len(p), *p))) + "\n" for p in polys).encode()
    else:  # VTK 5.1 offsets/connectivity
        offsets = np.concatenate([[0], np.cumsum([len(p) for p in polys])])
        out += f"POLYGONS {len(offsets)} {len(conn)}\n".encode()
        for key, arr in (("OFFSETS", offsets), ("CONNECTIVITY", conn)):
            out += f"{key} vtktypeint64\n".encode()
            if binary:
                out += np.asarray(arr, ">i8").tobytes() + b"\n"
            else:
                out += (" ".join(map(str, arr)) + "\n").encode()
    if normals is not None or scalars is not None:
        out += f"POINT_DATA {n}\n".encode()
        if normals is not None:
            out += b"NORMALS normals double\n"
            out += (np.asarray(normals, ">f8").tobytes() + b"\n" if binary else
                    "".join(f"{float(a)!r} {float(b)!r} {float(c)!r}\n"
                            for a, b, c in normals).encode())
        if scalars is not None:
            out += b"SCALARS quality float 1\nLOOKUP_TABLE default\n"
            out += (np.asarray(scalars, ">f4").tobytes() + b"\n" if binary else
                    "".join(f"{float(q)!r}\n" for q in np.float32(scalars)).encode())
    path.write_bytes(bytes(out))


#: `hemisphere_grid`: radius and centre height, mm.
HEMISPHERE_R = 40.0
HEMISPHERE_Z = -1000.0


def hemisphere_grid(rows=21, cols=25, spacing=2.5):
    """A range image of a hemisphere facing +z (the sensor), as FRGC lays it out: X grows
    with the column, Y falls with the row. Pixels outside the disc are invalid.

    Returns
    -------
    pts : (rows, cols, 3) float, mm (-999999 where invalid)
    valid : (rows, cols) bool
    """
    x = (np.arange(cols) - (cols - 1) / 2) * spacing
    y = -(np.arange(rows) - (rows - 1) / 2) * spacing
    X, Y = np.meshgrid(x, y)
    r2 = X ** 2 + Y ** 2
    valid = r2 < (0.95 * HEMISPHERE_R) ** 2
    Z = np.where(valid, HEMISPHERE_Z + np.sqrt(np.clip(HEMISPHERE_R ** 2 - r2, 0, None)),
                 -999999.0)
    pts = np.stack([np.where(valid, X, -999999.0), np.where(valid, Y, -999999.0), Z], axis=-1)
    return pts, valid


def write_abs(path, pts, valid, nan_at=None):
    """A FRGC ``.abs`` range image (text), optionally with one NaN z at `nan_at`."""
    rows, cols = valid.shape
    p = pts.copy()
    if nan_at is not None:
        p[nan_at][2] = np.nan
    lines = [f"{rows} rows", f"{cols} columns", "pixels (flag X Y Z):",
             " ".join(str(int(f)) for f in valid.ravel())]
    for k in range(3):
        lines.append(" ".join(f"{val:.6f}" for val in p[..., k].ravel()))
    path.write_text("\n".join(lines) + "\n")


def write_bnt(path, pts, valid, zmin=-1e6, imfile="scan.png", nan_at=None):
    """A Bosphorus ``.bnt`` range image (binary), optionally with one NaN z at `nan_at`."""
    rows, cols = valid.shape
    p = pts.copy()
    p[~valid] = zmin
    if nan_at is not None:
        p[nan_at][2] = np.nan
    u = np.broadcast_to(np.arange(cols) / (cols - 1), (rows, cols))
    vv = np.broadcast_to((np.arange(rows) / (rows - 1))[:, None], (rows, cols))
    arrays = [p[..., 0], p[..., 1], p[..., 2], u, vv]
    data = struct.pack("<HHdH", rows, cols, zmin, len(imfile)) + imfile.encode()
    data += struct.pack("<I", 5 * rows * cols)
    data += b"".join(np.ascontiguousarray(a, "<f8").tobytes() for a in arrays)
    path.write_bytes(data)


def disc(n: int, radius: float, seed: int = 0, height=None) -> Mesh:
    """Random points in a disc (centre included, rim sampled), Delaunay; z = height(r)."""
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    r[0] = 0.0
    rim = np.linspace(0, 2 * np.pi, int(2 * np.pi * radius / 1.5), endpoint=False)
    xy = np.vstack([np.c_[r * np.cos(a), r * np.sin(a)],
                    np.c_[radius * np.cos(rim), radius * np.sin(rim)]])
    z = np.zeros(len(xy)) if height is None else height(np.linalg.norm(xy, axis=1))
    return Mesh(np.c_[xy, z], Delaunay(xy).simplices, name="disc")
