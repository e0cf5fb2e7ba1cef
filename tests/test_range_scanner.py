"""The range scanner (facegeo.data.range_scanner): analytic scans of a plane, a sphere and a
cube, the hidden side of a turned face, the neck, occluders, settings, determinism, the
generators and the command line."""

import csv
from pathlib import Path

import numpy as np
import pytest

from facegeo.cli import main
from facegeo.core.errors import ConfigError
from facegeo.data.range_scanner import (PARTS, RangeScannerSettings, neck_mesh, range_scan,
                                        scanner_from_config)
from facegeo.data.scanner import read_poses
from facegeo.data.synthetic import (face_landmarks, sample_identity, scan_rng, synth_face,
                                    synth_scan)
from facegeo.mesh import topology
from facegeo.mesh.base import Mesh

ICT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ict-facekit" \
    / "ict_face_region.npz"


def grid_mesh(xs, ys, height):
    """A regular triangulated height field z = height(x, y)."""
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    v = np.column_stack([X.ravel(), Y.ravel(), height(X, Y).ravel()])
    nx, ny = len(xs), len(ys)
    a = (np.arange(nx - 1)[:, None] * ny + np.arange(ny - 1)[None, :]).ravel()
    t = np.concatenate([np.stack([a, a + ny, a + 1], 1), np.stack([a + 1, a + ny, a + ny + 1], 1)])
    return Mesh(v, t.astype(np.int32), name="grid")


