"""The block solve of warm quadratic contacts (kernels/warm_block) against the row solve.

A lane the block finishes must hold what ``geom_sq.contact_sq`` gives the same warm start (point,
normal, overlap, multiplier, iteration count) to round-off; a lane it hands back must be one the
row solve does not finish in one full Newton step. Through the pair kernel, a row's result must
not depend on which rows share its block or on its lane (bit for bit), and must agree with a cold
solve of the same pose to the Newton tolerance.
"""

import numpy as np
import pytest

from polysq_cli.api import Shape
from polysq_cli.kernels.constants import H_MU, H_WARM, N_HIST, ST_CONVERGED
from polysq_cli.kernels.geom_pairs import geom_polysq_polysq, geom_sq_sq
from polysq_cli.kernels.geom_polysq import contact_polysq
from polysq_cli.kernels.geom_sq import CONVERGED, contact_sq, piece_axes
from polysq_cli.kernels.warm_block import (Q_BLOCK, Q_COLUMNS, Q_DONE, Q_IT, Q_MU, Q_N, Q_OV,
                                           Q_X, Q_XL, quadratic_block, quadratic_gather)
from polysq_cli.state.shapes import Shapes
from tests.kernels.test_contact import make_rng, random_rotation, run_kernel

# Semi-axes (normalised) of symmetric ellipsoids: well shaped, a sphere, the hemisphere's
# 1/600 sliver, a flat one; and of poly-ellipsoids (rx+, rx-, ry+, ry-, rz+, rz-), a
# hemisphere among them.
PIECES = [(0.5, 0.4, 0.3), (0.3, 0.3, 0.3), (0.5, 0.5, 0.5 / 600.0), (0.2, 0.6, 0.35)]
POLY = [(0.5, 0.3, 0.4, 0.4, 0.35, 0.25), (0.4, 0.4, 0.4, 0.4, 0.4, 0.4 / 600.0),
        (0.3, 0.45, 0.2, 0.35, 0.4, 0.3), (0.3, 0.3, 0.3, 0.3, 0.3, 0.3)]
TOL = 1e-10


def col(qb, c, t):
    return qb[c * Q_BLOCK + t]


