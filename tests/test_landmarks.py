"""Tests of facegeo.mesh.landmarks: nose tip, symmetry plane, canonical frame."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from facegeo.core.errors import LandmarkError
from facegeo.mesh.landmarks import canonical_frame, find_nose_tip, outward_normals, symmetry_plane
from facegeo.mesh.base import Mesh
from facegeo.data.morphable import EXPRESSIONS, load_model, model_face, sample_identity
from facegeo.mesh.preprocess import PreprocessOptions, preprocess
from facegeo.data.scanner import ScannerSettings, apply_scanner
from facegeo.core.tolerances import NOSE_BRIDGE_MIN_CONTRAST
from helpers import grid_mesh


def sheet(n=50, size=120.0, z=None):
    """A square sheet of 2 n^2 triangles over [-size / 2, size / 2]^2, height z(x, y)."""
    t = np.linspace(-size / 2, size / 2, n + 1)
    return grid_mesh(t, t, z=z)


def bump(x, y, cx, cy, h=18.0, s=9.0):
    return h * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * s * s))


def random_rigid(seed):
    rng = np.random.default_rng(seed)
    R, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    R *= np.sign(np.linalg.det(R))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = rng.uniform(-200, 200, 3)
    return T


# ----------------------------------------------------------------------------- bad input


def test_no_triangles_raises():
    mesh = Mesh(np.zeros((5, 3)), np.zeros((0, 3)), name="pts.ply")
    with pytest.raises(LandmarkError, match="pts.ply.*no triangles"):
        find_nose_tip(mesh)
    with pytest.raises(LandmarkError, match="pts.ply"):
        canonical_frame(mesh)


def test_flat_sheet_has_no_nose():
    V, F = sheet()
    V[:, 2] += np.random.default_rng(0).normal(0, 0.1, len(V))
    with pytest.raises(LandmarkError, match="flat.*no nose|no nose"):
        find_nose_tip(Mesh(V, F, name="flat.ply"))
    with pytest.raises(LandmarkError, match="flat.ply"):
        canonical_frame(Mesh(V, F, name="flat.ply"))


def test_two_equal_bumps_are_ambiguous():
    V, F = sheet(z=lambda x, y: bump(x, y, -25, 0) + bump(x, y, 25, 0))
    with pytest.raises(LandmarkError, match="ambiguous"):
        find_nose_tip(Mesh(V, F, name="twins"))


def test_bad_known_tip_raises():
    V, F = sheet(z=lambda x, y: bump(x, y, 0, 0))
    with pytest.raises(LandmarkError, match="nose_tip"):
        canonical_frame(Mesh(V, F), nose_tip=[0.0, np.nan, 0.0])


# ----------------------------------------------------------------------------- analytic


def test_tip_of_a_single_bump_any_pose_and_winding():
    """The tip of a Gaussian bump on a gently curved sheet is its apex, whatever the pose
    and the triangle winding."""
    z = lambda x, y: bump(x, y, 5.0, -3.0) - 0.002 * (x * x + y * y)
    V, F = sheet(z=z)
    apex = np.array([5.0, -3.0, z(5.0, -3.0)])
    # near the apex the surface is z(5,-3) - (r^2 / 2)(h / s^2 + 0.004): find its max exactly
    p, i = find_nose_tip(Mesh(V, F))
    assert np.linalg.norm(p - apex) < 1.0
    for seed in range(3):
        T = random_rigid(seed)
        Fw = F[:, ::-1] if seed % 2 else F                      # inward winding too
        q, j = find_nose_tip(Mesh(V @ T[:3, :3].T + T[:3, 3], Fw))
        assert np.linalg.norm((q - T[:3, 3]) @ T[:3, :3] - p) < 1e-4   # float32 ray casting
        assert j == i


def test_outward_normals_ignore_winding():
    V, F = sheet(z=lambda x, y: bump(x, y, 0, 0) - 0.003 * (x * x + y * y))
    n1, f1 = outward_normals(Mesh(V, F))
    n2, f2 = outward_normals(Mesh(V, F[:, ::-1]))
    assert f1 != f2 and np.allclose(n1, n2)
    centre = np.argmin(np.linalg.norm(V[:, :2], axis=1))
    assert n1[centre] @ [0, 0, 1] > 0.99


def test_symmetry_plane_of_a_mirror_symmetric_surface():
    """A surface symmetric about the plane 0.6 x + 0.8 y = 0 (and nothing else)."""
    m = np.array([0.6, 0.8, 0.0])
    u = np.array([-0.8, 0.6, 0.0])
    def z(x, y):
        a, b = x * m[0] + y * m[1], x * u[0] + y * u[1]      # a across, b along the plane
        return bump(x, y, 0, 0) + 6.0 * np.exp(-(a * a) / 200 - (b - 30) ** 2 / 300) \
            + 0.05 * b - 0.002 * (a * a + b * b)
    V, F = sheet(n=60, z=z)
    normal, info = symmetry_plane(Mesh(V, F), np.array([0.0, 0.0, z(0.0, 0.0)]))
    assert abs(normal @ m) > np.cos(np.radians(1.0))
    assert info["fitness"] > 0.9


# ----------------------------------------------------------------------------- ICT faces


def sample_face(model, rng, expression="neutral"):
    """A random identity of the morphable model with a named expression, model frame, mm."""
    intensity = 0.0 if expression == "neutral" else float(rng.uniform(0.8, 1.0))
    return model_face(model, sample_identity(model, rng), expression, intensity)


@pytest.fixture(scope="module")
def model(ict_model_path):
    return load_model(ict_model_path)


#: Pose and noise only (the model's own mesh, holes at eyes and mouth) ...
POSE_ONLY = ScannerSettings.none().with_(max_rotation=30.0, max_translation=50.0, noise=0.1)
#: ... and every default scanner effect (ragged rim, holes, fragments, denser patches).
FULL_SCANNER = ScannerSettings(max_rotation=30.0)


def _scan_tips(model, rng, expression, n_scans, pre):
    V0 = sample_face(model, rng, expression)
    landmark = V0[model.nose_tip_index]
    face = Mesh(V0, model.triangles, name=expression)
    tips = []
    for k in range(n_scans):
        scan = apply_scanner(face, landmark, rng, FULL_SCANNER if pre else POSE_ONLY)
        mesh, T = scan.mesh, scan.pose
        if pre:
            mesh, _ = preprocess(mesh, PreprocessOptions(target_edge_length=3.0))
        p, _ = find_nose_tip(mesh)
        tips.append((p - T[:3, 3]) @ T[:3, :3])
    tips = np.asarray(tips)
    return np.linalg.norm(tips - landmark, axis=1), np.linalg.norm(tips - tips.mean(0), axis=1)


@pytest.mark.slow
def test_ict_nose_tip_accuracy_and_repeatability(model):
    """40 posed, noisy scans (8 subjects x 5, six expressions) on the model's own mesh, and
    4 more with every scanner effect through pre-processing: >= 95% within 5 mm of the landmark, >= 90% within 2 mm of
    their subject's mean (the full benchmark, all pre-processed: bench/landmarks.py)."""
    rng = np.random.default_rng(2024)
    err, spread = [], []
    for s in range(8):
        e, sp = _scan_tips(model, rng, EXPRESSIONS[s % len(EXPRESSIONS)], 5, pre=False)
        err.extend(e)
        spread.extend(sp)
    for s in range(1):
        e, sp = _scan_tips(model, rng, "smile", 4, pre=True)
        err.extend(e)
        spread.extend(sp)
    err, spread = np.asarray(err), np.asarray(spread)
    assert len(err) >= 44
    assert np.mean(err <= 5.0) >= 0.95, np.sort(err)[-5:]
    assert np.mean(spread <= 2.0) >= 0.90, np.sort(spread)[-5:]


