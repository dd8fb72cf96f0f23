"""Poly-superquadric contact: eight sub-OBBs per body, 15-axis SAT, midway Newton per surviving
octant pair, octant check (paper §3.2; PHYSICS.md §4).

The octant pair that contains the true midway point is always among the survivors (the point lies
inside both bodies and hence inside both octant boxes), and an octant-pair solution that passes
the octant check is the unique midway point of the whole bodies (geom_sq). So pairs are tried
warm pair first, then the pair holding the segment guess, then the rest; the first accepted answer
ends the search. If every octant pair fails, one Newton solve on the piecewise (C1) gauge is the
fallback; failures are reported, never hidden.
"""

import math

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.geom_sq import (CONVERGED, MAX_ITER, rescue, finish_contact,
                                        in_octant, midway_solve, octant_of, segment_guess,
                                        support_gap)
from polysq_cli.kernels.quat import rot_apply_t

SAT_EPS = 1e-12
OCTANT_EPS = 1e-9


@jit
def _rel_rotation(Ri, Rj):
    """R = Ri^T Rj (row-major) and |R| + eps."""
    r = (Ri[0] * Rj[0] + Ri[3] * Rj[3] + Ri[6] * Rj[6],
         Ri[0] * Rj[1] + Ri[3] * Rj[4] + Ri[6] * Rj[7],
         Ri[0] * Rj[2] + Ri[3] * Rj[5] + Ri[6] * Rj[8],
         Ri[1] * Rj[0] + Ri[4] * Rj[3] + Ri[7] * Rj[6],
         Ri[1] * Rj[1] + Ri[4] * Rj[4] + Ri[7] * Rj[7],
         Ri[1] * Rj[2] + Ri[4] * Rj[5] + Ri[7] * Rj[8],
         Ri[2] * Rj[0] + Ri[5] * Rj[3] + Ri[8] * Rj[6],
         Ri[2] * Rj[1] + Ri[5] * Rj[4] + Ri[8] * Rj[7],
         Ri[2] * Rj[2] + Ri[5] * Rj[5] + Ri[8] * Rj[8])
    a = (abs(r[0]) + SAT_EPS, abs(r[1]) + SAT_EPS, abs(r[2]) + SAT_EPS,
         abs(r[3]) + SAT_EPS, abs(r[4]) + SAT_EPS, abs(r[5]) + SAT_EPS,
         abs(r[6]) + SAT_EPS, abs(r[7]) + SAT_EPS, abs(r[8]) + SAT_EPS)
    return r, a


@jit
def obb_overlap(t0, t1, t2, R, A, ea0, ea1, ea2, eb0, eb1, eb2):
    """15-axis separating-axis test (PHYSICS.md §4). t = centre of B minus centre of A in A's
    frame, R = R_A^T R_B and A = |R| + eps, both row-major; e = half-extents. True if the boxes
    overlap."""
    # Axes of A.
    if abs(t0) > ea0 + eb0 * A[0] + eb1 * A[1] + eb2 * A[2]:
        return False
    if abs(t1) > ea1 + eb0 * A[3] + eb1 * A[4] + eb2 * A[5]:
        return False
    if abs(t2) > ea2 + eb0 * A[6] + eb1 * A[7] + eb2 * A[8]:
        return False
    # Axes of B.
    if abs(t0 * R[0] + t1 * R[3] + t2 * R[6]) > ea0 * A[0] + ea1 * A[3] + ea2 * A[6] + eb0:
        return False
    if abs(t0 * R[1] + t1 * R[4] + t2 * R[7]) > ea0 * A[1] + ea1 * A[4] + ea2 * A[7] + eb1:
        return False
    if abs(t0 * R[2] + t1 * R[5] + t2 * R[8]) > ea0 * A[2] + ea1 * A[5] + ea2 * A[8] + eb2:
        return False
    # The nine cross axes A_i x B_j.
    ea = (ea0, ea1, ea2)
    eb = (eb0, eb1, eb2)
    t = (t0, t1, t2)
    for i in range(3):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(3):
            j1 = (j + 1) % 3
            j2 = (j + 2) % 3
            lhs = abs(t[i2] * R[3 * i1 + j] - t[i1] * R[3 * i2 + j])
            rhs = (ea[i1] * A[3 * i2 + j] + ea[i2] * A[3 * i1 + j]
                   + eb[j1] * A[3 * i + j2] + eb[j2] * A[3 * i + j1])
            if lhs > rhs:
                return False
    return True


@jit
def _octant_box(semi, k):
    """Local centre and half-extents of octant k's box [0, +-a] x [0, +-b] x [0, +-c]."""
    a = semi[1] if k & 1 else semi[0]
    b = semi[3] if k & 2 else semi[2]
    c = semi[5] if k & 4 else semi[4]
    return (-0.5 * a if k & 1 else 0.5 * a, -0.5 * b if k & 2 else 0.5 * b,
            -0.5 * c if k & 4 else 0.5 * c, 0.5 * a, 0.5 * b, 0.5 * c)


