"""Particle-wall geometry: infinite planes via the closed-form support point (PHYSICS.md §3).

A plane is a point P and a unit normal n pointing from the wall into the particles' side. The
deepest point of a particle is its support point in the direction -n; the overlap is
delta = n . (P - X*) (contact when > 0) and the contact normal is n.

A step tests only the (particle, plane) pairs that a neighbour-list build found within reach
(``plane_candidates``), not every particle against every plane.
"""

import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.constants import SPHERE
from polysq_cli.kernels.quat import rot_apply, rot_apply_t
from polysq_cli.kernels.shapefn import polysq_support


@jit
def plane_contact(O, R, semi, n1, n2, sphere, px, py, pz, nx, ny, nz):
    """Overlap and deepest point of one body against one plane.

    O : 3-tuple geometric origin (m); R : 9-tuple shape -> world rotation; semi : 6-tuple (m);
    sphere : True for the closed-form sphere path (radius semi[0]).
    Returns (overlap, x, y, z): overlap > 0 means contact; (x, y, z) is the deepest point (m).
    """
    if sphere:
        r = semi[0]
        x = O[0] - r * nx
        y = O[1] - r * ny
        z = O[2] - r * nz
    else:
        ux, uy, uz = rot_apply_t(R, -nx, -ny, -nz)
        lx, ly, lz = polysq_support(ux, uy, uz, semi, n1, n2)
        wx, wy, wz = rot_apply(R, lx, ly, lz)
        x = O[0] + wx
        y = O[1] + wy
        z = O[2] + wz
    return nx * (px - x) + ny * (py - y) + nz * (pz - z), x, y, z


@jit
def plane_candidates(origin, shape_id, r_bound, active, plane_point, plane_normal, plane_active,
                     pad, out_p, out_w):
    """The (particle, plane) pairs whose bounding sphere reaches within ``pad`` of the plane:
    with the origins of a neighbour-list build and pad >= skin / 2, every plane contact before
    the next rebuild is among them (a rebuild comes when a particle moved more than skin / 2
    or became active; ``broadphase.needs_rebuild``), so a step tests these pairs only
    (``geom_planes``) instead of every particle against every plane.

    origin : (N, 3) m; shape_id : (N,) int64; r_bound : (S,) m; active : (N,) bool;
    plane_point, plane_normal : (P, 3); plane_active : (P,) bool; pad : m.
    out_p, out_w : (>= N P,) int64, written: particle and plane of each pair, sorted by
    (particle, plane). Returns the number of pairs.
    """
    count = 0
    for k in range(origin.shape[0]):
        if not active[k]:
            continue
        reach = r_bound[shape_id[k]] + pad
        for p in range(plane_point.shape[0]):
            if not plane_active[p]:
                continue
            dist = (plane_normal[p, 0] * (origin[k, 0] - plane_point[p, 0])
                    + plane_normal[p, 1] * (origin[k, 1] - plane_point[p, 1])
                    + plane_normal[p, 2] * (origin[k, 2] - plane_point[p, 2]))
            if dist < reach:
                out_p[count] = k
                out_w[count] = p
                count += 1
    return count


def plane_candidate_lists(origin, shape_id, r_bound, active, plane_point, plane_normal,
                          plane_active, pad):
    """(cand_p, cand_w) of ``plane_candidates`` as arrays of their length."""
    n_max = origin.shape[0] * plane_point.shape[0]
    cand_p = np.empty(n_max, np.int64)
    cand_w = np.empty(n_max, np.int64)
    k = plane_candidates(origin, np.ascontiguousarray(shape_id, np.int64), r_bound,
                         np.ascontiguousarray(active, np.bool_), plane_point, plane_normal,
                         np.ascontiguousarray(plane_active, np.bool_), float(pad), cand_p,
                         cand_w)
    return cand_p[:k].copy(), cand_w[:k].copy()


@jit
def geom_planes(cand_p, cand_w, origin, rot, shape_id, shape_class, semi_axes, blockiness,
                r_bound, active, plane_point, plane_normal, plane_active, out_p, out_w,
                out_overlap, out_point):
    """The plane contacts among candidate (particle, plane) pairs, as a compact list.

    Parameters
    ----------
    cand_p, cand_w : (C,) int64, candidate particle and plane of each pair, sorted by
        (particle, plane) (``plane_candidates``; with pad = 0 at the current origins, or
        every pair, the contacts of all particles with all planes).
    origin : (N, 3) geometric origins, m. rot : (N, 9) shape -> world rotations.
    shape_id : (N,) int64. shape_class, r_bound : (S,). semi_axes : (S, 6) m. blockiness : (S, 2).
    active : (N,) bool. plane_point, plane_normal : (P, 3), normal unit, into the domain.
    plane_active : (P,) bool.
    out_p, out_w : (K,) int64, written: particle and plane of each contact, sorted by
        (particle, plane). K >= C always suffices.
    out_overlap : (K,) float64, written: overlap (m), > 0.
    out_point : (K, 3) float64, written: deepest point of the particle (m).

    Returns
    -------
    int, number of contacts (rows written); -1 if K was too small (nothing usable written).
    """
    count = 0
    cap = out_p.shape[0]
    for c in range(cand_p.shape[0]):
        k = cand_p[c]
        p = cand_w[c]
        if not (active[k] and plane_active[p]):
            continue
        s = shape_id[k]
        nx = plane_normal[p, 0]
        ny = plane_normal[p, 1]
        nz = plane_normal[p, 2]
        # Bounding sphere first: a candidate may be out of reach now.
        dist = (nx * (origin[k, 0] - plane_point[p, 0]) + ny * (origin[k, 1] - plane_point[p, 1])
                + nz * (origin[k, 2] - plane_point[p, 2]))
        if dist >= r_bound[s]:
            continue
        O = (origin[k, 0], origin[k, 1], origin[k, 2])
        R = (rot[k, 0], rot[k, 1], rot[k, 2], rot[k, 3], rot[k, 4], rot[k, 5], rot[k, 6],
             rot[k, 7], rot[k, 8])
        semi = (semi_axes[s, 0], semi_axes[s, 1], semi_axes[s, 2], semi_axes[s, 3],
                semi_axes[s, 4], semi_axes[s, 5])
        ov, x, y, z = plane_contact(O, R, semi, blockiness[s, 0], blockiness[s, 1],
                                    shape_class[s] == SPHERE, plane_point[p, 0],
                                    plane_point[p, 1], plane_point[p, 2], nx, ny, nz)
        if ov > 0.0:
            if count == cap:
                return -1
            out_p[count] = k
            out_w[count] = p
            out_overlap[count] = ov
            out_point[count, 0] = x
            out_point[count, 1] = y
            out_point[count, 2] = z
            count += 1
    return count