def test_ict_upper_lip_as_prominent_as_the_nose_is_told_apart_by_the_bridge(model):
    """Identity 42 of `facegeo morph` seed 0 has an upper lip 2.7 mm more anterior than its
    nose tip. Through pre-processing, the cap score alone called the neutral scan ambiguous
    and took the lip, 29 mm from the landmark, for the angry one; the nose bridge (the
    profile runs straight up it, and turns on both sides of a lip) finds the nose."""
    from facegeo.data.morphable import morph_scan

    for expression in ("neutral", "angry"):
        scan, _ = morph_scan(model, 0, 42, expression)
        mesh, _ = preprocess(scan.mesh, PreprocessOptions())
        tip = find_nose_tip(mesh, details=True)
        assert np.linalg.norm(tip.point - scan.nose_tip) <= 5.0, expression
        assert tip.bridge_turning is not None, expression       # the test ran ...
        nose, lip = tip.bridge_turning
        assert nose + NOSE_BRIDGE_MIN_CONTRAST <= lip, expression  # ... and decided


def test_ict_chin_that_outscores_the_nose_gives_way_by_prominence(model):
    """Identity 2 of `facegeo morph` seed 0, mouth open, range-scanned at 30 degrees of yaw:
    the cap score takes the chin (37 mm from the landmark; the bridge test does not run, the
    score being 1.53 times the nose's), which has 230 mm^2 of surface standing up to 6 mm
    beyond it; the prominence test takes the runner-up, the nose, instead. A surface whose
    only candidate has surface standing beyond it is refused."""
    from facegeo.data.morphable import morph_scan
    from facegeo.data.range_scanner import RangeScannerSettings

    scan, _ = morph_scan(model, 0, 2, "open",
                         scanner=RangeScannerSettings(yaw=(30.0, 30.0), pitch=(0.0, 0.0)))
    mesh, _ = preprocess(scan.mesh, PreprocessOptions())
    tip = find_nose_tip(mesh, details=True)
    assert np.linalg.norm(tip.point - scan.nose_tip) <= 5.0
    assert tip.margin < 1.0                  # the score preferred the other candidate