def small_rotation(rng, angle):
    """A rotation matrix by ``angle`` about a random axis (Rodrigues)."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def solve(poly, si, sj, Ri, Rj, Oj, warm=None):
    """The row solve (``contact_polysq`` or ``contact_sq``), O_i = 0; ``warm``: (X, mu, octs).
    Returns (status, touching, overlap, normal, X, mu, iterations, octs)."""
    X0, mu0, octs = warm if warm is not None else ((0.0, 0.0, 0.0), -1.0, -1)
    args = ((0.0, 0.0, 0.0), tuple(Ri.ravel()), si, 2.0, 2.0, tuple(Oj), tuple(Rj.ravel()), sj,
            2.0, 2.0, warm is not None, tuple(X0), mu0)
    if poly:
        r = contact_polysq(*args, octs, 0.0, TOL, 50)
        return r[0], r[1], r[2], np.array(r[3:6]), np.array(r[6]), r[7], r[9], r[8]
    r = contact_sq(*args, 0.0, TOL, 50)
    return r[0], r[1], r[2], np.array(r[3:6]), np.array(r[6]), r[7], r[8], -1


def touching_pair(rng, trial, poly):
    """Two bodies in contact (a cold solve), O_i = 0: (si, sj, Ri, Rj, Oj, X, mu, octs)."""
    bodies = POLY if poly else [tuple(float(v) for v in np.repeat(p, 2)) for p in PIECES]
    si, sj = bodies[trial % 4], bodies[(trial // 4) % 4]
    while True:
        Ri = random_rotation(rng)[1]
        Rj = random_rotation(rng)[1]
        u = rng.normal(size=3)
        Oj = u / np.linalg.norm(u) * rng.uniform(0.1, 0.9)
        r = solve(poly, si, sj, Ri, Rj, Oj)
        if r[0] == CONVERGED and r[1]:
            return si, sj, Ri, Rj, Oj, r[4], r[5], r[7]


def moved(rng, Rj, Oj, size):
    """Body j moved by a step of relative size ``size``: rotated and shifted."""
    return small_rotation(rng, size) @ Rj, Oj + rng.normal(size=3) * size * 0.1


def gather(qb, t, pair):
    """Lane t of a block from ``touching_pair``'s tuple, warm start in body i's frame."""
    si, sj, Ri, Rj, Oj, X, mu, octs = pair
    ko = max(octs, 0)
    quadratic_gather(qb, t, float(t), 1.0, tuple(Oj), tuple(Ri.ravel()), tuple(Rj.ravel()),
                     piece_axes(0.0, 0.0, 0.0, si, ko >> 3), piece_axes(0.0, 0.0, 0.0, sj, ko & 7),
                     float(octs), tuple(Ri.T @ X), mu)


@pytest.mark.parametrize("poly", [False, True])
@pytest.mark.parametrize("size", [1e-6, 1e-4, 1e-2])
def test_block_lanes_agree_with_the_row_solve(size, poly):
    """Q_BLOCK warm contacts moved by one step of ``size`` (rotation, rad, and a tenth of it as
    a shift): every lane the block finishes agrees with the row solve from the same warm start
    (``contact_sq``; ``contact_polysq`` on its warm octant pair, which the block checks the
    point against); every lane it hands back is one the row solve needed more than one step for
    (or a line search cut, or another octant pair) or found apart. Steps of 1e-6 (a bed at rest
    moves less) finish nearly all lanes but those with the sliver as body j, whose residual one
    step does not bring below the tolerance; 1e-2 hands most back."""
    rng = make_rng("warm block", size, poly)
    done = handed_back = plain = plain_done = 0
    for rnd in range(8):
        qb = np.zeros(Q_COLUMNS * Q_BLOCK)
        rows = []
        for t in range(Q_BLOCK):
            si, sj, Ri, Rj, Oj, X, mu, octs = touching_pair(rng, rnd * Q_BLOCK + t, poly)
            Rj, Oj = moved(rng, Rj, Oj, size)
            rows.append((si, sj, Ri, Rj, Oj, X, mu, octs))
            gather(qb, t, rows[-1])
        quadratic_block(qb, TOL, 50)
        for t, (si, sj, Ri, Rj, Oj, X0, mu0, octs) in enumerate(rows):
            sliver = min(sj) < 0.01
            # The row path's warm start: the history's point taken to the world frame.
            status, touching, ov, n, X, mu, iters, found = solve(
                poly, si, sj, Ri, Rj, Oj, (Ri @ (Ri.T @ X0), mu0, octs))
            plain += not sliver
            if col(qb, Q_DONE, t) == 1.0:
                done += 1
                plain_done += not sliver
                assert status == CONVERGED and touching and found == octs, (rnd, t)
                assert iters == col(qb, Q_IT, t) <= 1, (rnd, t, iters)
                Xb = np.array([col(qb, Q_X + d, t) for d in range(3)])
                assert np.allclose(Xb, X, rtol=0, atol=1e-12), (rnd, t)
                assert np.allclose(Ri.T @ Xb, [col(qb, Q_XL + d, t) for d in range(3)],
                                   rtol=0, atol=1e-14)
                assert np.allclose([col(qb, Q_N + d, t) for d in range(3)], n, rtol=0,
                                   atol=1e-10), (rnd, t)
                assert abs(col(qb, Q_OV, t) - ov) <= 1e-12 + 1e-9 * abs(ov), (rnd, t)
                assert abs(col(qb, Q_MU, t) - mu) <= 1e-9 * abs(mu), (rnd, t)
            else:
                assert col(qb, Q_DONE, t) == 0.0
                handed_back += 1
                assert iters >= 1 or not touching or status != CONVERGED or found != octs, \
                    (rnd, t, iters)
    if size < 1e-5:
        assert plain_done >= 0.97 * plain, (plain_done, plain)
    if size > 1e-3:
        assert handed_back > 0.5 * 8 * Q_BLOCK and done > 0, (done, handed_back)


def test_block_hands_back_a_point_outside_its_octant_pair():
    """A poly-ellipsoid contact whose warm octant pair is not the one the point lies in: the
    block's octant check hands it back (the row path then searches the other pairs)."""
    rng = make_rng("warm block octant")
    pair = touching_pair(rng, 0, True)
    wrong = (pair[7] ^ 1) if (pair[7] & 7) else pair[7] + 1
    qb = np.zeros(Q_COLUMNS * Q_BLOCK)
    gather(qb, 0, pair)
    gather(qb, 1, pair[:7] + (wrong,))
    quadratic_block(qb, TOL, 50)
    assert col(qb, Q_DONE, 0) == 1.0 and col(qb, Q_DONE, 1) == 0.0


@pytest.mark.parametrize("poly", [False, True])
def test_block_lane_does_not_depend_on_its_neighbours(poly):
    """The same contact in every lane, the other lanes random: every lane gives the same bits."""
    rng = make_rng("warm block lanes", poly)
    si, sj, Ri, Rj, Oj, X, mu, octs = touching_pair(rng, 0, poly)
    Rj, Oj = moved(rng, Rj, Oj, 1e-6)
    one = (si, sj, Ri, Rj, Oj, X, mu, octs)
    others = [touching_pair(rng, s, poly) for s in range(Q_BLOCK)]
    results = []
    for t in range(Q_BLOCK):
        qb = np.zeros(Q_COLUMNS * Q_BLOCK)
        for s in range(Q_BLOCK):
            gather(qb, s, one if s == t else others[(s + t) % Q_BLOCK])
        quadratic_block(qb, TOL, 50)
        results.append([col(qb, c, t) for c in (Q_DONE, Q_X, Q_X + 1, Q_X + 2, Q_N, Q_N + 1,
                                                 Q_N + 2, Q_OV, Q_MU, Q_IT)])
    assert results[0][0] == 1.0
    assert all(r == results[0] for r in results)


