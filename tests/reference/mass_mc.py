"""Naive references for mass properties: Monte-Carlo integration and Jaklic's superquadric formulas.

Independent of polysq_cli: they use only the implicit function of the shape (paper Eq. 2) or
textbook closed forms.
"""

import math

import numpy as np


def inside(points: np.ndarray, semi_axes, n1: float, n2: float) -> np.ndarray:
    """Boolean mask of local points (N, 3) inside the poly-superquadric (F <= 0)."""
    x, y, z = points.T
    rxp, rxm, ryp, rym, rzp, rzm = semi_axes
    a = np.where(x >= 0, rxp, rxm)
    b = np.where(y >= 0, ryp, rym)
    c = np.where(z >= 0, rzp, rzm)
    return (np.abs(x / a) ** n2 + np.abs(y / b) ** n2) ** (n1 / n2) + np.abs(z / c) ** n1 <= 1.0


def monte_carlo_moments(semi_axes, n1, n2, n_points: int, seed: int):
    """Estimates and standard errors of V, int x_i dV and int x_i x_j dV over the bounding box.

    Returns (values, sigmas) as dicts with keys 'V' (scalar), 'first' (3,), 'second' (3, 3).
    """
    rng = np.random.default_rng(seed)
    lo = -np.array(semi_axes[1::2], dtype=float)
    hi = np.array(semi_axes[0::2], dtype=float)
    box = float(np.prod(hi - lo))
    p = lo + (hi - lo) * rng.random((n_points, 3))
    w = inside(p, semi_axes, n1, n2).astype(float)

    def est(f):
        g = box * f * (w if f.ndim == 1 else w[:, None])
        return g.mean(axis=0), g.std(axis=0, ddof=1) / math.sqrt(n_points)

    vals, sig = {}, {}
    vals["V"], sig["V"] = est(np.ones(n_points))
    vals["first"], sig["first"] = est(p)
    second = (p[:, :, None] * p[:, None, :]).reshape(n_points, 9)
    m, s = est(second)
    vals["second"], sig["second"] = m.reshape(3, 3), s.reshape(3, 3)
    return vals, sig


def _beta(x, y):
    return math.exp(math.lgamma(x) + math.lgamma(y) - math.lgamma(x + y))


def jaklic_superquadric(a, b, c, n1, n2, density=1.0):
    """Volume and central principal moments of a symmetric superquadric (Jaklic et al. 2000,
    'Segmentation and Recovery of Superquadrics', ch. 2), with eps1 = 2/n1, eps2 = 2/n2."""
    e1, e2 = 2.0 / n1, 2.0 / n2
    volume = 2 * a * b * c * e1 * e2 * _beta(e1 / 2 + 1, e1) * _beta(e2 / 2, e2 / 2)
    k = 0.5 * density * a * b * c * e1 * e2
    b1 = _beta(1.5 * e2, 0.5 * e2) * _beta(0.5 * e1, 2 * e1 + 1)
    b2 = _beta(0.5 * e2, 0.5 * e2 + 1) * _beta(1.5 * e1, e1 + 1)
    ixx = k * (b * b * b1 + 4 * c * c * b2)
    iyy = k * (a * a * b1 + 4 * c * c * b2)
    izz = k * (a * a + b * b) * b1
    return volume, np.array([ixx, iyy, izz])
