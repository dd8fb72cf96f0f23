"""Shape functions of a superquadric octant as scalar kernels (PHYSICS.md §0, §3).

The body is described by its **gauge** g(x) = T^(1/n1) with
T = (|x/a|^n2 + |y/b|^n2)^(n1/n2) + |z/c|^n1 (paper Eq. 1 is F = T - 1). The gauge is positively
homogeneous of degree one and convex, so g = s on the body scaled by s about its geometric origin;
the midway-point conditions written with g have a unique solution (see geom_sq). For a
poly-superquadric the octant of the point picks a = rx+ or rx-, etc.; g stays C1 across the octant
planes while its Hessian jumps there.

All functions work in the local geometric frame and return tuples (no allocation).
"""

import math

import numpy as np

from polysq_cli.kernels._jit import jit

# Floor for S = u^n2 + v^n2 on the z axis, where S^(n1/n2 - 2) would be 0 * inf; the products it
# multiplies vanish there, so any tiny positive value gives the right limit.
S_FLOOR = 1e-150


@jit(inline="always")
def fpow(x, e):
    """x ** e for x >= 0: repeated squaring when e is a whole number up to 32 (blockiness
    exponents and their differences usually are, and libm pow costs tens of ns), else pow."""
    k = int(e)
    if k == e and 0 <= k <= 32:
        r = 1.0
        b = x
        while k:
            if k & 1:
                r *= b
            b *= b
            k >>= 1
        return r
    return x ** e


@jit
def octant_axes(x, y, z, semi):
    """(a, b, c) of the octant containing the local point: semi = (rx+, rx-, ry+, ry-, rz+, rz-)."""
    a = semi[0] if x >= 0.0 else semi[1]
    b = semi[2] if y >= 0.0 else semi[3]
    c = semi[4] if z >= 0.0 else semi[5]
    return a, b, c


@jit
def sq_gauge(x, y, z, a, b, c, n1, n2):
    """Gauge g of the superquadric with semi-axes a, b, c at the local point (dimensionless)."""
    u = abs(x) / a
    v = abs(y) / b
    w = abs(z) / c
    if n1 == 2.0 and n2 == 2.0:
        return math.sqrt(u * u + v * v + w * w)
    S = fpow(u, n2) + fpow(v, n2)
    return (fpow(S, n1 / n2) + fpow(w, n1)) ** (1.0 / n1)


@jit(inline="always")
def _scaled(x, y, z, a, b, c):
    """The reciprocals 1/a, 1/b, 1/c, the scaled magnitudes u = |x|/a, v, w and the signed
    reciprocals sign(x)/a, ... of the gauge's derivatives (divisions once: each costs several
    multiplications' latency on the chain of dependent operations that a solve is)."""
    ia = 1.0 / a
    ib = 1.0 / b
    ic = 1.0 / c
    return (ia, ib, ic, abs(x) * ia, abs(y) * ib, abs(z) * ic, ia if x >= 0.0 else -ia,
            ib if y >= 0.0 else -ib, ic if z >= 0.0 else -ic)


# Below this |T / T0 - 1| a root is taken from a nearby one (``_root``).
ROOT_SERIES = 1e-3


@jit(inline="always")
def _root(T, n1, g0):
    """T^(1/n1), the gauge from T = g^n1. With a known gauge g0 > 0 of a nearby point (the
    start of a line search) and n1 a whole number up to 32: g0 (T / T0)^(1/n1), T0 = g0^n1, by
    the binomial series to the fourth power of e = T / T0 - 1 where |e| < ROOT_SERIES (the first
    term left out is below 4e-17 relative for 0 < 1/n1 <= 1), a few multiplications where pow
    costs about 27 ns of latency; otherwise pow."""
    k = np.int64(n1)
    if g0 > 0.0 and k == n1 and 0 < k <= 32:
        T0 = fpow(g0, n1)
        e = T / T0 - 1.0
        if abs(e) < ROOT_SERIES:
            r = 1.0 / n1
            return g0 * (1.0 + r * e * (1.0 + 0.5 * (r - 1.0) * e * (
                1.0 + (r - 2.0) * (1.0 / 3.0) * e * (1.0 + 0.25 * (r - 3.0) * e))))
    return T ** (1.0 / n1)


@jit
def sq_gauge_grad(x, y, z, a, b, c, n1, n2):
    """Gauge and its gradient (1/m) in the local frame: (g, gx, gy, gz)."""
    return _gauge_grad(x, y, z, a, b, c, n1, n2, 0.0)


