"""Warm contacts of two quadratic pieces a block at a time: the midway solve as a vector loop.

In a bed at rest or a slow flow nearly every touching pair of ellipsoids (or of superquadrics
with n1 = n2 = 2, or of poly-ellipsoids such as the pebble on their warm octant pair) starts
from the midway point of its last step and converges in one Newton step. Solved one row at a
time that step is a long chain of dependent operations (rotations, two 3 x 3 solves, a line
search evaluation, the overlap), about 140 ns of latency per contact with the processor mostly
waiting. ``geom_pairs._newton_rows`` therefore gathers such rows into a block of ``Q_BLOCK``
contacts (``quadratic_gather``), and ``quadratic_block`` runs the first Newton step of all of
them in one loop without branches, which LLVM vectorises: the iteration of
``geom_sq._quadratic_midway`` (its evaluations ``_quadratic_pair``, residual, Newton step and
stall test), but with the line search's first trial only and at most one step. A contact is
finished here when that is how the row solve would have finished it, touching (common gauge
t < 1) with a finite overlap (``geom_sq.overlap_at``'s support points) and, for the pieces of
a poly-ellipsoid, a midway point in their octant pair (``geom_polysq._accepts``); every other
row (no descent at the first trial, not converged after one step, apart, outside the octant
pair, a singular system, NaN) is handed back and solved by the row path from its warm start,
as if the block did not exist. The results agree with the row solve to round-off (the same
operations, contracted and ordered as the vector code does; test_warm_block), and a row's
result does not depend on the thread count or on which rows share its block
(``quadratic_block``). ``geom_sq.solve_sym3`` and ``_newton_step`` are written without
branches for this loop: LLVM (numba 0.68) does not vectorise it across their early returns
("loop control flow is not understood").

Block layout: column c of lane t at ``c * Q_BLOCK + t`` (float64); lengths normalised by the
pair's L with O_i at the origin, as in ``geom_pairs``.
"""

import math

import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite
from polysq_cli.kernels.geom_polysq import OCTANT_EPS
from polysq_cli.kernels.geom_sq import (_newton_step, _quadratic_pair, _residual, _stalled,
                                        _support_overlap, quadratic_frame)
from polysq_cli.kernels.quat import rot_apply, rot_apply_t

Q_BLOCK = 32
# inputs
Q_RI = 0  # R_i, row-major, 9 columns
Q_RJ = 9  # R_j, 9 columns
Q_OJ = 18  # O_j (normalised world frame, O_i = 0), 3 columns
Q_X0 = 21  # warm start in body i's frame (normalised), 3 columns
Q_MU0 = 24  # warm multiplier, > 0
Q_AI = 25  # semi-axes (a, b, c) of body i's piece (normalised), 3 columns
Q_AJ = 28  # body j's, 3 columns
Q_OCT = 31  # the pieces' octant pair 8 k_i + k_j to check the midway point against; -1: none
Q_ROW = 32  # the contact row (exact as a double); not read by quadratic_block
Q_L = 33  # the pair's length scale L, m; not read by quadratic_block
# outputs of quadratic_block
Q_DONE = 34  # 1.0: finished (the columns below hold the contact), 0.0: back to the row path
Q_X = 35  # midway point, normalised world frame, 3 columns
Q_N = 38  # unit normal from i to j, 3 columns
Q_OV = 41  # overlap, normalised
Q_XL = 42  # midway point in body i's frame (normalised): the next warm start, 3 columns
Q_MU = 45  # multiplier at the midway point
Q_IT = 46  # Newton iterations (0 or 1)
Q_T = 47  # common gauge at the midway point
Q_QUEUE = 48  # rows handed back to the row path (geom_pairs), as doubles
Q_COLUMNS = 49


@jit(inline="always")
def quadratic_gather(qb, t, k, L, Oj, Ri, Rj, si, sj, octs, x0, mu0):
    """Lane t of a block: row k's pair (normalised frame: O_j, rotations, the semi-axes si, sj
    of the two pieces, the octant pair octs they are to be checked against or -1), its warm
    start x0 (body i's frame, normalised) and multiplier mu0 > 0. A view from lane t, so that
    every store has a constant offset (``law_hertz_mindlin._block_slot``)."""
    lane = qb[t:]
    for c in range(9):
        lane[(Q_RI + c) * Q_BLOCK] = Ri[c]
        lane[(Q_RJ + c) * Q_BLOCK] = Rj[c]
    for c in range(3):
        lane[(Q_OJ + c) * Q_BLOCK] = Oj[c]
        lane[(Q_X0 + c) * Q_BLOCK] = x0[c]
    lane[Q_MU0 * Q_BLOCK] = mu0
    for c in range(3):
        lane[(Q_AI + c) * Q_BLOCK] = si[c]
        lane[(Q_AJ + c) * Q_BLOCK] = sj[c]
    lane[Q_OCT * Q_BLOCK] = octs
    lane[Q_ROW * Q_BLOCK] = k
    lane[Q_L * Q_BLOCK] = L


