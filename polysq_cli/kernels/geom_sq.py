"""Midway-point contact between two superquadric pieces (paper §3.2, Eqs. 18-19).

The midway point X0 and multiplier mu > 0 solve

    grad g_i(X) + mu grad g_j(X) = 0,    g_i(X) - g_j(X) = 0,

with g the gauge of each body (``shapefn``). Because g is convex and degree-one homogeneous about
the body's geometric origin, this is the KKT system of  min_X max(g_i, g_j):  the smallest common
inflation t at which the scaled bodies touch. Its solution is unique, the bodies overlap iff
t = g_i(X0) < 1, and for a poly-superquadric an octant-pair solution that lands in its own octants
is that unique solution (the octant check of the paper accepts exactly one answer).

Newton's method on the 4x4 system (paper Eq. 19) uses an augmented-Lagrangian Schur complement:
the gauge Hessians are singular along the radial directions, which coincide for spheres, so
A = H_i + mu H_j + rho c c^T (c = grad g_i - grad g_j) replaces A; the second block row keeps
the step exact. Backtracking (Armijo) on |residual|^2 and positivity of mu make it robust.

Everything here is in the normalised pair frame chosen by the caller (lengths divided by a pair
scale L), so tolerances are relative. Pieces: ``oct = -1`` evaluates the piecewise
poly-superquadric (octant from the point), ``oct = 0..7`` a fixed octant's superquadric (bit 0:
x < 0, bit 1: y < 0, bit 2: z < 0), which is also how a symmetric superquadric is evaluated.
"""

import math

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite
from polysq_cli.kernels.obb import bodies_separated
from polysq_cli.kernels.quat import rot_apply, rot_apply_t, rot_diagonal, rot_t_mul
from polysq_cli.kernels.shapefn import (ellipsoid_q_hess, polysq_support, sq_gauge,
                                        gauge_hess_near, sq_gauge_grad, sq_q_grad)

# A Newton step this small (normalised units) with a residual below STALL_RESIDUAL has reached
# the round-off floor.
STALL_STEP = 1e-13
STALL_RESIDUAL = 1e-8

# Status codes of a midway solve.
CONVERGED = 0
MAX_ITER = 1
SINGULAR = 2
NOT_FINITE = 3


@jit
def piece_axes(x, y, z, semi, oct_code):
    """Semi-axes (a, b, c) of the piece evaluated at local (x, y, z)."""
    if oct_code < 0:
        neg_x = x < 0.0
        neg_y = y < 0.0
        neg_z = z < 0.0
    else:
        neg_x = (oct_code & 1) != 0
        neg_y = (oct_code & 2) != 0
        neg_z = (oct_code & 4) != 0
    return (semi[1] if neg_x else semi[0], semi[3] if neg_y else semi[2],
            semi[5] if neg_z else semi[4])


@jit
def octant_of(x, y, z):
    """Octant code of a local point (ties at 0 go to the + side)."""
    return (1 if x < 0.0 else 0) | (2 if y < 0.0 else 0) | (4 if z < 0.0 else 0)


@jit
def in_octant(x, y, z, oct_code, eps):
    """True when the local point lies in octant ``oct_code`` up to ``eps`` across its planes."""
    ok_x = (x <= eps) if (oct_code & 1) else (x >= -eps)
    ok_y = (y <= eps) if (oct_code & 2) else (y >= -eps)
    ok_z = (z <= eps) if (oct_code & 4) else (z >= -eps)
    return ok_x and ok_y and ok_z


@jit
def gauge_world(X, O, R, semi, n1, n2, oct_code):
    """Gauge of a body at the world point X (both normalised)."""
    x, y, z = rot_apply_t(R, X[0] - O[0], X[1] - O[1], X[2] - O[2])
    a, b, c = piece_axes(x, y, z, semi, oct_code)
    return sq_gauge(x, y, z, a, b, c, n1, n2)


@jit
def gauge_grad_world(X, O, R, semi, n1, n2, oct_code):
    """Gauge and world-frame gradient (g, gx, gy, gz) at the world point X."""
    x, y, z = rot_apply_t(R, X[0] - O[0], X[1] - O[1], X[2] - O[2])
    a, b, c = piece_axes(x, y, z, semi, oct_code)
    g, lx, ly, lz = sq_gauge_grad(x, y, z, a, b, c, n1, n2)
    gx, gy, gz = rot_apply(R, lx, ly, lz)
    return g, gx, gy, gz


