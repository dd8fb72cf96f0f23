"""Quaternion and rotation helpers as scalar functions (tuples in, tuples out, no allocation).

Conventions: a quaternion is (w, x, y, z), unit, Hamilton product; ``quat_to_rot`` gives the
body -> world matrix A(q) as a row-major 9-tuple, so ``x_world = A @ x_body``. The paper's Eq. 22
matrix is the world -> body matrix A(q)^T (PHYSICS.md §0).
"""

import math

from polysq_cli.kernels._jit import jit


@jit
def quat_to_rot(w, x, y, z):
    """Row-major body -> world rotation matrix of the unit quaternion (w, x, y, z)."""
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@jit
def rot_apply(R, vx, vy, vz):
    """R @ v for a row-major 9-tuple R."""
    return (R[0] * vx + R[1] * vy + R[2] * vz,
            R[3] * vx + R[4] * vy + R[5] * vz,
            R[6] * vx + R[7] * vy + R[8] * vz)


@jit
def rot_apply_t(R, vx, vy, vz):
    """R^T @ v for a row-major 9-tuple R."""
    return (R[0] * vx + R[3] * vy + R[6] * vz,
            R[1] * vx + R[4] * vy + R[7] * vz,
            R[2] * vx + R[5] * vy + R[8] * vz)


@jit
def rot_mul(A, B):
    """A @ B for row-major 9-tuples."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[3] + A[5] * B[6], A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
            A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@jit
def rot_t_mul(A, B):
    """A^T @ B for row-major 9-tuples (B's frame in A's: R_A^T R_B)."""
    return (A[0] * B[0] + A[3] * B[3] + A[6] * B[6], A[0] * B[1] + A[3] * B[4] + A[6] * B[7],
            A[0] * B[2] + A[3] * B[5] + A[6] * B[8],
            A[1] * B[0] + A[4] * B[3] + A[7] * B[6], A[1] * B[1] + A[4] * B[4] + A[7] * B[7],
            A[1] * B[2] + A[4] * B[5] + A[7] * B[8],
            A[2] * B[0] + A[5] * B[3] + A[8] * B[6], A[2] * B[1] + A[5] * B[4] + A[8] * B[7],
            A[2] * B[2] + A[5] * B[5] + A[8] * B[8])


@jit
def rot_mul_t(A, B):
    """A @ B^T for row-major 9-tuples."""
    return (A[0] * B[0] + A[1] * B[1] + A[2] * B[2], A[0] * B[3] + A[1] * B[4] + A[2] * B[5],
            A[0] * B[6] + A[1] * B[7] + A[2] * B[8],
            A[3] * B[0] + A[4] * B[1] + A[5] * B[2], A[3] * B[3] + A[4] * B[4] + A[5] * B[5],
            A[3] * B[6] + A[4] * B[7] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[1] + A[8] * B[2], A[6] * B[3] + A[7] * B[4] + A[8] * B[5],
            A[6] * B[6] + A[7] * B[7] + A[8] * B[8])


@jit(inline="always")
def rot_diagonal(R, d0, d1, d2):
    """R diag(d) R^T for a row-major 9-tuple R: (xx, yy, zz, xy, xz, yz), the sum of
    d_k r_k r_k^T over the columns r_k of R."""
    r0 = R[0] * d0
    r1 = R[1] * d1
    r2 = R[2] * d2
    r3 = R[3] * d0
    r4 = R[4] * d1
    r5 = R[5] * d2
    return (r0 * R[0] + r1 * R[1] + r2 * R[2], r3 * R[3] + r4 * R[4] + r5 * R[5],
            R[6] * R[6] * d0 + R[7] * R[7] * d1 + R[8] * R[8] * d2,
            r0 * R[3] + r1 * R[4] + r2 * R[5], r0 * R[6] + r1 * R[7] + r2 * R[8],
            r3 * R[6] + r4 * R[7] + r5 * R[8])


@jit
def quat_mul(aw, ax, ay, az, bw, bx, by, bz):
    """Hamilton product a * b."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@jit
def quat_normalize(w, x, y, z):
    s = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * s, x * s, y * s, z * s)


@jit
def equal_moments(i1, i2, i3):
    """True when three principal moments are equal to round-off (1e-13 relative): the body's
    inertia tensor is then a multiple of the identity in every frame, so rotations into the
    principal frame can be skipped. The closed-form mass properties leave the last bit of a
    sphere's moments unequal, hence the tolerance."""
    return abs(i1 - i2) <= 1e-13 * i1 and abs(i1 - i3) <= 1e-13 * i1
