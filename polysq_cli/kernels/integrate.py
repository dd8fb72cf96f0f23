"""Time integration: velocity Verlet for translation, NO_SQUISH for rotation (PHYSICS.md §8).

State per particle, all at the mass centre G: ``pos`` (m) and ``vel`` (m/s) in the world frame,
``quat`` the unit quaternion (w, x, y, z) of the principal frame P -> world (A_P = quat_to_rot),
``angmom`` the angular momentum L about G in the WORLD frame (kg m^2/s), ``inertia`` the principal
moments (I_1, I_2, I_3) of axes e_1, e_2, e_3 of P, in any order (the scheme never sorts them).

One step of size dt, with F and tau the totals of the current step (world, about G):

1. ``integrate_first_half``: v += dt/2 (F/m + g); L += dt/2 tau; x += dt v; then, with
   L_b = A_P^T L, the exact free rotations about the body axes in the order
   (3, dt/2), (2, dt/2), (1, dt), (2, dt/2), (3, dt/2) (Dullweber-Leimkuhler-McLachlan
   splitting). Each one turns q by theta = L_b,k dt_k / I_k about e_k (q <- q * (cos theta/2,
   sin theta/2 e_k)) and L_b by -theta about e_k, so that L = A_P L_b is unchanged: the kernel
   keeps the world L it holds, which is then conserved exactly (to the last bit) without torque.
   q is renormalised (round-off only).
2. Forces and torques of the new configuration; ``angular_velocity`` gives omega = A_P (L_b / I).
3. ``integrate_second_half``: v += dt/2 (F/m + g); L += dt/2 tau.

The scheme is symplectic and time-reversible: energy errors are O(dt^2) and bounded. The per-
particle math is in scalar functions (``free_rotation``, ``no_squish_rotate``) so that a GPU path
only rewrites the outer loops (DESIGN.md §8). Particles are independent, so the ``prange`` loops
give the same bits on any number of threads. Inactive particles are not touched at all.

The CPU loops run over fixed chunks of ``CHUNK`` particles on flat views of the (N, k) arrays,
written so that LLVM vectorises them (``_first_half_range``): constant strides, indices it can
see are not negative, stores that select between values computed before, at most a few arrays
per loop, and the rotations by their series without a branch, the few bodies outside the
series range marked and done by the scalar functions afterwards. The
sphere bed's first half went 26 -> 8 us, the ellipsoid bed's 80 -> 20 us.
"""

import math

import numba
import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.quat import (equal_moments, quat_mul, quat_normalize, quat_to_rot, rot_apply,
                                    rot_apply_t, rot_diagonal)

# Particles per task of the parallel loops. Fixed, so that which particles a vectorised loop
# takes in its vector body and which in its scalar remainder (LLVM may contract their products
# differently) does not depend on the thread count.
CHUNK = 512


@jit(inline="always")
def _chunks(n):
    """Number of chunks of ``CHUNK`` particles in n."""
    return (n + CHUNK - 1) // CHUNK


@jit(inline="always")
def _bounds(c, n):
    """First particle and end of chunk c of n."""
    a = c * CHUNK
    return a, min(n, a + CHUNK)


@jit(inline="always")
def cos_sinc_series(x2):
    """(cos x, sin x / x) by their Taylor series to x^9, in x2 = x^2; for x2 < 0.01 the first
    omitted terms are below 3e-17 relative (round-off)."""
    return (1.0 - x2 * (0.5 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0 - x2 * (1.0 / 40320.0)))),
            1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0 - x2 * (
                1.0 / 362880.0)))))


@jit(inline="always")
def cos_sin(x):
    """(cos x, sin x). Below |x| = 0.1 rad (every rotation of a stable step: a particle turns by
    |omega| dt, about 1e-4 rad in the hopper) by ``cos_sinc_series``; libm's two calls cost
    about a third of the integration kernel."""
    x2 = x * x
    if x2 < 0.01:
        c, sinc = cos_sinc_series(x2)
        return c, x * sinc
    return math.cos(x), math.sin(x)


