"""Shape functions and support points against finite differences and dense surface sampling."""

import math

import numpy as np
import pytest

from polysq_cli.kernels.shapefn import (ellipsoid_q_hess, gauge_hess_near, polysq_support,
                                        sq_gauge, sq_gauge_grad, sq_gauge_hess, sq_q_grad)
from tests.reference.contact_ref import support_local

rng = np.random.default_rng(11)


def surface_points(semi, n1, n2, m=700):
    """Dense parametric sampling of the poly-superquadric surface (local frame)."""
    th = np.linspace(-np.pi / 2, np.pi / 2, m)
    ph = np.linspace(-np.pi, np.pi, 2 * m)
    T, P = np.meshgrid(th, ph)
    sp = lambda t, e: np.sign(t) * np.abs(t) ** e  # noqa: E731
    cx = sp(np.cos(T), 2 / n1) * sp(np.cos(P), 2 / n2)
    cy = sp(np.cos(T), 2 / n1) * sp(np.sin(P), 2 / n2)
    cz = sp(np.sin(T), 2 / n1)
    x = np.where(cx >= 0, semi[0], semi[1]) * cx
    y = np.where(cy >= 0, semi[2], semi[3]) * cy
    z = np.where(cz >= 0, semi[4], semi[5]) * cz
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


@pytest.mark.parametrize("n1,n2", [(2, 2), (2, 6), (6, 2), (4, 4), (10, 10), (3.5, 7)])
def test_gradient_and_hessian_match_finite_differences(n1, n2):
    a, b, c = 1.3, 0.7, 1.9
    h = 1e-6
    for _ in range(40):
        p = rng.normal(size=3)
        r = sq_gauge_hess(*p, a, b, c, n1, n2)
        g, grad = r[0], np.array(r[1:4])
        H = np.array([[r[4], r[7], r[8]], [r[7], r[5], r[9]], [r[8], r[9], r[6]]])
        assert g == pytest.approx(sq_gauge(*p, a, b, c, n1, n2), rel=1e-14)
        assert np.allclose(grad, sq_gauge_grad(*p, a, b, c, n1, n2)[1:], rtol=1e-13, atol=0)
        scale = np.linalg.norm(grad) / g  # curvature scale of a degree-one function
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            fd = (sq_gauge(*(p + e), a, b, c, n1, n2) - sq_gauge(*(p - e), a, b, c, n1, n2)) / (2 * h)
            assert fd == pytest.approx(grad[k], abs=1e-7 * np.linalg.norm(grad))
            gp = np.array(sq_gauge_grad(*(p + e), a, b, c, n1, n2)[1:])
            gm = np.array(sq_gauge_grad(*(p - e), a, b, c, n1, n2)[1:])
            assert np.allclose((gp - gm) / (2 * h), H[k], atol=1e-6 * scale * np.linalg.norm(grad))


@pytest.mark.parametrize("n1,n2", [(2, 2), (2, 6), (6, 2), (4, 4), (10, 10), (3.5, 7)])
def test_squared_gauge_gradient_matches_finite_differences(n1, n2):
    """q = g^2, the midway solve's function (n = 2: its own quadratic-form branch): the value
    is the gauge squared and the gradient the central differences of q."""
    a, b, c = 1.3, 0.7, 1.9
    h = 1e-6
    for _ in range(40):
        p = rng.normal(size=3)
        r = sq_q_grad(*p, a, b, c, n1, n2, 0.0)
        q, grad = r[0], np.array(r[1:4])
        assert q == pytest.approx(sq_gauge(*p, a, b, c, n1, n2) ** 2, rel=1e-14)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            fd = (sq_gauge(*(p + e), a, b, c, n1, n2) ** 2
                  - sq_gauge(*(p - e), a, b, c, n1, n2) ** 2) / (2 * h)
            assert fd == pytest.approx(grad[k], abs=1e-7 * np.linalg.norm(grad))


@pytest.mark.parametrize("n1,n2", [(2, 6), (6, 6), (4, 3), (10, 10), (3.5, 7), (32, 2)])
def test_squared_gauge_near_a_known_point_agrees_with_pow(n1, n2):
    """``sq_q_grad`` and ``gauge_hess_near`` given the gauge of a nearby point (a line
    search's start), whose root comes from that point's by a series where
    T moved by less than ROOT_SERIES (n1 whole): the same values as with pow to a few ulp,
    near and farther (where pow is taken)."""
    a, b, c = 1.3, 0.7, 1.9
    for _ in range(60):
        p = rng.normal(size=3)
        g0 = math.sqrt(sq_q_grad(*p, a, b, c, n1, n2, 0.0)[0])
        for step in (1e-9, 1e-6, 1e-4, 1e-3, 1e-1):
            x = p + rng.normal(size=3) * step * np.linalg.norm(p)
            ref = np.array(sq_q_grad(*x, a, b, c, n1, n2, 0.0))
            near = np.array(sq_q_grad(*x, a, b, c, n1, n2, g0))
            assert np.allclose(near, ref, rtol=6e-16, atol=6e-16 * np.abs(ref).max()), (step,)
            ref = np.array(sq_gauge_hess(*x, a, b, c, n1, n2))
            near = np.array(gauge_hess_near(*x, a, b, c, n1, n2, g0))
            # The gauge to an ulp or two; its Hessian's cancellations amplify that 1-ulp change.
            assert abs(near[0] - ref[0]) <= 4.5e-16 * ref[0], (step,)
            assert np.allclose(near, ref, rtol=0, atol=2e-14 * np.abs(ref).max()), (step,)