@jit(inline="always")
def _in_octant(x, y, z, k):
    """``geom_sq.in_octant`` with OCTANT_EPS, as selections."""
    nx = (k & 1) != 0
    ny = (k & 2) != 0
    nz = (k & 4) != 0
    return (((x <= OCTANT_EPS) if nx else (x >= -OCTANT_EPS))
            & ((y <= OCTANT_EPS) if ny else (y >= -OCTANT_EPS))
            & ((z <= OCTANT_EPS) if nz else (z >= -OCTANT_EPS)))


@jit(inline="always")
def _in_pieces(X, Ri, Rj, Oj, octs):
    """Whether the world midway point X (O_i = 0) lies in the octant pair octs = 8 k_i + k_j
    of the two bodies (``geom_polysq._accepts``)."""
    k = np.int64(octs)
    xi, yi, zi = rot_apply_t(Ri, X[0], X[1], X[2])
    xj, yj, zj = rot_apply_t(Rj, X[0] - Oj[0], X[1] - Oj[1], X[2] - Oj[2])
    return _in_octant(xi, yi, zi, k >> 3) & _in_octant(xj, yj, zj, k & 7)


@jit
def quadratic_block(qb, tol, max_iter):
    """The first Newton step of ``geom_sq._quadratic_midway`` for every lane of a block
    (module docstring), every branch a selection. Writes Q_DONE and, where done, the contact's
    columns. All Q_BLOCK lanes are solved, those past the rows gathered holding stale values
    (or the zeros the block starts with), so that every row goes through the vector code and
    none through the scalar remainder loop, whose contractions may round differently: a row's
    result then does not depend on its block's other rows or on its place there."""
    tol2 = tol * tol
    stepping = max_iter >= 1
    for t in range(Q_BLOCK):
        Ri = (qb[Q_RI * Q_BLOCK + t], qb[(Q_RI + 1) * Q_BLOCK + t],
              qb[(Q_RI + 2) * Q_BLOCK + t], qb[(Q_RI + 3) * Q_BLOCK + t],
              qb[(Q_RI + 4) * Q_BLOCK + t], qb[(Q_RI + 5) * Q_BLOCK + t],
              qb[(Q_RI + 6) * Q_BLOCK + t], qb[(Q_RI + 7) * Q_BLOCK + t],
              qb[(Q_RI + 8) * Q_BLOCK + t])
        Rj = (qb[Q_RJ * Q_BLOCK + t], qb[(Q_RJ + 1) * Q_BLOCK + t],
              qb[(Q_RJ + 2) * Q_BLOCK + t], qb[(Q_RJ + 3) * Q_BLOCK + t],
              qb[(Q_RJ + 4) * Q_BLOCK + t], qb[(Q_RJ + 5) * Q_BLOCK + t],
              qb[(Q_RJ + 6) * Q_BLOCK + t], qb[(Q_RJ + 7) * Q_BLOCK + t],
              qb[(Q_RJ + 8) * Q_BLOCK + t])
        Oj = (qb[Q_OJ * Q_BLOCK + t], qb[(Q_OJ + 1) * Q_BLOCK + t],
              qb[(Q_OJ + 2) * Q_BLOCK + t])
        x = qb[Q_X0 * Q_BLOCK + t]
        y = qb[(Q_X0 + 1) * Q_BLOCK + t]
        z = qb[(Q_X0 + 2) * Q_BLOCK + t]
        mu = qb[Q_MU0 * Q_BLOCK + t]
        ai = qb[Q_AI * Q_BLOCK + t]
        bi = qb[(Q_AI + 1) * Q_BLOCK + t]
        ci = qb[(Q_AI + 2) * Q_BLOCK + t]
        aj = qb[Q_AJ * Q_BLOCK + t]
        bj = qb[(Q_AJ + 1) * Q_BLOCK + t]
        cj = qb[(Q_AJ + 2) * Q_BLOCK + t]
        octs = qb[Q_OCT * Q_BLOCK + t]
        ei0, ei1, ei2, ej0, ej1, ej2, R, mxx, myy, mzz, mxy, mxz, myz, ox, oy, oz = \
            quadratic_frame(Ri, ai, bi, ci, Rj, aj, bj, cj, Oj[0], Oj[1], Oj[2])
        # The start: converged as it is, or one Newton step.
        qi, ix, iy, iz, qj, jx, jy, jz = _quadratic_pair(x, y, z, ei0, ei1, ei2, ox, oy, oz, R,
                                                          ej0, ej1, ej2)
        r1sq, r2, phi, gsq = _residual(ix, iy, iz, jx, jy, jz, qi, qj, mu)
        start_finite = finite(phi) & finite(gsq)
        at_start = (r1sq <= tol2 * gsq) & (abs(r2) <= tol * qi)
        ok, dx, dy, dz, dmu, step, alpha = _newton_step(
            ix, iy, iz, jx, jy, jz, qi, qj, mu, 2.0 * (ei0 + mu * mxx), 2.0 * (ei1 + mu * myy),
            2.0 * (ei2 + mu * mzz), 2.0 * mu * mxy, 2.0 * mu * mxz, 2.0 * mu * myz)
        # A step at the round-off floor ends the row solve at the start point too.
        at_start = at_start | (stepping & ok & _stalled(step, r1sq, gsq, r2, qi))
        xn = x + alpha * dx
        yn = y + alpha * dy
        zn = z + alpha * dz
        mun = mu + alpha * dmu
        qi1, ix1, iy1, iz1, qj1, jx1, jy1, jz1 = _quadratic_pair(xn, yn, zn, ei0, ei1, ei2, ox,
                                                                  oy, oz, R, ej0, ej1, ej2)
        r1sq1, r21, phi1, gsq1 = _residual(ix1, iy1, iz1, jx1, jy1, jz1, qi1, qj1, mun)
        # The line search's first trial descends, and the new point meets the tolerance.
        stepped = (stepping & ok & (phi1 <= (1.0 - 1e-4 * alpha) * phi) & finite(phi1)
                   & finite(gsq1) & (r1sq1 <= tol2 * gsq1) & (abs(r21) <= tol * qi1))
        done = start_finite & (at_start | stepped)
        x = x if at_start else xn
        y = y if at_start else yn
        z = z if at_start else zn
        mu = mu if at_start else mun
        qi = qi if at_start else qi1
        qj = qj if at_start else qj1
        ix = ix if at_start else ix1
        iy = iy if at_start else iy1
        iz = iz if at_start else iz1
        # The contact at the midway point (geom_sq.overlap_at; O_i = 0).
        gi = math.sqrt(max(qi, 0.0))  # a libm call (errno) for a possibly negative argument
        gj = math.sqrt(max(qj, 0.0))
        Gx, Gy, Gz = rot_apply(Ri, ix, iy, iz)
        X = rot_apply(Ri, x, y, z)
        norm = math.sqrt(Gx * Gx + Gy * Gy + Gz * Gz)
        nx = Gx / norm
        ny = Gy / norm
        nz = Gz / norm
        ov = _support_overlap(nx, ny, nz, X, gi, gj, (0.0, 0.0, 0.0), Oj)
        # The octant check of a poly-superquadric's pieces (geom_polysq._accepts, same sums).
        oct_ok = (octs < 0.0) | _in_pieces(X, Ri, Rj, Oj, octs)
        done = (done & (gi < 1.0) & (gi > 0.0) & (gj > 0.0) & (norm > 0.0) & finite(norm)
                & finite(ov) & oct_ok)
        qb[Q_DONE * Q_BLOCK + t] = 1.0 if done else 0.0
        qb[Q_X * Q_BLOCK + t] = X[0]
        qb[(Q_X + 1) * Q_BLOCK + t] = X[1]
        qb[(Q_X + 2) * Q_BLOCK + t] = X[2]
        qb[Q_N * Q_BLOCK + t] = nx
        qb[(Q_N + 1) * Q_BLOCK + t] = ny
        qb[(Q_N + 2) * Q_BLOCK + t] = nz
        qb[Q_OV * Q_BLOCK + t] = ov
        qb[Q_XL * Q_BLOCK + t] = x
        qb[(Q_XL + 1) * Q_BLOCK + t] = y
        qb[(Q_XL + 2) * Q_BLOCK + t] = z
        qb[Q_MU * Q_BLOCK + t] = mu
        qb[Q_IT * Q_BLOCK + t] = 0.0 if at_start else 1.0
        qb[Q_T * Q_BLOCK + t] = gi
