"""facegeo.mesh.topology: edges, half-edges, normals, boundary loops, fans, closest points."""

import numpy as np
import pytest

from facegeo.mesh import topology as tp
from facegeo.mesh.base import Mesh
from helpers import grid_mesh


def octahedron():
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                  [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return V, F


def test_edge_table_counts_and_numbering():
    V, F = grid_mesh(range(5), range(4))
    t = tp.edge_table(F, len(V))
    # Euler characteristic of a disc
    assert len(V) - len(t.edges) + len(F) == 1
    assert (t.edges[:, 0] < t.edges[:, 1]).all()
    np.testing.assert_array_equal(t.edges, np.unique(np.sort(
        np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0))
    src, dst = tp.half_edges(F)
    np.testing.assert_array_equal(np.sort(np.stack([src, dst], 1), axis=1), t.edges[t.he2e])
    # boundary edges: the rim of a 4 x 3 cell grid
    assert int(t.boundary.sum()) == 2 * (4 + 3)
    assert set(np.unique(t.count)) == {1, 2}
    np.testing.assert_array_equal(Mesh(V, F).edges(), t.edges)


def test_twins_are_an_involution_between_opposite_half_edges():
    V, F = grid_mesh(range(4), range(4))
    twin = tp.twins(F)
    src, dst = tp.half_edges(F)
    has = twin >= 0
    np.testing.assert_array_equal(twin[twin[has]], np.flatnonzero(has))
    np.testing.assert_array_equal(src[twin[has]], dst[has])
    assert (~has).sum() == tp.edge_table(F).boundary.sum()
    # a flipped triangle has no twins across its edges
    F2 = F.copy()
    F2[0] = F2[0, ::-1]
    assert (tp.twins(F2)[:3] == -1).all()


def test_vertex_normals_analytic():
    V, F = octahedron()
    np.testing.assert_allclose(tp.vertex_normals(V, F), V, atol=1e-15)
    np.testing.assert_allclose(tp.vertex_normals(V, F[:, ::-1]), -V, atol=1e-15)
    V, F = grid_mesh(range(3), range(3))
    np.testing.assert_allclose(tp.vertex_normals(V, F), np.tile([0, 0, 1.0], (len(V), 1)))
    V2 = np.vstack([V, [[5, 5, 5]]])            # an unused vertex gets a zero normal
    assert (tp.vertex_normals(V2, F)[-1] == 0).all()


def _check_loop(F, loop):
    """Consecutive loop vertices are joined by a boundary half-edge in loop direction."""
    src, dst = tp.half_edges(F)
    t = tp.edge_table(F)
    b = t.count[t.he2e] == 1
    directed = set(zip(src[b].tolist(), dst[b].tolist()))
    for u, v in zip(loop, np.roll(loop, -1)):
        assert (int(u), int(v)) in directed


def test_boundary_loops_disc_and_annulus():
    V, F = grid_mesh(range(6), range(6))
    (loop,) = tp.boundary_loops(F, len(V))
    assert len(loop) == 20 and loop[0] == loop.min()
    _check_loop(F, loop)
    # counter-clockwise mesh: the boundary runs counter-clockwise (positive signed area)
    p = V[loop]
    area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    assert area == pytest.approx(25.0)
    V, F = grid_mesh(range(7), range(7), hole=(2, 4, 2, 4))
    loops = tp.boundary_loops(Mesh(V, F))
    assert [len(lp) for lp in loops] == [24, 8]     # largest first
    for lp in loops:
        _check_loop(F, lp)
    p = V[loops[1]]
    area = 0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
    assert area == pytest.approx(-4.0)               # the hole runs the other way
    assert tp.boundary_loops(*octahedron()[1:]) == []


def test_pinched_vertex_belongs_to_each_loop_and_is_non_manifold():
    # two fans (squares of two triangles) sharing only vertex 0
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [-1, 0, 0], [-1, -1, 0], [0, -1, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 4, 5], [0, 5, 6]])
    loops = tp.boundary_loops(F, len(V))
    assert len(loops) == 2
    assert all(lp[0] == 0 and list(lp).count(0) == 1 and len(lp) == 4 for lp in loops)
    for lp in loops:
        _check_loop(F, lp)
    nm = tp.nonmanifold_vertices(F, len(V))
    np.testing.assert_array_equal(np.flatnonzero(nm), [0])
    np.testing.assert_array_equal(tp.fan_count(F, len(V)), [2, 1, 1, 1, 1, 1, 1])
    comp = tp.boundary_components(F, len(V))
    assert set(comp.tolist()) == {0}                # one component through the pinch
    topo = tp.MeshTopology.of(Mesh(V, F))
    np.testing.assert_array_equal(topo.nonmanifold_vertex, nm)


