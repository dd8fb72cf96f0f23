"""Contact rows after their geometry: the law a block at a time, and the sums.

``pair_rows`` runs the Hertz-Mindlin law of every touching pair row and adds its force and
torques to the two particles, in two fixed halves of the rows: the rows below m // 2 in ascending
order into force_total / torque_total, the others into spare buffers, which are then added. The
halves, not the threads, fix the order of every sum, so the result is the same on any number of
threads.

Within a half, each touching row's law inputs are gathered into a block of ``LAW_BLOCK`` contacts
(``law_hertz_mindlin.block_gather``); a full block goes through the vectorised law
(``hertz_mindlin_block``) and its results are summed onto the particles in row order
(``block_result``). No row's force or torques are written to memory.

Sphere pairs only (``fused``, ``_sphere_half``): the closed-form geometry (that of
``geom_pairs.geom_sphere_sphere``) is done in the same pass, row by row: a sphere contact costs
little more than moving its rows through memory, so it pays for one pass only. A row apart is
rejected on its squared centre distance, without a square root, and a touching row goes to the
block by ``block_gather_sphere``, which uses the sphere's lever arms along the normal (no
contact point, no mass-centre offset, no contact-point mass). Per row it writes only touch
(nothing after the pass reads a sphere row's overlap, status or iterations, and the pass counts
its contacts itself); it leaves the normal, point, overlap, status and iters arrays as they were.

Where every particle has one material (``common``, from ``engine.forces``), every row has the
same law parameters: the block's parameter columns are written once per call
(``block_fill_params``) and no row loads its materials or parameters or stores them (the
sphere bed 1.08 x faster).

Springs (H_SHEAR_*, H_ROLL_*) are cleared on rows that do not touch, as ``law_hertz_mindlin``
clears them; H_WARM is the geometry's (the fused pass keeps it 0, as ``geom_sphere_sphere``
does). The fused pass reads touch first: a row that did not touch at its last evaluation has
zero springs already and is not cleared again. Clearing them is what cost most on the rows
apart: their history rows (14 columns, megabytes in a large bed) are otherwise never loaded.
So on entry touch[k] must be True wherever the row's springs may be non-zero: the caller sets
every row True when the pair list or its arrays are new (``engine.forces``).

``wall_rows`` does the same for the particle-wall rows of a step (planes or mesh walls), in two
halves split at a particle boundary, adding each wall's load to its total.
"""

import math

import numba
import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.law_hertz_mindlin import (LAW_BLOCK, _params, block_fill_params,
                                                  block_gather, block_gather_sphere,
                                                  block_gather_wall, block_result,
                                                  block_result_sphere, block_result_wall,
                                                  clear_springs, hertz_mindlin_block)

# part_stats columns of each half
PS_CONTACTS = 0
PS_ITERATIONS = 1
PS_SLIDING = 2
PS_BEST = 3
PS_WORST = 4
N_PART_STATS = 5


@jit(inline="always")
def _add(total, r, v):
    total[r, 0] += v[0]
    total[r, 1] += v[1]
    total[r, 2] += v[2]


@jit(inline="always")
def _sub(total, r, v):
    total[r, 0] -= v[0]
    total[r, 1] -= v[1]
    total[r, 2] -= v[2]


@jit(inline="always")
def _sum_pair(force_total, torque_total, i, j, f, ti, tj):
    _sub(force_total, i, f)
    _add(force_total, j, f)
    _add(torque_total, i, ti)
    _add(torque_total, j, tj)


@jit
def _flush(blk, cnt, pair_i, pair_j, pos, omega, r_eq, hist, dt, force_total, torque_total):
    """The law of a block's cnt contacts, then their sums in slot order. Returns the number
    sliding."""
    hertz_mindlin_block(blk, cnt, dt)
    sliding = 0
    for t in range(cnt):
        k, i, j, f, ti, tj, slides = block_result(blk, t, pair_i, pair_j, pos, omega, r_eq,
                                                  hist, dt)
        _sum_pair(force_total, torque_total, i, j, f, ti, tj)
        if slides:
            sliding += 1
    return sliding


@jit
def _flush_spheres(blk, cnt, pair_i, pair_j, omega, r_eq, hist, dt, force_total,
                   torque_total):
    """``_flush`` for a block of ``block_gather_sphere``."""
    hertz_mindlin_block(blk, cnt, dt)
    sliding = 0
    for t in range(cnt):
        k, i, j, f, ti, tj, slides = block_result_sphere(blk, t, pair_i, pair_j, omega, r_eq,
                                                         hist, dt)
        _sum_pair(force_total, torque_total, i, j, f, ti, tj)
        if slides:
            sliding += 1
    return sliding