def test_a_cap_beside_a_higher_dome_is_refused():
    """A small bump beside a taller, broad dome: the bump is the cap-shaped candidate, but the
    dome stands beyond it, and no other candidate is a cap: refused, not accepted."""
    xs = np.arange(-80.0, 80.01, 1.5)

    def z(x, y):
        return (8.0 * np.exp(-(x ** 2 + (y + 20.0) ** 2) / (2 * 5.0 ** 2))
                + 16.0 * np.exp(-(x ** 2 + (y - 22.0) ** 2) / (2 * 22.0 ** 2)))

    V, F = grid_mesh(xs, xs, z=z)
    with pytest.raises(LandmarkError, match="most prominent"):
        find_nose_tip(Mesh(V, F, name="dome"))


def test_ict_canonical_frame_is_pose_invariant(model):
    rng = np.random.default_rng(7)
    V = sample_face(model, rng, "smile")
    mesh, _ = preprocess(Mesh(V, model.triangles, name="ict"),
                         PreprocessOptions(target_edge_length=3.5))
    frame = canonical_frame(mesh)
    assert np.linalg.det(frame[:3, :3]) == pytest.approx(1.0)
    assert np.allclose(frame[:3, :3] @ frame[:3, :3].T, np.eye(3), atol=1e-12)
    ref = mesh.vertices @ frame[:3, :3].T + frame[:3, 3]
    tree = cKDTree(ref)
    for seed in (1, 2, 3):
        T = random_rigid(seed)
        moved = mesh.transformed(T)
        f2 = canonical_frame(moved)
        W = moved.vertices @ f2[:3, :3].T + f2[:3, 3]
        dist = tree.query(W)[0]
        assert dist.max() < 0.5, (seed, dist.max())
        # the composite frame2 @ T equals frame
        assert np.allclose(f2 @ T, frame, atol=1e-3)


def test_ict_frontal_frame_matches_model_axes_and_known_tip(model):
    rng = np.random.default_rng(11)
    for k in range(2):
        V = sample_face(model, rng, ("neutral", "frown")[k])
        mesh, _ = preprocess(Mesh(V, model.triangles, name="ict"),
                             PreprocessOptions(target_edge_length=3.5))
        frame, info = canonical_frame(mesh, details=True)
        angles = np.degrees(np.arccos(np.clip(np.diag(frame[:3, :3]), -1, 1)))
        assert angles.max() < 6.0, angles      # 12 ICT faces: 0.4 to 5.3 degrees
        # the tip sits near the landmark, and passing a known tip puts it at the origin
        known = V[model.nose_tip_index]
        assert np.linalg.norm(info["nose_tip"] - known) < 5.0
        f2 = canonical_frame(mesh, nose_tip=known)
        assert np.allclose(f2[:3, :3] @ known + f2[:3, 3], 0.0, atol=1e-9)
