"""Sphere pairs in one pass: geometry, Hertz-Mindlin law and reduction of each row together.

Where every particle-particle row of a step is a sphere pair, ``sphere_pairs`` replaces the three
passes of the general path (``geom_pairs.geom_sphere_sphere``, ``law_hertz_mindlin``,
``halves.reduce_pairs_split``), which write each row's overlap, normal, point, force and two
torques to memory and read them back, and gather the particles' data twice.

Each half of the rows (``halves``) is walked in order: the closed-form geometry
(``geom_pairs.sphere_gap``), then each touching row's law inputs gathered into a block of
``LAW_BLOCK`` contacts (``law_hertz_mindlin.block_gather``); a full block goes through the
vectorised law (``hertz_mindlin_block``) and its results are summed onto the particles in row
order (``block_result``). The sums are in the order of the general path (the rows below m // 2
in ascending order into force_total / torque_total, the others into the spare buffers, then
added), so the result does not depend on the thread count; the law agrees with the scalar
law to round-off.

Per row it writes touch, overlap, status and iters (the counters and the stress benchmark read
them), the tangential and rolling springs (cleared where apart) and H_WARM = 0 where apart, as
the general path does; it does not write the normal, point, force and torque rows.
"""

import numba
import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.constants import (H_ROLL_X, H_ROLL_Y, H_ROLL_Z, H_SHEAR_X, H_SHEAR_Y,
                                          H_SHEAR_Z, H_WARM, ST_CONVERGED, ST_SEPARATED,
                                          ST_SINGULAR)
from polysq_cli.kernels.geom_pairs import sphere_gap
from polysq_cli.kernels.halves import add_spare, combine_halves
from polysq_cli.kernels.law_hertz_mindlin import (LAW_BLOCK, block_gather, block_result,
                                                  hertz_mindlin_block)


@jit
def _flush(blk, cnt, pair_i, pair_j, pos, omega, r_eq, hist, dt, force_total, torque_total):
    """The law of a block's cnt contacts, then their sums in slot order. Returns the number
    sliding."""
    hertz_mindlin_block(blk, cnt, dt)
    sliding = 0
    for t in range(cnt):
        k, i, j, f, ti, tj, slides = block_result(blk, t, pair_i, pair_j, pos, omega, r_eq,
                                                  hist, dt)
        force_total[i, 0] -= f[0]
        force_total[i, 1] -= f[1]
        force_total[i, 2] -= f[2]
        force_total[j, 0] += f[0]
        force_total[j, 1] += f[1]
        force_total[j, 2] += f[2]
        torque_total[i, 0] += ti[0]
        torque_total[i, 1] += ti[1]
        torque_total[i, 2] += ti[2]
        torque_total[j, 0] += tj[0]
        torque_total[j, 1] += tj[1]
        torque_total[j, 2] += tj[2]
        if slides:
            sliding += 1
    return sliding


