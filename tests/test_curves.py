"""Level curves on analytic surfaces: sphere cap, plane disc, Gaussian-bump "nose"."""

from __future__ import annotations

import numpy as np
import pytest

from facegeo.curves.levels import (critical_level, extract_curves, isoline, isoline_samples,
                                   largest_valid_level, orient_and_start, winding_number)
from facegeo.core.errors import FacegeoError, LevelCurveError
from facegeo.geometry.face import Face
from facegeo.mesh.base import Mesh
from facegeo.mesh.surface_distance import SurfaceDistance
from facegeo.mesh.topology import MeshTopology
from helpers import SPHERE_R as R
from helpers import disc, sphere_cap, sphere_distance


# Gaussian bump "nose": z = A exp(-r^2 / (2 s^2)) - A; tip at the origin, the rest below.
BUMP_A, BUMP_S = 20.0, 15.0


def bump_height(r):
    return BUMP_A * np.exp(-r ** 2 / (2 * BUMP_S ** 2)) - BUMP_A


def bump_meridian():
    """(r, s): radius and meridian arc length from the tip (the geodesic distance: on a surface
    of revolution the meridians from the pole are shortest paths)."""
    r = np.linspace(0.0, 80.0, 80001)
    dz = -BUMP_A * r / BUMP_S ** 2 * np.exp(-r ** 2 / (2 * BUMP_S ** 2))
    ds = np.sqrt(1 + dz ** 2)
    s = np.r_[0.0, np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(r))]
    return r, s


def barycentric_eval(mesh: Mesh, field: np.ndarray, points: np.ndarray, tri: np.ndarray):
    """Interpolate a vertex field at points inside the given triangles; also return how far
    the points are from their triangles' planes and the smallest barycentric coordinate."""
    c = mesh.vertices[mesh.triangles[tri]]  # (N, 3, 3)
    e0, e1, w = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0], points - c[:, 0]
    gram = np.stack([np.stack([(e0 * e0).sum(1), (e0 * e1).sum(1)], -1),
                     np.stack([(e0 * e1).sum(1), (e1 * e1).sum(1)], -1)], -2)
    rhs = np.stack([(w * e0).sum(1), (w * e1).sum(1)], -1)
    uv = np.linalg.solve(gram, rhs[..., None])[..., 0]
    bary = np.c_[1 - uv.sum(1), uv]
    off = np.linalg.norm(np.einsum("ij,ijk->ik", bary, c) - points, axis=1)
    return (bary * field[mesh.triangles[tri]]).sum(1), off, bary.min(axis=1)


@pytest.fixture(scope="module")
def cap():
    mesh = sphere_cap(8000, seed=1)
    return mesh, sphere_distance(mesh.vertices)


@pytest.fixture(scope="module")
def cap_face(cap):
    mesh, d = cap
    return extract_curves(mesh, d, 80.0, n_levels=10, n_samples=100)


def test_isoline_lies_on_the_mesh_and_on_its_level(cap):
    mesh, d = cap
    topo = MeshTopology.of(mesh)
    for lam in (3.0, 8.0, 16.0, 25.0, 50.0, 80.0, 110.0):
        pts, tri = isoline_samples(mesh, d, lam, 200, topo)
        value, off, bmin = barycentric_eval(mesh, d, pts, tri)
        assert off.max() < 1e-9 and bmin.min() > -1e-9  # in the triangle
        np.testing.assert_allclose(value, lam, rtol=1e-9)  # on the PL level
        # and on the true level set of the sphere within 1% once the level is a few edge
        # lengths from the tip (h = 2.6 mm; the pole's neighbours lie 1.4 to 3.8 mm away):
        # the linear interpolation of the cone-shaped distance bows inwards by ~h^2 / (8 lam)
        # on each edge. Measured max error: 35% at 3 mm, 4.7% at 8 mm, 1.07% at 16 mm,
        # 0.54% at 25 mm, 0.13% at 50 mm.
        err = np.abs(sphere_distance(pts) - lam).max() / lam
        if lam >= 25.0:
            assert err < 0.01, (lam, err)
        elif lam >= 8.0:
            assert err < 0.07, (lam, err)