@jit(inline="always")
def free_rotation(axis, rate, qw, qx, qy, qz, lx, ly, lz):
    """Exact flow of the free rotor T_k = L_k^2 / (2 I_k) about one principal axis.

    Parameters
    ----------
    axis : int
        0, 1 or 2 for e_1, e_2, e_3 of the principal frame.
    rate : float
        h / I_k: the sub-step's duration h (s) over the principal moment I_k about that axis
        (kg m^2, > 0), so that theta = L_b,k * rate.
    qw, qx, qy, qz : float
        Unit quaternion, principal frame -> world.
    lx, ly, lz : float
        Angular momentum in the principal (body) frame, kg m^2/s.

    Returns
    -------
    (qw, qx, qy, qz, lx, ly, lz) : tuple of float
        q * (cos theta/2, sin theta/2 e_k) and L_b turned by -theta about e_k, with
        theta = L_b,k h / I_k (rad). A_P L_b, the world angular momentum, is unchanged.
    """
    if axis == 0:
        theta = lx * rate
    elif axis == 1:
        theta = ly * rate
    else:
        theta = lz * rate
    ch, sh = cos_sin(0.5 * theta)
    return _turn(axis, ch, sh, qw, qx, qy, qz, lx, ly, lz)


@jit(inline="always")
def _free_rotation_series(axis, rate, qw, qx, qy, qz, lx, ly, lz):
    """``free_rotation`` with ``cos_sin``'s series whatever the angle (no branch), and
    x2 = (theta / 2)^2 first: (x2, q, L_b), ``free_rotation``'s where x2 < 0.01."""
    if axis == 0:
        theta = lx * rate
    elif axis == 1:
        theta = ly * rate
    else:
        theta = lz * rate
    x = 0.5 * theta
    x2 = x * x
    ch, sinc = cos_sinc_series(x2)
    return (x2,) + _turn(axis, ch, x * sinc, qw, qx, qy, qz, lx, ly, lz)


@jit(inline="always")
def _turn(axis, ch, sh, qw, qx, qy, qz, lx, ly, lz):
    """``free_rotation``'s turn by theta about e_k from (cos theta/2, sin theta/2)."""
    c = 1.0 - 2.0 * sh * sh
    s = 2.0 * sh * ch
    # Hamilton product q * (ch, sh e_k) written out for each axis.
    if axis == 0:
        return (qw * ch - qx * sh, qx * ch + qw * sh, qy * ch + qz * sh, qz * ch - qy * sh,
                lx, c * ly + s * lz, c * lz - s * ly)
    if axis == 1:
        return (qw * ch - qy * sh, qx * ch - qz * sh, qy * ch + qw * sh, qz * ch + qx * sh,
                c * lx - s * lz, ly, c * lz + s * lx)
    return (qw * ch - qz * sh, qx * ch + qy * sh, qy * ch - qx * sh, qz * ch + qw * sh,
            c * lx + s * ly, c * ly - s * lx, lz)


@jit(inline="always")
def no_squish_rotate(dt, qw, qx, qy, qz, lx, ly, lz, i1, i2, i3):
    """Free-rotation part of one NO_SQUISH step (PHYSICS.md §8, step 2 and 3).

    Parameters
    ----------
    dt : float
        Time step, s.
    qw, qx, qy, qz : float
        Unit quaternion, principal frame -> world, at the start of the drift.
    lx, ly, lz : float
        Angular momentum in the principal frame, kg m^2/s (L_b = A_P^T L after the half kick).
    i1, i2, i3 : float
        Principal moments about e_1, e_2, e_3, kg m^2, > 0, any order.

    Returns
    -------
    (qw, qx, qy, qz, lx, ly, lz) : tuple of float
        The renormalised quaternion after the sequence (3, dt/2), (2, dt/2), (1, dt), (2, dt/2),
        (3, dt/2) of exact free rotations, and L_b in the new principal frame.
    """
    # The three rates first: a division inside each sub-rotation lay on the chain of five
    # dependent rotations (the pebble bed's rotations ran 1.2 x slower).
    h = 0.5 * dt
    r1 = dt / i1
    r2 = h / i2
    r3 = h / i3
    qw, qx, qy, qz, lx, ly, lz = free_rotation(2, r3, qw, qx, qy, qz, lx, ly, lz)
    qw, qx, qy, qz, lx, ly, lz = free_rotation(1, r2, qw, qx, qy, qz, lx, ly, lz)
    qw, qx, qy, qz, lx, ly, lz = free_rotation(0, r1, qw, qx, qy, qz, lx, ly, lz)
    qw, qx, qy, qz, lx, ly, lz = free_rotation(1, r2, qw, qx, qy, qz, lx, ly, lz)
    qw, qx, qy, qz, lx, ly, lz = free_rotation(2, r3, qw, qx, qy, qz, lx, ly, lz)
    qw, qx, qy, qz = quat_normalize(qw, qx, qy, qz)
    return qw, qx, qy, qz, lx, ly, lz