@jit(inline="always")
def _gauge_grad(x, y, z, a, b, c, n1, n2, g0):
    """``sq_gauge_grad``, its root near the gauge g0 of a nearby point (``_root``; 0: none)."""
    _, _, _, u, v, w, sx, sy, sz = _scaled(x, y, z, a, b, c)
    if n1 == 2.0 and n2 == 2.0:
        g = math.sqrt(u * u + v * v + w * w)
        if g == 0.0:
            return 0.0, 0.0, 0.0, 0.0
        ig = 1.0 / g
        return g, u * sx * ig, v * sy * ig, w * sz * ig
    # The powers one below the exponents, the gauge's from them: u^n2 = u u^(n2-1), ...
    du = fpow(u, n2 - 1.0)
    dv = fpow(v, n2 - 1.0)
    dw = fpow(w, n1 - 1.0)
    S = max(u * du + v * dv, S_FLOOR)
    q = fpow(S, n1 / n2 - 1.0)
    T = S * q + w * dw
    if T == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    g = _root(T, n1, g0)
    # dg = T^(1/n1 - 1) * (S^(n1/n2 - 1) u^(n2-1) sx / a, ..., w^(n1-1) sz / c)
    k = g / T
    kq = k * q
    return g, kq * du * sx, kq * dv * sy, k * dw * sz


@jit
def sq_gauge_hess(x, y, z, a, b, c, n1, n2):
    """Gauge, gradient and Hessian in the local frame.

    Returns (g, gx, gy, gz, hxx, hyy, hzz, hxy, hxz, hyz), gradient in 1/m and Hessian in 1/m^2.
    Written as g = h(F) with h = (F + 1)^(1/n1): grad g = h' grad F and
    hess g = h' hess F + h'' grad F grad F^T.
    """
    return gauge_hess_near(x, y, z, a, b, c, n1, n2, 0.0)


@jit(inline="always")
def gauge_hess_near(x, y, z, a, b, c, n1, n2, g0):
    """``sq_gauge_hess``, its root near the gauge g0 > 0 of a nearby point (``_root``; 0:
    none)."""
    ia, ib, ic, u, v, w, sx, sy, sz = _scaled(x, y, z, a, b, c)
    if n1 == 2.0 and n2 == 2.0:
        # Ellipsoid: integer powers only.
        T = u * u + v * v + w * w
        if T == 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        g = math.sqrt(T)
        fx = 2.0 * u * sx
        fy = 2.0 * v * sy
        fz = 2.0 * w * sz
        fxx = 2.0 * ia * ia
        fyy = 2.0 * ib * ib
        fzz = 2.0 * ic * ic
        fxy = 0.0
        h1 = 0.5 / g
        h2 = -0.25 / (g * T)
    else:
        un = fpow(u, n2 - 2.0)
        vn = fpow(v, n2 - 2.0)
        wn = fpow(w, n1 - 2.0)
        S = max(u * u * un + v * v * vn, S_FLOOR)
        k = n1 / n2
        Sk1 = fpow(S, k - 1.0)
        Sk2 = Sk1 / S
        T = S * Sk1 + w * w * wn
        if T == 0.0:
            return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        g = _root(T, n1, g0)
        du = u * un  # u^(n2-1)
        dv = v * vn
        fx = n1 * Sk1 * du * sx
        fy = n1 * Sk1 * dv * sy
        fz = n1 * w * wn * sz
        fxx = n1 * ia * ia * ((n1 - n2) * Sk2 * du * du + (n2 - 1.0) * Sk1 * un)
        fyy = n1 * ib * ib * ((n1 - n2) * Sk2 * dv * dv + (n2 - 1.0) * Sk1 * vn)
        fzz = n1 * (n1 - 1.0) * wn * ic * ic
        fxy = n1 * (n1 - n2) * Sk2 * du * dv * sx * sy
        r = 1.0 / n1
        iT = 1.0 / T
        h1 = g * iT
        h2 = r * (r - 1.0) * h1 * iT
        h1 *= r
    return (g, h1 * fx, h1 * fy, h1 * fz,
            h1 * fxx + h2 * fx * fx, h1 * fyy + h2 * fy * fy, h1 * fzz + h2 * fz * fz,
            h1 * fxy + h2 * fx * fy, h2 * fx * fz, h2 * fy * fz)


