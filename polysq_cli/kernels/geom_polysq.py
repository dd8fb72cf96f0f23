"""Poly-superquadric contact: eight sub-OBBs per body, 15-axis SAT, midway Newton per surviving
octant pair, octant check (paper §3.2; PHYSICS.md §4).

The octant pair that contains the true midway point is always among the survivors (the point lies
inside both bodies and hence inside both octant boxes), and an octant-pair solution that passes
the octant check is the unique midway point of the whole bodies (geom_sq). So pairs are tried
warm pair first (before the box test, which a lasting contact then never needs), then the pair
holding the segment guess, then the rest; the first accepted answer ends the search. The 64 box
pairs are pruned by testing each octant box against the other body's whole box first. If every
octant pair fails, one Newton solve on the piecewise (C1) gauge is the
fallback; failures are reported, never hidden.
"""

import math

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.geom_sq import (CONVERGED, MAX_ITER, contact_at, in_octant, midway_solve,
                                        no_contact, octant_of, rescue, segment_guess,
                                        separation_at)
from polysq_cli.kernels.obb import body_box, centre_in_a, obb_overlap, rel_rotation
from polysq_cli.kernels.quat import rot_apply_t

OCTANT_EPS = 1e-9


@jit(inline="always")
def _octant_box(semi, k):
    """Local centre and half-extents of octant k's box [0, +-a] x [0, +-b] x [0, +-c]."""
    a = semi[1] if k & 1 else semi[0]
    b = semi[3] if k & 2 else semi[2]
    c = semi[5] if k & 4 else semi[4]
    return (-0.5 * a if k & 1 else 0.5 * a, -0.5 * b if k & 2 else 0.5 * b,
            -0.5 * c if k & 4 else 0.5 * c, 0.5 * a, 0.5 * b, 0.5 * c)


@jit
def surviving_octant_pairs(Oi, Ri, semi_i, Oj, Rj, semi_j):
    """64-bit mask of octant pairs (bit 8 ki + kj) whose boxes overlap.

    An octant box lies inside its body's box, so a pair can only survive if each of its boxes
    overlaps the other body's whole box: 8 + 8 tests against the body boxes select the
    candidates, and only their combinations get the pair test (instead of all 64).
    """
    R, A = rel_rotation(Ri, Rj)
    dx, dy, dz = rot_apply_t(Ri, Oj[0] - Oi[0], Oj[1] - Oi[1], Oj[2] - Oi[2])
    fax, fay, faz, fa0, fa1, fa2 = body_box(semi_i)
    fbx, fby, fbz, fb0, fb1, fb2 = body_box(semi_j)
    # Octant boxes of j (centres in frame i: d + R cB) against the body box of i.
    jmask = 0
    for kj in range(8):
        bx, by, bz, eb0, eb1, eb2 = _octant_box(semi_j, kj)
        cx, cy, cz = centre_in_a(dx, dy, dz, R, bx, by, bz)
        if obb_overlap(cx - fax, cy - fay, cz - faz, R, A, fa0, fa1, fa2, eb0, eb1, eb2):
            jmask |= 1 << kj
    if jmask == 0:
        return 0
    # Octant boxes of i against the body box of j.
    cx, cy, cz = centre_in_a(dx, dy, dz, R, fbx, fby, fbz)
    imask = 0
    for ki in range(8):
        ax, ay, az, ea0, ea1, ea2 = _octant_box(semi_i, ki)
        if obb_overlap(cx - ax, cy - ay, cz - az, R, A, ea0, ea1, ea2, fb0, fb1, fb2):
            imask |= 1 << ki
    mask = 0
    for kj in range(8):
        if not (jmask >> kj) & 1:
            continue
        bx, by, bz, eb0, eb1, eb2 = _octant_box(semi_j, kj)
        cx, cy, cz = centre_in_a(dx, dy, dz, R, bx, by, bz)
        for ki in range(8):
            if not (imask >> ki) & 1:
                continue
            ax, ay, az, ea0, ea1, ea2 = _octant_box(semi_i, ki)
            if obb_overlap(cx - ax, cy - ay, cz - az, R, A, ea0, ea1, ea2, eb0, eb1, eb2):
                mask |= 1 << (8 * ki + kj)
    return mask


@jit
def _accepts(X, Oi, Ri, ki, Oj, Rj, kj):
    xi, yi, zi = rot_apply_t(Ri, X[0] - Oi[0], X[1] - Oi[1], X[2] - Oi[2])
    xj, yj, zj = rot_apply_t(Rj, X[0] - Oj[0], X[1] - Oj[1], X[2] - Oj[2])
    return in_octant(xi, yi, zi, ki, OCTANT_EPS) and in_octant(xj, yj, zj, kj, OCTANT_EPS)


