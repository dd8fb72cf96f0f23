"""Array kernels: contact geometry for a slice of the contact table, one kernel per pair class.

All share one signature (DESIGN.md §4)::

    geom_<class>(rows, pair_i, pair_j, origin, rot, shape_id, semi_axes, blockiness, r_bound,
                 path, hist, tol, max_iter, touch, overlap, normal, point, status, iters)
        -> failures

rows : (K,) int64, contact rows of this class. pair_i, pair_j : (C,) int64 particle indices.
origin : (N, 3) geometric origins, m. rot : (N, 9) shape-frame -> world rotations (row-major).
shape_id : (N,) int64. semi_axes : (S, 6) m. blockiness : (S, 2) n1, n2. r_bound : (S,) m,
bounding radius about the origin. path : (N,) m, each particle's summed pose distances
(``kernels.pose.pose_path``; NaN where not tracked: no certificate). hist : (C, N_HIST) contact
history, read and written (warm start and separation certificate columns). tol, max_iter :
Newton settings. Written per row: touch (bool, the bodies overlap by a converged solve: a failed
solve carries no force), overlap (m), normal (3, unit, from i to j), point (3, m, the midway
point), status (ST_*), iters (Newton iterations). Returns the number of rows whose solve did
not converge.

Separation certificates (the Newton classes): a pair proven apart by a gap g (the centre-line
support gap, the rescue's plane, or the plane of a midway point with common gauge t >= 1) stores
H_SEP = g - 1e-9 L + path_i + path_j. The gap between two convex bodies along a fixed direction
moves by at most the pose distances of the two bodies (``pose_path``), and a path only grows by
them, so while H_SEP > path_i + path_j the bodies are still apart: the row is written as apart
(converged, not touching, no iterations) without any transcendental function, and its history
is left as it was (a warm start stays for when the certificate runs out).

Lengths are normalised per pair by L = r_i + r_j and shifted to O_i before solving, so the
tolerances are relative. The Newton kernels run their rows in parallel; each row writes only
its own outputs and history, so the results do not depend on the thread count.
"""

import math

import numba
import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite
from polysq_cli.kernels.constants import (H_GAUGE, H_MU, H_OCT, H_SEP, H_WARM, H_X0_X, H_X0_Y,
                                          H_X0_Z, ST_CONVERGED, ST_SEPARATED, ST_SINGULAR)
from polysq_cli.kernels.geom_polysq import contact_polysq
from polysq_cli.kernels.geom_sq import contact_sq, piece_axes
from polysq_cli.kernels.quat import rot_apply, rot_apply_t
from polysq_cli.kernels.warm_block import (Q_BLOCK, Q_COLUMNS, Q_DONE, Q_IT, Q_L, Q_MU, Q_N,
                                           Q_OCT, Q_OV, Q_QUEUE, Q_ROW, Q_T, Q_X, Q_XL,
                                           quadratic_block, quadratic_gather)


@jit(inline="always")
def _frame(k, i, j, origin, rot, shape_id, semi_axes, blockiness, r_bound):
    """Normalised pair frame: O_i at 0, lengths / L. Returns (sep, L, Oj, Ri, Rj, si, sj, n...)."""
    si_ = np.uint64(shape_id[i])
    sj_ = np.uint64(shape_id[j])
    L = r_bound[si_] + r_bound[sj_]
    dx = origin[j, 0] - origin[i, 0]
    dy = origin[j, 1] - origin[i, 1]
    dz = origin[j, 2] - origin[i, 2]
    sep = dx * dx + dy * dy + dz * dz >= L * L
    inv = 1.0 / L
    Oj = (dx * inv, dy * inv, dz * inv)
    Ri = (rot[i, 0], rot[i, 1], rot[i, 2], rot[i, 3], rot[i, 4], rot[i, 5], rot[i, 6],
          rot[i, 7], rot[i, 8])
    Rj = (rot[j, 0], rot[j, 1], rot[j, 2], rot[j, 3], rot[j, 4], rot[j, 5], rot[j, 6],
          rot[j, 7], rot[j, 8])
    si = (semi_axes[si_, 0] * inv, semi_axes[si_, 1] * inv, semi_axes[si_, 2] * inv,
          semi_axes[si_, 3] * inv, semi_axes[si_, 4] * inv, semi_axes[si_, 5] * inv)
    sj = (semi_axes[sj_, 0] * inv, semi_axes[sj_, 1] * inv, semi_axes[sj_, 2] * inv,
          semi_axes[sj_, 3] * inv, semi_axes[sj_, 4] * inv, semi_axes[sj_, 5] * inv)
    return (sep, L, Oj, Ri, Rj, si, sj, blockiness[si_, 0], blockiness[si_, 1],
            blockiness[sj_, 0], blockiness[sj_, 1])


