"""Geometric pose of every particle from its mass-centre state (paper Fig. 7, PHYSICS.md §0, §8).

Particles are integrated at the mass centre G in the principal frame (``quat``: principal ->
world). Contact geometry needs the geometric origin O and the shape frame:
A_geo = A_P V_P^T and X_O = X_G - A_geo x_c, with V_P the shape's principal axes and x_c its
centroid offset.
"""

import numba

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.quat import quat_to_rot, rot_apply, rot_mul_t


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
        s = shape_id[k]
        AP = quat_to_rot(quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3])
        VP = quat_to_rot(q_principal[s, 0], q_principal[s, 1], q_principal[s, 2],
                         q_principal[s, 3])
        A = rot_mul_t(AP, VP)
        cx, cy, cz = rot_apply(A, centroid[s, 0], centroid[s, 1], centroid[s, 2])
        origin[k, 0] = pos[k, 0] - cx
        origin[k, 1] = pos[k, 1] - cy
        origin[k, 2] = pos[k, 2] - cz
        for m in range(9):
            rot[k, m] = A[m]