@jit
def _sphere_rows(a, b, rows, pair_i, pair_j, origin, shape_id, semi_axes, pos, vel, omega, quat,
                 mass, inertia, r_eq, material_id, pair_params, hist, dt, touch, overlap,
                 status, iters, force_total, torque_total, blk):
    """rows[a:b] in order: geometry, then the touching rows' law a block (``blk``) at a time,
    sums into force_total / torque_total. Returns (contacts, sliding, largest overlap /
    min r_eq, its row or -1; the first on ties)."""
    contacts = 0
    sliding = 0
    best = -1.0
    worst = -1
    cnt = 0
    for m in range(a, b):
        k = rows[m]
        i = pair_i[k]
        j = pair_j[k]
        dx, dy, dz, d, ri, rj = sphere_gap(i, j, origin, shape_id, semi_axes)
        iters[k] = 0
        if d >= ri + rj or d == 0.0:
            # Coincident centres have no normal (the instability guard reports the overlap).
            status[k] = ST_SINGULAR if d == 0.0 else ST_SEPARATED
            touch[k] = False
            overlap[k] = 0.0
            hist[k, H_WARM] = 0.0
            hist[k, H_SHEAR_X] = 0.0
            hist[k, H_SHEAR_Y] = 0.0
            hist[k, H_SHEAR_Z] = 0.0
            hist[k, H_ROLL_X] = 0.0
            hist[k, H_ROLL_Y] = 0.0
            hist[k, H_ROLL_Z] = 0.0
            continue
        s = ri / (ri + rj)
        delta = ri + rj - d
        status[k] = ST_CONVERGED
        touch[k] = True
        overlap[k] = delta
        block_gather(blk, cnt, k, i, j, delta, dx / d, dy / d, dz / d, origin[i, 0] + s * dx,
                     origin[i, 1] + s * dy, origin[i, 2] + s * dz, pos, vel, omega, quat, mass,
                     inertia, r_eq, material_id, pair_params, hist)
        cnt += 1
        contacts += 1
        ratio = delta / min(r_eq[i], r_eq[j])
        if ratio > best:
            best = ratio
            worst = k
        if cnt == LAW_BLOCK:
            sliding += _flush(blk, cnt, pair_i, pair_j, pos, omega, r_eq, hist, dt, force_total,
                              torque_total)
            cnt = 0
    if cnt:
        sliding += _flush(blk, cnt, pair_i, pair_j, pos, omega, r_eq, hist, dt, force_total,
                          torque_total)
    return contacts, sliding, best, worst


@jit(parallel=True)
def sphere_pairs(rows, pair_i, pair_j, origin, shape_id, semi_axes, pos, vel, omega, quat, mass,
                 inertia, r_eq, material_id, pair_params, hist, dt, touch, overlap, status,
                 iters, force_total, torque_total, spare_force, spare_torque, part_stats,
                 law_block):
    """Every row of ``rows`` (ascending; all sphere pairs) evaluated and summed onto the
    particles (module docstring).

    Parameters
    ----------
    rows : (K,) int64 ascending, the rows to evaluate (those of two active particles).
    pair_i, pair_j : (C,) int64. origin : (N, 3) sphere centres (m). shape_id : (N,) int64;
    semi_axes : (S, 6), column 0 the radius (m). pos, vel, omega, quat, mass, inertia, r_eq,
    material_id, pair_params, hist, dt : as in ``law_hertz_mindlin``.
    touch, overlap, status, iters : (C,) written for the rows of ``rows``.
    force_total, torque_total : (N, 3), accumulated into (not cleared).
    spare_force, spare_torque : (>= N, 3) scratch. part_stats : (2, 4) scratch.
    law_block : (2, B_COLUMNS * LAW_BLOCK) scratch, a block of contacts per half.

    Returns
    -------
    (contacts, sliding, largest overlap / min(r_eq), its row or -1).
    """
    n = force_total.shape[0]
    split = np.searchsorted(rows, pair_i.shape[0] // 2)
    for q in numba.prange(2):
        if q == 0:
            c, sl, best, worst = _sphere_rows(0, split, rows, pair_i, pair_j, origin, shape_id,
                                              semi_axes, pos, vel, omega, quat, mass, inertia,
                                              r_eq, material_id, pair_params, hist, dt, touch,
                                              overlap, status, iters, force_total,
                                              torque_total, law_block[0])
        else:
            spare_force[:n, :] = 0.0
            spare_torque[:n, :] = 0.0
            c, sl, best, worst = _sphere_rows(split, rows.shape[0], rows, pair_i, pair_j, origin,
                                              shape_id, semi_axes, pos, vel, omega, quat, mass,
                                              inertia, r_eq, material_id, pair_params, hist, dt,
                                              touch, overlap, status, iters, spare_force,
                                              spare_torque, law_block[1])
        part_stats[q, 0] = c
        part_stats[q, 1] = sl
        part_stats[q, 2] = best
        part_stats[q, 3] = worst
    add_spare(force_total, torque_total, spare_force, spare_torque)
    return combine_halves(part_stats)