@jit(inline="always")
def _deepest(ratio, row, best, worst):
    """The running largest overlap ratio and its row (the first one on ties)."""
    if ratio > best:
        return ratio, row
    return best, worst


@jit(inline="always")
def _note_half(part_stats, q, contacts, n_iter, sliding, best, worst):
    part_stats[q, PS_CONTACTS] = contacts
    part_stats[q, PS_ITERATIONS] = n_iter
    part_stats[q, PS_SLIDING] = sliding
    part_stats[q, PS_BEST] = best
    part_stats[q, PS_WORST] = worst


@jit(inline="always")
def _block_params(blk, pair_params, common):
    """(uniform, shared): whether every row has the material pair (common, common) (``common``
    >= 0), and its parameters (``_params``), written into the block's parameter columns once
    (``block_fill_params``) where it does."""
    shared = _params(pair_params, max(common, 0), max(common, 0))
    if common >= 0:
        block_fill_params(blk, shared)
    return common >= 0, shared


@jit
def _sphere_half(a, b, rows, pair_i, pair_j, origin, shape_id, semi_axes, touch, vel, omega,
                 mass, r_eq, material_id, pair_params, common, hist, dt, force_total,
                 torque_total, blk, part_stats, q):
    """rows[a:b] of sphere pairs, geometry included, in order into force_total /
    torque_total; its counters into part_stats[q]. ``common``: the material of every particle,
    or -1: with one, the block's parameter columns are written once (``block_fill_params``)
    and no row loads its materials or parameters."""
    contacts = 0
    sliding = 0
    best = -1.0
    worst = -1
    cnt = 0
    uniform, shared = _block_params(blk, pair_params, common)
    for m in range(a, b):
        # Unsigned indices: numba tests a signed one for a negative (wrapped) index at every
        # access; these are never negative (kernels._jit).
        k = np.uint64(rows[m])
        i = np.uint64(pair_i[k])
        j = np.uint64(pair_j[k])
        ri = semi_axes[np.uint64(shape_id[i]), 0]
        rj = semi_axes[np.uint64(shape_id[j]), 0]
        dx = origin[j, 0] - origin[i, 0]
        dy = origin[j, 1] - origin[i, 1]
        dz = origin[j, 2] - origin[i, 2]
        d2 = dx * dx + dy * dy + dz * dz
        reach = ri + rj
        if d2 >= reach * reach or d2 == 0.0:
            # Coincident centres have no normal (the instability guard reports the overlap).
            if touch[k]:
                touch[k] = False
                clear_springs(k, hist)
            continue
        touch[k] = True
        contacts += 1
        d = math.sqrt(d2)
        delta = reach - d
        best, worst = _deepest(delta / min(r_eq[i], r_eq[j]), rows[m], best, worst)
        if not delta > 0.0:
            clear_springs(k, hist)
            continue
        inv = 1.0 / d
        # The point where |X - O_i| / r_i = |X - O_j| / r_j, on the centre line.
        li = d * (ri / reach)
        params = shared if uniform else _params(pair_params, material_id[i], material_id[j])
        block_gather_sphere(blk, cnt, k, i, j, delta, dx * inv, dy * inv, dz * inv, li, d - li,
                            vel, omega, mass, r_eq, params, not uniform, hist)
        cnt += 1
        if cnt == LAW_BLOCK:
            sliding += _flush_spheres(blk, cnt, pair_i, pair_j, omega, r_eq, hist, dt,
                                      force_total, torque_total)
            cnt = 0
    if cnt:
        sliding += _flush_spheres(blk, cnt, pair_i, pair_j, omega, r_eq, hist, dt, force_total,
                                  torque_total)
    _note_half(part_stats, q, contacts, 0, sliding, best, worst)


@jit
def _general_half(a, b, rows, pair_i, pair_j, touch, overlap, normal, point, iters, pos, vel,
                  omega, mass, inv_inertia, r_eq, material_id, pair_params, common, hist, dt,
                  force_total, torque_total, blk, part_stats, q):
    """rows[a:b] after their geometry, in order into force_total / torque_total; its
    counters into part_stats[q] (``common`` as in ``_sphere_half``)."""
    contacts = 0
    n_iter = 0
    sliding = 0
    best = -1.0
    worst = -1
    cnt = 0
    uniform, shared = _block_params(blk, pair_params, common)
    for m in range(a, b):
        k = np.uint64(rows[m])
        n_iter += iters[k]
        if not touch[k]:
            clear_springs(k, hist)
            continue
        i = np.uint64(pair_i[k])
        j = np.uint64(pair_j[k])
        delta = overlap[k]
        contacts += 1
        best, worst = _deepest(delta / min(r_eq[i], r_eq[j]), rows[m], best, worst)
        if not delta > 0.0:
            clear_springs(k, hist)
            continue
        params = shared if uniform else _params(pair_params, material_id[i], material_id[j])
        block_gather(blk, cnt, k, i, j, delta, normal[k, 0], normal[k, 1], normal[k, 2],
                     point[k, 0], point[k, 1], point[k, 2], pos, vel, omega, mass,
                     inv_inertia, r_eq, params, not uniform, hist)
        cnt += 1
        if cnt == LAW_BLOCK:
            sliding += _flush(blk, cnt, pair_i, pair_j, pos, omega, r_eq, hist, dt,
                              force_total, torque_total)
            cnt = 0
    if cnt:
        sliding += _flush(blk, cnt, pair_i, pair_j, pos, omega, r_eq, hist, dt, force_total,
                          torque_total)
    _note_half(part_stats, q, contacts, n_iter, sliding, best, worst)


