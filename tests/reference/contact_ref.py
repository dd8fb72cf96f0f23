"""Brute-force reference for contact between convex bodies: the minimum translational distance
(MTD) from support functions, by exhaustive search over directions plus local refinement.

Independent of the midway-point method under test: only the support function of each body is
used (the closed form of PHYSICS.md §3, written here in NumPy and itself checked against dense
surface sampling in tests/kernels/test_shapefn.py).
"""

import math

import numpy as np


def support_local(u: np.ndarray, semi, n1: float, n2: float) -> np.ndarray:
    """Support points (M, 3) of a poly-superquadric for local unit directions u (M, 3)."""
    u = np.atleast_2d(u)
    a = np.where(u[:, 0] >= 0, semi[0], semi[1])
    b = np.where(u[:, 1] >= 0, semi[2], semi[3])
    c = np.where(u[:, 2] >= 0, semi[4], semi[5])
    p = np.abs(u) * np.stack([a, b, c], axis=1)
    p = p / p.max(axis=1, keepdims=True)
    q1, q2 = n1 / (n1 - 1), n2 / (n2 - 1)
    S = p[:, 0] ** q2 + p[:, 1] ** q2
    P = S ** (1 / q2)
    T = P ** q1 + p[:, 2] ** q1
    t1 = T ** (1 / n1)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = P ** (1 / (n1 - 1)) / t1
        X = np.where(S > 0, rho * p[:, 0] ** (1 / (n2 - 1)) / S ** (1 / n2), 0.0)
        Y = np.where(S > 0, rho * p[:, 1] ** (1 / (n2 - 1)) / S ** (1 / n2), 0.0)
    W = p[:, 2] ** (1 / (n1 - 1)) / t1
    return np.sign(np.where(u == 0, 1, u)) * np.stack([a * X, b * Y, c * W], axis=1)


def support_value(u_world: np.ndarray, origin, R, semi, n1, n2) -> np.ndarray:
    """h(u) = max over the body of u . x, for world unit directions (M, 3)."""
    ul = u_world @ R  # rows: R^T u
    x = support_local(ul, semi, n1, n2)
    return np.einsum("ij,ij->i", ul, x) + u_world @ np.asarray(origin)


def fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    theta = math.pi * (1 + 5**0.5) * k
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def _unit(th, ph):
    return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)


def mtd(body_i, body_j, n_dirs: int = 20000):
    """(depth, normal) of the minimum translational distance: depth = min over unit u of
    h_i(u) + h_j(-u) (about their origins, i.e. with the offset included). Positive depth means
    overlap; the normal points from i to j. body = (origin, R, semi, n1, n2)."""
    def f(U):
        return support_value(U, *body_i) + support_value(-U, *body_j)

    U = fibonacci_sphere(n_dirs)
    vals = f(U)
    best = U[np.argmin(vals)]
    th, ph = math.acos(np.clip(best[2], -1, 1)), math.atan2(best[1], best[0])
    step = 2.0 / math.sqrt(n_dirs)
    fbest = float(f(_unit(np.array([th]), np.array([ph])))[0])
    offsets = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [-1, -1], [1, -1], [-1, 1]])
    for _ in range(4000):
        if step <= 1e-10:
            break
        cand = np.array([th, ph]) + step * offsets
        vals = f(_unit(cand[:, 0], cand[:, 1]))
        k = int(np.argmin(vals))
        if vals[k] < fbest:
            fbest = float(vals[k])
            th, ph = cand[k]
        else:
            step *= 0.5
    return fbest, _unit(np.array(th), np.array(ph))


def pose_at_depth(rng, body_i_shape, body_j_shape, depth):
    """Random orientations and a direction; place body j so that along that direction the
    support gap equals -depth (so the true MTD depth is at most ``depth``). Returns two bodies."""
    def rand_rot():
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]), q
    Ri, qi = rand_rot()
    Rj, qj = rand_rot()
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    hi = support_value(u[None], np.zeros(3), Ri, *body_i_shape)[0]
    hj = support_value(-u[None], np.zeros(3), Rj, *body_j_shape)[0]
    Oj = (hi + hj - depth) * u
    return (np.zeros(3), Ri, *body_i_shape), (Oj, Rj, *body_j_shape), qi, qj


def place_at_depth(body_i, Rj, body_j_shape, e, depth, n_dirs: int = 4000):
    """Origin of body j (orientation Rj) on the ray from body i's origin along the unit e such
    that the reference MTD depth equals ``depth`` (secant method, to 1e-3 relative)."""
    e = np.asarray(e, float) / np.linalg.norm(e)

    def depth_at(s):
        return mtd(body_i, (body_i[0] + s * e, Rj, *body_j_shape), n_dirs)[0] - depth

    hi = support_value(e[None], body_i[0], body_i[1], *body_i[2:])[0] - e @ body_i[0]
    hj = support_value(-e[None], np.zeros(3), Rj, *body_j_shape)[0]
    s1 = hi + hj - depth
    f1 = depth_at(s1)
    s0 = s1 - 2.0 * abs(f1) - depth
    f0 = depth_at(s0)
    for _ in range(30):
        if abs(f1) <= 1e-3 * depth or f1 == f0:
            break
        s0, s1, f0 = s1, s1 - f1 * (s1 - s0) / (f1 - f0), f1
        f1 = depth_at(s1)
    return body_i[0] + s1 * e


def pose_with_mtd(rng, body_i_shape, body_j_shape, depth, n_dirs: int = 4000):
    """A random pose whose reference MTD depth equals ``depth`` (to 1e-3 relative): random
    orientations, a random direction e for the offset of body j, and the distance along e from
    ``place_at_depth``. Returns (body_i, body_j, qi, qj, mtd_depth, normal)."""
    bi, bj, qi, qj = pose_at_depth(rng, body_i_shape, body_j_shape, depth)
    origin = place_at_depth(bi, bj[1], body_j_shape, bj[0], depth, n_dirs)
    bj = (origin, bj[1], *body_j_shape)
    dep, u = mtd(bi, bj, n_dirs)
    return bi, bj, qi, qj, dep, u