def test_face_closure_length_start_orientation(cap_face):
    f = cap_face
    assert isinstance(f, Face)
    assert f.velocity.shape == (10, 100, 3) and f.points.shape == (10, 100, 3)
    np.testing.assert_allclose(f.levels, 8.0 * np.arange(1, 11))
    np.testing.assert_allclose(np.linalg.norm(f.velocity, axis=2), 1.0, atol=1e-12)
    assert (np.linalg.norm(f.velocity.sum(axis=1), axis=1) / 100 < 1e-9).all()
    # length vs 2 pi R sin(lambda / R): the resampled polygon of the PL isoline is short by
    # O(h^2 / lambda^2) (h = 2.6 mm) plus the chords of 100 samples.
    analytic = 2 * np.pi * R * np.sin(f.levels / R)
    rel = (f.length - analytic) / analytic
    assert np.all(rel < 0) and np.all(rel > -0.012), rel
    assert np.all(np.abs(rel[2:]) < 0.002), rel  # levels >= 24 mm
    # start: on x = 0, forehead side, at the analytic height
    np.testing.assert_allclose(f.start, f.points[:, 0])
    assert np.abs(f.start[:, 0]).max() < 1e-12
    expected = np.c_[np.zeros(10), R * np.sin(f.levels / R), R * np.cos(f.levels / R) - R]
    miss = np.linalg.norm(f.start - expected, axis=1)
    assert (miss < 0.02 * f.levels).all() and (miss[2:] < 0.005 * f.levels[2:]).all(), miss
    # counter-clockwise seen from +z: winding +1, area vector along +z, first step towards -x
    for k in range(10):
        assert winding_number(f.points[k]) == 1
        area = 0.5 * np.cross(f.points[k], np.roll(f.points[k], -1, axis=0)).sum(axis=0)
        assert area[2] > 0
    assert (f.velocity[:, 0, 0] < -0.99).all()
    # uniform arc length: the resampled chords are equal to within the curvature effect
    chords = np.linalg.norm(np.roll(f.points, -1, axis=1) - f.points, axis=2)
    assert (chords.max(axis=1) / chords.min(axis=1) < 1.05).all()
    # reconstruction from (p, v, l) follows the points
    recon = f.curve_points()
    assert (np.linalg.norm(recon - f.points, axis=2).max(axis=1) < 0.01 * f.length).all()
    assert f.attrs["extraction"] == "isoline" and f.attrs["max_level"] == 80.0


def test_curves_do_not_depend_on_vertex_order_or_triangle_orientation(cap, cap_face):
    mesh, d = cap
    rng = np.random.default_rng(7)
    perm = rng.permutation(mesh.n_vertices)
    inv = np.argsort(perm)
    tri = inv[mesh.triangles][rng.permutation(mesh.n_triangles)][:, ::-1]  # flipped
    other = Mesh(mesh.vertices[perm], tri, name="shuffled")
    g = extract_curves(other, d[perm], 80.0, n_levels=10, n_samples=100)
    np.testing.assert_allclose(g.points, cap_face.points, atol=1e-9)
    np.testing.assert_allclose(g.velocity, cap_face.velocity, atol=1e-8)
    np.testing.assert_allclose(g.length, cap_face.length, rtol=1e-12)


def test_plane_disc_circles():
    mesh = disc(6000, 60.0, seed=2)
    d = np.linalg.norm(mesh.vertices[:, :2], axis=1)
    f = extract_curves(mesh, d, 50.0, n_levels=5, n_samples=200)
    # mean edge 1.5 mm, up to 5 mm: the PL isoline of the cone |x| lies inside the circle by
    # up to ~h^2 / (8 lam) (measured: 1.1% at 10 mm, 0.36% at 20 mm, 0.07% at 50 mm)
    np.testing.assert_allclose(f.length, 2 * np.pi * f.levels * np.cos(np.pi / 200), rtol=1e-2)
    radius = np.linalg.norm(f.points[..., :2], axis=2)
    err = np.abs(radius - f.levels[:, None]).max(axis=1) / f.levels
    assert err[0] < 0.02 and (err[1:] < 0.005).all(), err
    assert np.abs(f.points[..., 2]).max() == 0.0
    np.testing.assert_allclose(f.start[:, 1], f.levels, rtol=1e-2)