@jit
def _half(a, b, fused, rows, pair_i, pair_j, origin, shape_id, semi_axes, touch, overlap,
          normal, point, iters, pos, vel, omega, mass, inv_inertia, r_eq, material_id,
          pair_params, common, hist, dt, force_total, torque_total, blk, part_stats, q):
    """rows[a:b] into force_total / torque_total, by the sphere pass or the general one."""
    if fused:
        _sphere_half(a, b, rows, pair_i, pair_j, origin, shape_id, semi_axes, touch, vel, omega,
                     mass, r_eq, material_id, pair_params, common, hist, dt, force_total,
                     torque_total, blk, part_stats, q)
    else:
        _general_half(a, b, rows, pair_i, pair_j, touch, overlap, normal, point, iters, pos,
                      vel, omega, mass, inv_inertia, r_eq, material_id, pair_params, common,
                      hist, dt, force_total, torque_total, blk, part_stats, q)


@jit(parallel=True)
def pair_rows(fused, rows, pair_i, pair_j, origin, shape_id, semi_axes, touch, overlap, normal,
              point, iters, pos, vel, omega, mass, inv_inertia, r_eq, material_id,
              pair_params, common, hist, dt, force_total, torque_total, spare_force,
              spare_torque, part_stats, law_block):
    """Law and sums of every row of ``rows`` (module docstring).

    Parameters
    ----------
    fused : bool, every row is a sphere pair and its geometry is done here.
    rows : (K,) int64 ascending, the rows of two active particles.
    pair_i, pair_j : (C,) int64. origin : (N, 3) geometric origins (m); shape_id : (N,) int64;
    semi_axes : (S, 6) (column 0 a sphere's radius, m): the fused geometry's.
    touch, overlap, normal, point, iters : the geometry of each row (geom_pairs): read, or,
    fused, touch read and written (module docstring) and the others left alone.
    pos, vel, omega, mass, r_eq, material_id, pair_params, hist, dt : as in
    ``law_hertz_mindlin``; common : int, the material id of every particle, or -1 (then the
    rows' own; ``_sphere_half``); inv_inertia : (N, 6) world inverse inertia tensors
    (``integrate.angular_velocity``).
    force_total, torque_total : (N, 3), accumulated into (not cleared).
    spare_force, spare_torque : (>= N, 3) scratch. part_stats : (2, N_PART_STATS) scratch.
    law_block : (2, B_COLUMNS * LAW_BLOCK) scratch, a block of contacts per half.

    Returns
    -------
    (contacts, Newton iterations, sliding, largest overlap / min(r_eq), its row or -1; the
    first row on ties).
    """
    n = force_total.shape[0]
    split = np.searchsorted(rows, pair_i.shape[0] // 2)
    for q in numba.prange(2):
        if q == 0:
            _half(0, split, fused, rows, pair_i, pair_j, origin, shape_id, semi_axes, touch,
                  overlap, normal, point, iters, pos, vel, omega, mass, inv_inertia,
                  r_eq, material_id, pair_params, common, hist, dt, force_total, torque_total,
                  law_block[0], part_stats, 0)
        else:
            spare_force[:n, :] = 0.0
            spare_torque[:n, :] = 0.0
            _half(split, rows.shape[0], fused, rows, pair_i, pair_j, origin, shape_id, semi_axes,
                  touch, overlap, normal, point, iters, pos, vel, omega, mass, inv_inertia,
                  r_eq, material_id, pair_params, common, hist, dt, spare_force, spare_torque,
                  law_block[1], part_stats, 1)
    for p in numba.prange(n):
        for d in range(3):
            force_total[p, d] += spare_force[p, d]
            torque_total[p, d] += spare_torque[p, d]
    worst = int(part_stats[0, PS_WORST])
    best = part_stats[0, PS_BEST]
    if part_stats[1, PS_BEST] > best:
        best = part_stats[1, PS_BEST]
        worst = int(part_stats[1, PS_WORST])
    return (int(part_stats[0, PS_CONTACTS] + part_stats[1, PS_CONTACTS]),
            int(part_stats[0, PS_ITERATIONS] + part_stats[1, PS_ITERATIONS]),
            int(part_stats[0, PS_SLIDING] + part_stats[1, PS_SLIDING]), best, worst)


@jit
def _flush_walls(blk, cnt, wall_p, wall_w, pos, omega, r_eq, hist, dt, force_total,
                 torque_total, wall_total):
    """``_flush`` for wall rows: the particle gets the force and torque, the wall the negative
    force."""
    hertz_mindlin_block(blk, cnt, dt)
    sliding = 0
    for t in range(cnt):
        k, p, f, tp, slides = block_result_wall(blk, t, wall_p, pos, omega, r_eq, hist, dt)
        _add(force_total, p, f)
        _add(torque_total, p, tp)
        _sub(wall_total, np.uint64(wall_w[k]), f)
        if slides:
            sliding += 1
    return sliding


@jit
def _wall_range(a, b, wall_p, wall_w, overlap, normal, point, pos, vel, omega, mass,
                inv_inertia, r_eq, material_id, wall_vel, wall_material, pair_params, hist, dt,
                force_total, torque_total, wall_total, blk):
    """Rows a .. b - 1 of ``wall_rows`` in order; returns the number sliding."""
    sliding = 0
    cnt = 0
    for r in range(a, b):
        if not overlap[r] > 0.0:
            clear_springs(r, hist)
            continue
        block_gather_wall(blk, cnt, r, np.uint64(wall_p[r]), np.uint64(wall_w[r]), overlap[r],
                          normal[r, 0], normal[r, 1], normal[r, 2], point[r, 0], point[r, 1],
                          point[r, 2], pos, vel, omega, mass, inv_inertia, r_eq, material_id,
                          wall_vel, wall_material, pair_params, hist)
        cnt += 1
        if cnt == LAW_BLOCK:
            sliding += _flush_walls(blk, cnt, wall_p, wall_w, pos, omega, r_eq, hist, dt,
                                    force_total, torque_total, wall_total)
            cnt = 0
    if cnt:
        sliding += _flush_walls(blk, cnt, wall_p, wall_w, pos, omega, r_eq, hist, dt,
                                force_total, torque_total, wall_total)
    return sliding


@jit(parallel=True)
def wall_rows(k, wall_p, wall_w, overlap, normal, point, pos, vel, omega, mass, inv_inertia,
              r_eq, material_id, wall_vel, wall_material, pair_params, hist, dt, force_total,
              torque_total, wall_total, law_block):
    """Law and sums of the first k particle-wall rows (module docstring), in two halves split
    at a particle boundary near k / 2: every row of a particle is in one half, in row order.
    The walls' loads are the first half's sum plus the second's, on any number of threads.

    wall_p, wall_w : (>= k,) int64 particle and wall of each row, rows grouped by particle.
    overlap (m), normal (unit, from the wall into the particle), point (m): the rows' geometry.
    pos ... pair_params, dt: as in ``law_hertz_mindlin_wall`` (inv_inertia : (N, 6), as in
    ``pair_rows``); hist : (>= k, N_HIST), the rows'
    history, springs read and written. force_total, torque_total : (N, 3), accumulated into.
    wall_total : (2, W, 3): [0] the walls' loads, accumulated into; [1] scratch. law_block :
    (2, B_COLUMNS * LAW_BLOCK) scratch. Returns the number sliding."""
    split = k // 2
    while 0 < split < k and wall_p[split] == wall_p[split - 1]:
        split += 1
    sliding = 0
    for q in numba.prange(2):
        if q == 0:
            sliding += _wall_range(0, split, wall_p, wall_w, overlap, normal, point, pos, vel,
                                   omega, mass, inv_inertia, r_eq, material_id, wall_vel,
                                   wall_material, pair_params, hist, dt, force_total,
                                   torque_total, wall_total[0], law_block[0])
        else:
            wall_total[1, :, :] = 0.0
            sliding += _wall_range(split, k, wall_p, wall_w, overlap, normal, point, pos, vel,
                                   omega, mass, inv_inertia, r_eq, material_id, wall_vel,
                                   wall_material, pair_params, hist, dt, force_total,
                                   torque_total, wall_total[1], law_block[1])
    for w in range(wall_total.shape[1]):
        for d in range(3):
            wall_total[0, w, d] += wall_total[1, w, d]
    return sliding
