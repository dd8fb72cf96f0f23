"""The pair rows' deterministic parallel reduction: two fixed halves of the rows.

Rows below m // 2 are added in ascending order into force_total / torque_total, the others into
spare buffers, which are then added to the totals. The halves, not the threads, fix the order of
every sum, so the result is the same on any number of threads (not bit for bit a serial loop's).
Used by the general pair path (``reduce_pairs_split``, after the law) and by the fused sphere
path (``pairs_sphere``).
"""

import numba

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.law_hertz_mindlin import add_pair_row


@jit
def _reduce_pairs(k0, k1, pair_i, pair_j, touch, iters, overlap, r_eq, force, torque_i,
                  torque_j, force_total, torque_total):
    """Rows k0 .. k1 - 1 after the law: ``reduce_forces`` over the touching ones in ascending
    order into force_total / torque_total, the number of contacts, the Newton iterations and
    the largest overlap ratio. Returns (contacts, iterations, largest ratio, its row or -1)."""
    n_iter = 0
    c = 0
    best = -1.0
    worst = -1
    for k in range(k0, k1):
        n_iter += iters[k]
        if not touch[k]:
            continue
        c += 1
        add_pair_row(k, pair_i, pair_j, force, torque_i, torque_j, force_total, torque_total)
        ratio = overlap[k] / min(r_eq[pair_i[k]], r_eq[pair_j[k]])
        if ratio > best:
            best = ratio
            worst = k
    return c, n_iter, best, worst


@jit(parallel=True)
def reduce_pairs_split(pair_i, pair_j, touch, iters, overlap, r_eq, force, torque_i, torque_j,
                       force_total, torque_total, spare_force, spare_torque, part_stats):
    """``_reduce_pairs`` over the two halves of the rows in parallel (module docstring), the
    second into spare_force / spare_torque (>= N rows). part_stats (2, 4) gets each half's
    counters; returns the combined (contacts, iterations, largest ratio, its row or -1; the
    first row on ties)."""
    m = pair_i.shape[0]
    n = force_total.shape[0]
    half = m // 2
    for q in numba.prange(2):
        if q == 0:
            c, it, best, worst = _reduce_pairs(0, half, pair_i, pair_j, touch, iters, overlap,
                                               r_eq, force, torque_i, torque_j, force_total,
                                               torque_total)
        else:
            spare_force[:n, :] = 0.0
            spare_torque[:n, :] = 0.0
            c, it, best, worst = _reduce_pairs(half, m, pair_i, pair_j, touch, iters, overlap,
                                               r_eq, force, torque_i, torque_j, spare_force,
                                               spare_torque)
        part_stats[q, 0] = c
        part_stats[q, 1] = it
        part_stats[q, 2] = best
        part_stats[q, 3] = worst
    add_spare(force_total, torque_total, spare_force, spare_torque)
    return combine_halves(part_stats)


@jit(parallel=True)
def add_spare(force_total, torque_total, spare_force, spare_torque):
    """The second half's sums (spare_force / spare_torque) added to the first half's."""
    for p in numba.prange(force_total.shape[0]):
        for d in range(3):
            force_total[p, d] += spare_force[p, d]
            torque_total[p, d] += spare_torque[p, d]


@jit
def combine_halves(part_stats):
    """(count, count, largest ratio, its row) of the two halves' part_stats rows: counts
    added, the larger ratio kept (the first half's on ties)."""
    worst = int(part_stats[0, 3])
    best = part_stats[0, 2]
    if part_stats[1, 2] > best:
        best = part_stats[1, 2]
        worst = int(part_stats[1, 3])
    return (int(part_stats[0, 0] + part_stats[1, 0]), int(part_stats[0, 1] + part_stats[1, 1]),
            best, worst)