def test_gaussian_bump_nose_with_exact_distance():
    mesh = disc(6000, 70.0, seed=3, height=bump_height)
    r_tab, s_tab = bump_meridian()
    truth = np.interp(np.linalg.norm(mesh.vertices[:, :2], axis=1), r_tab, s_tab)
    d = SurfaceDistance(mesh, "exact").from_vertex(0)
    far = truth > 10
    assert np.abs(d[far] - truth[far]).max() / truth[far].min() < 0.01
    f = extract_curves(mesh, d, 60.0, n_levels=6, n_samples=150)
    radius = np.interp(f.levels, s_tab, r_tab)
    np.testing.assert_allclose(f.length, 2 * np.pi * radius, rtol=0.01)
    dist_at_points = np.interp(np.linalg.norm(f.points[..., :2], axis=2), r_tab, s_tab)
    err = np.abs(dist_at_points - f.levels[:, None]).max(axis=1) / f.levels
    # h = 2.4 mm; measured 1.5% at 10 mm, 0.4% at 20 mm, <= 0.22% beyond
    assert err[0] < 0.03 and (err[1:] < 0.01).all(), err
    np.testing.assert_allclose(f.start[:, 2], bump_height(radius), atol=0.3)


def test_heat_distance_isolines_on_the_sphere(cap):
    mesh, _ = cap
    d = SurfaceDistance(mesh, "heat").from_vertex(0)
    f = extract_curves(mesh, d, 100.0, n_levels=5, n_samples=100)
    err = np.abs(sphere_distance(f.points.reshape(-1, 3)).reshape(5, 100) - f.levels[:, None])
    # heat (t_coef 3) on this 8000-vertex irregular cap: measured max error 4.1% of the level
    # at 20 mm, 1.2-2.0% from 40 mm on (mean 2.3% at 20 mm, 0.9-1.4% beyond)
    assert (err.max(axis=1) < 0.05 * f.levels).all(), err.max(axis=1) / f.levels
    assert (err.max(axis=1)[1:] < 0.025 * f.levels[1:]).all(), err.max(axis=1) / f.levels


def test_strip_agrees_with_isoline(cap, cap_face):
    mesh, d = cap
    g = extract_curves(mesh, d, 80.0, n_levels=10, n_samples=100, method="strip")
    assert g.attrs["extraction"] == "strip" and g.attrs["strip_half_width"] > 0
    assert (np.linalg.norm(g.velocity.sum(axis=1), axis=1) / 100 < 1e-9).all()
    topo = MeshTopology.of(mesh)
    h = np.linalg.norm(np.ptp(mesh.vertices[topo.edges], axis=1), axis=1).mean()
    # the strip is a few edges wide and smoothing shortens it: rough agreement
    np.testing.assert_allclose(g.length[1:], cap_face.length[1:], rtol=0.02)
    assert abs(g.length[0] / cap_face.length[0] - 1) < 0.15
    dense = [isoline(mesh, d, lam, topo)[0] for lam in cap_face.levels]
    for k in range(10):
        gap = np.linalg.norm(g.points[k][:, None] - dense[k][None], axis=2).min(axis=1)
        assert gap.max() < 1.0 * h, (k, gap.max(), h)
    assert np.abs(g.start[:, 0]).max() < 1e-9 and (g.start[:, 1] > 0).all()
    assert all(winding_number(p) == 1 for p in g.points)