def sphere_mesh(centre, radius, n=120):
    th = np.linspace(0.0, np.pi, n + 1)
    ph = np.linspace(0.0, 2 * np.pi, 2 * n, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    v = radius * np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    v = v.reshape(-1, 3) + centre
    cols = 2 * n
    r, c = np.meshgrid(np.arange(n), np.arange(cols), indexing="ij")
    a, b = r * cols + c, r * cols + (c + 1) % cols
    d, e = (r + 1) * cols + c, (r + 1) * cols + (c + 1) % cols
    t = np.concatenate([np.stack([a, d, b], -1).reshape(-1, 3),
                        np.stack([b, d, e], -1).reshape(-1, 3)])
    return Mesh(v, t.astype(np.int32), name="sphere")


def cube_mesh(half, centre, n=40):
    """A closed cube of grids, one grid per face (outward winding not needed: the scanner
    orients only the face, and a closed convex body's first hits face the sensor)."""
    s = np.linspace(-half, half, n + 1)
    vs, ts, off = [], [], 0
    for axis in range(3):
        for sign in (-1.0, 1.0):
            A, B = np.meshgrid(s, s, indexing="ij")
            p = np.zeros(A.shape + (3,))
            others = [k for k in range(3) if k != axis]
            p[..., others[0]], p[..., others[1]], p[..., axis] = A, B, sign * half
            v = p.reshape(-1, 3) + centre
            a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
            t = np.concatenate([np.stack([a, a + n + 1, a + 1], 1),
                                np.stack([a + 1, a + n + 1, a + n + 2], 1)])
            if (sign > 0) == (axis == 1):      # outward winding on every face
                t = t[:, [0, 2, 1]]
            vs.append(v)
            ts.append(t + off)
            off += len(v)
    return Mesh(np.concatenate(vs), np.concatenate(ts).astype(np.int32), name="cube")


def synth(expression="neutral", n_vertices=6000, seed=3):
    identity = sample_identity(np.random.default_rng(seed))
    mesh, tip, _ = synth_face(identity, expression, n_vertices=n_vertices,
                              rng=np.random.default_rng(seed))
    return mesh, tip, face_landmarks(identity, expression)


def to_generator(result, points):
    R, t = result.pose[:3, :3], result.pose[:3, 3]
    return (points - t) @ R


# --------------------------------------------------------------------------- analytic


@pytest.mark.parametrize("distance", [1000.0, 0.0])
def test_frontal_plane_is_sampled_on_the_grid_at_the_pitch(distance):
    # vertices off the rays' grid (a ray along an edge may slip between float32 triangles)
    plane = grid_mesh(np.linspace(-60, 60, 61) + 0.31, np.linspace(-40, 40, 41) + 0.17,
                      lambda x, y: 0 * x)
    s = RangeScannerSettings.clean(grid_pitch=1.25, sensor_distance=distance)
    r = range_scan(plane, np.zeros(3), np.random.default_rng(0), s)
    np.testing.assert_array_equal(r.pose, np.eye(4))
    v, cell = r.mesh.vertices, r.mesh.vertex_data["cell"]
    np.testing.assert_allclose(v[:, 2], 0.0, atol=1e-9)
    np.testing.assert_allclose(v[:, 0], cell[:, 1] * 1.25, atol=1e-9)
    np.testing.assert_allclose(v[:, 1], cell[:, 0] * 1.25, atol=1e-9)
    # every ray through the plane hits it: columns -47..48, rows -31..32
    assert r.mesh.n_vertices == 96 * 64
    assert set(cell[:, 1]) == set(range(-47, 49)) and set(cell[:, 0]) == set(range(-31, 33))
    e = topology.edges(r.mesh.triangles)
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    assert np.isclose(length.min(), 1.25) and np.isclose(length.max(), 1.25 * np.sqrt(2))
    assert (topology.triangle_normals(v, r.mesh.triangles)[:, 2] > 0).all()   # faces the sensor


def test_plane_behind_the_focus_is_sampled_at_the_perspective_spacing_with_noise_along_rays():
    z0, D, p, sigma = -200.0, 1000.0, 1.0, 0.05
    plane = grid_mesh(np.linspace(-50, 50, 51) + 0.31, np.linspace(-50, 50, 51) + 0.17,
                      lambda x, y: 0 * x + z0)
    s = RangeScannerSettings.clean(grid_pitch=p, sensor_distance=D, pivot_depth=100.0,
                                   depth_noise=sigma)
    r = range_scan(plane, np.zeros(3), np.random.default_rng(1), s)
    v, cell = r.mesh.vertices, r.mesh.vertex_data["cell"]
    scale = (D - z0) / D
    # the noise is along the ray: the point stays on the ray through its cell
    ray = np.column_stack([cell[:, 1] * p, cell[:, 0] * p, np.full(len(v), -D)])
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    off = v - np.array([0.0, 0.0, D])
    along = (off * ray).sum(axis=1)
    np.testing.assert_allclose(off, along[:, None] * ray, atol=1e-9)
    depth_error = (v[:, 2] - z0) / ray[:, 2]            # signed distance along the ray
    assert abs(depth_error.std() - sigma) < 0.1 * sigma and abs(depth_error.mean()) < 0.01
    # the x spacing of neighbouring cells is the pitch times (D - z) / D
    order = np.lexsort((cell[:, 1], cell[:, 0]))
    c, x = cell[order], v[order, 0] * D / (D - v[order, 2])
    same_row = (c[1:, 0] == c[:-1, 0]) & (c[1:, 1] == c[:-1, 1] + 1)
    np.testing.assert_allclose(np.diff(x)[same_row], p, atol=1e-9)
    gx = v[order, 0]
    assert abs(np.median(np.diff(gx)[same_row]) - p * scale) < 0.02


def test_sphere_shows_at_most_its_visible_cap():
    centre, radius, D = np.array([0.0, 0.0, -50.0]), 50.0, 1000.0
    sphere = sphere_mesh(centre, radius)
    s = RangeScannerSettings.clean(grid_pitch=1.0, sensor_distance=D, max_incidence=90.0)
    r = range_scan(sphere, np.zeros(3), np.random.default_rng(2), s)
    v = r.mesh.vertices
    d = np.linalg.norm(v - centre, axis=1)
    assert np.abs(d - radius).max() < 0.05              # on the (faceted) sphere
    sensor = np.array([0.0, 0.0, D])
    n = (v - centre) / d[:, None]
    # seen from a finite distance: the cap inside the tangent cone, less than a hemisphere
    assert ((v - centre) @ (sensor - centre) >= radius ** 2 - 1.0).all()
    assert ((sensor - v) * n).sum(axis=1).min() > -0.05
    assert v[:, 2].min() > centre[2] + radius ** 2 / (D - centre[2]) - 0.5
    # a grazing limit of 60 degrees leaves the cap within 60 degrees of the ray
    s60 = s.with_(max_incidence=60.0)
    r60 = range_scan(sphere, np.zeros(3), np.random.default_rng(2), s60)
    w = r60.mesh.vertices
    ray = (w - sensor) / np.linalg.norm(w - sensor, axis=1, keepdims=True)
    m = (w - centre) / np.linalg.norm(w - centre, axis=1, keepdims=True)
    angle = np.degrees(np.arccos(np.clip(-(ray * m).sum(axis=1), -1, 1)))
    assert angle.max() < 61.0 and r60.mesh.n_vertices < r.mesh.n_vertices


def test_turned_cube_shows_only_the_faces_towards_the_sensor():
    half = 40.0
    cube = cube_mesh(half, np.array([0.0, 0.0, -half]))
    s = RangeScannerSettings.clean(grid_pitch=1.0, yaw=(30.0, 30.0), max_incidence=90.0,
                                   pivot_depth=half)
    r = range_scan(cube, np.zeros(3), np.random.default_rng(3), s)
    np.testing.assert_allclose(r.angles, [30.0, 0.0, 0.0])
    g = to_generator(r, r.mesh.vertices) - np.array([0.0, 0.0, -half])
    on_front = np.isclose(g[:, 2], half, atol=1e-6)
    on_minus_x = np.isclose(g[:, 0], -half, atol=1e-6)
    on_plus_x = np.isclose(g[:, 0], half, atol=1e-6) & ~on_front
    # yaw +30 turns the front towards +x: the -x side turns to the sensor, the +x side away
    assert (on_front | on_minus_x).all()
    assert not on_plus_x.any()
    assert on_front.sum() > 3000 and on_minus_x.sum() > 1000
    assert not np.isclose(g[:, 2], -half, atol=1e-6).any()          # the back


# --------------------------------------------------------------------------- faces


def test_turned_face_loses_its_far_side_and_keeps_only_front_facing_points():
    mesh, tip, L = synth(n_vertices=20000)
    base = RangeScannerSettings.clean(grid_pitch=1.0)
    frontal = range_scan(mesh, tip, np.random.default_rng(4), base, L)
    turned = range_scan(mesh, tip, np.random.default_rng(4), base.with_(yaw=(25.0, 25.0)), L)
    assert turned.face_visible < frontal.face_visible
    sensor = np.array([0.0, 0.0, base.sensor_distance])
    normals = topology.vertex_normals(mesh.vertices, mesh.triangles)
    from scipy.spatial import cKDTree

    tree = cKDTree(mesh.vertices)
    for r in (frontal, turned):
        g = to_generator(r, r.mesh.vertices)
        _, nearest = tree.query(g)
        n = normals[nearest] @ r.pose[:3, :3].T
        facing = ((sensor - r.mesh.vertices) * n).sum(axis=1)
        assert (facing > 0).all()                       # no point on a side facing away
    # the side turned away (+x in the face's frame: the nose turns to +x) loses points, the
    # other side gains
    g = to_generator(turned, turned.mesh.vertices)
    g0 = to_generator(frontal, frontal.mesh.vertices)
    far, near = (g[:, 0] > 50).sum(), (g[:, 0] < -50).sum()
    assert far < 0.7 * (g0[:, 0] > 50).sum() and near > 1.5 * (g0[:, 0] < -50).sum()
    assert frontal.nose_visible and turned.nose_visible
    assert np.linalg.norm(turned.nose_tip - (turned.pose[:3, :3] @ tip
                                             + turned.pose[:3, 3])) < 1e-12


def test_nose_tip_hidden_when_the_head_turns_far_enough():
    mesh, tip, L = synth()
    s = RangeScannerSettings.clean(grid_pitch=1.0, yaw=(-88.0, -88.0), max_incidence=60.0)
    r = range_scan(mesh, tip, np.random.default_rng(5), s, L)
    assert not r.nose_visible
    assert np.linalg.norm(r.mesh.vertices - r.nose_tip, axis=1).min() > 1.5


def test_neck_is_joined_below_the_chin_and_in_view():
    mesh, tip, L = synth(n_vertices=8000)
    s = RangeScannerSettings.clean(grid_pitch=1.0, neck_length=80.0)
    v, t = neck_mesh(mesh.vertices, mesh.triangles.astype(np.int64), tip, L["chin"], s)
    loops = topology.boundary_loops(mesh.triangles, mesh.n_vertices)
    outer = max(loops, key=lambda lp: topology.loop_length(mesh.vertices, lp))
    rim = mesh.vertices[outer]
    # the neck's top row is the face's outer boundary below the chin, point for point
    top = {tuple(p) for p in np.round(rim[rim[:, 1] < L["chin"][1]], 9)}
    joined = {tuple(p) for p in np.round(v, 9)} & top
    assert len(joined) >= 0.9 * len(top) > 10
    assert v[:, 1].max() < L["chin"][1] and v[:, 1].min() < rim[:, 1].min() - 79.0
    r = range_scan(mesh, tip, np.random.default_rng(6), s, L)
    part = r.mesh.vertex_data["part"]
    assert (part == PARTS["neck"]).sum() > 1000
    chin = r.pose[:3, :3] @ L["chin"] + r.pose[:3, 3]
    assert (r.mesh.vertices[part == PARTS["neck"], 1] < chin[1]).all()
    # connected: triangles hold face and neck vertices, and one piece holds tip and neck
    mixed = (part[r.mesh.triangles] == 0).any(axis=1) & (part[r.mesh.triangles] == 1).any(axis=1)
    assert mixed.sum() > 20
    _, labels = topology.vertex_components(r.mesh.triangles, r.mesh.n_vertices)
    at_tip = labels[np.argmin(np.linalg.norm(r.mesh.vertices - r.nose_tip, axis=1))]
    assert (part[labels == at_tip] == PARTS["neck"]).sum() > 1000
    no_neck = range_scan(mesh, tip, np.random.default_rng(6), s.with_(neck_length=0.0), L)
    assert (no_neck.mesh.vertex_data["part"] == PARTS["neck"]).sum() == 0
    wide = range_scan(mesh, tip, np.random.default_rng(6), s.with_(shoulders=60.0), L)
    w = wide.mesh.vertices[wide.mesh.vertex_data["part"] == PARTS["neck"]]
    n = r.mesh.vertices[part == PARTS["neck"]]
    assert np.ptp(w[:, 0]) > np.ptp(n[:, 0]) + 60.0


def test_occluders_replace_the_region_they_cover_and_nothing_else():
    mesh, tip, L = synth(n_vertices=8000)
    s = RangeScannerSettings.clean(grid_pitch=1.0, depth_noise=0.1, dropout=0.01,
                                   spikes=0.001, neck_length=60.0)
    plain = range_scan(mesh, tip, np.random.default_rng(7), s, L)
    for name, region in (("hand", "mouth"), ("glasses", None), ("hair", "forehead")):
        r = range_scan(mesh, tip, np.random.default_rng(7), s.with_(**{name: 1.0}), L)
        assert r.occluders == (name,)
        part = r.mesh.vertex_data["part"]
        g = to_generator(r, r.mesh.vertices)
        occ = part == PARTS[name]
        assert occ.sum() > 300
        if name == "hand":
            # the palm covers the mouth: no face point left near it, the palm in front
            near_mouth = np.hypot(g[:, 0] - L["mouth"][0], g[:, 1] - L["mouth"][1]) < 15
            assert (part[near_mouth] == PARTS["hand"]).all() and near_mouth.sum() > 100
            assert g[near_mouth, 2].min() > L["mouth"][2]
        elif name == "glasses":
            eyes = np.minimum(np.linalg.norm(g[occ][:, :2] - L["eye_right"][:2], axis=1),
                              np.linalg.norm(g[occ][:, :2] - L["eye_left"][:2], axis=1))
            assert np.median(eyes) < 25
        else:
            assert (g[occ, 1] > L["forehead"][1] - 25).all()
            above = g[:, 1] > L["forehead"][1] + 10
            assert (part[above & (np.abs(g[:, 0]) < 30)] == PARTS["hair"]).all()
        # away from the occluder every cell is the same point as without it
        cells = {tuple(c): i for i, c in enumerate(plain.mesh.vertex_data["cell"])}
        same, moved = 0, 0
        for i, c in enumerate(r.mesh.vertex_data["cell"]):
            j = cells.get(tuple(c))
            if j is None or part[i] != PARTS["face"]:
                continue
            if np.array_equal(r.mesh.vertices[i], plain.mesh.vertices[j]):
                same += 1
            else:
                moved += 1
        assert moved == 0 and same > 0.7 * (plain.mesh.vertex_data["part"] == 0).sum()


def test_eyes_give_holes_and_spikes():
    mesh, tip, L = synth(n_vertices=8000)
    s = RangeScannerSettings.clean(grid_pitch=1.0)
    clean = range_scan(mesh, tip, np.random.default_rng(8), s, L)
    holes = range_scan(mesh, tip, np.random.default_rng(8), s.with_(eye_dropout=0.6), L)

    def eye_points(r):
        g = to_generator(r, r.mesh.vertices)
        d = np.minimum(np.linalg.norm(g - L["eye_right"], axis=1),
                       np.linalg.norm(g - L["eye_left"], axis=1))
        return d < s.eye_radius - 2, g

    e0, _ = eye_points(clean)
    e1, _ = eye_points(holes)
    assert e1.sum() < 0.6 * e0.sum()                    # 60 % dropped, corners with them
    spiky = range_scan(mesh, tip, np.random.default_rng(8),
                       s.with_(eye_spikes=0.3, spike_depth=(1.0, 2.0)), L)
    # a spike moves a point along its ray by 1-2 mm: off the surface
    from scipy.spatial import cKDTree

    dense, _, _ = synth(n_vertices=40000)
    gap, _ = cKDTree(dense.vertices).query(to_generator(spiky, spiky.mesh.vertices))
    assert (gap > 0.8).sum() > 50 and (gap > 2.5).sum() == 0


def test_same_seed_same_scan_other_seed_other_scan():
    mesh, tip, L = synth(n_vertices=4000)
    s = RangeScannerSettings(grid_pitch=1.5, hand=0.5, glasses=0.5, hair=0.5)
    a = range_scan(mesh, tip, np.random.default_rng(9), s, L)
    b = range_scan(mesh, tip, np.random.default_rng(9), s, L)
    c = range_scan(mesh, tip, np.random.default_rng(10), s, L)
    assert a.mesh.vertices.tobytes() == b.mesh.vertices.tobytes()
    assert a.mesh.triangles.tobytes() == b.mesh.triangles.tobytes()
    assert a.pose.tobytes() == b.pose.tobytes()
    assert a.mesh.n_vertices != c.mesh.n_vertices or not np.array_equal(a.pose, c.pose)
    assert s.yaw[0] <= a.angles[0] <= s.yaw[1] and s.pitch[0] <= a.angles[1] <= s.pitch[1]
    assert abs(a.angles[2]) <= s.max_roll


def test_synth_scan_takes_either_scanner_and_the_mesh_one_is_unchanged():
    range_s = RangeScannerSettings(grid_pitch=2.0)
    r, _ = synth_scan(2, 1, "smile", n_vertices=3000, scanner=range_s)
    assert r.mesh.n_vertices > 1000 and hasattr(r, "angles")
    m1, _ = synth_scan(2, 1, "smile", n_vertices=3000)
    from facegeo.data.scanner import ScannerSettings, apply_scanner

    # the mesh scanner's scan is what apply_scanner makes from the same stream
    identity = sample_identity(scan_rng(2, 1, None))
    rng = scan_rng(2, 1, "smile")
    intensity = float(rng.uniform(0.8, 1.0))
    face, tip, _ = synth_face(identity, "smile", intensity=intensity, n_vertices=3000, rng=rng)
    m2 = apply_scanner(face, tip, rng, ScannerSettings())
    assert m1.mesh.vertices.tobytes() == m2.mesh.vertices.tobytes()


@pytest.mark.skipif(not ICT.is_file(), reason="the ICT-FaceKit extract is not there")
def test_open_mouth_of_the_morphable_model_is_a_hole_in_the_range_scan():
    from facegeo.data.morphable import EXPRESSIONS, load_model, morph_scan

    assert EXPRESSIONS == ("neutral", "smile", "frown", "angry", "squint", "scared")
    model = load_model(ICT)
    s = RangeScannerSettings.clean(grid_pitch=1.0, neck_length=80.0)
    shut, _ = morph_scan(model, 0, 1, "neutral", scanner=s)
    wide, _ = morph_scan(model, 0, 1, "open", scanner=s)
    for r, expected_hole in ((shut, False), (wide, True)):
        # the mouth landmark (lip centres) in scan coordinates: no point in front of the gap
        g = to_generator(r, r.mesh.vertices)
        lips = np.abs(g[:, 0]) < 5
        # the gap: a vertical run of missing rows between the lips on x = 0
        y = np.sort(g[lips & (g[:, 1] < -10) & (g[:, 1] > -90), 1])
        gap = np.diff(y).max() if len(y) > 1 else 0.0
        assert (gap > 8.0) == expected_hole, gap
        assert r.nose_visible


# --------------------------------------------------------------------------- settings


@pytest.mark.parametrize("changes, field", [
    ({"yaw": (10.0, -10.0)}, "yaw"),
    ({"pitch": (-100.0, 0.0)}, "pitch"),
    ({"grid_pitch": 0.0}, "grid_pitch"),
    ({"dropout": 1.5}, "dropout"),
    ({"depth_noise": -0.1}, "depth_noise"),
    ({"spikes": float("nan")}, "spikes"),
    ({"eye_dropout": 0.7, "eye_spikes": 0.5}, "eye_dropout"),
    ({"sensor_distance": 200.0}, "sensor_distance"),
    ({"dropout_blobs": 1.5}, "dropout_blobs"),
    ({"max_incidence": 0.0}, "max_incidence"),
    ({"field_of_view": (0.0, 100.0)}, "field_of_view"),
    ({"neck_width": 0.0}, "neck_width"),
    ({"max_roll": 50.0}, "max_roll"),
    ({"hand": True}, "hand"),
])
def test_bad_settings_name_the_field(changes, field):
    with pytest.raises(ConfigError, match=field):
        RangeScannerSettings(**changes)


def test_settings_from_a_config_section():
    assert scanner_from_config(None) is None and scanner_from_config({"kind": "mesh"}) is None
    s = scanner_from_config({"kind": "range", "yaw": [-20, 20], "grid_pitch": 1.2})
    assert s == RangeScannerSettings(yaw=(-20, 20), grid_pitch=1.2)
    with pytest.raises(ConfigError, match="dataset.scanner.*grid_pich"):
        scanner_from_config({"kind": "range", "grid_pich": 1.0})
    with pytest.raises(ConfigError, match="metric.train.scanner.*yaw"):
        scanner_from_config({"kind": "mesh", "yaw": [0, 1]}, "metric.train.scanner")
    with pytest.raises(ConfigError, match="dataset.scanner: range scanner setting grid_pitch"):
        scanner_from_config({"kind": "range", "grid_pitch": -1})


def test_workflow_config_scanner_keys_and_stage_hashes():
    from facegeo.workflow import config as fc

    plain = fc.validate({})
    mesh = fc.validate({"dataset": {"scanner": {"kind": "mesh"}}})
    assert fc.stage_hash(plain, "frames") == fc.stage_hash(mesh, "frames")
    assert "scanner" not in plain["dataset"]           # no default enters the config
    ranged = fc.validate({"dataset": {"scanner": {"kind": "range", "yaw": [-30, 30]}},
                          "metric": {"train": {"seed": 5, "scanner": {"kind": "range"}}}})
    assert fc.stage_hash(ranged, "frames") != fc.stage_hash(plain, "frames")
    filled = ranged["dataset"]["scanner"]
    assert filled["yaw"] == [-30, 30] and filled["grid_pitch"] == RangeScannerSettings.grid_pitch
    assert scanner_from_config(filled) == RangeScannerSettings(yaw=(-30, 30))
    assert fc.train_dataset(ranged)["scanner"]["kind"] == "range"
    with pytest.raises(ConfigError, match="dataset.scanner.*yaw"):
        fc.validate({"dataset": {"scanner": {"kind": "mesh", "yaw": [0, 1]}}})
    with pytest.raises(ConfigError, match="metric.train.scanner.grid_pitch"):
        fc.validate({"metric": {"train": {"seed": 5, "scanner": {"kind": "range",
                                                                 "grid_pitch": 0}}}})


# --------------------------------------------------------------------------- data sets


def files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_cli_writes_a_range_data_set_twice_the_same(tmp_path):
    args = ["synth", "--subjects", "2", "--expressions", "neutral,smile", "--vertices", "2000",
            "--seed", "4", "--scanner", "range", "--grid-pitch", "2", "--yaw", "20,20",
            "--pitch=-5,5", "--quiet"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert main([*args, "--out", str(a)]) == 0
    assert main([*args, "--out", str(b)]) == 0
    fa = files(a)
    assert fa == files(b)
    assert {"manifest.csv", "truth.csv", "poses.csv", "views.csv"} <= set(fa) and len(fa) == 8
    from facegeo.data.manifest import read_manifest, read_truth
    from facegeo.io.meshes import read_mesh

    table = read_manifest(a / "manifest.csv")
    truth = read_truth(a / "truth.csv")
    poses = read_poses(a / "poses.csv")
    views = {r["scan_id"]: r for r in csv.DictReader(open(a / "views.csv"))}
    assert list(table["scan_id"]) == list(views) == list(truth.index)
    for sid in table["scan_id"]:
        v = views[sid]
        assert v["scanner"] == "range" and float(v["yaw"]) == 20.0
        assert -5 <= float(v["pitch"]) <= 5 and v["nose_visible"] == "1"
        mesh = read_mesh(a / "scans" / f"{sid}.ply")
        assert mesh.n_vertices == int(v["points"]) > 2000
        tip = truth.loc[sid].to_numpy()
        assert np.linalg.norm(mesh.vertices - tip, axis=1).min() < 1.5 * 2 + 0.3
        R = poses[sid][:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    # --no-scanner with the range scanner: frontal, no noise
    c = tmp_path / "c"
    assert main(["synth", "--out", str(c), "--subjects", "1", "--expressions", "neutral",
                 "--vertices", "2000", "--scanner", "range", "--grid-pitch", "2",
                 "--no-scanner", "--quiet"]) == 0
    row = next(csv.DictReader(open(c / "views.csv")))
    assert float(row["yaw"]) == float(row["pitch"]) == float(row["roll"]) == 0.0
    # the mesh scanner's data set has no views.csv
    d = tmp_path / "d"
    assert main(["synth", "--out", str(d), "--subjects", "1", "--expressions", "neutral",
                 "--vertices", "2000", "--quiet"]) == 0
    assert not (d / "views.csv").exists()


def test_cli_refuses_bad_range_options(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "x"), "--subjects", "1", "--vertices", "2000",
                 "--scanner", "range", "--grid-pitch", "0", "--quiet"]) == 2
    assert "grid_pitch" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["synth", "--out", str(tmp_path / "y"), "--scanner", "range", "--yaw", "20"])