@jit(inline="always")
def _no_squish_series(dt, qw, qx, qy, qz, lx, ly, lz, i1, i2, i3):
    """``no_squish_rotate`` by ``_free_rotation_series`` (no branch): (x2, q, L_b) with x2
    the largest of the five sub-rotations', ``no_squish_rotate``'s result where x2 < 0.01."""
    h = 0.5 * dt
    r1 = dt / i1
    r2 = h / i2
    r3 = h / i3
    a, qw, qx, qy, qz, lx, ly, lz = _free_rotation_series(2, r3, qw, qx, qy, qz, lx, ly, lz)
    b, qw, qx, qy, qz, lx, ly, lz = _free_rotation_series(1, r2, qw, qx, qy, qz, lx, ly, lz)
    c, qw, qx, qy, qz, lx, ly, lz = _free_rotation_series(0, r1, qw, qx, qy, qz, lx, ly, lz)
    d, qw, qx, qy, qz, lx, ly, lz = _free_rotation_series(1, r2, qw, qx, qy, qz, lx, ly, lz)
    e, qw, qx, qy, qz, lx, ly, lz = _free_rotation_series(2, r3, qw, qx, qy, qz, lx, ly, lz)
    qw, qx, qy, qz = quat_normalize(qw, qx, qy, qz)
    return max(max(max(a, b), max(c, d)), e), qw, qx, qy, qz, lx, ly, lz


@jit(inline="always")
def _isotropic_series(dt, qw, qx, qy, qz, lx, ly, lz, i_iso):
    """(x2, q') of ``isotropic_rotate`` by its series, with x2 = (dt |L| / (2 I))^2: q' is the
    turned, renormalised quaternion where x2 < 0.01 (no branch, no square root but the
    normalisation's)."""
    a = 0.5 * dt / i_iso
    l2 = lx * lx + ly * ly + lz * lz
    x2 = a * a * l2
    c, sinc = cos_sinc_series(x2)
    s = a * sinc
    qw, qx, qy, qz = quat_mul(c, s * lx, s * ly, s * lz, qw, qx, qy, qz)
    qw, qx, qy, qz = quat_normalize(qw, qx, qy, qz)
    return x2, qw, qx, qy, qz


@jit(inline="always")
def isotropic_rotate(dt, qw, qx, qy, qz, lx, ly, lz, i_iso):
    """Exact free rotation of a body with equal principal moments (a sphere, a cube-like sq).

    omega = L / I is constant, so the body turns by |omega| dt about the world axis L:
    q <- (cos theta/2, sin theta/2 L/|L|) * q. Same arguments as ``no_squish_rotate`` except
    that L (lx, ly, lz) is in the WORLD frame and ``i_iso`` is the common moment (kg m^2);
    returns the renormalised quaternion only. Exact (no splitting error), with one sine and
    cosine instead of NO_SQUISH's five sub-rotations, and for a stable step none at all: below
    theta/2 = 0.1 rad, cos(a |L|) and sin(a |L|) / |L| (a = dt / (2 I)) come from
    ``cos_sinc_series`` of a^2 |L|^2, which needs no |L| and so no square root (L = 0 gives q;
    ``_isotropic_series``).
    """
    x2, pw, px, py, pz = _isotropic_series(dt, qw, qx, qy, qz, lx, ly, lz, i_iso)
    if x2 < 0.01:
        return pw, px, py, pz
    a = 0.5 * dt / i_iso
    norm = math.sqrt(lx * lx + ly * ly + lz * lz)
    c = math.cos(a * norm)
    s = math.sin(a * norm) / norm
    qw, qx, qy, qz = quat_mul(c, s * lx, s * ly, s * lz, qw, qx, qy, qz)
    return quat_normalize(qw, qx, qy, qz)