def test_boundary_breaks_the_level_and_auto_level_works():
    mesh = disc(3000, 50.0, seed=4)
    d = np.linalg.norm(mesh.vertices[:, :2], axis=1)
    crit = critical_level(mesh, d)
    assert crit.kind == "outer boundary" and abs(crit.level - 50.0) < 1e-9
    with pytest.raises(LevelCurveError) as info:
        extract_curves(mesh, d, 60.0, n_levels=6)
    e = info.value
    assert "level 5 of 6 (50.000 mm)" in str(e) and "outer boundary" in str(e)
    assert e.level == 50.0 and abs(e.suggested_max_level - 0.95 * 50.0) < 1e-9
    f = extract_curves(mesh, d, e.suggested_max_level, n_levels=6)
    g = extract_curves(mesh, d, "auto", n_levels=6)
    assert g.attrs["max_level_auto"] and g.max_level == pytest.approx(47.5)
    np.testing.assert_allclose(f.points, g.points)
    assert largest_valid_level(mesh, d) == pytest.approx(47.5)
    assert largest_valid_level(mesh, d, safety=1.0) == pytest.approx(50.0)


def holed_disc():
    mesh = disc(6000, 60.0, seed=5)
    centroid = mesh.vertices[mesh.triangles].mean(axis=1)
    keep = np.linalg.norm(centroid[:, :2] - [0.0, 30.0], axis=1) > 6.0
    used = np.unique(mesh.triangles[keep])
    remap = np.full(mesh.n_vertices, -1)
    remap[used] = np.arange(len(used))
    return Mesh(mesh.vertices[used], remap[mesh.triangles[keep]], name="holed-disc")


def test_hole_breaks_the_level():
    mesh = holed_disc()
    d = SurfaceDistance(mesh, "exact").from_vertex(int(np.argmin(
        np.linalg.norm(mesh.vertices, axis=1))))
    crit = critical_level(mesh, d)
    assert crit.kind == "hole" and 22.0 < crit.level < 25.0
    assert np.linalg.norm(crit.point[:2] - [0, 30]) < 7.0
    with pytest.raises(LevelCurveError, match="boundary of a hole") as info:
        extract_curves(mesh, d, 40.0, n_levels=8)
    assert info.value.suggested_max_level == pytest.approx(0.95 * crit.level)
    # the level set itself, just above the critical level, reaches the hole
    with pytest.raises(LevelCurveError, match="reaches a hole in the mesh"):
        isoline(mesh, d, crit.level * (1 + 1e-9))
    isoline(mesh, d, crit.level * (1 - 1e-9))
    f = extract_curves(mesh, d, "auto", n_levels=8)
    assert f.max_level == pytest.approx(0.95 * crit.level)


def test_missing_levels_beyond_the_rim_keep_the_levels_below():
    """With min_levels, levels beyond the rim are missing (not an error): the valid ones equal
    a strict extraction of the same levels, the missing ones hold finite placeholders."""
    mesh = disc(3000, 50.0, seed=4)
    d = np.linalg.norm(mesh.vertices[:, :2], axis=1)
    f = extract_curves(mesh, d, 60.0, n_levels=6, min_levels=3)
    np.testing.assert_array_equal(f.valid, [True, True, True, True, False, False])
    assert f.attrs["valid_levels"] == 4 and "outer boundary" in f.attrs["missing_reason"]
    assert "level 5 (50.000 mm)" in f.attrs["missing_reason"]
    for arr in (f.start, f.velocity, f.length, f.points):
        assert np.isfinite(arr).all()
    # placeholders: copies of the last valid level
    np.testing.assert_array_equal(f.points[4], f.points[3])
    np.testing.assert_array_equal(f.velocity[5], f.velocity[3])
    strict = extract_curves(mesh, d, 40.0, n_levels=4)  # the same four levels, 10..40 mm
    np.testing.assert_allclose(f.points[:4], strict.points, atol=1e-9)
    np.testing.assert_allclose(f.length[:4], strict.length, atol=1e-9)
    assert strict.all_valid and strict.attrs["min_levels"] is None
    with pytest.raises(LevelCurveError, match="only 4 of 6 levels") as info:
        extract_curves(mesh, d, 60.0, n_levels=6, min_levels=5)
    assert info.value.suggested_max_level == pytest.approx(47.5)
    with pytest.raises(LevelCurveError, match="min_levels must be"):
        extract_curves(mesh, d, 60.0, n_levels=6, min_levels=7)