BEDS = {
    "ellipsoid": (geom_sq_sq, lambda: [Shape.superquadric(0.0025, 0.002, 0.0015),
                                       Shape.superquadric(0.002, 0.002, 0.002)]),
    "pebble": (geom_polysq_polysq, lambda: [Shape.preset("pebble", d_eq=0.004),
                                            Shape.preset("half_sphere", d_eq=0.004)]),
}


def _kernel(kernel, shapes, ids, origins, rots, pairs, hist=None):
    """A pair kernel on explicit bodies with a shape id per particle."""
    table = Shapes.from_shapes(shapes)
    n = len(pairs)
    out = dict(touch=np.zeros(n, bool), overlap=np.zeros(n), normal=np.zeros((n, 3)),
               point=np.zeros((n, 3)), status=np.zeros(n, np.int64), iters=np.zeros(n, np.int64))
    hist = np.zeros((n, N_HIST)) if hist is None else hist
    kernel(np.arange(n, dtype=np.int64), np.array([p[0] for p in pairs], np.int64),
           np.array([p[1] for p in pairs], np.int64), origins, rots.reshape(-1, 9),
           np.array(ids, np.int64), table.semi_axes, table.blockiness, table.r_bound,
           np.full(len(origins), np.nan), hist, 1e-12, 50, out["touch"], out["overlap"],
           out["normal"], out["point"], out["status"], out["iters"])
    out["hist"] = hist
    return out


def _bed_of_pairs(rng, kernel, shapes, n):
    """n pairs of touching bodies (of two shapes, in m) far from each other."""
    r_bound = Shapes.from_shapes(shapes).r_bound
    origins, rots, ids, pairs = [], [], [], []
    for p in range(n):
        base = np.array([0.02 * p, 0.0, 0.0])
        pid = [p % 2, (p // 2) % 2]
        while True:
            R = np.array([random_rotation(rng)[1], random_rotation(rng)[1]])
            u = rng.normal(size=3)
            d = u / np.linalg.norm(u) * rng.uniform(0.4, 0.9) * r_bound[pid].sum()
            O = np.array([base, base + d])
            if _kernel(kernel, shapes, pid, O, R, [(0, 1)])["touch"][0]:
                break
        origins += list(O)
        rots += list(R)
        ids += pid
        pairs.append((2 * p, 2 * p + 1))
    return np.array(origins), np.array(rots), ids, pairs


@pytest.mark.parametrize("bed", sorted(BEDS))
def test_pair_kernel_blocks_warm_rows_independently_of_order_and_threads(bed):
    """600 warm contacts through the pair kernel (two chunks of rows, each of full blocks and a
    partial one; ellipsoids, and pebbles and half spheres on their warm octant pairs), in the
    given order, reversed and shuffled, on one thread and on two: each row's outputs are the
    same bits, and they agree with a cold solve of the moved pose to the tolerance's level."""
    import numba

    kernel, make = BEDS[bed]
    shapes = make()
    rng = make_rng("warm block kernel", bed)
    n = 600
    origins, rots, ids, pairs = _bed_of_pairs(rng, kernel, shapes, n)
    cold = _kernel(kernel, shapes, ids, origins, rots, pairs)
    assert cold["touch"].all()
    hist0 = cold["hist"].copy()
    assert (hist0[:, H_WARM] == 1.0).all() and (hist0[:, H_MU] > 0).all()
    # One step of motion: j of each pair turned by 1 µrad and shifted by 1 nm, every third
    # pair by 1 mrad and 1 µm (these need two Newton steps: the block hands them back).
    for p in range(n):
        j = 2 * p + 1
        big = p % 3 == 0
        rots[j] = small_rotation(rng, 1e-3 if big else 1e-6) @ rots[j]
        origins[j] += rng.normal(size=3) * (1e-6 if big else 1e-9)
    warm = _kernel(kernel, shapes, ids, origins, rots, pairs, hist0.copy())
    assert (warm["status"] == ST_CONVERGED).all() and warm["touch"].all()
    # Both paths taken: rows the block can finish (one step) and rows it hands back.
    assert (warm["iters"] <= 1).sum() >= n // 2 and (warm["iters"] >= 2).sum() >= n // 5
    ref = _kernel(kernel, shapes, ids, origins, rots, pairs)  # cold: the row path
    assert np.allclose(warm["overlap"], ref["overlap"], rtol=1e-8, atol=1e-15)
    assert np.allclose(warm["normal"], ref["normal"], rtol=0, atol=1e-8)
    old = numba.get_num_threads()
    try:
        for threads, order in ((1, np.arange(n)), (2, np.arange(n)[::-1]),
                               (1, rng.permutation(n))):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            perm = _kernel(kernel, shapes, ids, origins, rots, [pairs[o] for o in order],
                           hist0[order].copy())
            for key in ("touch", "overlap", "normal", "point", "status", "iters", "hist"):
                assert np.array_equal(perm[key], warm[key][order]), (threads, key)
    finally:
        numba.set_num_threads(old)
