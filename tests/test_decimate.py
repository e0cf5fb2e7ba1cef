"""Tests of the decimation of dense scans (`facegeo.mesh._kernels.decimate`, through
`facegeo.mesh.preprocess._decimate`), the density floor `min_edge_length` and the
main-component choice of `facegeo.mesh.preprocess`."""

from __future__ import annotations

import numpy as np
import pytest

from facegeo.core._open3d import open3d
from facegeo.core.errors import PreprocessError
from facegeo.core.tolerances import PREPROCESS_DECIMATE_BELOW
from facegeo.data.synthetic import synth_scan
from facegeo.mesh import preprocess as pp
from facegeo.mesh.base import Mesh
from facegeo.mesh.preprocess import PreprocessOptions, preprocess
from facegeo.mesh.topology import (ClosestPoints, boundary_loops, edge_table,
                                   nonmanifold_vertices)
from helpers import SPHERE_R, grid_mesh, sphere_cap


def _median_edge(V, F):
    E = edge_table(F, len(V)).edges
    return float(np.median(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)))


def _check_manifold(V, F):
    t = edge_table(F, len(V))
    assert t.count.max() <= 2
    assert not nonmanifold_vertices(F, len(V), t).any()
    assert len(np.unique(F.ravel())) == len(V)          # compacted
    a = np.sort(F, axis=1)
    assert (a[:, 0] != a[:, 1]).all() and (a[:, 1] != a[:, 2]).all()


def _plane(spacing=0.4, size=40.0, jitter=0.3, hole=True):
    t = np.arange(0.0, size + 1e-9, spacing)
    k = len(t)
    h = (k // 3, k // 3 + k // 6, k // 2, k // 2 + k // 8) if hole else None
    V, F = grid_mesh(t, t, jitter=jitter, hole=h)
    V, F, _ = pp._topology.compact(V, F)
    return V, F


def test_plane_decimated_to_the_target_keeps_its_border_and_hole():
    V, F = _plane()
    target = 2.0
    Vd, Fd, k = pp._decimate(V, F, target)
    assert k > 0.8 * len(V) * (1 - (0.4 / target) ** 2 * 2)  # most vertices went
    _check_manifold(Vd, Fd)
    assert len(boundary_loops(Fd, len(Vd))) == len(boundary_loops(F, len(V))) == 2
    assert abs(_median_edge(Vd, Fd) / target - 1) < 0.2
    assert np.abs(Vd[:, 2]).max() == 0.0                   # midpoints of a plane stay on it
    # boundary vertices are input boundary vertices, unmoved (the square's corners too)
    def boundary_points(V, F):
        t = edge_table(F, len(V))
        return V[np.unique(t.edges[t.count == 1].ravel())]

    before = {tuple(p) for p in boundary_points(V, F)}
    after = boundary_points(Vd, Fd)
    assert all(tuple(p) in before for p in after)
    for corner in ([0, 0], [0, 40], [40, 0], [40, 40]):
        assert np.isclose(after[:, :2], corner).all(1).sum() == 1


def test_sphere_decimated_vertices_stay_on_the_sphere():
    m = sphere_cap(20000, seed=1)
    V, F = m.vertices, m.triangles.astype(np.int64)
    med = _median_edge(V, F)
    target = 4.0 * med
    Vd, Fd, k = pp._decimate(V, F, target)
    _check_manifold(Vd, Fd)
    assert len(boundary_loops(Fd, len(Vd))) == 1
    assert abs(_median_edge(Vd, Fd) / target - 1) < 0.2
    r = np.linalg.norm(Vd - np.array([0.0, 0.0, -SPHERE_R]), axis=1)
    # midpoints of chords: inside the sphere by at most (4/3 target)^2 / (8 R) per level
    assert np.abs(r - SPHERE_R).max() < (4.0 / 3.0 * target) ** 2 / SPHERE_R
    d = np.linalg.norm(ClosestPoints(V, F)(Vd) - Vd, axis=1)
    assert d.max() < 0.5 * (4.0 / 3.0 * target) ** 2 / SPHERE_R


def test_decimation_is_deterministic_and_leaves_a_coarse_mesh_alone():
    V, F = _plane(hole=False)
    a = pp._decimate(V, F, 2.0)
    b = pp._decimate(V.copy(), F.copy(), 2.0)
    assert a[2] == b[2]
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
    # nothing shorter than 4/5 of the target: nothing collapses, same arrays
    Vc, Fc, k = pp._decimate(V, F, 0.4 / 0.8 * 0.5)
    assert k == 0 and Vc.tobytes() == V.tobytes() and Fc.tobytes() == F.tobytes()


def test_nonmanifold_vertex_is_kept_and_so_are_the_two_fans():
    # two dense squares touching at one corner vertex (a bowtie): that vertex never moves
    V1, F1 = _plane(size=10.0, hole=False, jitter=0.0)
    V2 = V1 + np.array([10.0, 10.0, 0.0])
    V = np.concatenate([V1, V2])
    F = np.concatenate([F1, F1 + len(V1)])
    corner = int(np.flatnonzero(np.isclose(V1, [10.0, 10.0, 0.0]).all(1))[0])
    other = len(V1) + int(np.flatnonzero(np.isclose(V1, [0.0, 0.0, 0.0]).all(1))[0])
    F[F == other] = corner
    V, F, _ = pp._topology.compact(V, F)
    assert nonmanifold_vertices(F, len(V)).sum() == 1
    Vd, Fd, k = pp._decimate(V, F, 2.0)
    assert k > 0
    assert np.isclose(Vd, [10.0, 10.0, 0.0]).all(1).sum() == 1
    assert nonmanifold_vertices(Fd, len(Vd)).sum() == 1
    assert edge_table(Fd, len(Vd)).count.max() <= 2


def test_main_component_is_the_one_open3d_keeps():
    # three sheets of different areas, in an order where the largest is not the first
    parts = []
    for size, offset in ((10.0, 0.0), (30.0, 50.0), (20.0, 100.0)):
        t = np.arange(0.0, size + 1e-9, 2.0)
        V, F = grid_mesh(t, t, jitter=0.2, seed=int(size))
        parts.append((V + offset, F))
    n = np.cumsum([0] + [len(p[0]) for p in parts])
    V = np.concatenate([p[0] for p in parts])
    F = np.concatenate([p[1] + n[i] for i, p in enumerate(parts)])
    F = F[np.random.default_rng(3).permutation(len(F))]
    o3d = open3d()
    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(V),
                                  o3d.utility.Vector3iVector(F.astype(np.int32)))
    ids, _, areas = m.cluster_connected_triangles()
    keep = np.asarray(ids) == int(np.argmax(np.asarray(areas)))
    Vr, Fr, _ = pp._topology.compact(V, F[keep])
    Vo, Fo, removed, removed_tris = pp._main_component(V, F)
    assert removed == 2 and removed_tris == int((~keep).sum())
    assert Vo.tobytes() == Vr.tobytes() and Fo.tobytes() == Fr.tobytes()