@jit
def _q_world(X, O, R, semi, n1, n2, oct_code, g0):
    """q = g^2 with its world gradient and Hessian (xx, yy, zz, xy, xz, yz) at the world point
    X; g0 > 0 the gauge of a point near X (0: none), from which the root is taken
    (``shapefn._root``). The square has the same level sets as g but is strictly convex along
    rays (the Hessian of g is singular radially), and is exactly quadratic for ellipsoids,
    where Newton then needs one step for given mu. (Other pieces: hess q = 2 g hess g + 2 grad
    g grad g^T, the products taken in the world frame, which measured a few per cent faster on
    cube-like beds than in the local one.)"""
    x, y, z = rot_apply_t(R, X[0] - O[0], X[1] - O[1], X[2] - O[2])
    a, b, c = piece_axes(x, y, z, semi, oct_code)
    if n1 == 2.0 and n2 == 2.0:
        # q is the quadratic form (no root; shapefn.ellipsoid_q_hess), H diagonal.
        q, lx, ly, lz, hxx, hyy, hzz = ellipsoid_q_hess(x, y, z, a, b, c)
        gx, gy, gz = rot_apply(R, lx, ly, lz)
        wxx, wyy, wzz, wxy, wxz, wyz = rot_diagonal(R, hxx, hyy, hzz)
        return q, gx, gy, gz, wxx, wyy, wzz, wxy, wxz, wyz
    g, lx, ly, lz, hxx, hyy, hzz, hxy, hxz, hyz = gauge_hess_near(x, y, z, a, b, c, n1, n2, g0)
    gx, gy, gz = rot_apply(R, lx, ly, lz)
    # H_w = R H R^T, with M = R H first.
    m00 = R[0] * hxx + R[1] * hxy + R[2] * hxz
    m01 = R[0] * hxy + R[1] * hyy + R[2] * hyz
    m02 = R[0] * hxz + R[1] * hyz + R[2] * hzz
    m10 = R[3] * hxx + R[4] * hxy + R[5] * hxz
    m11 = R[3] * hxy + R[4] * hyy + R[5] * hyz
    m12 = R[3] * hxz + R[4] * hyz + R[5] * hzz
    m20 = R[6] * hxx + R[7] * hxy + R[8] * hxz
    m21 = R[6] * hxy + R[7] * hyy + R[8] * hyz
    m22 = R[6] * hxz + R[7] * hyz + R[8] * hzz
    t = 2.0 * g
    wxx = m00 * R[0] + m01 * R[1] + m02 * R[2]
    wyy = m10 * R[3] + m11 * R[4] + m12 * R[5]
    wzz = m20 * R[6] + m21 * R[7] + m22 * R[8]
    wxy = m00 * R[3] + m01 * R[4] + m02 * R[5]
    wxz = m00 * R[6] + m01 * R[7] + m02 * R[8]
    wyz = m10 * R[6] + m11 * R[7] + m12 * R[8]
    return (g * g, t * gx, t * gy, t * gz,
            t * wxx + 2.0 * gx * gx, t * wyy + 2.0 * gy * gy, t * wzz + 2.0 * gz * gz,
            t * wxy + 2.0 * gx * gy, t * wxz + 2.0 * gx * gz, t * wyz + 2.0 * gy * gz)


@jit
def solve_sym3(axx, ayy, azz, axy, axz, ayz, bx, by, bz):
    """Solve a symmetric 3x3 system by cofactors; returns (ok, x, y, z), the solution
    meaningful only where ok (no branch, so that a loop calling it can be vectorised)."""
    c00 = ayy * azz - ayz * ayz
    c01 = axz * ayz - axy * azz
    c02 = axy * ayz - axz * ayy
    det = axx * c00 + axy * c01 + axz * c02
    scale = abs(axx) + abs(ayy) + abs(azz)
    ok = (abs(det) > 1e-14 * scale * scale * scale) & finite(det)
    c11 = axx * azz - axz * axz
    c12 = axy * axz - axx * ayz
    c22 = axx * ayy - axy * axy
    inv = 1.0 / det
    return (ok, (c00 * bx + c01 * by + c02 * bz) * inv,
            (c01 * bx + c11 * by + c12 * bz) * inv,
            (c02 * bx + c12 * by + c22 * bz) * inv)


@jit
def _q_grad_world(X, O, R, semi, n1, n2, oct_code, g0):
    """q = g^2 and its world gradient at X, no Hessian, X near a point of gauge g0 (the line
    search's start: ``shapefn.sq_q_grad``)."""
    x, y, z = rot_apply_t(R, X[0] - O[0], X[1] - O[1], X[2] - O[2])
    a, b, c = piece_axes(x, y, z, semi, oct_code)
    q, lx, ly, lz = sq_q_grad(x, y, z, a, b, c, n1, n2, g0)
    gx, gy, gz = rot_apply(R, lx, ly, lz)
    return q, gx, gy, gz


@jit(inline="always")
def _first_mu(mu, ix, iy, iz, jx, jy, jz):
    """The starting multiplier: mu0 when positive (a warm start), else |grad q_i| / |grad q_j|
    at the starting point (1 where a gradient vanishes)."""
    if mu > 0.0:
        return mu
    nj = math.sqrt(jx * jx + jy * jy + jz * jz)
    ni = math.sqrt(ix * ix + iy * iy + iz * iz)
    return ni / nj if nj > 0.0 and ni > 0.0 else 1.0


@jit(inline="always")
def _residual(ix, iy, iz, jx, jy, jz, qi, qj, mu):
    """The midway system's residual at a point: (|r1|^2, r2, phi = |r1|^2 + r2^2, |grad q_i|^2),
    r1 = grad q_i + mu grad q_j, r2 = q_i - q_j. A solve has converged when
    |r1| <= tol |grad q_i| and |r2| <= tol q_i."""
    r1x = ix + mu * jx
    r1y = iy + mu * jy
    r1z = iz + mu * jz
    r2 = qi - qj
    r1sq = r1x * r1x + r1y * r1y + r1z * r1z
    return r1sq, r2, r1sq + r2 * r2, ix * ix + iy * iy + iz * iz


@jit(inline="always")
def _descends(ix, iy, iz, jx, jy, jz, qi, qj, mu, alpha, phi):
    """Armijo test of the line search: |residual|^2 at the trial point (gradients, q values and
    multiplier there) below (1 - 1e-4 alpha) phi, phi that of the start."""
    return _residual(ix, iy, iz, jx, jy, jz, qi, qj, mu)[2] <= (1.0 - 1e-4 * alpha) * phi