@jit(inline="always")
def body_angular_velocity(qw, qx, qy, qz, lx, ly, lz, i1, i2, i3):
    """World angular velocity omega = A_P (L_b / I) with L_b = A_P^T L, and the world inverse
    inertia tensor W = A_P diag(1 / I) A_P^T (omega = W L).

    Parameters
    ----------
    qw, qx, qy, qz : float
        Unit quaternion, principal frame -> world.
    lx, ly, lz : float
        Angular momentum about the mass centre, world frame, kg m^2/s.
    i1, i2, i3 : float
        Principal moments, kg m^2, > 0.

    Returns
    -------
    ((wx, wy, wz), (Wxx, Wyy, Wzz, Wxy, Wxz, Wyz)) : tuples of float
        Angular velocity, world frame, rad/s; W, 1/(kg m^2), world frame.
    """
    if equal_moments(i1, i2, i3):
        inv = 1.0 / i1
        return (lx / i1, ly / i1, lz / i1), (inv, inv, inv, 0.0, 0.0, 0.0)
    A = quat_to_rot(qw, qx, qy, qz)
    bx, by, bz = rot_apply_t(A, lx, ly, lz)
    return (rot_apply(A, bx / i1, by / i2, bz / i3),
            rot_diagonal(A, 1.0 / i1, 1.0 / i2, 1.0 / i3))


@jit(inline="always")
def rotational_energy(qw, qx, qy, qz, lx, ly, lz, i1, i2, i3):
    """Rotational kinetic energy sum_k L_b,k^2 / (2 I_k), J, of world L (kg m^2/s)."""
    A = quat_to_rot(qw, qx, qy, qz)
    bx, by, bz = rot_apply_t(A, lx, ly, lz)
    return 0.5 * (bx * bx / i1 + by * by / i2 + bz * bz / i3)