@jit
def surviving_octant_pairs(Oi, Ri, semi_i, Oj, Rj, semi_j):
    """64-bit mask of octant pairs (bit 8 ki + kj) whose boxes overlap."""
    R, A = _rel_rotation(Ri, Rj)
    dx, dy, dz = rot_apply_t(Ri, Oj[0] - Oi[0], Oj[1] - Oi[1], Oj[2] - Oi[2])
    mask = 0
    for kj in range(8):
        bx, by, bz, eb0, eb1, eb2 = _octant_box(semi_j, kj)
        # Centre of box B in frame i: d + R cB.
        cx = dx + R[0] * bx + R[1] * by + R[2] * bz
        cy = dy + R[3] * bx + R[4] * by + R[5] * bz
        cz = dz + R[6] * bx + R[7] * by + R[8] * bz
        for ki in range(8):
            ax, ay, az, ea0, ea1, ea2 = _octant_box(semi_i, ki)
            if obb_overlap(cx - ax, cy - ay, cz - az, R, A, ea0, ea1, ea2, eb0, eb1, eb2):
                mask |= 1 << (8 * ki + kj)
    return mask


@jit
def _accepts(X, Oi, Ri, ki, Oj, Rj, kj):
    xi, yi, zi = rot_apply_t(Ri, X[0] - Oi[0], X[1] - Oi[1], X[2] - Oi[2])
    xj, yj, zj = rot_apply_t(Rj, X[0] - Oj[0], X[1] - Oj[1], X[2] - Oj[2])
    return in_octant(xi, yi, zi, ki, OCTANT_EPS) and in_octant(xj, yj, zj, kj, OCTANT_EPS)


@jit
def contact_polysq(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j, warm, Xw, muw, octw,
                   tol, max_iter):
    """Contact of two poly-superquadrics (normalised lengths, see geom_sq).

    Order: the centre-line support test and the 8 x 8 octant-box SAT (exact no-contact
    certificates); Newton per surviving octant pair, warm pair first, then the pair holding the
    segment guess, then the rest, accepting the first solution that passes the octant check;
    finally the rescue of geom_sq (separation along the last normal, else the dual solve on the
    piecewise gauge). ``warm``/``Xw``/``muw``/``octw`` come from the contact history
    (octw = 8 ki + kj).

    Returns (status, touching, overlap, nx, ny, nz, X, mu, oct_pair, iterations, pairs_tried).
    """
    seg = segment_guess(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
    dx = Oj[0] - Oi[0]
    dy = Oj[1] - Oi[1]
    dz = Oj[2] - Oi[2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d > 0.0 and support_gap(dx / d, dy / d, dz / d, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j,
                               n1j, n2j) > 0.0:
        return CONVERGED, False, 0.0, 0.0, 0.0, 0.0, seg, 1.0, -1, 0, 0
    mask = surviving_octant_pairs(Oi, Ri, semi_i, Oj, Rj, semi_j)
    if mask == 0:
        return CONVERGED, False, 0.0, 0.0, 0.0, 0.0, seg, 1.0, -1, 0, 0
    xi, yi, zi = rot_apply_t(Ri, seg[0] - Oi[0], seg[1] - Oi[1], seg[2] - Oi[2])
    xj, yj, zj = rot_apply_t(Rj, seg[0] - Oj[0], seg[1] - Oj[1], seg[2] - Oj[2])
    first = 8 * octant_of(xi, yi, zi) + octant_of(xj, yj, zj)
    iters = 0
    tried = 0
    found = -1
    X = seg
    mu = -1.0
    t = 2.0
    status = MAX_ITER
    for slot in range(66):
        if slot == 0:
            if not warm or octw < 0:
                continue
            p = octw
        elif slot == 1:
            p = first
            if warm and p == octw:
                continue
        else:
            p = slot - 2
            if p == first or (warm and p == octw):
                continue
        if not (mask >> p) & 1:
            continue
        tried += 1
        guess = Xw if warm else seg
        st, Xs, mus, ts, it = midway_solve(Oi, Ri, semi_i, n1i, n2i, p // 8, Oj, Rj, semi_j,
                                           n1j, n2j, p % 8, guess, muw if warm else -1.0, tol,
                                           max_iter)
        iters += it
        if st == CONVERGED and _accepts(Xs, Oi, Ri, p // 8, Oj, Rj, p % 8):
            found = p
            X = Xs
            mu = mus
            t = ts
            status = CONVERGED
            break
        if st == CONVERGED or found < 0:
            X = Xs
            mu = mus
    if found < 0:
        sep, X, mu, t, it = rescue(X, mu, Oi, Ri, semi_i, n1i, n2i, -1, Oj, Rj, semi_j, n1j,
                                    n2j, -1, seg, tol, max_iter)
        iters += it
        if sep:
            return CONVERGED, False, 0.0, 0.0, 0.0, 0.0, X, mu, -1, iters, tried
        if t < 0.0:
            return MAX_ITER, False, 0.0, 0.0, 0.0, 0.0, X, mu, -1, iters, tried
        status = CONVERGED
        xi, yi, zi = rot_apply_t(Ri, X[0] - Oi[0], X[1] - Oi[1], X[2] - Oi[2])
        xj, yj, zj = rot_apply_t(Rj, X[0] - Oj[0], X[1] - Oj[1], X[2] - Oj[2])
        found = 8 * octant_of(xi, yi, zi) + octant_of(xj, yj, zj)
    if t >= 1.0:
        return status, False, 0.0, 0.0, 0.0, 0.0, X, mu, found, iters, tried
    ok, overlap, nx, ny, nz = finish_contact(X, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j,
                                             n2j, tol, max_iter)
    if not ok:
        return MAX_ITER, False, 0.0, 0.0, 0.0, 0.0, X, mu, found, iters, tried
    return status, True, overlap, nx, ny, nz, X, mu, found, iters, tried
