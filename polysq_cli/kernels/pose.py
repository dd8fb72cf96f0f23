"""Geometric pose of every particle from its mass-centre state (paper Fig. 7, PHYSICS.md §0, §8).

Particles are integrated at the mass centre G in the principal frame (``quat``: principal ->
world). Contact geometry needs the geometric origin O and the shape frame:
A_geo = A_P V_P^T and X_O = X_G - A_geo x_c, with V_P the shape's principal axes and x_c its
centroid offset.
"""

import math

import numba

from polysq_cli.kernels._jit import FASTMATH, jit
from polysq_cli.kernels.finite import finite
from polysq_cli.kernels.quat import quat_to_rot, rot_apply, rot_mul_t


@jit(inline="always")
def _pose(k, pos, quat, shape_id, centroid, q_principal):
    """Geometric origin (3-tuple) and shape-frame rotation (9-tuple) of particle k.

    Shapes whose principal axes are the shape axes (V_P = I: spheres, symmetric superquadrics)
    skip the product A_P V_P^T, and those with the centroid at the origin the offset; both
    give what the products would (x * 1 + y * 0 + z * 0 = x). (One return statement: numba
    compiled this function about 3 times slower with two.)"""
    s = shape_id[k]
    A = quat_to_rot(quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3])
    qw, qx, qy, qz = q_principal[s, 0], q_principal[s, 1], q_principal[s, 2], q_principal[s, 3]
    if not (qw == 1.0 and qx == 0.0 and qy == 0.0 and qz == 0.0):
        A = rot_mul_t(A, quat_to_rot(qw, qx, qy, qz))
    c0, c1, c2 = centroid[s, 0], centroid[s, 1], centroid[s, 2]
    ox, oy, oz = pos[k, 0], pos[k, 1], pos[k, 2]
    if not (c0 == 0.0 and c1 == 0.0 and c2 == 0.0):
        cx, cy, cz = rot_apply(A, c0, c1, c2)
        ox -= cx
        oy -= cy
        oz -= cz
    return (ox, oy, oz), A


@jit(parallel=True)
def geometric_pose(pos, quat, shape_id, centroid, q_principal, origin, rot):
    """Write the geometric origin and shape-frame rotation of each particle.

    Parameters
    ----------
    pos : (N, 3) float64, mass centres, m, world frame.
    quat : (N, 4) float64, unit quaternions (w, x, y, z), principal frame -> world.
    shape_id : (N,) int64, row of the shape tables.
    centroid : (S, 3) float64, centroid offset x_c from the geometric origin, m, shape frame.
    q_principal : (S, 4) float64, quaternion of V_P (principal -> shape frame).
    origin : (N, 3) float64, written: geometric origins X_O, m.
    rot : (N, 9) float64, written: row-major shape-frame -> world rotations A_geo.

    Parallel over particles (each writes its own rows: the same values on any thread count).
    """
    for k in numba.prange(pos.shape[0]):
        O, A = _pose(k, pos, quat, shape_id, centroid, q_principal)
        for m in range(3):
            origin[k, m] = O[m]
        for m in range(9):
            rot[k, m] = A[m]


@jit
def sphere_origins(pos, centroid, origin):
    """The pose of a scene of spheres only: origin = pos, where every shape's centroid is its
    geometric origin (a sphere's is); returns False, writing nothing, where one is not.

    The shape frames (``rot``) are not written: a sphere's contact geometry uses its origin and
    radius only (the sphere pass, ``geom_wall.plane_contact`` and ``geom_mesh``'s sphere
    paths), and only a pair with a body of another class (a Newton solve) or a certificate
    path would read a sphere's frame. So in such a scene ``rot`` keeps the frames of the
    insertion (finite). The 6000-sphere hopper's pose went 31 -> 1.9 us on one thread.

    pos, origin : (N, 3) float64, m (origin written); centroid : (S, 3) float64, m."""
    for s in range(centroid.shape[0]):
        if not (centroid[s, 0] == 0.0 and centroid[s, 1] == 0.0 and centroid[s, 2] == 0.0):
            return False
    p = pos.reshape(-1)
    o = origin.reshape(-1)
    for m in range(p.shape[0]):
        o[m] = p[m]
    return True


# Without reassociation: the serial twin's compile (kernels._jit) then sums in the same order
# (with it, the twin's certificates differed from this compile's by 7e-18 m).
@jit(parallel=True, fastmath=FASTMATH - {"reassoc"})
def pose_path(origin, rot, shape_id, r_bound, path, path_origin, path_rot):
    """Add each particle's pose distance since the last call to its path length, m.

    The pose distance of two poses (O, R), (O', R') is |O' - O| + r_bound |R' - R|_2 (a metric;
    |R' - R|_2 = 2 sin(theta / 2) = |R' - R|_F / sqrt(2) for rotations): it bounds how far any
    support value u . O + max_x u . R x of the body moves, so the separation certificates of
    geom_pairs hold while the summed paths of two bodies stay below their slack. ``path`` only
    grows: each increment is rounded up (a relative 1e-12 plus one ulp of the sum), and a
    particle whose reference pose ``path_origin``/``path_rot`` is unknown (NaN) jumps by twice
    the largest bounding radius, which voids every certificate it is part of. The reference
    pose is then set to the current one.
    """
    jump = 0.0
    for s in range(r_bound.shape[0]):
        jump = max(jump, 2.0 * r_bound[s])
    for k in numba.prange(origin.shape[0]):
        dx = origin[k, 0] - path_origin[k, 0]
        dy = origin[k, 1] - path_origin[k, 1]
        dz = origin[k, 2] - path_origin[k, 2]
        f2 = 0.0
        for m in range(9):
            e = rot[k, m] - path_rot[k, m]
            f2 += e * e
        d = math.sqrt(dx * dx + dy * dy + dz * dz) + r_bound[shape_id[k]] * math.sqrt(0.5 * f2)
        if not finite(d):
            d = jump
        base = path[k] if finite(path[k]) else 0.0
        path[k] = base + d * (1.0 + 1e-12) + 2.3e-16 * base
        for m in range(3):
            path_origin[k, m] = origin[k, m]
        for m in range(9):
            path_rot[k, m] = rot[k, m]