@jit
def ellipsoid_q_hess(x, y, z, a, b, c):
    """q = g^2 of an ellipsoid piece (n1 = n2 = 2) with its gradient and its constant, diagonal
    Hessian in the local frame: (q, qx, qy, qz, hxx, hyy, hzz) = ((x/a)^2 + (y/b)^2 + (z/c)^2,
    2 x / a^2, ..., 2 / a^2, 2 / b^2, 2 / c^2)."""
    ia = 2.0 / (a * a)
    ib = 2.0 / (b * b)
    ic = 2.0 / (c * c)
    return (0.5 * (x * x * ia + y * y * ib + z * z * ic), x * ia, y * ib, z * ic, ia, ib, ic)


@jit
def sq_q_grad(x, y, z, a, b, c, n1, n2, g0):
    """q = g^2 and its gradient in the local frame: (q, qx, qy, qz), gradient in 1/m; g0 > 0
    the gauge of a nearby point (a line search's start; 0: none), from which the root is
    taken (``_root``).

    q has the level sets of g and is what the midway solve works with (geom_sq). For
    n1 = n2 = 2 it is the quadratic form of ``ellipsoid_q_hess``, with no root and no
    division by g.
    """
    if n1 == 2.0 and n2 == 2.0:
        q, qx, qy, qz, _, _, _ = ellipsoid_q_hess(x, y, z, a, b, c)
        return q, qx, qy, qz
    g, gx, gy, gz = _gauge_grad(x, y, z, a, b, c, n1, n2, g0)
    t = 2.0 * g
    return g * g, t * gx, t * gy, t * gz


@jit
def polysq_gauge_grad(x, y, z, semi, n1, n2):
    """Piecewise gauge and gradient of a poly-superquadric at a local point."""
    a, b, c = octant_axes(x, y, z, semi)
    return sq_gauge_grad(x, y, z, a, b, c, n1, n2)


@jit
def polysq_support(ux, uy, uz, semi, n1, n2):
    """Support point: the point of the body maximising u . x, for a local direction u (PHYSICS §3).

    Exact for a poly-superquadric: the octant is picked by the signs of u. Needs n1, n2 > 1.
    Returns the local point (x, y, z), m.
    """
    a = semi[0] if ux >= 0.0 else semi[1]
    b = semi[2] if uy >= 0.0 else semi[3]
    c = semi[4] if uz >= 0.0 else semi[5]
    if n1 == 2.0 and n2 == 2.0:
        # Ellipsoid octant: x = (a^2 ux, b^2 uy, c^2 uz) / |(a ux, b uy, c uz)|, no powers.
        ax = a * ux
        by = b * uy
        cz = c * uz
        h = math.sqrt(ax * ax + by * by + cz * cz)
        if h == 0.0:
            return 0.0, 0.0, 0.0
        return a * ax / h, b * by / h, c * cz / h
    p1 = a * abs(ux)
    p2 = b * abs(uy)
    p3 = c * abs(uz)
    top = max(p1, p2, p3)
    if top == 0.0:
        return 0.0, 0.0, 0.0
    p1 /= top
    p2 /= top
    p3 /= top
    # With q = n / (n - 1), p^q = p * p^(1 / (n - 1)): each power is taken once, 6 powers in all
    # (4 when n1 = n2) instead of the 11 of the formula as written in PHYSICS.md §3.
    e1 = p1 ** (1.0 / (n2 - 1.0))
    e2 = p2 ** (1.0 / (n2 - 1.0))
    e3 = p3 ** (1.0 / (n1 - 1.0))
    S = p1 * e1 + p2 * e2  # p1^q2 + p2^q2
    if S > 0.0:
        if n1 == n2:
            # P = S^(1/q), P^(1/(n-1)) = S^(1/n): rho / S^(1/n2) = 1 / t1.
            t1 = (S + p3 * e3) ** (1.0 / n1)
            X = e1 / t1
            Y = e2 / t1
        else:
            sn = S ** (1.0 / n2)
            P = S / sn  # S^(1/q2)
            eP = P ** (1.0 / (n1 - 1.0))
            t1 = (P * eP + p3 * e3) ** (1.0 / n1)  # T = P^q1 + p3^q1
            rho = eP / t1  # P^(1/(n1-1)) / t1
            X = rho * e1 / sn
            Y = rho * e2 / sn
    else:
        t1 = (p3 * e3) ** (1.0 / n1)
        X = 0.0
        Y = 0.0
    W = e3 / t1
    return (a * X if ux >= 0.0 else -a * X, b * Y if uy >= 0.0 else -b * Y,
            c * W if uz >= 0.0 else -c * W)