@jit
def _first_half_range(dt, pos, vel, quat, angmom, force, torque, mass, inertia, active, gx, gy,
                      gz):
    """``integrate_first_half`` of the particles of a chunk, as flat views of their rows ((n, 3)
    as (3 n,), (n, 4) as (4 n,)) from particle 0 on: constant strides and indices LLVM can see
    are not negative (numba tests any other for wrapping) let it vectorise the loop. Indexing
    the 2-d arrays, whose row stride is a run-time value, kept it scalar: the sphere bed's first
    half ran 2.5 x slower.

    The first loops have no branch: they kick and drift every particle, and turn the isotropic
    ones whose rotation is in ``isotropic_rotate``'s series range (every sphere of a stable
    step), with each store selected (an inactive particle's values are stored back unchanged).
    The others are marked by doubling their quaternion, which is exact. Where some are, a
    third branch-free loop turns those without equal moments whose NO_SQUISH sub-rotations are
    all in the series range (every one of a stable step), and a last one, run only where some
    are still marked (a sub-rotation or an isotropic turn beyond 0.2 rad), halves their
    quaternion again and turns them as the scalar functions do."""
    h = 0.5 * dt
    marked = 0
    n = mass.shape[0]
    # Two loops: one loop over all seven arrays is not vectorised (LLVM tests every pair of
    # arrays a loop writes and reads for overlap, up to a limit).
    for k in range(n):
        # Old and new values computed first, then each store selects one: numba compiles a
        # conditional expression as a branch, and a branch computing the value (or loading the
        # old one) is vectorised badly, if at all (2-4 x slower).
        act = active[k]
        inv_m = 1.0 / mass[k]
        vx0, vy0, vz0 = vel[3 * k], vel[3 * k + 1], vel[3 * k + 2]
        px0, py0, pz0 = pos[3 * k], pos[3 * k + 1], pos[3 * k + 2]
        vx = vx0 + h * (force[3 * k] * inv_m + gx)
        vy = vy0 + h * (force[3 * k + 1] * inv_m + gy)
        vz = vz0 + h * (force[3 * k + 2] * inv_m + gz)
        px = px0 + dt * vx
        py = py0 + dt * vy
        pz = pz0 + dt * vz
        vel[3 * k] = vx if act else vx0
        vel[3 * k + 1] = vy if act else vy0
        vel[3 * k + 2] = vz if act else vz0
        pos[3 * k] = px if act else px0
        pos[3 * k + 1] = py if act else py0
        pos[3 * k + 2] = pz if act else pz0
    for k in range(n):
        act = active[k]
        lx0, ly0, lz0 = angmom[3 * k], angmom[3 * k + 1], angmom[3 * k + 2]
        qw0, qx0, qy0, qz0 = quat[4 * k], quat[4 * k + 1], quat[4 * k + 2], quat[4 * k + 3]
        lx = lx0 + h * torque[3 * k]
        ly = ly0 + h * torque[3 * k + 1]
        lz = lz0 + h * torque[3 * k + 2]
        i1 = inertia[3 * k]
        x2, qw, qx, qy, qz = _isotropic_series(dt, qw0, qx0, qy0, qz0, lx, ly, lz, i1)
        done = equal_moments(i1, inertia[3 * k + 1], inertia[3 * k + 2]) & (x2 < 0.01)
        left = act & (not done)
        marked += np.int64(left)
        f = 1.0 + np.float64(left)
        mw = f * qw0
        mx = f * qx0
        my = f * qy0
        mz = f * qz0
        angmom[3 * k] = lx if act else lx0
        angmom[3 * k + 1] = ly if act else ly0
        angmom[3 * k + 2] = lz if act else lz0
        turn = act & done
        quat[4 * k] = qw if turn else mw
        quat[4 * k + 1] = qx if turn else mx
        quat[4 * k + 2] = qy if turn else my
        quat[4 * k + 3] = qz if turn else mz
    if marked == 0:
        return
    # The marked bodies without equal moments whose five sub-rotations are all in the
    # series range (every one of a stable step), vectorised as the first loops: NO_SQUISH by
    # the series of each sub-rotation, what ``no_squish_rotate`` gives them.
    still = 0
    for k in range(n):
        act = active[k]
        qw0, qx0, qy0, qz0 = quat[4 * k], quat[4 * k + 1], quat[4 * k + 2], quat[4 * k + 3]
        i1 = inertia[3 * k]
        i2 = inertia[3 * k + 1]
        i3 = inertia[3 * k + 2]
        left = act & (qw0 * qw0 + qx0 * qx0 + qy0 * qy0 + qz0 * qz0 > 2.0)
        qw = 0.5 * qw0
        qx = 0.5 * qx0
        qy = 0.5 * qy0
        qz = 0.5 * qz0
        A = quat_to_rot(qw, qx, qy, qz)
        bx, by, bz = rot_apply_t(A, angmom[3 * k], angmom[3 * k + 1], angmom[3 * k + 2])
        x2, qw, qx, qy, qz, bx, by, bz = _no_squish_series(dt, qw, qx, qy, qz, bx, by, bz, i1,
                                                            i2, i3)
        turn = left & (not equal_moments(i1, i2, i3)) & (x2 < 0.01)
        still += np.int64(left & (not turn))
        quat[4 * k] = qw if turn else qw0
        quat[4 * k + 1] = qx if turn else qx0
        quat[4 * k + 2] = qy if turn else qy0
        quat[4 * k + 3] = qz if turn else qz0
    if still == 0:
        return
    for k in range(n):
        if not active[k]:
            continue
        qw = quat[4 * k]
        qx = quat[4 * k + 1]
        qy = quat[4 * k + 2]
        qz = quat[4 * k + 3]
        if not qw * qw + qx * qx + qy * qy + qz * qz > 2.0:
            continue  # turned by a loop above (|q| = 1; one still marked has |q| = 2)
        qw *= 0.5
        qx *= 0.5
        qy *= 0.5
        qz *= 0.5
        lx = angmom[3 * k]
        ly = angmom[3 * k + 1]
        lz = angmom[3 * k + 2]
        i1 = inertia[3 * k]
        if equal_moments(i1, inertia[3 * k + 1], inertia[3 * k + 2]):
            qw, qx, qy, qz = isotropic_rotate(dt, qw, qx, qy, qz, lx, ly, lz, i1)
        else:
            A = quat_to_rot(qw, qx, qy, qz)
            bx, by, bz = rot_apply_t(A, lx, ly, lz)
            qw, qx, qy, qz, bx, by, bz = no_squish_rotate(dt, qw, qx, qy, qz, bx, by, bz, i1,
                                                          inertia[3 * k + 1],
                                                          inertia[3 * k + 2])
        quat[4 * k] = qw
        quat[4 * k + 1] = qx
        quat[4 * k + 2] = qy
        quat[4 * k + 3] = qz


