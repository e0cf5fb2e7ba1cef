"""Nose-tip accuracy and repeatability, and canonical-frame axes, on ICT-FaceKit faces.

Scans: `--subjects` random identities (``neutral + sum_k w_k identity_modes[k]``,
``w ~ N(0, 1)``), each scanned `--scans` times with a random expression (none, a smile, a frown,
an open jaw, a pucker, brows up, at random weights), a random rotation (up to `--max-angle`
degrees about each axis), a random translation (up to 100 mm) and Gaussian noise
(`--noise` mm per coordinate); each scan is pre-processed (`facegeo.preprocess`, target edge
length `--edge` mm) and its nose tip detected (`facegeo.landmarks.find_nose_tip`) and mapped
back into the model frame.

Printed: the error to the model's nose-tip landmark (vertex `nose_tip_index`, which sits
about 3 mm above the most protruding point), the spread of one subject's tips about their
mean (same expression only: the `--scans` scans of a subject share one expression), the
frame axes of frontal neutral faces against the model axes, and timings (medians).

Usage: ``python bench/landmarks.py [--subjects 10 --scans 5 --edge 2.0 --noise 0.1]``
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from facegeo.landmarks import canonical_frame, find_nose_tip
from facegeo.mesh import Mesh
from facegeo.preprocess import PreprocessOptions, preprocess

DEFAULT_MODEL = (Path(__file__).resolve().parents[1].parent / "shared" / "data" / "ict-facekit"
                 / "ict_face_region.npz")

EXPRESSIONS = {
    "neutral": {},
    "smile": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0},
    "frown": {"mouthFrown_L": 1.0, "mouthFrown_R": 1.0},
    "jaw_open": {"jawOpen": 0.7},
    "pucker": {"mouthPucker": 1.0},
    "brows_up": {"browInnerUp_L": 1.0, "browInnerUp_R": 1.0, "browOuterUp_L": 0.5,
                 "browOuterUp_R": 0.5},
}


def rotation(angles_deg: np.ndarray) -> np.ndarray:
    """Rotation matrix ``Rz @ Ry @ Rx`` for angles about x, y, z, (3, 3)."""
    ax, ay, az = np.radians(angles_deg)
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def model_face(model, identity: np.ndarray, expression: dict[str, float]) -> np.ndarray:
    """Vertices of the model face for identity weights and expression weights, (n, 3) mm."""
    names = list(model["expression_names"])
    V = model["neutral"].astype(np.float64) + np.einsum(
        "k,kvi->vi", identity, model["identity_modes"].astype(np.float64))
    for key, w in expression.items():
        V = V + w * model["expression_modes"][names.index(key)].astype(np.float64)
    return V


def random_pose(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    """A random rigid 4 x 4 transform: rotation up to `max_angle` degrees per axis,
    translation up to 100 mm per axis."""
    T = np.eye(4)
    T[:3, :3] = rotation(rng.uniform(-max_angle, max_angle, 3))
    T[:3, 3] = rng.uniform(-100, 100, 3)
    return T


def run(model_path: Path, subjects: int, scans: int, edge: float, noise: float,
        max_angle: float, seed: int) -> dict:
    model = dict(np.load(model_path))
    tri = model["triangles"]
    tip_index = int(model["nose_tip_index"])
    rng = np.random.default_rng(seed)
    errors, spreads, t_pre, t_tip, t_frame, rows = [], [], [], [], [], []
    keys = list(EXPRESSIONS)
    for s in range(subjects):
        identity = rng.standard_normal(model["identity_modes"].shape[0])
        expr_name = keys[s % len(keys)]
        weights = {k: w * rng.uniform(0.5, 1.0) for k, w in EXPRESSIONS[expr_name].items()}
        Vm = model_face(model, identity, weights)
        landmark = Vm[tip_index]
        tips = []
        for k in range(scans):
            T = random_pose(rng, max_angle)
            V = Vm @ T[:3, :3].T + T[:3, 3] + rng.normal(0.0, noise, Vm.shape)
            scan = Mesh(V, tri, name=f"subject{s}-scan{k}")
            t0 = time.perf_counter()
            clean, _ = preprocess(scan, PreprocessOptions(target_edge_length=edge))
            t1 = time.perf_counter()
            point, _ = find_nose_tip(clean)
            t2 = time.perf_counter()
            t_pre.append(t1 - t0)
            t_tip.append(t2 - t1)
            back = (point - T[:3, 3]) @ T[:3, :3]        # into the model frame
            tips.append(back)
            errors.append(np.linalg.norm(back - landmark))
            rows.append((s, k, expr_name, errors[-1]))
        tips = np.asarray(tips)
        spreads.extend(np.linalg.norm(tips - tips.mean(axis=0), axis=1))
    # frame axes on frontal neutral faces (no pose, no noise)
    axis_err = []
    for s in range(min(subjects, 10)):
        identity = np.random.default_rng(seed + 1000 + s).standard_normal(
            model["identity_modes"].shape[0])
        scan = Mesh(model_face(model, identity, {}), tri, name=f"frontal{s}")
        clean, _ = preprocess(scan, PreprocessOptions(target_edge_length=edge))
        t0 = time.perf_counter()
        frame = canonical_frame(clean)
        t_frame.append(time.perf_counter() - t0)
        R = frame[:3, :3]
        axis_err.append([np.degrees(np.arccos(np.clip(R[i, i], -1, 1))) for i in range(3)])
    return {"errors": np.asarray(errors), "spreads": np.asarray(spreads),
            "axis_err": np.asarray(axis_err), "t_pre": np.asarray(t_pre),
            "t_tip": np.asarray(t_tip), "t_frame": np.asarray(t_frame), "rows": rows}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", type=Path, default=DEFAULT_MODEL)
    p.add_argument("--subjects", type=int, default=10)
    p.add_argument("--scans", type=int, default=5)
    p.add_argument("--edge", type=float, default=2.0, help="target edge length, mm")
    p.add_argument("--noise", type=float, default=0.1, help="noise sd per coordinate, mm")
    p.add_argument("--max-angle", type=float, default=30.0, help="degrees per axis")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    if not a.model.is_file():
        print(f"ICT-FaceKit extract not found at {a.model}", file=sys.stderr)
        return 1
    r = run(a.model, a.subjects, a.scans, a.edge, a.noise, a.max_angle, a.seed)
    e, sp, ax = r["errors"], r["spreads"], r["axis_err"]
    n = len(e)
    print(f"# nose tip on {n} ICT scans ({a.subjects} subjects x {a.scans}), random pose up to "
          f"{a.max_angle:g} deg/axis, noise {a.noise:g} mm, edge {a.edge:g} mm")
    print("| measure | value |")
    print("|---|---|")
    print(f"| error to landmark, median / 95th pct / max (mm) | {np.median(e):.2f} / "
          f"{np.percentile(e, 95):.2f} / {e.max():.2f} |")
    print(f"| scans within 5 mm of the landmark | {np.mean(e <= 5.0) * 100:.1f}% (need >= 95%) |")
    print(f"| spread about the subject's mean, median / max (mm) | {np.median(sp):.2f} / "
          f"{sp.max():.2f} |")
    print(f"| scans within 2 mm of their subject's mean | {np.mean(sp <= 2.0) * 100:.1f}% "
          f"(need >= 90%) |")
    print(f"| frame axis error x / y / z on {len(ax)} frontal faces, max (deg) | "
          f"{ax[:, 0].max():.2f} / {ax[:, 1].max():.2f} / {ax[:, 2].max():.2f} |")
    print(f"| time: preprocess / nose tip / frame, median (s) | {np.median(r['t_pre']):.2f} / "
          f"{np.median(r['t_tip']):.2f} / {np.median(r['t_frame']):.2f} |")
    worst = sorted(r["rows"], key=lambda row: -row[3])[:3]
    print("worst scans: " + ", ".join(f"subject {s} scan {k} ({ex}) {err:.2f} mm"
                                      for s, k, ex, err in worst))
    return 0


if __name__ == "__main__":
    sys.exit(main())