def test_root_series_bound():
    """``shapefn._root`` from a nearby root against pow, over the whole series range
    |T / T0 - 1| < ROOT_SERIES and n1 = 1..32: within 2 ulp."""
    from polysq_cli.kernels.shapefn import ROOT_SERIES, _root
    worst = 0.0
    for n1 in range(1, 33):
        for e in np.linspace(-0.999, 0.999, 41) * ROOT_SERIES:
            g0 = rng.uniform(0.5, 1.5)
            T = g0 ** n1 * (1.0 + e)
            worst = max(worst, abs(_root(T, float(n1), g0) / T ** (1.0 / n1) - 1.0))
    assert worst <= 4.5e-16, worst


def test_ellipsoid_q_hessian_against_the_gauge_hessian():
    """The ellipsoid piece's q, gradient and constant Hessian against q = g^2 from the gauge's
    own derivatives: grad q = 2 g grad g, hess q = 2 g hess g + 2 grad g grad g^T."""
    a, b, c = 1.3, 0.7, 1.9
    for _ in range(40):
        p = rng.normal(size=3)
        q, qx, qy, qz, hxx, hyy, hzz = ellipsoid_q_hess(*p, a, b, c)
        r = sq_gauge_hess(*p, a, b, c, 2.0, 2.0)
        g, gg = r[0], np.array(r[1:4])
        Hg = np.array([[r[4], r[7], r[8]], [r[7], r[5], r[9]], [r[8], r[9], r[6]]])
        assert q == pytest.approx(g * g, rel=1e-14)
        assert np.allclose((qx, qy, qz), 2 * g * gg, rtol=1e-13, atol=0)
        Hq = 2 * g * Hg + 2 * np.outer(gg, gg)
        assert np.allclose(np.diag((hxx, hyy, hzz)), Hq, rtol=1e-12, atol=1e-12 * abs(Hq).max())
        assert np.allclose((hxx, hyy, hzz), (2 / a**2, 2 / b**2, 2 / c**2), rtol=1e-15)


def test_gauge_is_degree_one_homogeneous_and_one_on_the_surface():
    semi = (1.0, 0.4, 0.8, 0.6, 0.5, 1.2)
    pts = surface_points(semi, 4.0, 3.0, m=60)
    for x in pts[::37]:
        a = semi[0] if x[0] >= 0 else semi[1]
        b = semi[2] if x[1] >= 0 else semi[3]
        c = semi[4] if x[2] >= 0 else semi[5]
        assert sq_gauge(*x, a, b, c, 4.0, 3.0) == pytest.approx(1.0, abs=1e-12)
        assert sq_gauge(*(2.5 * x), a, b, c, 4.0, 3.0) == pytest.approx(2.5, abs=1e-12)


@pytest.mark.parametrize("n1,n2", [(2, 2), (4, 3), (10, 10), (2, 6), (6, 2)])
def test_support_point_against_surface_sampling(n1, n2):
    semi = (1.0, 0.4, 0.8, 0.6, 0.5, 1.2)
    pts = surface_points(semi, n1, n2)
    for _ in range(8):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        x = np.array(polysq_support(*u, semi, float(n1), float(n2)))
        best = (pts @ u).max()
        assert x @ u >= best - 1e-12
        assert x @ u <= best + 2e-4
        # The kernel and the NumPy reference are the same formula written twice.
        assert np.allclose(x, support_local(u[None], semi, n1, n2)[0], atol=1e-13)


def test_support_point_at_the_poles():
    semi = (1.0, 0.4, 0.8, 0.6, 0.5, 1.2)
    assert polysq_support(0.0, 0.0, 1.0, semi, 4.0, 4.0) == pytest.approx((0.0, 0.0, 0.5))
    assert polysq_support(0.0, 0.0, -1.0, semi, 4.0, 4.0) == pytest.approx((0.0, 0.0, -1.2))
    assert polysq_support(-1.0, 0.0, 0.0, semi, 2.0, 2.0) == pytest.approx((-0.4, 0.0, 0.0))


@pytest.mark.parametrize("e", [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 10.0, 32.0, 0.5, 1.2, 4.0 / 3.0,
                               7.5, 33.0])
def test_fpow_matches_pow(e):
    from polysq_cli.kernels.shapefn import fpow
    for x in (0.0, 1e-300, 1e-8, 0.3, 0.999, 1.0, 1.7):
        ref = x ** e
        assert fpow(x, e) == pytest.approx(ref, rel=1e-14, abs=0.0), (x, e)