@jit(parallel=True)
def integrate_first_half(dt, pos, vel, quat, angmom, force, torque, mass, inertia, active,
                         gravity):
    """First half of a velocity Verlet / NO_SQUISH step: half kick, drift, free rotations.

    Parameters
    ----------
    dt : float
        Time step, s.
    pos : (N, 3) float64, written
        Mass-centre positions, world frame, m; advanced by dt v_{n+1/2}.
    vel : (N, 3) float64, written
        Mass-centre velocities, world frame, m/s; advanced to v_{n+1/2}.
    quat : (N, 4) float64, written
        Unit quaternions (w, x, y, z), principal frame -> world; advanced and renormalised.
    angmom : (N, 3) float64, written
        Angular momentum about the mass centre, world frame, kg m^2/s; advanced to L_{n+1/2}
        (the free rotations leave the world L unchanged).
    force : (N, 3) float64
        Total force of the current step, world frame, N (gravity not included).
    torque : (N, 3) float64
        Total torque about the mass centre of the current step, world frame, N m.
    mass : (N,) float64
        Masses, kg, > 0.
    inertia : (N, 3) float64
        Principal moments about e_1, e_2, e_3 of the principal frame, kg m^2, > 0, any order.
    active : (N,) bool
        Inactive particles are left untouched.
    gravity : 3-tuple of float or (3,) float64
        Gravitational acceleration, world frame, m/s^2 (adds mass * g to the force).

    All (N, k) arrays C-contiguous. Runs over fixed chunks of ``CHUNK`` particles
    (``_first_half_range``).
    """
    gx = float(gravity[0])
    gy = float(gravity[1])
    gz = float(gravity[2])
    n = pos.shape[0]
    p = pos.reshape(-1)
    v = vel.reshape(-1)
    q = quat.reshape(-1)
    L = angmom.reshape(-1)
    f = force.reshape(-1)
    t = torque.reshape(-1)
    inert = inertia.reshape(-1)
    for c in numba.prange(_chunks(n)):
        a, b = _bounds(c, n)
        _first_half_range(dt, p[3 * a:3 * b], v[3 * a:3 * b], q[4 * a:4 * b], L[3 * a:3 * b],
                          f[3 * a:3 * b], t[3 * a:3 * b], mass[a:b], inert[3 * a:3 * b],
                          active[a:b], gx, gy, gz)


@jit
def _second_half_range(dt, vel, angmom, force, torque, mass, active, gx, gy, gz):
    """``integrate_second_half`` of a chunk, on flat views, stores selected
    (``_first_half_range``)."""
    h = 0.5 * dt
    for k in range(mass.shape[0]):
        act = active[k]
        inv_m = 1.0 / mass[k]
        vx0, vy0, vz0 = vel[3 * k], vel[3 * k + 1], vel[3 * k + 2]
        vx = vx0 + h * (force[3 * k] * inv_m + gx)
        vy = vy0 + h * (force[3 * k + 1] * inv_m + gy)
        vz = vz0 + h * (force[3 * k + 2] * inv_m + gz)
        vel[3 * k] = vx if act else vx0
        vel[3 * k + 1] = vy if act else vy0
        vel[3 * k + 2] = vz if act else vz0
    for k in range(mass.shape[0]):
        act = active[k]
        lx0, ly0, lz0 = angmom[3 * k], angmom[3 * k + 1], angmom[3 * k + 2]
        lx = lx0 + h * torque[3 * k]
        ly = ly0 + h * torque[3 * k + 1]
        lz = lz0 + h * torque[3 * k + 2]
        angmom[3 * k] = lx if act else lx0
        angmom[3 * k + 1] = ly if act else ly0
        angmom[3 * k + 2] = lz if act else lz0


@jit(parallel=True)
def integrate_second_half(dt, vel, angmom, force, torque, mass, active, gravity):
    """Second half kick of a velocity Verlet / NO_SQUISH step, with the new forces.

    Parameters
    ----------
    dt : float
        Time step, s.
    vel : (N, 3) float64, written
        Velocities, world frame, m/s; v_{n+1/2} in, v_{n+1} out.
    angmom : (N, 3) float64, written
        Angular momentum about the mass centre, world frame, kg m^2/s; L_{n+1/2} in, L_{n+1} out.
    force : (N, 3) float64
        Total force at the new positions, world frame, N (gravity not included).
    torque : (N, 3) float64
        Total torque about the mass centre at the new positions, world frame, N m.
    mass : (N,) float64
        Masses, kg, > 0.
    active : (N,) bool
        Inactive particles are left untouched.
    gravity : 3-tuple of float or (3,) float64
        Gravitational acceleration, world frame, m/s^2.
    """
    gx = float(gravity[0])
    gy = float(gravity[1])
    gz = float(gravity[2])
    n = vel.shape[0]
    v = vel.reshape(-1)
    L = angmom.reshape(-1)
    f = force.reshape(-1)
    t = torque.reshape(-1)
    for c in numba.prange(_chunks(n)):
        a, b = _bounds(c, n)
        _second_half_range(dt, v[3 * a:3 * b], L[3 * a:3 * b], f[3 * a:3 * b], t[3 * a:3 * b],
                           mass[a:b], active[a:b], gx, gy, gz)