@jit(inline="always")
def _newton_step(ix, iy, iz, jx, jy, jz, qi, qj, mu, axx, ayy, azz, axy, axz, ayz):
    """The Newton step (dX, dmu) of the midway system at a point with gradients grad q_i,
    grad q_j, values q_i, q_j, multiplier mu and A = H_i + mu H_j (xx, yy, zz, xy, xz, yz).

    The gauge Hessians are singular along the radial directions, which coincide for spheres,
    so A is augmented with rho c c^T, c = grad q_i - grad q_j (exact: the second block row
    c . dX = -r2 is enforced), and a tiny Levenberg term for flat faces, where both Hessians
    are near-singular in the tangent plane; the Schur complement on dmu needs two solves with
    that matrix. Returns (ok, dx, dy, dz, dmu, |dX|, alpha): alpha <= 1 keeps mu positive and
    the step at most 0.25 (normalised); ok is False for a singular system, and then the rest
    is meaningless (computed without a branch, for ``warm_block``'s vector loop)."""
    r1x = ix + mu * jx
    r1y = iy + mu * jy
    r1z = iz + mu * jz
    r2 = qi - qj
    cx = ix - jx
    cy = iy - jy
    cz = iz - jz
    cc = cx * cx + cy * cy + cz * cz
    tr = abs(axx) + abs(ayy) + abs(azz)
    rho = tr / cc if cc > 0.0 else 0.0
    lam = 1e-10 * tr
    axx += rho * cx * cx + lam
    ayy += rho * cy * cy + lam
    azz += rho * cz * cz + lam
    axy += rho * cx * cy
    axz += rho * cx * cz
    ayz += rho * cy * cz
    # (A + rho c c^T) dX + b dmu = -r1 - rho c r2 ;  c . dX = -r2 ;  b = grad q_j.
    ok1, ux, uy, uz = solve_sym3(axx, ayy, azz, axy, axz, ayz,
                                  -r1x - rho * cx * r2, -r1y - rho * cy * r2,
                                  -r1z - rho * cz * r2)
    ok2, wx, wy, wz = solve_sym3(axx, ayy, azz, axy, axz, ayz, jx, jy, jz)
    den = cx * wx + cy * wy + cz * wz
    ok = ok1 & ok2 & (den != 0.0)
    dmu = (cx * ux + cy * uy + cz * uz + r2) / den
    dx = ux - wx * dmu
    dy = uy - wy * dmu
    dz = uz - wz * dmu
    step = math.sqrt(dx * dx + dy * dy + dz * dz)
    alpha = 0.9 * mu / (-dmu) if mu + dmu < 0.1 * mu else 1.0
    alpha = 0.25 / step if alpha * step > 0.25 else alpha
    return ok, dx, dy, dz, dmu, step, alpha


@jit(inline="always")
def _stalled(step, r1sq, gsq, r2, qi):
    """Round-off floor: with very unequal semi-axes (the 0.01 mm sliver) the residual stalls
    near 1e-11 while the step is at machine precision; that point is converged."""
    return (step <= STALL_STEP and r1sq <= STALL_RESIDUAL * STALL_RESIDUAL * gsq
            and abs(r2) <= STALL_RESIDUAL * qi)


@jit(inline="always")
def midway_solve(Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j, oct_j,
                 X0, mu0, t0, tol, max_iter):
    """Newton solve of the midway-point system from the guess (X0, mu0).

    The system is written with q = g^2 (``_q_world``): grad q_i + mu grad q_j = 0,
    q_i = q_j, which has the same solution X as with g and the same mu.

    Parameters
    ----------
    Oi, Oj : 3-tuples, geometric origins (normalised world frame).
    Ri, Rj : 9-tuples, row-major local -> world rotations of the geometric frames.
    semi_i, semi_j : 6-tuples rx+, rx-, ry+, ry-, rz+, rz- (normalised).
    n1i, n2i, n1j, n2j : blockiness.
    oct_i, oct_j : piece selectors (-1 piecewise, 0..7 fixed octant).
    X0 : 3-tuple initial point; mu0 : initial multiplier (<= 0: estimated from the gradients).
    t0 : the common gauge at X0 when known (a warm start's, from the history), from which
         the general solve takes the first roots of both bodies (``shapefn._root``; the
         series falls back to pow where a gauge at X0 is not near it); 0: unknown.
    tol : convergence tolerance on the residual (relative, dimensionless).
    max_iter : iteration cap.

    Returns
    -------
    (status, X, mu, t, iterations, G, tj) with X a 3-tuple, t = g_i(X) the common gauge value,
    G = grad q_i(X) (a 3-tuple along the contact normal) and tj = g_j(X): the last evaluation,
    from which ``overlap_at`` finishes a contact without evaluating anything again.

    Evaluations. The Hessians at the starting point are taken at once, with its gradients: a
    warm start almost never meets the tolerance as it is (a bed at rest moves its contacts by
    about 1e-6 of their size per step), so testing it first would cost two gradients that the
    Hessians then repeat. Later iterations test the residual from the line search's gradients
    before any Hessian: the last iteration's line search gives the residual that ends the solve.
    Two quadratic pieces (n1 = n2 = 2 with a fixed octant: ellipsoids, and the octants of
    poly-ellipsoids such as the pebble) are solved by ``_quadratic_midway``, the same iteration
    in body i's frame; any other pair by ``_general_midway``.

    This dispatch, the quadratic solve and the contact functions around it are inlined
    (``inline="always"``) so that a warm contact of quadratic pieces makes no call: a call
    passes some 50 scalars (the tuples are flattened), most of them through the stack, and
    the calls of a warm pebble contact took about half its time (pebble bed at rest, one
    thread, with the quadratic solve: 294 -> 156 ns per touching pair, benchmarks/RESULTS.md).
    The general solve stays a call (four call sites, and its evaluations dominate it).
    """
    if n1i == 2.0 and n2i == 2.0 and oct_i >= 0 and n1j == 2.0 and n2j == 2.0 and oct_j >= 0:
        ai, bi, ci = piece_axes(0.0, 0.0, 0.0, semi_i, oct_i)
        aj, bj, cj = piece_axes(0.0, 0.0, 0.0, semi_j, oct_j)
        return _quadratic_midway(Oi, Ri, ai, bi, ci, Oj, Rj, aj, bj, cj, X0, mu0, tol, max_iter)
    return _general_midway(Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j, oct_j, X0,
                           mu0, t0, tol, max_iter)