@jit(inline="always")
def contact_polysq(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j, warm, Xw, muw, octw,
                   tw, tol, max_iter):
    """Contact of two poly-superquadrics (normalised lengths, see geom_sq).

    Order: without a warm start the no-contact certificates of geom_sq (body boxes, centre
    line; skipped for a warm pair as in ``contact_sq``); Newton on the warm octant pair, which
    ends the search when its solution passes the octant check; otherwise the
    octant-box SAT (a second certificate) and Newton per surviving octant pair, the pair holding
    the segment guess first, accepting the first solution that passes the octant check;
    finally the rescue of geom_sq (separation along the last normal, else the dual solve on the
    piecewise gauge). ``warm``/``Xw``/``muw``/``octw``/``tw`` come from the contact history
    (octw = 8 ki + kj; tw the common gauge at Xw, 0: unknown).

    Returns (status, touching, overlap, nx, ny, nz, X, mu, oct_pair, iterations, pairs_tried,
    gap, t), gap > 0 the separation proven for a pair apart (normalised; 0 when none was
    measured), t the common gauge at X when solved (the next warm start's tw; 0: none).
    """
    gap = 0.0
    if not warm:
        sep, gap = no_contact(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
        if sep:
            return CONVERGED, False, 0.0, 0.0, 0.0, 0.0, Oi, math.nan, -1, 0, 0, gap, 0.0
    iters = 0
    tried = 0
    found = -1
    X = Oi
    seg = Oi
    mu = -1.0
    t = 2.0
    G = (0.0, 0.0, 0.0)
    tj = 2.0
    status = MAX_ITER
    # A warm octant pair whose solution passes the octant check is the unique midway point:
    # the box test is then not needed at all (the common case of a lasting contact).
    if warm and octw >= 0:
        tried += 1
        st, Xs, mus, ts, it, Gs, tjs = midway_solve(Oi, Ri, semi_i, n1i, n2i, octw // 8, Oj, Rj,
                                                    semi_j, n1j, n2j, octw % 8, Xw, muw, tw,
                                                    tol, max_iter)
        iters += it
        X = Xs
        mu = mus
        if st == CONVERGED and _accepts(Xs, Oi, Ri, octw // 8, Oj, Rj, octw % 8):
            found = octw
            t = ts
            G = Gs
            tj = tjs
            status = CONVERGED
    if found < 0:
        mask = surviving_octant_pairs(Oi, Ri, semi_i, Oj, Rj, semi_j)
        if mask == 0:
            return (CONVERGED, False, 0.0, 0.0, 0.0, 0.0, Oi, math.nan, -1, iters, tried, 0.0,
                    0.0)
        seg = segment_guess(Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
        if tried == 0:
            X = seg
        xi, yi, zi = rot_apply_t(Ri, seg[0] - Oi[0], seg[1] - Oi[1], seg[2] - Oi[2])
        xj, yj, zj = rot_apply_t(Rj, seg[0] - Oj[0], seg[1] - Oj[1], seg[2] - Oj[2])
        first = 8 * octant_of(xi, yi, zi) + octant_of(xj, yj, zj)
        for slot in range(65):
            if slot == 0:
                p = first
            else:
                p = slot - 1
                if p == first:
                    continue
            if (warm and p == octw) or not (mask >> p) & 1:
                continue
            tried += 1
            guess = Xw if warm else seg
            st, Xs, mus, ts, it, Gs, tjs = midway_solve(Oi, Ri, semi_i, n1i, n2i, p // 8, Oj, Rj,
                                                        semi_j, n1j, n2j, p % 8, guess,
                                                        muw if warm else -1.0,
                                                        tw if warm else 0.0, tol, max_iter)
            iters += it
            X = Xs
            mu = mus
            if st == CONVERGED and _accepts(Xs, Oi, Ri, p // 8, Oj, Rj, p % 8):
                found = p
                t = ts
                G = Gs
                tj = tjs
                status = CONVERGED
                break
    solved = found >= 0  # X, G, t, tj from an accepted midway_solve
    if not solved:
        sep, X, mu, t, it, gap = rescue(X, mu, Oi, Ri, semi_i, n1i, n2i, -1, Oj, Rj, semi_j,
                                         n1j, n2j, -1, seg, tol, max_iter)
        iters += it
        if sep:
            return CONVERGED, False, 0.0, 0.0, 0.0, 0.0, X, mu, -1, iters, tried, gap, 0.0
        if t < 0.0:
            return MAX_ITER, False, 0.0, 0.0, 0.0, 0.0, X, mu, -1, iters, tried, 0.0, 0.0
        status = CONVERGED
        xi, yi, zi = rot_apply_t(Ri, X[0] - Oi[0], X[1] - Oi[1], X[2] - Oi[2])
        xj, yj, zj = rot_apply_t(Rj, X[0] - Oj[0], X[1] - Oj[1], X[2] - Oj[2])
        found = 8 * octant_of(xi, yi, zi) + octant_of(xj, yj, zj)
    if t >= 1.0:
        gap = separation_at(X, Oi, Ri, semi_i, n1i, n2i, Oj, Rj, semi_j, n1j, n2j)
        return status, False, 0.0, 0.0, 0.0, 0.0, X, mu, found, iters, tried, gap, t
    ok, overlap, nx, ny, nz = contact_at(solved, X, G, t, tj, Oi, Ri, semi_i, n1i, n2i, Oj, Rj,
                                         semi_j, n1j, n2j)
    if not ok:
        return MAX_ITER, False, 0.0, 0.0, 0.0, 0.0, X, mu, found, iters, tried, 0.0, 0.0
    return status, True, overlap, nx, ny, nz, X, mu, found, iters, tried, 0.0, t