@jit(inline="always")
def _warm_guess(k, hist, Ri, L):
    """Warm-start point (normalised world frame) from the history stored in body i's frame."""
    x, y, z = rot_apply(Ri, hist[k, H_X0_X] / L, hist[k, H_X0_Y] / L, hist[k, H_X0_Z] / L)
    return (hist[k, H_WARM] > 0.5, (x, y, z), hist[k, H_MU], np.int64(hist[k, H_OCT]),
            hist[k, H_GAUGE])


@jit(inline="always")
def _store(k, i, st, touching, ov, nx, ny, nz, X, mu, octp, it, t, L, Ri, origin, hist,
           touch, overlap, normal, point, status, iters):
    status[k] = st
    iters[k] = it
    touch[k] = touching and st == ST_CONVERGED
    overlap[k] = ov * L if touching else 0.0
    normal[k, 0] = nx
    normal[k, 1] = ny
    normal[k, 2] = nz
    point[k, 0] = origin[i, 0] + X[0] * L
    point[k, 1] = origin[i, 1] + X[1] * L
    point[k, 2] = origin[i, 2] + X[2] * L
    if st == ST_CONVERGED and finite(mu):
        _keep_warm(k, hist, rot_apply_t(Ri, X[0] * L, X[1] * L, X[2] * L), mu, octp, t)
    else:
        hist[k, H_WARM] = 0.0


@jit(inline="always")
def _keep_warm(k, hist, x0, mu, octp, t):
    """Row k's next warm start: the midway point x0 in body i's frame (m), its multiplier,
    octant pair and common gauge (0 where not a positive number)."""
    hist[k, H_X0_X] = x0[0]
    hist[k, H_X0_Y] = x0[1]
    hist[k, H_X0_Z] = x0[2]
    hist[k, H_MU] = mu
    hist[k, H_OCT] = octp
    hist[k, H_GAUGE] = t if finite(t) and t > 0.0 else 0.0
    hist[k, H_WARM] = 1.0


@jit(inline="always")
def _certified(k, i, j, path, hist):
    return hist[k, H_SEP] > path[i] + path[j]


@jit(inline="always")
def _certify(k, i, j, gap, L, path, hist):
    """Keep the separation ``gap`` (normalised) proven at this pose, less 1e-9 L for round-off,
    as a certificate (0: none)."""
    slack = (gap - 1e-9) * L
    c = slack + path[i] + path[j]
    hist[k, H_SEP] = c if slack > 0.0 and finite(c) else 0.0


@jit(inline="always")
def _apart(k, status, touch, overlap, iters):
    """A certified pair: apart, no solve; its warm start (if any) is kept for when the
    certificate runs out."""
    status[k] = ST_CONVERGED
    touch[k] = False
    overlap[k] = 0.0
    iters[k] = 0


@jit(inline="always")
def _separated(k, status, touch, overlap, iters, hist):
    status[k] = ST_SEPARATED
    touch[k] = False
    overlap[k] = 0.0
    iters[k] = 0
    hist[k, H_WARM] = 0.0


@jit
def sphere_gap(i, j, origin, shape_id, semi_axes):
    """Centre line of spheres i and j: (dx, dy, dz) = O_j - O_i, its length d, radii r_i, r_j."""
    ri = semi_axes[shape_id[i], 0]
    rj = semi_axes[shape_id[j], 0]
    dx = origin[j, 0] - origin[i, 0]
    dy = origin[j, 1] - origin[i, 1]
    dz = origin[j, 2] - origin[i, 2]
    return dx, dy, dz, math.sqrt(dx * dx + dy * dy + dz * dz), ri, rj