@jit
def _general_midway(Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j, oct_j,
                   X0, mu0, t0, tol, max_iter):
    """``midway_solve`` for any other pair of pieces."""
    X = X0
    qi, ix, iy, iz, ixx, iyy, izz, ixy, ixz, iyz = _q_world(X, Oi, Ri, semi_i, n1i, n2i, oct_i,
                                                            t0)
    qj, jx, jy, jz, jxx, jyy, jzz, jxy, jxz, jyz = _q_world(X, Oj, Rj, semi_j, n1j, n2j, oct_j,
                                                            t0)
    mu = _first_mu(mu0, ix, iy, iz, jx, jy, jz)
    for it in range(max_iter):
        r1sq, r2, phi, gsq = _residual(ix, iy, iz, jx, jy, jz, qi, qj, mu)
        if not (finite(phi) and finite(gsq)):
            return NOT_FINITE, X, mu, math.sqrt(abs(qi)), it, (ix, iy, iz), math.sqrt(abs(qj))
        if r1sq <= tol * tol * gsq and abs(r2) <= tol * qi:
            return CONVERGED, X, mu, math.sqrt(qi), it, (ix, iy, iz), math.sqrt(qj)
        if it > 0:
            # The start's Hessians came with its gradients; a later iteration takes them here,
            # with q and the gradient again (the roots from the line search's, at X).
            qi, ix, iy, iz, ixx, iyy, izz, ixy, ixz, iyz = _q_world(X, Oi, Ri, semi_i, n1i, n2i,
                                                                    oct_i, math.sqrt(qi))
            qj, jx, jy, jz, jxx, jyy, jzz, jxy, jxz, jyz = _q_world(X, Oj, Rj, semi_j, n1j, n2j,
                                                                    oct_j, math.sqrt(qj))
        ok, dx, dy, dz, dmu, step, alpha = _newton_step(
            ix, iy, iz, jx, jy, jz, qi, qj, mu, ixx + mu * jxx, iyy + mu * jyy, izz + mu * jzz,
            ixy + mu * jxy, ixz + mu * jxz, iyz + mu * jyz)
        if not ok:
            return SINGULAR, X, mu, math.sqrt(qi), it, (ix, iy, iz), math.sqrt(qj)
        if _stalled(step, r1sq, gsq, r2, qi):
            return CONVERGED, X, mu, math.sqrt(qi), it, (ix, iy, iz), math.sqrt(qj)
        # Backtrack on |residual|^2 (the trial points' roots from the start's).
        gi0 = math.sqrt(qi)
        gj0 = math.sqrt(qj)
        for _ in range(30):
            Xn = (X[0] + alpha * dx, X[1] + alpha * dy, X[2] + alpha * dz)
            mun = mu + alpha * dmu
            qi, ix, iy, iz = _q_grad_world(Xn, Oi, Ri, semi_i, n1i, n2i, oct_i, gi0)
            qj, jx, jy, jz = _q_grad_world(Xn, Oj, Rj, semi_j, n1j, n2j, oct_j, gj0)
            if _descends(ix, iy, iz, jx, jy, jz, qi, qj, mun, alpha, phi):
                break
            alpha *= 0.5
        X = Xn
        mu = mun
    return MAX_ITER, X, mu, math.sqrt(abs(qi)), max_iter, (ix, iy, iz), math.sqrt(abs(qj))


@jit(inline="always")
def quadratic_frame(Ri, ai, bi, ci, Rj, aj, bj, cj, dx, dy, dz):
    """The constants of ``_quadratic_midway`` for pieces (ai, bi, ci) of body i and (aj, bj,
    cj) of body j, (dx, dy, dz) = O_j - O_i: (1/ai^2, 1/bi^2, 1/ci^2, 1/aj^2, 1/bj^2, 1/cj^2,
    R = R_i^T R_j, M = R D_j R^T as (xx, yy, zz, xy, xz, yz), o = R_i^T (O_j - O_i))."""
    ej0 = 1.0 / (aj * aj)
    ej1 = 1.0 / (bj * bj)
    ej2 = 1.0 / (cj * cj)
    R = rot_t_mul(Ri, Rj)
    mxx, myy, mzz, mxy, mxz, myz = rot_diagonal(R, ej0, ej1, ej2)
    ox, oy, oz = rot_apply_t(Ri, dx, dy, dz)
    return (1.0 / (ai * ai), 1.0 / (bi * bi), 1.0 / (ci * ci), ej0, ej1, ej2, R, mxx, myy, mzz,
            mxy, mxz, myz, ox, oy, oz)