def test_missing_levels_at_a_hole():
    mesh = holed_disc()
    d = SurfaceDistance(mesh, "exact").from_vertex(int(np.argmin(
        np.linalg.norm(mesh.vertices, axis=1))))
    crit = critical_level(mesh, d)
    f = extract_curves(mesh, d, 40.0, n_levels=8, min_levels=2)
    expected = f.levels < crit.level
    np.testing.assert_array_equal(f.valid, expected)
    assert "boundary of a hole" in f.attrs["missing_reason"]


def test_critical_level_is_exact_for_a_saddle():
    """A field with a bump: the growing disc flows round it and closes behind it (a saddle);
    above the saddle the level set has two loops, one round the bump's maximum (an island,
    dropped) and the curve round the tip (kept)."""
    mesh = disc(6000, 60.0, seed=6)
    xy = mesh.vertices[:, :2]
    d = np.linalg.norm(xy, axis=1) + 8.0 * np.exp(-((xy - [25.0, 0]) ** 2).sum(1) / 18.0)
    crit = critical_level(mesh, d, interior=True)
    assert crit.kind == "saddle" and 25.0 < crit.point[0] < 40.0 and crit.level < 40.0
    # interior critical points do not break levels: only the rim at 60 mm does
    assert critical_level(mesh, d).kind == "outer boundary"
    topo = MeshTopology.of(mesh)
    below, _ = isoline(mesh, d, crit.level * (1 - 1e-9), topo)
    above, _ = isoline(mesh, d, crit.level * (1 + 1e-6), topo)
    assert winding_number(below) in (1, -1) and winding_number(above) in (1, -1)
    # the kept loop goes round the tip; the island round the bump's maximum is not in it
    assert np.linalg.norm(above[:, :2] - [25.0, 0.0], axis=1).min() > 1.0
    lam = 0.5 * (crit.level + 45.0)
    ring, _ = isoline(mesh, d, lam, topo)
    r = np.linalg.norm(ring[:, :2], axis=1)
    far = np.linalg.norm(ring[:, :2] - [25.0, 0], axis=1) > 15.0
    np.testing.assert_allclose(r[far], lam, rtol=0.02)   # d = |xy| away from the bump
    f = extract_curves(mesh, d, 45.0, n_levels=9)
    assert all(winding_number(p) == 1 for p in f.points)
    g = extract_curves(mesh, d, 45.0, n_levels=9, method="strip")
    np.testing.assert_allclose(g.length[-3:], f.length[-3:], rtol=0.05)
    # every level below the critical one extracts as one loop
    for lam in np.linspace(1.0, crit.level * 0.999, 40):
        pts, _ = isoline(mesh, d, lam, topo)
        assert winding_number(pts) in (1, -1)


def test_tip_on_the_boundary():
    mesh = disc(2000, 50.0, seed=7)
    rim = int(np.argmax(mesh.vertices[:, 0]))
    d = np.linalg.norm(mesh.vertices - mesh.vertices[rim], axis=1)
    assert critical_level(mesh, d).kind == "tip on boundary"
    with pytest.raises(LevelCurveError, match="nose tip lies on the mesh boundary"):
        extract_curves(mesh, d, "auto")


