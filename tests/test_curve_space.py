"""Tests of facegeo.curve_space: the Riemannian structure of C, projections, geodesics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from facegeo import curve_space as cs
from facegeo.errors import GeometryError

TWO_PI = 2.0 * math.pi


def circle(n: int, shift: float = 0.0) -> np.ndarray:
    """The planar unit circle's velocity ``v(s) = (-sin(s + shift), cos(s + shift), 0)``."""
    s = TWO_PI * np.arange(n) / n + shift
    return np.stack([-np.sin(s), np.cos(s), np.zeros(n)], axis=-1)


def random_curves(rng, shape, n: int, amplitude: float = 0.6, modes: int = 3) -> np.ndarray:
    """Smooth random closed curves on C: a circle randomly rotated, bent by a few Fourier
    modes, projected onto C."""
    s = TWO_PI * np.arange(n) / n
    out = np.empty(tuple(shape) + (n, 3))
    for idx in np.ndindex(*shape):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        v = circle(n) @ q.T
        for k in range(1, modes + 1):
            a = rng.normal(size=3) * amplitude / k
            b = rng.normal(size=3) * amplitude / k
            v = v + np.cos(k * s)[:, None] * a + np.sin(k * s)[:, None] * b
        out[idx] = v
    return cs.project_to_curves(out)


def closure(v):
    return np.linalg.norm(np.asarray(v).sum(axis=-2), axis=-1) / np.asarray(v).shape[-2]


# --------------------------------------------------------------------------------------------
# inner product, projections

def test_inner_product_of_rotation_field():
    n = 64
    v = circle(n)
    f = np.cross(np.array([0.0, 0.0, 1.0]), v)  # rotation about z: |f_i| = 1
    assert cs.inner(f, f) == pytest.approx(TWO_PI, rel=1e-14)
    assert cs.norm(2.0 * f) == pytest.approx(2.0 * math.sqrt(TWO_PI), rel=1e-14)


def test_inner_is_batched_and_bilinear():
    rng = np.random.default_rng(0)
    f = rng.normal(size=(4, 2, 30, 3))
    g = rng.normal(size=(4, 2, 30, 3))
    got = cs.inner(f, g)
    assert got.shape == (4, 2)
    ref = np.array([[TWO_PI / 30 * sum(f[a, b, i] @ g[a, b, i] for i in range(30))
                     for b in range(2)] for a in range(4)])
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    np.testing.assert_allclose(cs.inner(2 * f + g, g), 2 * got + cs.inner(g, g), rtol=1e-12)


def test_project_tangent_is_orthogonal_projection():
    rng = np.random.default_rng(1)
    v = random_curves(rng, (3,), 40)
    f = rng.normal(size=(3, 40, 3))
    p = cs.project_tangent(v, f)
    # in T_v C
    assert np.abs(np.sum(p * v, axis=-1)).max() < 1e-13
    assert np.abs(p.sum(axis=-2)).max() < 1e-12
    # idempotent
    np.testing.assert_allclose(cs.project_tangent(v, p), p, atol=1e-13)
    # the residual is orthogonal to every tangent vector
    g = cs.project_tangent(v, rng.normal(size=(3, 40, 3)))
    assert np.abs(cs.inner(f - p, g)).max() < 1e-12


def test_project_tangent_against_plain_least_squares():
    """Independent check: the projection minimises |f - p| over the tangent space, which we
    parameterise explicitly (two tangent directions per sample, closure as linear constraints)
    and solve with a dense constrained least-squares system."""
    rng = np.random.default_rng(2)
    n = 12
    v = random_curves(rng, (), n)
    f = rng.normal(size=(n, 3))
    basis = []
    for i in range(n):
        a = np.cross(v[i], [1.0, 0.0, 0.0])
        if np.linalg.norm(a) < 0.1:
            a = np.cross(v[i], [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        basis.append((a, np.cross(v[i], a)))
    # unknowns: 2 coefficients per sample; p_i = c_i0 a_i + c_i1 b_i
    e = np.zeros((3 * n, 2 * n))
    for i, (a, b) in enumerate(basis):
        e[3 * i:3 * i + 3, 2 * i] = a
        e[3 * i:3 * i + 3, 2 * i + 1] = b
    cons = np.zeros((3, 2 * n))
    for i in range(n):
        cons[:, 2 * i:2 * i + 2] = e[3 * i:3 * i + 3, 2 * i:2 * i + 2]
    kkt = np.block([[e.T @ e, cons.T], [cons, np.zeros((3, 3))]])
    rhs = np.concatenate([e.T @ f.ravel(), np.zeros(3)])
    coef = np.linalg.solve(kkt, rhs)[:2 * n]
    ref = (e @ coef).reshape(n, 3)
    np.testing.assert_allclose(cs.project_tangent(v, f), ref, atol=1e-12)


@pytest.mark.parametrize("amplitude", [0.3, 1.0, 3.0])
def test_project_to_curves_lands_on_c(amplitude):
    rng = np.random.default_rng(3)
    n = 50
    s = TWO_PI * np.arange(n) / n
    raw = circle(n)[None].repeat(6, axis=0)
    raw = raw + amplitude * rng.normal(size=(6, 1, 3)) * (1 + 0.5 * np.sin(s))[None, :, None]
    raw = raw.reshape(2, 3, n, 3)
    v = cs.project_to_curves(raw)
    assert v.shape == raw.shape
    assert np.abs(np.linalg.norm(v, axis=-1) - 1).max() < 1e-12
    assert closure(v).max() < 1e-10


def test_project_to_curves_keeps_curves_on_c_and_moves_little():
    rng = np.random.default_rng(4)
    v = random_curves(rng, (5,), 60)
    np.testing.assert_allclose(cs.project_to_curves(v), v, atol=1e-12)
    w = cs.project_to_curves(v + 0.01 * rng.normal(size=v.shape))
    assert np.abs(w - v).max() < 0.1
    assert closure(w).max() < 1e-10


def test_project_to_curves_rejects_bad_input():
    with pytest.raises(GeometryError, match="shape"):
        cs.project_to_curves(np.zeros((10, 2)))
    with pytest.raises(GeometryError, match="non-finite"):
        cs.project_to_curves(np.full((10, 3), np.nan))
    with pytest.raises(GeometryError, match="zero-length"):
        cs.project_to_curves(np.zeros((10, 3)), name="velocity")
    with pytest.raises(GeometryError, match="velocity"):
        cs.project_to_curves(np.tile([0.0, 0.0, 1.0], (10, 1)), name="velocity")


def test_sphere_exp_log_inverse():
    rng = np.random.default_rng(5)
    x = rng.normal(size=(100, 3))
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = rng.normal(size=(100, 3))
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    u = cs.sphere_log(x, y)
    assert np.abs(np.sum(u * x, axis=-1)).max() < 1e-14
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), cs.sphere_angle(x, y), rtol=1e-12)
    np.testing.assert_allclose(cs.sphere_exp(x, u), y, atol=1e-12)
    np.testing.assert_allclose(cs.sphere_exp(x, 0 * u), x, atol=0)


def test_parallel_transport_keeps_norm():
    rng = np.random.default_rng(6)
    v = random_curves(rng, (4,), 40)
    w = random_curves(rng, (4,), 40)
    f = cs.project_tangent(v, rng.normal(size=v.shape))
    g = cs.parallel_transport(f, w)
    np.testing.assert_allclose(cs.norm(g), cs.norm(f), rtol=1e-12)
    np.testing.assert_allclose(g, cs.project_tangent(w, g), atol=1e-12)