@jit(inline="always")
def _quadratic_midway(Oi, Ri, ai, bi, ci, Oj, Rj, aj, bj, cj, X0, mu0, tol, max_iter):
    """``midway_solve`` for two quadratic pieces: the octant (ai, bi, ci) of body i and
    (aj, bj, cj) of body j, n1 = n2 = 2 (ellipsoids, and the octants of poly-ellipsoids such
    as the pebble). The iteration and tests of ``_general_midway`` (and the point after the
    last step is tested too), in body i's frame, where

        q_i(x) = x . D_i x,    q_j(x) = (x - o) . M (x - o),    M = R D_j R^T,

    D = diag(1/a^2, 1/b^2, 1/c^2), R = R_i^T R_j and o = R_i^T (O_j - O_i): the Hessians 2 D_i
    and 2 M are constant, taken once, and an evaluation needs the one rotation R (no world
    frame), so the line search evaluates its trial points instead of extrapolating them."""
    ei0, ei1, ei2, ej0, ej1, ej2, R, mxx, myy, mzz, mxy, mxz, myz, ox, oy, oz = quadratic_frame(
        Ri, ai, bi, ci, Rj, aj, bj, cj, Oj[0] - Oi[0], Oj[1] - Oi[1], Oj[2] - Oi[2])
    x, y, z = rot_apply_t(Ri, X0[0] - Oi[0], X0[1] - Oi[1], X0[2] - Oi[2])
    qi, ix, iy, iz, qj, jx, jy, jz = _quadratic_pair(x, y, z, ei0, ei1, ei2, ox, oy, oz, R, ej0,
                                                      ej1, ej2)
    mu = _first_mu(mu0, ix, iy, iz, jx, jy, jz)
    status = MAX_ITER
    it = 0
    while True:
        r1sq, r2, phi, gsq = _residual(ix, iy, iz, jx, jy, jz, qi, qj, mu)
        if not (finite(phi) and finite(gsq)):
            status = NOT_FINITE
            break
        if r1sq <= tol * tol * gsq and abs(r2) <= tol * qi:
            status = CONVERGED
            break
        if it == max_iter:
            break
        ok, dx, dy, dz, dmu, step, alpha = _newton_step(
            ix, iy, iz, jx, jy, jz, qi, qj, mu, 2.0 * (ei0 + mu * mxx), 2.0 * (ei1 + mu * myy),
            2.0 * (ei2 + mu * mzz), 2.0 * mu * mxy, 2.0 * mu * mxz, 2.0 * mu * myz)
        if not ok:
            status = SINGULAR
            break
        if _stalled(step, r1sq, gsq, r2, qi):
            status = CONVERGED
            break
        for _ in range(30):
            xn = x + alpha * dx
            yn = y + alpha * dy
            zn = z + alpha * dz
            mun = mu + alpha * dmu
            qi, ix, iy, iz, qj, jx, jy, jz = _quadratic_pair(xn, yn, zn, ei0, ei1, ei2, ox, oy,
                                                              oz, R, ej0, ej1, ej2)
            if _descends(ix, iy, iz, jx, jy, jz, qi, qj, mun, alpha, phi):
                break
            alpha *= 0.5
        x = xn
        y = yn
        z = zn
        mu = mun
        it += 1
    wx, wy, wz = rot_apply(Ri, x, y, z)
    G = rot_apply(Ri, ix, iy, iz)
    return (status, (Oi[0] + wx, Oi[1] + wy, Oi[2] + wz), mu, math.sqrt(abs(qi)), it, G,
            math.sqrt(abs(qj)))


@jit(inline="always")
def _quadratic_pair(x, y, z, ei0, ei1, ei2, ox, oy, oz, R, ej0, ej1, ej2):
    """q_i, grad q_i, q_j, grad q_j of ``_quadratic_midway`` at (x, y, z) in body i's frame;
    q_j is taken in body j's frame (its point R^T (x - o)), where a sliver's 1 / c^2 multiplies
    its own coordinate only: through M in body i's frame it would cost q_j 1 / c^2 times the
    round-off of the point, and the residual could then not reach the tolerance."""
    ux, uy, uz = rot_apply_t(R, x - ox, y - oy, z - oz)
    wx = ej0 * ux
    wy = ej1 * uy
    wz = ej2 * uz
    gx, gy, gz = rot_apply(R, 2.0 * wx, 2.0 * wy, 2.0 * wz)
    return (ei0 * x * x + ei1 * y * y + ei2 * z * z, 2.0 * ei0 * x, 2.0 * ei1 * y,
            2.0 * ei2 * z, ux * wx + uy * wy + uz * wz, gx, gy, gz)


@jit
def support_gap(ux, uy, uz, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j):
    """u . (O_j - O_i) - h_i(u) - h_j(-u): positive means the plane normal to u separates the
    bodies (an exact certificate of no contact), for a unit world direction u from i to j."""
    ax, ay, az = rot_apply_t(Ri, ux, uy, uz)
    px, py, pz = polysq_support(ax, ay, az, semi_i, n1i, n2i)
    bx, by, bz = rot_apply_t(Rj, -ux, -uy, -uz)
    qx, qy, qz = polysq_support(bx, by, bz, semi_j, n1j, n2j)
    hi = ax * px + ay * py + az * pz
    hj = bx * qx + by * qy + bz * qz
    return ux * (Oj[0] - Oi[0]) + uy * (Oj[1] - Oi[1]) + uz * (Oj[2] - Oi[2]) - hi - hj