def test_bad_inputs(cap):
    mesh, d = cap
    with pytest.raises(LevelCurveError, match="shape"):
        extract_curves(mesh, d[:-1], 50.0)
    bad = d.copy()
    bad[3] = np.nan
    with pytest.raises(LevelCurveError, match="non-finite"):
        extract_curves(mesh, bad, 50.0)
    with pytest.raises(LevelCurveError, match="unknown extraction"):
        extract_curves(mesh, d, 50.0, method="marching")
    with pytest.raises(LevelCurveError, match="n_samples"):
        extract_curves(mesh, d, 50.0, n_samples=2)
    with pytest.raises(LevelCurveError, match="n_levels"):
        extract_curves(mesh, d, 50.0, n_levels=0)
    for max_level in (-1.0, "big", None):
        with pytest.raises(LevelCurveError, match="max_level"):
            extract_curves(mesh, d, max_level)
    with pytest.raises(LevelCurveError, match="no triangles"):
        extract_curves(Mesh(mesh.vertices, np.zeros((0, 3), int)), d, 50.0)
    # not in the canonical frame: the tip is not at the origin
    moved = Mesh(mesh.vertices + [300.0, 0, 0], mesh.triangles)
    with pytest.raises(LevelCurveError, match="not in the canonical frame"):
        extract_curves(moved, d, 50.0)
    # a strip polygon that does not wind round the z axis
    with pytest.raises(LevelCurveError, match="winds 0 times"):
        orient_and_start(moved.vertices[:10] * [1, 0.01, 1], "strip")
    with pytest.raises(LevelCurveError, match="empty"):
        isoline(mesh, d, 1e4)
    assert issubclass(LevelCurveError, FacegeoError)


def test_synthetic_face_curves():
    synth = pytest.importorskip("facegeo.data.synthetic")
    mesh, tip, _ = synth.synth_face(synth.Identity(), n_vertices=12000)
    face = Mesh(mesh.vertices - tip, mesh.triangles, name="synth")  # already aligned
    d = SurfaceDistance(face).from_point(np.zeros(3))
    crit = critical_level(face, d)
    assert crit.kind == "outer boundary"
    f = extract_curves(face, d, "auto", n_levels=12, n_samples=120)
    assert f.max_level == pytest.approx(0.95 * crit.level)
    assert (np.linalg.norm(f.velocity.sum(axis=1), axis=1) / 120 < 1e-9).all()
    assert np.abs(f.start[:, 0]).max() < 1e-9 and (f.start[:, 1] > 0).all()
    assert all(winding_number(p) == 1 for p in f.points)
    assert np.all(np.diff(f.length) > 0)
    # on the mesh and on the PL level
    topo = MeshTopology.of(face)
    for lam in f.levels[::3]:
        pts, tri = isoline_samples(face, d, lam, 120, topo)
        value, off, _ = barycentric_eval(face, d, pts, tri)
        assert off.max() < 1e-9
        np.testing.assert_allclose(value, lam, rtol=1e-9)
    # the face is mirror-symmetric about x = 0: mirrored and reversed from the same start,
    # each curve falls back on itself (up to the asymmetry of the random sampling)
    mirrored = f.points[:, (-np.arange(120)) % 120] * [-1.0, 1.0, 1.0]
    gap = np.linalg.norm(mirrored - f.points, axis=2).max(axis=1)
    assert (gap < 0.5).all(), gap  # mm; measured 0.07-0.29 mm (mean edge 2.4 mm)
    # the paper's strip agrees roughly beyond the first levels (a few edges from the tip;
    # measured: 8% short at the first level, within 1.7% from the third on)
    g = extract_curves(face, d, f.max_level, n_levels=12, n_samples=120, method="strip")
    np.testing.assert_allclose(g.length[2:], f.length[2:], rtol=0.03)


def test_isoline_samples_orient_like_extract_curves():
    """`isoline_samples` orients intrinsically, as `extract_curves` does: the same samples."""
    synth = pytest.importorskip("facegeo.data.synthetic")
    mesh, tip, _ = synth.synth_face(synth.Identity(), n_vertices=6000)
    face = Mesh(mesh.vertices - tip, mesh.triangles, name="synth")
    d = SurfaceDistance(face).from_point(np.zeros(3))
    f = extract_curves(face, d, 60.0, n_levels=6, n_samples=80)
    topo = MeshTopology.of(face)
    for k, lam in enumerate(f.levels):
        pts, _ = isoline_samples(face, d, lam, 80, topo)
        np.testing.assert_allclose(pts, f.points[k], atol=1e-9)