def test_open_fan_is_one_loop_through_its_centre():
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [1, 1, 0]], float)
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4]])   # a fan round 4, open between 3 and 0
    (loop,) = tp.boundary_loops(F, len(V))
    _check_loop(F, loop)
    np.testing.assert_array_equal(loop, [0, 1, 2, 3, 4])
    assert not tp.nonmanifold_vertices(F, len(V)).any()


def test_non_manifold_edge_flagged_and_open_chains_left_out():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])   # edge (0, 1) on three triangles
    nm = tp.nonmanifold_vertices(F, len(V))
    assert nm[0] and nm[1] and not nm[2:].any()
    for lp in tp.boundary_loops(F, len(V)):
        _check_loop(F, lp)


def test_loop_length_of_the_rim_of_a_grid():
    V, F = grid_mesh(range(5), np.linspace(0.0, 6.0, 4))   # a 4 x 6 mm rectangle
    (rim,) = tp.boundary_loops(F, len(V))
    assert tp.loop_length(V, rim) == pytest.approx(2 * (4 + 6))
    assert tp.loop_length(V, [0, 1]) == pytest.approx(2 * 2.0)   # there and back


def test_boundary_vertices_of_a_grid_and_a_closed_surface():
    V, F = grid_mesh(range(5), range(4))
    b = tp.boundary_vertices(F, len(V))
    x, y = V[b, 0], V[b, 1]
    assert len(b) == 2 * (5 + 4) - 4
    assert ((x == 0) | (x == 4) | (y == 0) | (y == 3)).all()
    assert len(tp.boundary_vertices(*octahedron()[1:])) == 0


def test_compact_drops_unused_vertices_and_keeps_the_order():
    V, F = grid_mesh(range(3), range(3))
    # put an unused vertex before every used one: the used ones are the odd rows
    padded = np.repeat(V, 2, axis=0)
    padded[0::2] = 99.0
    Fp = 2 * F + 1
    Vc, Fc, kept = tp.compact(padded, Fp)
    np.testing.assert_array_equal(kept, 2 * np.arange(len(V)) + 1)
    np.testing.assert_array_equal(Vc, V)
    np.testing.assert_array_equal(Fc, F)
    assert Fc.dtype == np.int64
    # nothing to drop: the same arrays
    Vc, Fc, kept = tp.compact(V, F)
    np.testing.assert_array_equal(Vc, V)
    np.testing.assert_array_equal(Fc, F)
    np.testing.assert_array_equal(kept, np.arange(len(V)))


def test_vertex_and_triangle_components():
    V, F = grid_mesh(range(3), range(3))
    n = len(V)
    # a second copy of the grid, shifted, and one unused vertex at the end
    F2 = np.concatenate([F, F + n])
    count, labels = tp.vertex_components(F2, 2 * n + 1)
    assert count == 2
    np.testing.assert_array_equal(labels, np.r_[np.zeros(n), np.ones(n), -1])
    assert len(np.unique(tp.triangle_components(F2))) == 2
    # two triangles sharing only a vertex: one vertex component, two triangle components
    Fv = np.array([[0, 1, 2], [0, 3, 4]])
    assert tp.vertex_components(Fv, 5)[0] == 1
    lab = tp.triangle_components(Fv)
    assert lab[0] != lab[1]


def test_lumped_mass_adds_up_to_the_area():
    V, F = grid_mesh(range(5), range(4))
    V = V * [2.0, 3.0, 0.0]                       # cells of 2 x 3 mm
    mass = tp.lumped_mass(V, F)
    assert mass.sum() == pytest.approx(4 * 3 * 6.0)
    # an interior vertex of a regular grid carries six triangles of 3 mm^2, a third each
    inner = (V[:, 0] > 0) & (V[:, 0] < 8) & (V[:, 1] > 0) & (V[:, 1] < 9)
    np.testing.assert_allclose(mass[inner], 6 * 3.0 / 3)
    assert tp.lumped_mass(np.vstack([V, [[9, 9, 9]]]), F)[-1] == 0