@jit
def _inner_minimise(X, a, Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j, oct_j,
                    tol, max_iter):
    """Minimise the convex w = a q_i + (1 - a) q_j (q = g^2) by damped Newton with Armijo
    backtracking; the gauges themselves would not do (a weighted sum of gauges is minimised at
    a centre unless the weights balance exactly)."""
    b = 1.0 - a
    w0 = (a * gauge_world(X, Oi, Ri, semi_i, n1i, n2i, oct_i) ** 2
          + b * gauge_world(X, Oj, Rj, semi_j, n1j, n2j, oct_j) ** 2)
    for it in range(max_iter):
        qi, ix, iy, iz, ixx, iyy, izz, ixy, ixz, iyz = _q_world(
            X, Oi, Ri, semi_i, n1i, n2i, oct_i, 0.0)
        qj, jx, jy, jz, jxx, jyy, jzz, jxy, jxz, jyz = _q_world(
            X, Oj, Rj, semi_j, n1j, n2j, oct_j, 0.0)
        wx = a * ix + b * jx
        wy = a * iy + b * jy
        wz = a * iz + b * jz
        gn = math.sqrt(wx * wx + wy * wy + wz * wz)
        scale = a * math.sqrt(ix * ix + iy * iy + iz * iz) + b * math.sqrt(jx * jx + jy * jy
                                                                           + jz * jz)
        if gn <= tol * scale:
            return True, X
        hxx = a * ixx + b * jxx
        hyy = a * iyy + b * jyy
        hzz = a * izz + b * jzz
        lam = 1e-10 * (abs(hxx) + abs(hyy) + abs(hzz)) + 1e-300
        ok, dx, dy, dz = solve_sym3(hxx + lam, hyy + lam, hzz + lam, a * ixy + b * jxy,
                                     a * ixz + b * jxz, a * iyz + b * jyz, -wx, -wy, -wz)
        if not ok or dx * wx + dy * wy + dz * wz >= 0.0:
            dx, dy, dz = -wx, -wy, -wz
        step = math.sqrt(dx * dx + dy * dy + dz * dz)
        alpha = 1.0 if step <= 0.25 else 0.25 / step
        slope = dx * wx + dy * wy + dz * wz
        for _ in range(50):
            Xn = (X[0] + alpha * dx, X[1] + alpha * dy, X[2] + alpha * dz)
            wn = (a * gauge_world(Xn, Oi, Ri, semi_i, n1i, n2i, oct_i) ** 2
                  + b * gauge_world(Xn, Oj, Rj, semi_j, n1j, n2j, oct_j) ** 2)
            if wn <= w0 + 1e-4 * alpha * slope:
                break
            alpha *= 0.5
        if alpha * step < 1e-16:
            return True, X
        X = Xn
        w0 = wn
    return False, X


@jit
def dual_solve(Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j, oct_j, X0, mu0, tol,
               max_iter):
    """Robust fallback for ``midway_solve``: the same midway point through the dual problem.

    For a in (0, 1), X(a) minimises the convex a g_i + (1 - a) g_j (damped Newton, always
    descends); h(a) = g_i(X(a)) - g_j(X(a)) decreases monotonically and its root a* gives the
    midway point with mu = (1 - a*) / a*. The root is bracketed and found by bisection blended
    with the secant rule. Slower than the direct solve, but globally convergent.
    Returns (status, X, mu, t, iterations) like ``midway_solve``.
    """
    a = 1.0 / (1.0 + mu0) if mu0 > 0.0 else 0.5
    lo = 0.0
    hi = 1.0
    h_lo = 1.0
    h_hi = -1.0
    X = X0
    for it in range(4 * max_iter):
        ok, X = _inner_minimise(X, a, Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j,
                                oct_j, tol, max_iter)
        gi = gauge_world(X, Oi, Ri, semi_i, n1i, n2i, oct_i)
        gj = gauge_world(X, Oj, Rj, semi_j, n1j, n2j, oct_j)
        h = gi - gj
        if not finite(h):
            return NOT_FINITE, X, 1.0, gi, it
        if ok and abs(h) <= tol * max(gi, 1e-300):
            return CONVERGED, X, (1.0 - a) / a, gi, it
        if h > 0.0:
            lo = a
            h_lo = h
        else:
            hi = a
            h_hi = h
        if hi - lo <= 1e-15:
            return (CONVERGED if ok else MAX_ITER), X, (1.0 - a) / a, gi, it
        # Secant inside the bracket when both ends are known, else bisection.
        if 0.0 < lo and hi < 1.0:
            a_new = lo + (hi - lo) * h_lo / (h_lo - h_hi)
            if not (lo + 0.05 * (hi - lo) < a_new < hi - 0.05 * (hi - lo)):
                a_new = 0.5 * (lo + hi)
        else:
            a_new = 0.5 * (lo + hi)
        a = a_new
    return MAX_ITER, X, (1.0 - a) / a, gauge_world(X, Oi, Ri, semi_i, n1i, n2i, oct_i), 4 * max_iter


@jit
def segment_guess(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j):
    """The point on the segment O_i O_j where the two (piecewise) gauges are equal.

    Closed form, by homogeneity: g_i(O_i + s D) = s g_i(D) and g_j(O_i + s D) = (1 - s) g_j(-D).
    Exact for two spheres.
    """
    dx = Oj[0] - Oi[0]
    dy = Oj[1] - Oi[1]
    dz = Oj[2] - Oi[2]
    gi = gauge_world((Oj[0], Oj[1], Oj[2]), Oi, Ri, semi_i, n1i, n2i, -1)
    gj = gauge_world((Oi[0], Oi[1], Oi[2]), Oj, Rj, semi_j, n1j, n2j, -1)
    s = gj / (gi + gj) if gi + gj > 0.0 else 0.5
    return (Oi[0] + s * dx, Oi[1] + s * dy, Oi[2] + s * dz)