@jit
def _angular_velocity_range(quat, angmom, inertia, omega, inv_inertia):
    """``angular_velocity`` of a chunk, on flat views (``_first_half_range``)."""
    for k in range(omega.shape[0] // 3):
        w, W = body_angular_velocity(quat[4 * k], quat[4 * k + 1], quat[4 * k + 2],
                                     quat[4 * k + 3], angmom[3 * k], angmom[3 * k + 1],
                                     angmom[3 * k + 2], inertia[3 * k], inertia[3 * k + 1],
                                     inertia[3 * k + 2])
        omega[3 * k] = w[0]
        omega[3 * k + 1] = w[1]
        omega[3 * k + 2] = w[2]
        for m in range(6):
            inv_inertia[6 * k + m] = W[m]


@jit(parallel=True)
def angular_velocity(quat, angmom, inertia, omega, inv_inertia):
    """World angular velocity omega = A_P (L_b / I), L_b = A_P^T L, of every particle, and its
    world inverse inertia tensor W = A_P diag(1 / I) A_P^T (``body_angular_velocity``), which
    the law's contact-point mass takes (one product per contact and body instead of a rotation
    of the quaternion's matrix).

    Parameters
    ----------
    quat : (N, 4) float64
        Unit quaternions (w, x, y, z), principal frame -> world.
    angmom : (N, 3) float64
        Angular momentum about the mass centre, world frame, kg m^2/s.
    inertia : (N, 3) float64
        Principal moments about e_1, e_2, e_3, kg m^2, > 0, any order.
    omega : (N, 3) float64, written
        Angular velocity, world frame, rad/s (every row, active or not).
    inv_inertia : (N, 6) float64, written
        W (xx, yy, zz, xy, xz, yz), 1/(kg m^2), world frame (every row).
    """
    n = quat.shape[0]
    q = quat.reshape(-1)
    L = angmom.reshape(-1)
    inert = inertia.reshape(-1)
    w = omega.reshape(-1)
    W = inv_inertia.reshape(-1)
    for c in numba.prange(_chunks(n)):
        a, b = _bounds(c, n)
        _angular_velocity_range(q[4 * a:4 * b], L[3 * a:3 * b], inert[3 * a:3 * b],
                                w[3 * a:3 * b], W[6 * a:6 * b])


@jit
def kinetic_energy(vel, quat, angmom, mass, inertia, active):
    """Total translational and rotational kinetic energy of the active particles.

    Summed serially in index order, so the result does not depend on the thread count.

    Parameters
    ----------
    vel : (N, 3) float64
        Velocities, world frame, m/s.
    quat : (N, 4) float64
        Unit quaternions (w, x, y, z), principal frame -> world.
    angmom : (N, 3) float64
        Angular momentum about the mass centre, world frame, kg m^2/s.
    mass : (N,) float64
        Masses, kg.
    inertia : (N, 3) float64
        Principal moments, kg m^2, > 0.
    active : (N,) bool
        Only active particles are counted.

    Returns
    -------
    (translational, rotational) : tuple of float
        sum m |v|^2 / 2 and sum_k L_b,k^2 / (2 I_k), J.
    """
    e_trans = 0.0
    e_rot = 0.0
    for k in range(vel.shape[0]):
        if not active[k]:
            continue
        e_trans += 0.5 * mass[k] * (vel[k, 0] * vel[k, 0] + vel[k, 1] * vel[k, 1]
                                    + vel[k, 2] * vel[k, 2])
        e_rot += rotational_energy(quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3],
                                   angmom[k, 0], angmom[k, 1], angmom[k, 2],
                                   inertia[k, 0], inertia[k, 1], inertia[k, 2])
    return e_trans, e_rot