def test_cotan_laplacian_is_exact_on_linear_functions():
    rng = np.random.default_rng(3)
    V, F = grid_mesh(range(7), range(6))
    inner = (V[:, 0] > 0) & (V[:, 0] < 6) & (V[:, 1] > 0) & (V[:, 1] < 5)
    V = V.copy()
    V[inner, :2] += rng.uniform(-0.2, 0.2, (int(inner.sum()), 2))   # irregular, still planar
    L = tp.cotan_laplacian(V, F)
    np.testing.assert_allclose((L - L.T).toarray(), 0, atol=1e-12)
    np.testing.assert_allclose(L @ np.ones(len(V)), 0, atol=1e-12)
    f = 2.0 * V[:, 0] - 0.5 * V[:, 1] + 1.0
    # a linear function is discretely harmonic at interior vertices, and its Dirichlet
    # energy f^T L f is |grad f|^2 times the area
    np.testing.assert_allclose((L @ f)[inner], 0, atol=1e-10)
    assert f @ (L @ f) == pytest.approx((2.0 ** 2 + 0.5 ** 2) * 6 * 5)
    assert np.linalg.eigvalsh(L.toarray()).min() > -1e-10


def test_uniform_laplacian_is_degree_minus_adjacency():
    V, F = grid_mesh(range(4), range(4))
    L = tp.uniform_laplacian(F, len(V)).toarray()
    E = tp.edges(F)
    deg = np.bincount(E.ravel(), minlength=len(V))
    np.testing.assert_array_equal(np.diag(L), deg)
    np.testing.assert_array_equal(L.sum(axis=1), 0)
    off = -L[E[:, 0], E[:, 1]]
    np.testing.assert_array_equal(off, 1)
    assert (L != 0).sum() == len(V) + 2 * len(E)


def test_closest_points_on_a_square():
    V, F = grid_mesh(range(3), range(3))
    P = np.array([[0.5, 0.7, 3.0], [1.2, 1.9, -2.0], [-1.0, 1.0, 0.5]])
    want = np.array([[0.5, 0.7, 0.0], [1.2, 1.9, 0.0], [0.0, 1.0, 0.0]])
    np.testing.assert_allclose(tp.closest_points(V, F, P), want, atol=1e-5)
    np.testing.assert_allclose(tp.ClosestPoints(V, F)(P), want, atol=1e-5)


def test_numpy_and_compiled_edge_tables_agree(monkeypatch):
    """`edge_table` and `adjacency` use numpy until the numba kernels are loaded; both paths
    give the same arrays (shuffled grid with a hole, plus a non-manifold fin and an edge
    with two equally oriented triangles)."""
    V, F = grid_mesh(range(17), range(13), hole=(4, 7, 3, 6))
    F = F[np.random.default_rng(2).permutation(len(F))]
    F = np.concatenate([F, [[0, 1, 221], [0, 1, 222], [14, 15, 223]]])
    n = 230
    monkeypatch.setattr(tp, "_FORCE_KERNELS", False)
    monkeypatch.delitem(__import__("sys").modules, "facegeo.mesh._kernels", raising=False)
    a = tp.edge_table(F, n)
    Aa = tp.adjacency(a.edges, n)
    monkeypatch.setattr(tp, "_FORCE_KERNELS", True)
    b = tp.edge_table(F, n)
    Ab = tp.adjacency(b.edges, n)
    for x, y in ((a.edges, b.edges), (a.he2e, b.he2e), (a.count, b.count)):
        assert x.dtype == y.dtype == np.int64 and np.array_equal(x, y)
    assert a.count.max() == 3 and (a.count == 1).any()
    assert (Aa != Ab).nnz == 0 and np.array_equal(Aa.indices, Ab.indices)
    assert np.array_equal(Aa.indptr, Ab.indptr)
    # and against the definition: np.unique of the undirected keys
    keys = np.sort(np.stack([F.reshape(-1), np.roll(F, -1, axis=1).reshape(-1)], 1), axis=1)
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    assert np.array_equal(b.edges, uniq) and np.array_equal(b.he2e, inv.reshape(-1))


@pytest.mark.parametrize("kind", ["int", "float", "float_nan"])
def test_compiled_stable_argsort_is_numpys_stable_argsort(kind):
    from facegeo.mesh import _kernels

    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 7, 64, 1000):
        if kind == "int":
            keys = rng.integers(-5, 5, size=n)          # many ties
        else:
            keys = rng.integers(0, 20, size=n) / 4.0     # ties, exactly representable
            if kind == "float_nan" and n:
                keys[rng.random(n) < 0.1] = np.nan
        np.testing.assert_array_equal(_kernels.stable_argsort(keys),
                                      np.argsort(keys, kind="stable"))