@jit
def surface_along(X, nx, ny, nz, O, R, semi, n1, n2, oct_code, tol, max_iter):
    """Distance s >= 0 from X (inside the body) along the unit direction n to the surface g = 1.

    The gauge is convex along the ray, so Newton from the first-order estimate overshoots at most
    once and then decreases monotonically to the root; a bracket guards the rest.
    Returns (ok, s).
    """
    g, gx, gy, gz = gauge_grad_world(X, O, R, semi, n1, n2, oct_code)
    slope = gx * nx + gy * ny + gz * nz
    if g >= 1.0:
        return g - 1.0 < tol, 0.0
    lo = 0.0
    hi = -1.0
    s = (1.0 - g) / slope if slope > 0.0 else 1.0
    for _ in range(max_iter):
        P = (X[0] + s * nx, X[1] + s * ny, X[2] + s * nz)
        g, gx, gy, gz = gauge_grad_world(P, O, R, semi, n1, n2, oct_code)
        f = g - 1.0
        if abs(f) <= tol:
            return True, s
        if f < 0.0:
            lo = s
        else:
            hi = s
        slope = gx * nx + gy * ny + gz * nz
        s_new = s - f / slope if slope > 0.0 else -1.0
        if hi < 0.0:
            if not (s_new > lo):
                s_new = 2.0 * s + 1e-3
        elif not (lo < s_new < hi):
            s_new = 0.5 * (lo + hi)
        s = s_new
    return False, s