@jit(parallel=True)
def geom_sphere_sphere(rows, pair_i, pair_j, origin, rot, shape_id, semi_axes, blockiness,
                       r_bound, path, hist, tol, max_iter, touch, overlap, normal, point, status,
                       iters):
    """Closed form for two spheres: overlap r_i + r_j - d, normal along the centre line, point on
    it where |X - O_i| / r_i = |X - O_j| / r_j (the midway point of the gauges)."""
    for m in numba.prange(rows.shape[0]):
        k = rows[m]
        i = pair_i[k]
        j = pair_j[k]
        dx, dy, dz, d, ri, rj = sphere_gap(i, j, origin, shape_id, semi_axes)
        if d >= ri + rj or d == 0.0:
            # Coincident centres have no normal; they never occur in a sane run and the
            # instability guard reports the overlap.
            status[k] = ST_SINGULAR if d == 0.0 else ST_SEPARATED
            touch[k] = False
            overlap[k] = 0.0
            iters[k] = 0
            hist[k, H_WARM] = 0.0
            continue
        s = ri / (ri + rj)
        status[k] = ST_CONVERGED
        iters[k] = 0
        touch[k] = True
        overlap[k] = ri + rj - d
        normal[k, 0] = dx / d
        normal[k, 1] = dy / d
        normal[k, 2] = dz / d
        point[k, 0] = origin[i, 0] + s * dx
        point[k, 1] = origin[i, 1] + s * dy
        point[k, 2] = origin[i, 2] + s * dz
    return 0


@jit
def _quadratic_flush(qb, cnt, tol, max_iter, pair_i, origin, hist, touch, overlap, normal, point,
                     status, iters):
    """Solve a block of warm quadratic rows (``warm_block.quadratic_block``) and store the rows
    it finished as ``_store`` would (their next warm start straight from body i's frame). The
    others are listed in the block's Q_QUEUE column for the row path; returns their number."""
    quadratic_block(qb, tol, max_iter)
    queued = 0
    for t in range(cnt):
        lane = qb[t:]
        k = np.uint64(np.int64(lane[Q_ROW * Q_BLOCK]))
        if not lane[Q_DONE * Q_BLOCK] > 0.5:
            qb[Q_QUEUE * Q_BLOCK + queued] = lane[Q_ROW * Q_BLOCK]
            queued += 1
            continue
        L = lane[Q_L * Q_BLOCK]
        i = np.uint64(pair_i[k])
        status[k] = ST_CONVERGED
        iters[k] = np.int64(lane[Q_IT * Q_BLOCK])
        touch[k] = True
        overlap[k] = lane[Q_OV * Q_BLOCK] * L
        for d in range(3):
            normal[k, d] = lane[(Q_N + d) * Q_BLOCK]
            point[k, d] = origin[i, d] + lane[(Q_X + d) * Q_BLOCK] * L
        # Symmetric bodies keep octant pair 0, as _store.
        _keep_warm(k, hist, (lane[Q_XL * Q_BLOCK] * L, lane[(Q_XL + 1) * Q_BLOCK] * L,
                             lane[(Q_XL + 2) * Q_BLOCK] * L), lane[Q_MU * Q_BLOCK],
                   max(lane[Q_OCT * Q_BLOCK], 0.0), lane[Q_T * Q_BLOCK])
        hist[k, H_SEP] = 0.0  # a touching pair proves no separation (_certify's 0)
    return queued


