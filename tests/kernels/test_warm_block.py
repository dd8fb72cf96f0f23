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
from polysq_cli.kernels.geom_pairs import geom_sq_sq
from polysq_cli.kernels.geom_sq import CONVERGED, contact_sq
from polysq_cli.kernels.warm_block import (Q_BLOCK, Q_COLUMNS, Q_DONE, Q_IT, Q_MU, Q_N, Q_OV,
                                           Q_X, Q_XL, quadratic_block, quadratic_gather)
from polysq_cli.state.shapes import Shapes
from tests.kernels.test_contact import make_rng, random_rotation, run_kernel

# Octant-0 semi-axes (normalised) of symmetric ellipsoids: well shaped, a sphere, the
# hemisphere's 1/600 sliver, a flat one.
PIECES = [(0.5, 0.4, 0.3), (0.3, 0.3, 0.3), (0.5, 0.5, 0.5 / 600.0), (0.2, 0.6, 0.35)]
TOL = 1e-10


def col(qb, c, t):
    return qb[c * Q_BLOCK + t]


def small_rotation(rng, angle):
    """A rotation matrix by ``angle`` about a random axis (Rodrigues)."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def touching_pair(rng, trial):
    """Two ellipsoids in contact (cold ``contact_sq``), O_i = 0: (si, sj, Ri, Rj, Oj, X, mu)."""
    while True:
        si = tuple(float(v) for v in np.repeat(PIECES[trial % 4], 2))
        sj = tuple(float(v) for v in np.repeat(PIECES[(trial // 4) % 4], 2))
        Ri = random_rotation(rng)[1]
        Rj = random_rotation(rng)[1]
        u = rng.normal(size=3)
        Oj = u / np.linalg.norm(u) * rng.uniform(0.1, 0.9)
        r = contact_sq((0.0, 0.0, 0.0), tuple(Ri.ravel()), si, 2.0, 2.0, tuple(Oj),
                       tuple(Rj.ravel()), sj, 2.0, 2.0, False, (0.0, 0.0, 0.0), -1.0, TOL, 50)
        if r[0] == CONVERGED and r[1]:
            return si, sj, Ri, Rj, Oj, np.array(r[6]), r[7]


def moved(rng, Rj, Oj, size):
    """Body j moved by a step of relative size ``size``: rotated and shifted."""
    return small_rotation(rng, size) @ Rj, Oj + rng.normal(size=3) * size * 0.1


@pytest.mark.parametrize("size", [1e-6, 1e-4, 1e-2])
def test_block_lanes_agree_with_the_row_solve(size):
    """Q_BLOCK warm contacts moved by one step of ``size`` (rotation, rad, and a tenth of it as
    a shift): every lane the block finishes agrees with ``contact_sq`` from the same warm start;
    every lane it hands back is one the row solve needed more than one step for (or a line
    search cut) or found apart. Steps of 1e-6 (a bed at rest moves less) finish nearly all
    lanes but those with the sliver as body j, whose residual one step does not bring below
    the tolerance; 1e-2 hands most back."""
    rng = make_rng("warm block", size)
    done = handed_back = plain = plain_done = 0
    for rnd in range(8):
        qb = np.zeros(Q_COLUMNS * Q_BLOCK)
        rows = []
        for t in range(Q_BLOCK):
            si, sj, Ri, Rj, Oj, X, mu = touching_pair(rng, rnd * Q_BLOCK + t)
            Rj, Oj = moved(rng, Rj, Oj, size)
            x0 = Ri.T @ X  # the history keeps the warm start in body i's frame
            quadratic_gather(qb, t, float(t), 1.0, tuple(Oj), tuple(Ri.ravel()),
                             tuple(Rj.ravel()), si, sj, tuple(x0), mu)
            rows.append((si, sj, Ri, Rj, Oj, x0, mu))
        quadratic_block(qb, TOL, 50)
        for t, (si, sj, Ri, Rj, Oj, x0, mu) in enumerate(rows):
            sliver = min(sj) < 0.01
            r = contact_sq((0.0, 0.0, 0.0), tuple(Ri.ravel()), si, 2.0, 2.0, tuple(Oj),
                           tuple(Rj.ravel()), sj, 2.0, 2.0, True, tuple(Ri @ x0), mu, TOL, 50)
            status, touching, ov, nx, ny, nz, X, mu_r, iters = r[:9]
            plain += not sliver
            if col(qb, Q_DONE, t) == 1.0:
                done += 1
                plain_done += not sliver
                assert status == CONVERGED and touching, (rnd, t)
                assert iters == col(qb, Q_IT, t) <= 1, (rnd, t, iters)
                Xb = np.array([col(qb, Q_X + d, t) for d in range(3)])
                assert np.allclose(Xb, X, rtol=0, atol=1e-12), (rnd, t)
                assert np.allclose(Ri.T @ Xb, [col(qb, Q_XL + d, t) for d in range(3)],
                                   rtol=0, atol=1e-14)
                assert np.allclose([col(qb, Q_N + d, t) for d in range(3)], (nx, ny, nz),
                                   rtol=0, atol=1e-10), (rnd, t)
                assert abs(col(qb, Q_OV, t) - ov) <= 1e-12 + 1e-9 * abs(ov), (rnd, t)
                assert abs(col(qb, Q_MU, t) - mu_r) <= 1e-9 * abs(mu_r), (rnd, t)
            else:
                assert col(qb, Q_DONE, t) == 0.0
                handed_back += 1
                assert iters >= 1 or not touching or status != CONVERGED, (rnd, t, iters)
    if size < 1e-5:
        assert plain_done >= 0.97 * plain, (plain_done, plain)
    if size > 1e-3:
        assert handed_back > 0.5 * 8 * Q_BLOCK and done > 0, (done, handed_back)


def test_block_lane_does_not_depend_on_its_neighbours():
    """The same contact in every lane, the other lanes random: every lane gives the same bits."""
    rng = make_rng("warm block lanes")
    one = touching_pair(rng, 0)
    si, sj, Ri, Rj, Oj, X, mu = one
    Rj, Oj = moved(rng, Rj, Oj, 1e-6)
    results = []
    for t in range(Q_BLOCK):
        qb = np.zeros(Q_COLUMNS * Q_BLOCK)
        for s in range(Q_BLOCK):
            if s == t:
                args = (si, sj, Ri, Rj, Oj, Ri.T @ X, mu)
            else:
                o = touching_pair(rng, s)
                args = (o[0], o[1], o[2], o[3], o[4], o[2].T @ o[5], o[6])
            quadratic_gather(qb, s, float(s), 1.0, tuple(args[4]), tuple(args[2].ravel()),
                             tuple(args[3].ravel()), args[0], args[1], tuple(args[5]), args[6])
        quadratic_block(qb, TOL, 50)
        results.append([col(qb, c, t) for c in (Q_DONE, Q_X, Q_X + 1, Q_X + 2, Q_N, Q_N + 1,
                                                 Q_N + 2, Q_OV, Q_MU, Q_IT)])
    assert results[0][0] == 1.0
    assert all(r == results[0] for r in results)


def _bed_of_pairs(rng, n):
    """n pairs of touching ellipsoids (two shapes, unit-free sizes in m) far from each other."""
    shapes = [Shape.superquadric(0.0025, 0.002, 0.0015), Shape.superquadric(0.002, 0.002, 0.002)]
    origins, rots, ids, pairs = [], [], [], []
    for p in range(n):
        base = np.array([0.02 * p, 0.0, 0.0])
        for _ in range(100):
            Ri = random_rotation(rng)[1]
            Rj = random_rotation(rng)[1]
            u = rng.normal(size=3)
            d = u / np.linalg.norm(u) * rng.uniform(0.0022, 0.0040)
            out = run_kernel(geom_sq_sq, [shapes[p % 2], shapes[(p // 2) % 2]],
                             [base, base + d], [Ri, Rj], [(0, 1)])
            if out["touch"][0]:
                break
        origins += [base, base + d]
        rots += [Ri, Rj]
        ids += [p % 2, (p // 2) % 2]
        pairs.append((2 * p, 2 * p + 1))
    return shapes, np.array(origins), np.array(rots), ids, pairs


def _kernel(shapes, ids, origins, rots, pairs, hist=None):
    """``run_kernel`` with a shape id per particle (two shapes)."""
    table = Shapes.from_shapes(shapes)
    n = len(pairs)
    out = dict(touch=np.zeros(n, bool), overlap=np.zeros(n), normal=np.zeros((n, 3)),
               point=np.zeros((n, 3)), status=np.zeros(n, np.int64), iters=np.zeros(n, np.int64))
    hist = np.zeros((n, N_HIST)) if hist is None else hist
    geom_sq_sq(np.arange(n, dtype=np.int64), np.array([p[0] for p in pairs], np.int64),
               np.array([p[1] for p in pairs], np.int64), origins, rots.reshape(-1, 9),
               np.array(ids, np.int64), table.semi_axes, table.blockiness, table.r_bound,
               np.full(len(origins), np.nan), hist, 1e-12, 50, out["touch"], out["overlap"],
               out["normal"], out["point"], out["status"], out["iters"])
    out["hist"] = hist
    return out


def test_pair_kernel_blocks_warm_rows_independently_of_order_and_threads():
    """600 warm ellipsoid contacts through ``geom_sq_sq`` (two chunks of rows, each of full
    blocks and a partial one), in the given order, reversed and shuffled, on one thread and on
    two: each row's outputs are the same bits, and they agree with a cold solve of the moved
    pose to the tolerance's level."""
    import numba

    rng = make_rng("warm block kernel")
    n = 600
    shapes, origins, rots, ids, pairs = _bed_of_pairs(rng, n)
    cold = _kernel(shapes, ids, origins, rots, pairs)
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
    warm = _kernel(shapes, ids, origins, rots, pairs, hist0.copy())
    assert (warm["status"] == ST_CONVERGED).all() and warm["touch"].all()
    small = np.arange(n) % 3 != 0
    assert (warm["iters"][small] <= 1).mean() >= 0.9 \
        and (warm["iters"][~small] >= 2).mean() >= 0.7
    ref = _kernel(shapes, ids, origins, rots, pairs)  # cold: the row path from the segment
    assert np.allclose(warm["overlap"], ref["overlap"], rtol=1e-8, atol=1e-15)
    assert np.allclose(warm["normal"], ref["normal"], rtol=0, atol=1e-8)
    old = numba.get_num_threads()
    try:
        for threads, order in ((1, np.arange(n)), (2, np.arange(n)[::-1]),
                               (1, rng.permutation(n))):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            perm = _kernel(shapes, ids, origins, rots, [pairs[o] for o in order],
                           hist0[order].copy())
            for key in ("touch", "overlap", "normal", "point", "status", "iters", "hist"):
                assert np.array_equal(perm[key], warm[key][order]), (threads, key)
    finally:
        numba.set_num_threads(old)