@jit(inline="always")
def overlap_at(X, G, gi, gj, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j):
    """Normal and overlap at a midway point X, from a vector G along grad g_i(X) and the gauges
    gi = g_i(X), gj = g_j(X) (the last evaluation of ``midway_solve``, or ``contact_at``'s).

    The normal is the paper's n = grad g_i(X) / |grad g_i(X)|, from body i to body j. The overlap
    is measured between the two surface points that are deepest along n, the support points
    x_i(n) and x_j(-n): delta = h_i(n) + h_j(-n) - n . (O_j - O_i) (PHYSICS.md §3). For smooth
    bodies this equals the paper's gamma - beta along the ray through X (1-D Newton) to second
    order in the overlap, but the ray through X can miss the deepest point of a sharp feature:
    for the hemisphere's 0.01 mm rim pressed into a flat face the ray gives 4 % of the true
    penetration, the support points give it exactly. The result is the minimum translational
    distance evaluated at n, so a normal error enters only quadratically.

    The support points come from X itself, by homogeneity: the gauge is of degree one about each
    origin, so its gradient is the same at X and at O + (X - O) / g(X), the surface point on the
    ray from O through X. That point has the outward normal n, so it is x_i(n) exactly, with
    h_i(n) = n . (X - O_i) / g_i(X). At the midway point grad g_j(X) is opposite to n, so
    O_j + (X - O_j) / g_j(X) is x_j(-n) to the solve's tolerance: a point of body j, whose
    height along -n is below h_j(-n) by the square of the residual's angle (1e-16 at the default
    tolerance). No powers at all, where the support points take 4 to 6 ``pow`` each for n != 2.
    Where a gauge is 0 (X at an origin: bodies inside each other) the support points are
    computed (``support_gap``).
    Returns (ok, overlap, nx, ny, nz).
    """
    norm = math.sqrt(G[0] * G[0] + G[1] * G[1] + G[2] * G[2])
    if not (norm > 0.0 and finite(norm)):
        return False, 0.0, 0.0, 0.0, 0.0
    nx = G[0] / norm
    ny = G[1] / norm
    nz = G[2] / norm
    if gi > 0.0 and gj > 0.0:
        overlap = _support_overlap(nx, ny, nz, X, gi, gj, Oi, Oj)
    else:
        overlap = -support_gap(nx, ny, nz, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
    return finite(overlap), overlap, nx, ny, nz


@jit(inline="always")
def _support_overlap(nx, ny, nz, X, gi, gj, Oi, Oj):
    """``overlap_at``'s h_i(n) + h_j(-n) - n . (O_j - O_i) from the midway point X and its
    gauges gi, gj > 0 (the support points by homogeneity)."""
    hi = (nx * (X[0] - Oi[0]) + ny * (X[1] - Oi[1]) + nz * (X[2] - Oi[2])) / gi
    hj = -(nx * (X[0] - Oj[0]) + ny * (X[1] - Oj[1]) + nz * (X[2] - Oj[2])) / gj
    return hi + hj - (nx * (Oj[0] - Oi[0]) + ny * (Oj[1] - Oi[1]) + nz * (Oj[2] - Oi[2]))


@jit(inline="always")
def contact_at(solved, X, G, gi, gj, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j):
    """Normal and overlap of a touching pair at its midway point X (``overlap_at``): from the
    solve's last evaluation (G, gi, gj) when ``solved`` by ``midway_solve``, else from the two
    piecewise gauges at X (the dual solve's X comes with no evaluation).
    Returns (ok, overlap, nx, ny, nz)."""
    if not solved:
        gi, gx, gy, gz = gauge_grad_world(X, Oi, Ri, semi_i, n1i, n2i, -1)
        gj = gauge_world(X, Oj, Rj, semi_j, n1j, n2j, -1)
        G = (gx, gy, gz)
    return overlap_at(X, G, gi, gj, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)


@jit
def no_contact(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j):
    """Exact certificates of no contact, cheapest first: the boxes of the whole bodies are
    disjoint (no transcendental functions), or the plane normal to the centre line separates the
    support points. A separated pair returns no midway point, so it keeps no warm start.

    Returns (separated, gap): gap > 0 is the separation proven (normalised): along a face
    normal of the boxes (``bodies_separated``) or along the centre line (``support_gap``); 0
    when only a cross axis of the boxes proved it, or nothing did. (Box-separated pairs without
    a gap were proven apart afresh every step: 635 of the pebble bed's 7944 rows, 6 % of its
    step.)"""
    boxes_apart, box_gap = bodies_separated(Oi, Ri, semi_i, Oj, Rj, semi_j)
    if boxes_apart:
        return True, box_gap
    dx = Oj[0] - Oi[0]
    dy = Oj[1] - Oi[1]
    dz = Oj[2] - Oi[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if not d > 0.0:
        return False, 0.0
    gap = support_gap(dx / d, dy / d, dz / d, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j,
                      n2j)
    return gap > 0.0, max(gap, 0.0)


@jit
def separation_at(X, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j):
    """Separation along the normal of body i's gauge at X (``support_gap``; <= 0: none proven).
    At a converged midway point with common gauge t >= 1 that plane separates the bodies."""
    g, gx, gy, gz = gauge_grad_world(X, Oi, Ri, semi_i, n1i, n2i, -1)
    norm = math.sqrt(gx * gx + gy * gy + gz * gz)
    if not (norm > 0.0 and finite(norm)):
        return 0.0
    return support_gap(gx / norm, gy / norm, gz / norm, Oi, Ri, semi_i, n1i, n2i, Oj, Rj,
                       semi_j, n1j, n2j)


@jit(inline="always")
def contact_sq(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j, warm, Xw, muw, tw, tol,
               max_iter):
    """Contact of two symmetric superquadrics (classes ELLIPSOID and SQ): one body each, no
    octant logic; ellipsoids take the integer-power branch of the shape functions.

    Order: without a warm start the no-contact certificates (``no_contact``); Newton from the
    warm start (history), Newton cold from the segment point if there is none or it failed,
    and the dual solve if Newton failed and the last normal does not separate the bodies. A
    warm pair skips ``no_contact``: it is mostly a lasting contact, for which the certificates
    always fail (two support points each, four ``pow`` calls apiece for n != 2), and a warm pair
    apart is proven apart by its converged midway point (t >= 1, ``separation_at``) instead.
    (Measured: settled beds of 1500 cube-like bodies 14 % and ellipsoids 12 % faster per step.)
    All lengths are normalised by the caller.

    ``tw``: the warm start's common gauge (``midway_solve``'s t0; 0: unknown).
    Returns (status, touching, overlap, nx, ny, nz, X, mu, iterations, gap, t), gap > 0 the
    separation proven for a pair apart (normalised; 0 when none was measured), t the common
    gauge at X when solved (the next warm start's tw; 0: none).
    """
    gap = 0.0
    if not warm:
        sep, gap = no_contact(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
        if sep:
            return CONVERGED, False, 0.0, 0.0, 0.0, 0.0, Oi, math.nan, 0, gap, 0.0
    iters = 0
    status = MAX_ITER
    X = Oi
    mu = -1.0
    t = 2.0
    G = (0.0, 0.0, 0.0)
    tj = 2.0
    if warm:
        status, X, mu, t, it, G, tj = midway_solve(Oi, Ri, semi_i, n1i, n2i, 0, Oj, Rj, semi_j,
                                                   n1j, n2j, 0, Xw, muw, tw, tol, max_iter)
        iters += it
    seg = X  # the segment point is only needed (and computed) when the warm start fails
    if status != CONVERGED:
        seg = segment_guess(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
        status, X, mu, t, it, G, tj = midway_solve(Oi, Ri, semi_i, n1i, n2i, 0, Oj, Rj, semi_j,
                                                   n1j, n2j, 0, seg, -1.0, 0.0, tol,
                                                   max_iter)
        iters += it
    solved = status == CONVERGED  # X, G, t, tj from midway_solve
    if not solved:
        sep, X, mu, t, it, gap = rescue(X, mu, Oi, Ri, semi_i, n1i, n2i, 0, Oj, Rj, semi_j,
                                         n1j, n2j, 0, seg, tol, max_iter)
        iters += it
        if sep:
            return CONVERGED, False, 0.0, 0.0, 0.0, 0.0, X, mu, iters, gap, 0.0
        status = CONVERGED if finite(t) else MAX_ITER
        if t < 0.0:
            return MAX_ITER, False, 0.0, 0.0, 0.0, 0.0, X, mu, iters, 0.0, 0.0
    if t >= 1.0:
        gap = separation_at(X, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j) \
            if status == CONVERGED else 0.0
        return status, False, 0.0, 0.0, 0.0, 0.0, X, mu, iters, gap, t
    ok, overlap, nx, ny, nz = contact_at(solved, X, G, t, tj, Oi, Ri, semi_i, n1i, n2i, Oj, Rj,
                                         semi_j, n1j, n2j)
    if not ok:
        return MAX_ITER, False, 0.0, 0.0, 0.0, 0.0, X, mu, iters, 0.0, 0.0
    return status, True, overlap, nx, ny, nz, X, mu, iters, 0.0, t


@jit
def rescue(X, mu, Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j, oct_j, seg, tol,
           max_iter):
    """After a failed Newton solve: prove separation along the last normal estimate, else run
    the dual solve. Returns (separated, X, mu, t, iterations, gap); t < 0 flags a failure, gap
    is the proven separation (normalised) when separated."""
    if finite(X[0] + X[1] + X[2]):
        gap = separation_at(X, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
        if gap > 0.0:
            return True, X, mu, 2.0, 0, gap
    st, X, mu, t, it = dual_solve(Oi, Ri, semi_i, n1i, n2i, oct_i, Oj, Rj, semi_j, n1j, n2j,
                                  oct_j, seg, -1.0, tol, max_iter)
    if st != CONVERGED:
        return False, X, mu, -1.0, it, 0.0
    return False, X, mu, t, it, 0.0