def test_scan_above_the_floor_is_unchanged_byte_for_byte():
    mesh = synth_scan(0, 1, "neutral", n_vertices=10000)[0].mesh
    a, sa = preprocess(mesh)
    b, sb = preprocess(mesh, PreprocessOptions(min_edge_length=None))
    assert sa["target_edge_length"] == sb["target_edge_length"] > 2.0
    assert sa["decimation"]["collapses"] == 0
    assert a.vertices.tobytes() == b.vertices.tobytes()
    assert a.triangles.tobytes() == b.triangles.tobytes()


def test_dense_scan_is_brought_to_the_floor():
    mesh = synth_scan(3, 1, "smile", n_vertices=60000)[0].mesh
    out, s = preprocess(mesh)
    assert s["edge_length_before"]["median"] < PREPROCESS_DECIMATE_BELOW * 2.0
    assert s["target_edge_length"] == 2.0
    assert s["decimation"]["collapses"] > 0.5 * mesh.n_vertices
    assert abs(s["edge_length_after"]["median"] / 2.0 - 1) < 0.2
    assert s["boundary_loops"] == 1
    _check_manifold(out.vertices, out.triangles.astype(np.int64))
    again, _ = preprocess(mesh)
    assert again.vertices.tobytes() == out.vertices.tobytes()
    # without filling and smoothing, the vertices lie on the (noisy) scanned surface to
    # within its noise and the chord error of 2-2.7 mm edges
    bare, _ = preprocess(mesh, PreprocessOptions(fill_holes=False, smooth=False))
    d = np.linalg.norm(ClosestPoints(mesh.vertices, mesh.triangles)(bare.vertices)
                       - bare.vertices, axis=1)
    assert np.median(d) < 0.06 and np.percentile(d, 99) < 0.3


def test_bad_min_edge_length_raises():
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(PreprocessError, match="min_edge_length"):
            preprocess(Mesh(np.eye(3), np.array([[0, 1, 2]]), name="m"),
                       PreprocessOptions(min_edge_length=bad))
