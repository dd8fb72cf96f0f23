"""Oriented-box tests of the contact search (paper §3.2; PHYSICS.md §4): the 15-axis
separating-axis test, the relative rotation it needs, and the box of a whole poly-superquadric.

The tests are conservative by SAT_EPS (added to |R| against parallel edges): they may call
touching boxes that are a hair apart overlapping, never the reverse, so a "separated" answer is an
exact certificate of no contact for bodies inside the boxes.
"""

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.quat import rot_apply, rot_apply_t, rot_t_mul

SAT_EPS = 1e-12


@jit
def rel_rotation(Ri, Rj):
    """R = Ri^T Rj (row-major) and |R| + eps."""
    r = rot_t_mul(Ri, Rj)
    a = (abs(r[0]) + SAT_EPS, abs(r[1]) + SAT_EPS, abs(r[2]) + SAT_EPS,
         abs(r[3]) + SAT_EPS, abs(r[4]) + SAT_EPS, abs(r[5]) + SAT_EPS,
         abs(r[6]) + SAT_EPS, abs(r[7]) + SAT_EPS, abs(r[8]) + SAT_EPS)
    return r, a


@jit(inline="always")
def face_gap(t0, t1, t2, R, A, ea0, ea1, ea2, eb0, eb1, eb2):
    """The widest gap between two boxes along the six face normals, the first six axes of the
    separating-axis test (arguments as ``obb_overlap``): > 0 is the width of a slab between
    them."""
    return max(abs(t0) - (ea0 + eb0 * A[0] + eb1 * A[1] + eb2 * A[2]),
               abs(t1) - (ea1 + eb0 * A[3] + eb1 * A[4] + eb2 * A[5]),
               abs(t2) - (ea2 + eb0 * A[6] + eb1 * A[7] + eb2 * A[8]),
               abs(t0 * R[0] + t1 * R[3] + t2 * R[6])
               - (ea0 * A[0] + ea1 * A[3] + ea2 * A[6] + eb0),
               abs(t0 * R[1] + t1 * R[4] + t2 * R[7])
               - (ea0 * A[1] + ea1 * A[4] + ea2 * A[7] + eb1),
               abs(t0 * R[2] + t1 * R[5] + t2 * R[8])
               - (ea0 * A[2] + ea1 * A[5] + ea2 * A[8] + eb2))


@jit(inline="always")
def obb_overlap(t0, t1, t2, R, A, ea0, ea1, ea2, eb0, eb1, eb2):
    """15-axis separating-axis test (PHYSICS.md §4). t = centre of B minus centre of A in A's
    frame, R = R_A^T R_B and A = |R| + eps, both row-major; e = half-extents. True if the boxes
    overlap."""
    if face_gap(t0, t1, t2, R, A, ea0, ea1, ea2, eb0, eb1, eb2) > 0.0:
        return False
    return cross_overlap(t0, t1, t2, R, A, ea0, ea1, ea2, eb0, eb1, eb2)


@jit(inline="always")
def cross_overlap(t0, t1, t2, R, A, ea0, ea1, ea2, eb0, eb1, eb2):
    """The nine cross axes A_i x B_j of the separating-axis test (arguments as
    ``obb_overlap``): False if one of them separates the boxes."""
    # Unrolled (tuples indexed by a loop variable spill to memory).
    if abs(t2 * R[3] - t1 * R[6]) > (ea1 * A[6] + ea2 * A[3]
                                              + eb1 * A[2] + eb2 * A[1]):
        return False
    if abs(t2 * R[4] - t1 * R[7]) > (ea1 * A[7] + ea2 * A[4]
                                              + eb2 * A[0] + eb0 * A[2]):
        return False
    if abs(t2 * R[5] - t1 * R[8]) > (ea1 * A[8] + ea2 * A[5]
                                              + eb0 * A[1] + eb1 * A[0]):
        return False
    if abs(t0 * R[6] - t2 * R[0]) > (ea2 * A[0] + ea0 * A[6]
                                              + eb1 * A[5] + eb2 * A[4]):
        return False
    if abs(t0 * R[7] - t2 * R[1]) > (ea2 * A[1] + ea0 * A[7]
                                              + eb2 * A[3] + eb0 * A[5]):
        return False
    if abs(t0 * R[8] - t2 * R[2]) > (ea2 * A[2] + ea0 * A[8]
                                              + eb0 * A[4] + eb1 * A[3]):
        return False
    if abs(t1 * R[0] - t0 * R[3]) > (ea0 * A[3] + ea1 * A[0]
                                              + eb1 * A[8] + eb2 * A[7]):
        return False
    if abs(t1 * R[1] - t0 * R[4]) > (ea0 * A[4] + ea1 * A[1]
                                              + eb2 * A[6] + eb0 * A[8]):
        return False
    if abs(t1 * R[2] - t0 * R[5]) > (ea0 * A[5] + ea1 * A[2]
                                              + eb0 * A[7] + eb1 * A[6]):
        return False
    return True


@jit
def body_box(semi):
    """Local centre and half-extents of the whole body's box [-rx-, rx+] x [-ry-, ry+] x ..."""
    return (0.5 * (semi[0] - semi[1]), 0.5 * (semi[2] - semi[3]), 0.5 * (semi[4] - semi[5]),
            0.5 * (semi[0] + semi[1]), 0.5 * (semi[2] + semi[3]), 0.5 * (semi[4] + semi[5]))


@jit
def centre_in_a(dx, dy, dz, R, bx, by, bz):
    """A point of box B's frame (bx, by, bz) in box A's frame: d + R b, with d the origin of B
    in A's frame and R = R_A^T R_B (row-major)."""
    rx, ry, rz = rot_apply(R, bx, by, bz)
    return dx + rx, dy + ry, dz + rz


@jit
def bodies_separated(Oi, Ri, semi_i, Oj, Rj, semi_j):
    """Whether the boxes of the two whole bodies do not overlap (no contact possible), with the
    widest gap between them along a face normal of either box: (separated, gap), gap > 0 the
    width of a slab between the boxes, and so between the bodies (a separation certificate,
    ``geom_pairs``), 0 when only a cross axis separates them or they overlap. The face axes are
    the first six of the 15-axis test, with the same conservative projections."""
    R, A = rel_rotation(Ri, Rj)
    dx, dy, dz = rot_apply_t(Ri, Oj[0] - Oi[0], Oj[1] - Oi[1], Oj[2] - Oi[2])
    fax, fay, faz, fa0, fa1, fa2 = body_box(semi_i)
    fbx, fby, fbz, fb0, fb1, fb2 = body_box(semi_j)
    cx, cy, cz = centre_in_a(dx, dy, dz, R, fbx, fby, fbz)
    t0 = cx - fax
    t1 = cy - fay
    t2 = cz - faz
    gap = face_gap(t0, t1, t2, R, A, fa0, fa1, fa2, fb0, fb1, fb2)
    if gap > 0.0:
        return True, gap
    return not cross_overlap(t0, t1, t2, R, A, fa0, fa1, fa2, fb0, fb1, fb2), 0.0