@jit
def _newton_rows(a, b, polysq, rows, pair_i, pair_j, origin, rot, shape_id, semi_axes,
                 blockiness, r_bound, path, hist, tol, max_iter, touch, overlap, normal, point,
                 status, iters, qb):
    """Rows rows[a:b] of a Newton class: symmetric superquadrics and ellipsoids (``contact_sq``)
    or poly-superquadrics (``polysq``: ``contact_polysq``). Returns the failed solves. (One
    serial loop per chunk of rows, so that the row helpers, which take arrays, are inlined:
    numba cannot inline them into a parallel loop, and a call with arrays costs about 7
    arguments per array.)

    Warm rows of two quadratic pieces (n1 = n2 = 2: ellipsoids, and poly-ellipsoids such as the
    pebble with their warm octant pair) go to the block ``qb`` (``warm_block``), which is
    solved when full and at the end; the rows it hands back come through this loop again
    (``queued``) and take the row path."""
    failures = 0
    m = a
    cnt = 0
    queued = 0
    while True:
        blockable = True
        if queued > 0:
            queued -= 1
            k = np.uint64(np.int64(qb[Q_QUEUE * Q_BLOCK + queued]))
            blockable = False
        elif m < b:
            k = np.uint64(rows[m])  # unsigned: no wraparound tests (kernels._jit)
            m += 1
        elif cnt > 0:
            queued = _quadratic_flush(qb, cnt, tol, max_iter, pair_i, origin, hist, touch,
                                      overlap, normal, point, status, iters)
            cnt = 0
            continue
        else:
            break
        i = np.uint64(pair_i[k])
        j = np.uint64(pair_j[k])
        sep, L, Oj, Ri, Rj, si, sj, n1i, n2i, n1j, n2j = _frame(
            k, i, j, origin, rot, shape_id, semi_axes, blockiness, r_bound)
        if sep:
            _separated(k, status, touch, overlap, iters, hist)
            continue
        if _certified(k, i, j, path, hist):
            _apart(k, status, touch, overlap, iters)
            continue
        octs = hist[k, H_OCT] if polysq else -1.0
        if (blockable and hist[k, H_WARM] > 0.5 and hist[k, H_MU] > 0.0 and n1i == 2.0
                and n2i == 2.0 and n1j == 2.0 and n2j == 2.0 and (octs >= 0.0 or not polysq)):
            ko = np.int64(max(octs, 0.0))
            quadratic_gather(qb, cnt, k, L, Oj, Ri, Rj, piece_axes(0.0, 0.0, 0.0, si, ko >> 3),
                             piece_axes(0.0, 0.0, 0.0, sj, ko & 7), octs,
                             (hist[k, H_X0_X] / L, hist[k, H_X0_Y] / L, hist[k, H_X0_Z] / L),
                             hist[k, H_MU])
            cnt += 1
            if cnt == Q_BLOCK:
                queued = _quadratic_flush(qb, cnt, tol, max_iter, pair_i, origin, hist, touch,
                                          overlap, normal, point, status, iters)
                cnt = 0
            continue
        warm, Xw, muw, octw, tw = _warm_guess(k, hist, Ri, L)
        if polysq:
            st, touching, ov, nx, ny, nz, X, mu, octp, it, tried, gap, t = contact_polysq(
                (0.0, 0.0, 0.0), Ri, si, n1i, n2i, Oj, Rj, sj, n1j, n2j, warm, Xw, muw, octw,
                tw, tol, max_iter)
        else:
            st, touching, ov, nx, ny, nz, X, mu, it, gap, t = contact_sq(
                (0.0, 0.0, 0.0), Ri, si, n1i, n2i, Oj, Rj, sj, n1j, n2j, warm, Xw, muw, tw,
                tol, max_iter)
            octp = 0
        if st != ST_CONVERGED:
            failures += 1
        _certify(k, i, j, gap, L, path, hist)
        _store(k, i, st, touching, ov, nx, ny, nz, X, mu, octp, it, t, L, Ri, origin, hist,
               touch, overlap, normal, point, status, iters)
    return failures


# Chunks of rows per Newton kernel call: enough for the threads to share uneven solves, but
# each of CHUNK_ROWS rows at least, so that its warm quadratic rows fill whole blocks (a block
# solves all Q_BLOCK lanes however few rows it holds).
ROW_CHUNKS = 64
CHUNK_ROWS = 8 * Q_BLOCK


@jit(parallel=True)
def _newton_chunks(polysq, rows, pair_i, pair_j, origin, rot, shape_id, semi_axes, blockiness,
                   r_bound, path, hist, tol, max_iter, touch, overlap, normal, point, status,
                   iters):
    n = rows.shape[0]
    chunks = max(1, min(n // CHUNK_ROWS, ROW_CHUNKS))
    failures = 0
    for c in numba.prange(chunks):
        qb = np.zeros(Q_COLUMNS * Q_BLOCK)  # the chunk's block of warm quadratic rows
        failures += _newton_rows(c * n // chunks, (c + 1) * n // chunks, polysq, rows, pair_i,
                                 pair_j, origin, rot, shape_id, semi_axes, blockiness, r_bound,
                                 path, hist, tol, max_iter, touch, overlap, normal, point,
                                 status, iters, qb)
    return failures


@jit(refcounted=True)
def geom_sq_sq(rows, pair_i, pair_j, origin, rot, shape_id, semi_axes, blockiness, r_bound,
               path, hist, tol, max_iter, touch, overlap, normal, point, status, iters):
    """Symmetric superquadrics and ellipsoids (one body each, no octant logic)."""
    return _newton_chunks(False, rows, pair_i, pair_j, origin, rot, shape_id, semi_axes,
                          blockiness, r_bound, path, hist, tol, max_iter, touch, overlap, normal,
                          point, status, iters)


@jit(refcounted=True)
def geom_polysq_polysq(rows, pair_i, pair_j, origin, rot, shape_id, semi_axes, blockiness,
                       r_bound, path, hist, tol, max_iter, touch, overlap, normal, point, status,
                       iters):
    """Poly-superquadrics: octant OBBs, octant-pair Newton, octant check (geom_polysq)."""
    return _newton_chunks(True, rows, pair_i, pair_j, origin, rot, shape_id, semi_axes,
                          blockiness, r_bound, path, hist, tol, max_iter, touch, overlap, normal,
                          point, status, iters)
