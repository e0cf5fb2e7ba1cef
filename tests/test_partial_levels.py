"""Partial levels: per-sample validity masks (docs/method.md section 7), their distances,
geodesics, means, stores and bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from facegeo.core.errors import GeometryError, LevelCurveError
from facegeo.geometry import bounds
from facegeo.geometry import curve_space as cs
from facegeo.geometry import face_space as fs
from facegeo.geometry.karcher import karcher_mean, variance
from helpers import disc, synthetic_face

TWO_PI = 2.0 * math.pi


def circle(n: int, shift: float = 0.0) -> np.ndarray:
    s = TWO_PI * np.arange(n) / n + shift
    return np.stack([-np.sin(s), np.cos(s), np.zeros_like(s)], axis=-1)


def gap_mask(k_levels: int, n: int, gaps) -> np.ndarray:
    """(K, N) mask with the samples ``[lo, hi)`` of each ``(k, lo, hi)`` invalid."""
    mask = np.ones((k_levels, n), dtype=bool)
    for k, lo, hi in gaps:
        mask[k, lo:hi] = False
    return mask


def with_gaps(face: fs.Face, gaps, scramble: bool = True) -> fs.Face:
    """`face` with the samples of `gaps` invalid and, with `scramble`, other velocities
    there (the gap's samples in reverse order: still unit, still closed)."""
    vel = face.velocity.copy()
    if scramble:
        for k, lo, hi in gaps:
            vel[k, lo:hi] = vel[k, lo:hi][::-1]
    return fs.Face(levels=face.levels, start=face.start, velocity=vel, length=face.length,
                   attrs=dict(face.attrs), valid=face.valid,
                   sample_valid=gap_mask(face.n_levels, face.n_samples, gaps))


@pytest.fixture(scope="module")
def faces():
    return [synthetic_face(s) for s in range(4)]


# ------------------------------------------------------------------------------ curves

@pytest.mark.parametrize("theta", [0.4, 1.2, 2.2])
def test_shifted_circle_with_a_mask(theta):
    """Every sample turns by theta: d = theta sqrt(int w m ds) on the valid samples, and
    theta sqrt(int w ds) once renormalised, whatever the mask (docs/method.md sections 3, 7)."""
    n = 100
    rng = np.random.default_rng(int(theta * 10))
    w = 0.2 + rng.random(n) * 3.0
    mask = np.ones(n, dtype=bool)
    mask[20:45] = False
    mask[70:74] = False
    v0, v1 = circle(n)[None], circle(n, theta)[None]
    geo = cs.masked_geodesic(v0, v1, mask[None], w)
    assert geo.length[0] == pytest.approx(theta * math.sqrt(TWO_PI / n * w[mask].sum()),
                                          rel=1e-12)
    assert cs.masked_distance(v0, v1, mask[None], w)[0] == pytest.approx(
        theta * math.sqrt(TWO_PI / n * w.sum()), rel=1e-12)
    # the stored path lies in C and every valid sample moves at constant speed
    assert np.abs(geo.path.mean(axis=-2)).max() < 1e-9
    steps = cs.sphere_angle(geo.path[0, :-1], geo.path[0, 1:])[:, mask]
    np.testing.assert_allclose(steps, theta / geo.params.T, rtol=1e-9)


def test_masked_distance_is_the_limit_of_small_weights():
    """An independent second method: path straightening in C with the invalid samples'
    weight falling to 0 approaches the masked distance from above."""
    a, b = synthetic_face(0, n=100), synthetic_face(1, n=100)
    mask = gap_mask(5, 100, [(k, 10, 30) for k in range(5)])
    exact = cs.masked_distance(a.velocity, b.velocity, mask)
    prev = None
    for small in (1e-1, 1e-2, 1e-3):
        w, factor = cs.masked_weights(None, mask, small=small)
        d = cs.distance(a.velocity, b.velocity, w=w) * np.sqrt(factor)
        assert (d >= exact * (1 - 1e-9)).all()
        if prev is not None:
            assert (d <= prev).all()
        prev = d
    np.testing.assert_allclose(prev, exact, rtol=3e-3)


def test_close_with_free_samples_moves_only_the_free_ones():
    rng = np.random.default_rng(3)
    v = circle(60)[None] + 0.2 * rng.normal(size=(1, 60, 3))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    mask = np.ones((1, 60), dtype=bool)
    mask[0, 5:25] = False
    closed, ok = cs.close_with_free_samples(v, mask)
    assert ok.all()
    assert np.abs(closed.mean(axis=-2)).max() < 1e-10
    np.testing.assert_array_equal(closed[mask], v[mask])
    np.testing.assert_allclose(np.linalg.norm(closed, axis=-1), 1.0, atol=1e-12)
    one = np.ones((1, 60), dtype=bool)
    one[0, 7] = False
    assert not cs.close_with_free_samples(v, one)[1].any()     # one free sample cannot


# ------------------------------------------------------------------------------- faces

def test_gap_against_the_same_face_is_zero(faces):
    a = faces[0]
    gaps = [(2, 10, 22), (3, 10, 24), (4, 5, 30)]
    cut = with_gaps(a, gaps)
    assert (cs.sphere_angle(cut.velocity, a.velocity) > 1e-3).any()   # the gaps differ
    # a partial level's length holds its bridge's: the length term skips it
    cut.length[3] += 7.0
    d = fs.distance(a, cut)
    assert d.total == 0.0 and d.levels_used == 5
    np.testing.assert_array_equal(d.curve_distances, 0.0)
    # and without the mask the scrambled gaps count
    unmasked = fs.Face(levels=cut.levels, start=cut.start, velocity=cut.velocity,
                       length=cut.length)
    assert fs.distance(a, unmasked).total > 0


def test_symmetry_with_different_masks(faces):
    a = with_gaps(faces[0], [(3, 10, 22), (4, 0, 1)], scramble=False)
    # the start sample invalid is allowed here (the extraction never makes one)
    b = with_gaps(faces[1], [(3, 18, 30), (1, 40, 50)], scramble=False)
    ab, ba = fs.distance(a, b), fs.distance(b, a)
    assert ab.total == pytest.approx(ba.total, rel=1e-9)
    np.testing.assert_allclose(ab.curve_distances, ba.curve_distances, rtol=1e-9)
    # the masked levels follow the formula: samples valid in both, renormalised
    both = a.sample_mask()[3] & b.sample_mask()[3]
    theta = cs.sphere_angle(a.velocity[3], b.velocity[3])
    expected = math.sqrt(TWO_PI / 50 * np.sum(theta[both] ** 2) * 50 / both.sum())
    assert ab.curve_distances[3] == pytest.approx(expected, rel=1e-12)
    full = fs.distance(faces[0], faces[1]).curve_distances
    assert ab.curve_distances[0] == full[0] and ab.curve_distances[2] == full[2]
    # under a fitted metric (arc weights w_k): int w m theta^2 ds * int w ds / int w m ds
    rng = np.random.default_rng(5)
    arc = 0.3 + 2.0 * rng.random((5, 50))
    metric = fs.FaceMetric(weights=(1.0, 2.0, 0.5), level=0.5 + rng.random((3, 5)), arc=arc,
                           scale=(3.0, 0.5, 2.0), name="fitted")
    mab, mba = fs.distance(a, b, metric), fs.distance(b, a, metric)
    # the closed levels are straightened from either end, each stopping at its tolerance
    assert mab.total == pytest.approx(mba.total, rel=1e-8)
    assert mab.curve_distances[3] == mba.curve_distances[3]       # the masked level: exactly
    w = arc[3]
    expected = math.sqrt(TWO_PI / 50 * np.sum(w[both] * theta[both] ** 2) * w.sum()
                         / w[both].sum())
    assert mab.curve_distances[3] == pytest.approx(expected, rel=1e-12)
    # the length part skips level 3 (partial in both) and renormalises over the others
    lv = metric.level[2]
    keep = np.array([0, 2])                       # level 1 (b) and 4 (a) are partial too
    l2 = (a.max_level / 5) * lv.sum() / lv[keep].sum() * np.sum(
        lv[keep] * (a.length - b.length)[keep] ** 2)
    assert mab.length == pytest.approx(math.sqrt(l2), rel=1e-12)


def test_all_valid_masks_give_identical_numbers(faces):
    masked = [fs.Face(levels=f.levels, start=f.start, velocity=f.velocity, length=f.length,
                      attrs=dict(f.attrs), sample_valid=np.ones((5, 50), dtype=bool))
              for f in faces]
    for weights in (fs.DEFAULT_WEIGHTS, fs.FaceMetric(weights=(1, 2, 0.5),
                                                      level=np.ones((3, 5)),
                                                      arc=np.linspace(0.5, 2, 50)[None]
                                                      .repeat(5, 0))):
        d0, d1 = fs.distance(faces[0], faces[1], weights), fs.distance(masked[0], masked[1],
                                                                       weights)
        assert d0.total == d1.total
        np.testing.assert_array_equal(d0.curve_distances, d1.curve_distances)
        p0, p1 = fs.pairwise_distances(faces, weights=weights), fs.pairwise_distances(
            masked, weights=weights)
        for name in ("total", "start", "velocity", "length", "levels_used"):
            np.testing.assert_array_equal(getattr(p0, name), getattr(p1, name))
    g0, g1 = fs.geodesic(faces[0], faces[2]), fs.geodesic(masked[0], masked[2])
    np.testing.assert_array_equal(g0.curves.path, g1.curves.path)
    np.testing.assert_array_equal(bounds.lower_bounds(faces), bounds.lower_bounds(masked))


def test_pairwise_and_pairs_agree_with_distance(faces, monkeypatch):
    a = with_gaps(faces[0], [(3, 10, 30), (4, 10, 35)])
    b = with_gaps(faces[1], [(4, 20, 40)])
    c = with_gaps(faces[2], [(2, 0 + 5, 20)])
    group = [a, b, c, faces[3]]
    block = fs.pairwise_distances(group, chunk=3)
    pairs = fs.pair_distances(group, [[0, 1], [1, 2], [3, 0], [2, 2]])
    for i in range(4):
        for j in range(4):
            if i != j:
                d = fs.distance(group[i], group[j])
                # the closed levels are straightened in other batches (sums in another order)
                assert block.total[i, j] == pytest.approx(d.total, rel=1e-8)
                assert block.levels_used[i, j] == d.levels_used
    monkeypatch.setattr(fs, "_MASK_CHUNK", 2)          # masks formed two curve pairs at a time
    small = fs.pairwise_distances(group, chunk=3)
    np.testing.assert_array_equal(small.total, block.total)
    np.testing.assert_array_equal(small.levels_used, block.levels_used)
    assert pairs.total[0] == pytest.approx(block.total[0, 1], rel=1e-12)
    assert pairs.total[2] == pytest.approx(block.total[3, 0], rel=1e-12)
    assert pairs.total[3] == 0.0
    # level 4: a keeps 25 of 50 samples, b 30; in common fewer than half: missing for the pair
    assert block.levels_used[0, 1] == 4 and fs.distance(a, b).levels_used == 4
    assert np.isnan(fs.distance(a, b).curve_distances[4])


def test_geodesic_with_partial_levels(faces):
    a = with_gaps(faces[0], [(3, 10, 30)])
    b = faces[1]
    geo = fs.geodesic(a, b)
    d = fs.distance(a, b)
    assert geo.distance().total == pytest.approx(d.total, rel=1e-6)
    assert np.abs(geo.curves.path.mean(axis=-2)).max() < 1e-9     # every curve closed
    mid = geo.at(0.37)
    assert np.abs(mid.velocity.mean(axis=-2)).max() < 1e-8
    energy = geo.energy()
    assert energy[-1] <= energy[0] + 1e-12


def test_karcher_mean_with_partial_levels(faces):
    group = [with_gaps(faces[0], [(3, 10, 30), (4, 5, 25)]), with_gaps(faces[1], [(4, 30, 45)]),
             faces[2]]
    res = karcher_mean(group, max_iter=8)
    assert np.all(np.diff(res.variance) <= 1e-12)
    assert res.variance[-1] < res.variance[0]
    assert res.mean.sample_valid is not None and res.mean.sample_valid.all()
    assert np.abs(res.mean.velocity.mean(axis=-2)).max() < 1e-9
    assert variance(res.mean, group) == pytest.approx(res.variance[-1], rel=1e-6)
    np.testing.assert_allclose(res.distances ** 2,
                               [fs.distance(res.mean, f).total ** 2 for f in group], rtol=1e-5)


def test_bounds_refuse_partial_levels(faces):
    group = [with_gaps(faces[0], [(3, 10, 30)]), faces[1]]
    with pytest.raises(GeometryError, match="partial levels.*level 4 of 5"):
        bounds.lower_bounds(group)


# ------------------------------------------------------------------------------- stores

def test_stores_keep_the_mask(tmp_path, faces):
    from facegeo.io.store import read_face, read_faces, write_face, write_faces

    cut = with_gaps(faces[0], [(3, 10, 30), (4, 10, 35)])
    cut.attrs.update(subject="s0", expression="neutral", frame=np.eye(4).tolist(),
                     nose_tip=[0.0, 0.0, 0.0])
    write_face(tmp_path / "cut.zarr", cut)
    back = read_face(tmp_path / "cut.zarr")
    np.testing.assert_array_equal(back.sample_valid, cut.sample_valid)
    assert back.attrs["bridged_samples"] == [0, 0, 0, 20, 25]
    assert fs.distance(back, faces[1]).total == fs.distance(cut, faces[1]).total
    plain = faces[1]
    plain.attrs.update(subject="s1", expression="neutral", frame=np.eye(4).tolist(),
                       nose_tip=[0.0, 0.0, 0.0])
    write_face(tmp_path / "plain.zarr", plain)
    old = read_face(tmp_path / "plain.zarr")
    assert old.sample_valid is None and "bridged_samples" not in old.attrs
    write_faces(tmp_path / "faces.zarr", [cut, plain])
    both = read_faces(tmp_path / "faces.zarr")
    np.testing.assert_array_equal(both[0].sample_valid, cut.sample_valid)
    assert both[1].sample_valid.all()
    import zarr
    attrs = dict(zarr.open_consolidated(str(tmp_path / "faces.zarr"), mode="r").attrs)
    assert attrs["bridged_samples"] == [[0, 0, 0, 20, 25], [0] * 5]
    write_faces(tmp_path / "plain_faces.zarr", [plain])
    assert read_faces(tmp_path / "plain_faces.zarr")[0].sample_valid is None


# --------------------------------------------------------------------------- extraction

def _disc(n=5000, radius=60.0, seed=2):
    return disc(n, radius, seed=seed)


def _cut(mesh, keep_triangle):
    """`mesh` without the triangles where ``keep_triangle(centroids)`` is False, its unused
    vertices dropped."""
    from facegeo.mesh.base import Mesh

    c = mesh.vertices[mesh.triangles].mean(axis=1)
    tri = mesh.triangles[keep_triangle(c)]
    used, inverse = np.unique(tri, return_inverse=True)
    return Mesh(mesh.vertices[used], inverse.reshape(tri.shape), name=f"{mesh.name}-cut")


def test_a_wedge_cut_keeps_the_levels_beyond_as_partial():
    """A plane disc (distance = radius) with a wedge of 200-250 degrees removed beyond 25 mm:
    the levels beyond are open arcs; the cylindrical bridge is the missing arc itself, so the
    samples fall where the uncut disc's do and the invalid ones span the wedge."""
    from facegeo.curves.levels import extract_curves

    disc = _disc()
    ang = lambda c: np.degrees(np.arctan2(c[:, 1], c[:, 0])) % 360   # noqa: E731
    cut = _cut(disc, lambda c: ~((ang(c) > 200) & (ang(c) < 250)
                                 & (np.hypot(c[:, 0], c[:, 1]) > 25)))
    dist = lambda m: np.hypot(m.vertices[:, 0], m.vertices[:, 1])    # noqa: E731
    full = extract_curves(disc, dist(disc), 50.0, n_levels=5, n_samples=120, min_levels=1)
    old = extract_curves(cut, dist(cut), 50.0, n_levels=5, n_samples=120, min_levels=1)
    new = extract_curves(cut, dist(cut), 50.0, n_levels=5, n_samples=120, min_levels=1,
                         partial=True)
    assert full.all_valid and full.sample_valid is None
    np.testing.assert_array_equal(old.valid, [True, True, False, False, False])
    assert new.all_valid and new.attrs["partial_levels"] == 3
    assert new.attrs["bridges"] == {"mirror": 3, "cylinder": 0, "chord": 0}
    np.testing.assert_array_equal(new.partial_levels, [False, False, True, True, True])
    # the closed levels are exactly today's
    np.testing.assert_array_equal(new.points[:2], old.points[:2])
    np.testing.assert_array_equal(new.velocity[:2], old.velocity[:2])
    for k in (2, 3, 4):
        bad = ~new.sample_valid[k]
        # the bridged edges lie in the wedge (with one edge's slack at each end)
        mid = 0.5 * (new.points[k] + np.roll(new.points[k], -1, axis=0))
        a_bad = np.degrees(np.arctan2(mid[bad, 1], mid[bad, 0])) % 360
        assert (a_bad > 200 - 4).all() and (a_bad < 250 + 4).all()
        assert bad.sum() == pytest.approx(120 * 50 / 360, abs=2.5)
        # correspondence: the samples lie where the uncut disc's do (edges 1.5 to 3 mm)
        gap = np.linalg.norm(new.points[k] - full.points[k], axis=1)
        assert gap.max() < 1.0, gap.max()
        assert new.length[k] == pytest.approx(full.length[k], rel=2e-3)
    d = fs.distance(full, new)
    assert d.levels_used == 5 and np.nanmax(d.curve_distances) < 0.05
    # on a disc the cylindrical bridge is the missing arc too; the chord is shorter, and
    # the samples after it slide
    for bridge, offset in (("cylinder", 1.0), ("chord", None)):
        other = extract_curves(cut, dist(cut), 50.0, n_levels=5, n_samples=120, min_levels=1,
                               partial=True, bridge=bridge)
        assert other.attrs["bridges"][bridge] == 3
        gap = np.linalg.norm(other.points[4] - full.points[4], axis=1)
        if offset is not None:
            assert gap.max() < offset
        else:
            # a 50-degree chord is 3.2% shorter than its arc: 1.6 mm over the curve's 314 mm,
            # which the samples after the gap carry
            assert other.length[4] == pytest.approx(full.length[4] - 50 * (
                math.radians(50) - 2 * math.sin(math.radians(25))), rel=2e-3)
            assert gap.max() > 1.0
    # without partial levels the cut face keeps two levels only
    assert fs.distance(full, old).levels_used == 2


def test_a_chin_cut_and_the_end_of_the_scan():
    """A disc of 65 mm cut along y = -33: levels above 33 mm are one arc with a gap at the
    bottom (partial), a level beyond 65 mm is empty (missing, the scan ends), and a level with
    too little arc is missing; levels after a missing one are still tried."""
    from facegeo.curves.levels import extract_curves

    cut = _cut(_disc(radius=65.0), lambda c: c[:, 1] > -33)
    d = np.hypot(cut.vertices[:, 0], cut.vertices[:, 1])
    f = extract_curves(cut, d, 70.0, n_levels=7, n_samples=100, min_levels=1, partial=True)
    np.testing.assert_array_equal(f.valid, [True, True, True, True, True, True, False])
    np.testing.assert_array_equal(f.partial_levels, [False, False, False, True, True, True,
                                                     False])
    assert "empty" in f.attrs["missing_levels"][0] and "level 7" in f.attrs["missing_levels"][0]
    # the gap under the chin crosses x = 0: cylindrical (the ragged cut also splits off
    # small gaps, some of them mirrored)
    assert f.attrs["bridges"]["cylinder"] >= 3 and f.attrs["bridges"]["chord"] == 0
    for k, lam in ((3, 40.0), (4, 50.0), (5, 60.0)):
        missing_angle = 2 * math.acos(33.0 / lam)
        # the cut's edge is ragged by a triangle (about 2 mm): a few samples either way
        assert (~f.sample_valid[k]).sum() == pytest.approx(100 * missing_angle / TWO_PI, abs=4)
        mid = 0.5 * (f.points[k] + np.roll(f.points[k], -1, axis=0))[~f.sample_valid[k]]
        assert (mid[:, 1] < -33 + 3.0).all()          # the bridged edges span the cut's gap
    g = extract_curves(cut, d, 70.0, n_levels=7, n_samples=100, min_levels=1, partial=True,
                       min_valid_fraction=0.75)
    # seen: 81% of the circle at 40 mm, 73% at 50 mm, 69% at 60 mm
    np.testing.assert_array_equal(g.valid, [True, True, True, True, False, False, False])
    assert any("min_valid_fraction" in m for m in g.attrs["missing_levels"])
    with pytest.raises(LevelCurveError, match="need min_levels"):
        extract_curves(cut, d, 70.0, n_levels=7, partial=True)


def test_the_start_point_in_a_gap_makes_the_level_missing():
    from facegeo.curves.levels import extract_curves

    cut = _cut(_disc(), lambda c: ~((np.abs(c[:, 0]) < 8) & (c[:, 1] > 25)))
    d = np.hypot(cut.vertices[:, 0], cut.vertices[:, 1])
    f = extract_curves(cut, d, 50.0, n_levels=5, n_samples=100, min_levels=1, partial=True)
    np.testing.assert_array_equal(f.valid, [True, True, False, False, False])
    assert "start point" in f.attrs["missing_levels"][0]


def test_a_synthetic_face_with_a_cheek_hidden():
    """A synthetic scan, one cheek removed in the canonical frame (a yaw occlusion): today's
    levels stop at the cut; partial levels keep the levels beyond it, bridged by the mirrored
    cheek, their valid samples where the uncut face has them; the options are stored only
    when on."""
    from facegeo.curves.levels import critical_level
    from facegeo.curves.pipeline import CanonicalScan, CurveOptions, canonicalise, \
        face_from_canonical
    from facegeo.data.scanner import ScannerSettings
    from facegeo.data.synthetic import synth_scan
    from facegeo.mesh.preprocess import preprocess
    from facegeo.mesh.surface_distance import SurfaceDistance

    scan, _ = synth_scan(0, 1, "neutral", n_vertices=4000, scanner=ScannerSettings.none())
    canonical = canonicalise(preprocess(scan.mesh)[0])
    angle = lambda c: np.degrees(np.arctan2(c[:, 1], c[:, 0]))        # noqa: E731
    mesh = _cut(canonical.mesh, lambda c: ~((angle(c) > -60) & (angle(c) < 10)
                                           & (np.hypot(c[:, 0], c[:, 1]) > 30)))
    dist = SurfaceDistance(mesh).from_point(np.zeros(3))
    cut = CanonicalScan(mesh, dist, canonical.frame, canonical.nose_tip, canonical.landmarks,
                        critical_level(mesh, dist))
    options = {"n_levels": 10, "n_samples": 60, "max_level": 60.0, "min_levels": 1}
    full = face_from_canonical(canonical, CurveOptions(**options))
    before = face_from_canonical(cut, CurveOptions(**options))
    after = face_from_canonical(cut, CurveOptions(**options, partial_levels=True))
    assert full.all_valid and "partial_levels" not in full.attrs["parameters"]["curves"]
    assert after.attrs["parameters"]["curves"]["partial_levels"] is True
    kept = before.n_valid
    assert kept < 10 and after.all_valid
    np.testing.assert_array_equal(after.partial_levels[kept:], True)
    assert after.attrs["parameters"]["extraction"]["bridges"]["mirror"] >= 10 - kept
    for k in range(kept, 10):
        ok = after.sample_valid[k]
        assert 0.6 < ok.mean() < 0.95
        gap = np.linalg.norm(after.points[k][ok] - full.points[k][ok], axis=1)
        assert np.median(gap) < 1.0, (k, np.median(gap))   # mm (measured 0.3 to 0.8; edges 3 to 6)
    d_after, d_before = fs.distance(full, after), fs.distance(full, before)
    assert d_after.levels_used == 10 and d_before.levels_used == kept
    assert CurveOptions(**options).partial_levels is False
    with pytest.raises(Exception, match="partial_levels needs min_levels"):
        CurveOptions(n_levels=10, partial_levels=True).validate()
