"""Nonlinear Hertz-Mindlin contact law with damping, Coulomb cap and rolling friction.

Source: the paper's Table 1, read as in PHYSICS.md §7 (dimensionally consistent damping). One
scalar function ``hertz_mindlin`` evaluates one contact (tuples and scalars, no allocation, so it
can later be compiled as a CUDA device function); the array kernels loop over contact rows:

* ``law_hertz_mindlin``: particle-particle rows of the contact table, each row's force and
  torques written out,
* ``law_hertz_mindlin_wall``: particle-wall rows (the wall is body i, of infinite mass and radius),
* ``reduce_forces`` / ``reduce_wall_forces``: per-contact results summed onto particles serially
  in row order, so the sums are deterministic.

The stepper runs the same law as a block law (``kernels.pair_rows``), and the tests' step
reference checks it against the array kernels above: ``block_gather`` / ``block_gather_wall``
put a touching row's inputs into a slot of a block of ``LAW_BLOCK`` contacts (columns ``B_*``),
``hertz_mindlin_block`` evaluates a block with every branch of ``hertz_mindlin`` written as a
selection (LLVM vectorises it, about 3 x faster per contact than the scalar function on this
machine), and ``block_result`` / ``block_result_wall`` store a slot's springs and return its
force and torques. Sphere pairs have their own pair (``block_gather_sphere`` /
``block_result_sphere``), which uses the lever arms along the normal instead of a contact point.

Conventions. n is the unit normal from body i to body j. v_rel is the velocity of j relative to i
at the contact point, so v_n = v_rel . n > 0 means separating and delta_dot = -v_n. The force
returned is the force ON BODY j; body i gets its negative. The tangential spring (history columns
H_SHEAR_X..Z, world frame, m) is the accumulated tangential displacement of j relative to i.
Material parameters come from a pair table whose columns are named in ``law_params``.

Rolling friction is Table 1's constant directional torque (in ``hertz_mindlin``) unless the pair
sets ``P_ROLL_SPRING``: then ``rolling_spring`` replaces it by an elastic-plastic spring whose
torque (history columns H_ROLL_X..Z) is capped at the same value, so that a body at rest under
a rolling moment stays at rest instead of the torque flipping sign every step.
"""

import math

import numba
import numpy as np

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite
from polysq_cli.kernels.constants import (H_ROLL_X, H_ROLL_Y, H_ROLL_Z, H_SHEAR_X, H_SHEAR_Y,
                                          H_SHEAR_Z)
from polysq_cli.kernels.law_params import (P_ALLOW_TENSION, P_C_N, P_C_T, P_CONTACT_MASS,
                                           P_ESTAR, P_MU_R, P_MU_S, P_NU, P_ROLL_SPRING)
from polysq_cli.kernels.quat import equal_moments, quat_to_rot, rot_apply_t

# A spring whose projection onto the new tangent plane keeps less than 1e-10 of its length was
# (numerically) parallel to the new normal: it has no tangential direction left and is dropped.
_PROJ_MIN2 = 1e-20


@jit
def hertz_mindlin(delta, n, v_rel, w_rel, m_eff, m_damp, r_eff, r_i, r_j, e_star, mu_s, mu_r,
                  c_n, c_t, nu, spring, dt, allow_tension):
    """One contact of the Hertz-Mindlin law (paper Table 1, PHYSICS.md §7).

    Parameters
    ----------
    delta : float, normal overlap (m); delta <= 0 (or NaN) returns zeros and a zero spring.
    n : 3-tuple, unit normal from body i to body j (world).
    v_rel : 3-tuple, velocity of j relative to i at the contact point (m/s, world).
    w_rel : 3-tuple, omega_i - omega_j (rad/s, world), for the rolling torque.
    m_eff, r_eff : m* (kg) and R* (m).
    m_damp : the mass in the normal damping (kg): m* as in Table 1, or the effective mass of the
        contact point along n when the pair asks for it (``P_CONTACT_MASS``, see the kernels).
    r_i, r_j : rolling radii of i and j (m; the volume-equivalent radii).
    e_star, mu_s, mu_r, c_n, c_t, nu : E* (Pa), sliding and rolling friction, normal and
        tangential damping coefficients, Poisson ratio (< 1) of the pair.
    spring : 3-tuple, tangential spring of the previous step (m, world).
    dt : float, time step (s).
    allow_tension : bool, False clips the total normal force at zero (no cohesion).

    Returns
    -------
    (force, torque_i, torque_j, spring, sliding): force on j (N, 3-tuple; on i it is the
    negative); rolling torques on i and j (N m, 3-tuples; the torques of the force about the
    mass centres are added by the caller); the new spring (m, 3-tuple); sliding (bool, True when
    the Coulomb limit is active).

    Notes
    -----
    Normal: F_n^e = 4/3 E* sqrt(R*) delta^(3/2) along +n. Damping, read dimensionally
    consistently: F_n^d = -C_n sqrt(8 m* E* sqrt(R* delta)) v_n n. Since
    dF_n^e/d delta = 2 E* sqrt(R* delta) = k_n, this is C_n * 2 sqrt(m* k_n) * delta_dot: C_n is
    the fraction of critical damping of the current normal stiffness (LIGGGHTS' -sqrt(5/6) beta).
    The literal Table-1 grouping sqrt(8 m* E* sqrt(R*) delta) is not a damping coefficient in
    kg/s. The total F_n = F_n^e + F_n^d is clipped at zero unless ``allow_tension``; the clipped
    law has a larger e than exp(-pi gamma / sqrt(5 - gamma^2)) (law_params).

    Tangential spring (LIGGGHTS convention): the old spring is first rotated onto the current
    tangent plane by removing its normal component and rescaling it to its old length, then
    incremented by v_t dt, v_t = v_rel - v_n n. With delta_t,max = mu_s (2 - nu) / (2 (1 - nu))
    delta and s = min(|delta_t|, delta_t,max) / delta_t,max:
    F_t^e = -mu_s |F_n^e| (1 - (1 - s)^(3/2)) delta_t / |delta_t| and
    F_t^d = -C_t (6 mu_s m* |F_n^e| sqrt(1 - s) / delta_t,max)^(1/2) v_t. Table 1 prints the
    damping bracket without the division by delta_t,max, which gives kg^2 m/s^2 under the root;
    with it the bracket is kg * N/m = kg^2/s^2 and the coefficient kg/s. It equals 4 m* k_t with
    k_t = dF_t^e/d|delta_t| = 3/2 mu_s |F_n^e| sqrt(1 - s) / delta_t,max, so C_t too is a fraction
    of critical damping. At s = 0, k_t = 4 E* sqrt(R* delta) (1 - nu) / (2 - nu), Mindlin's
    8 G* sqrt(R* delta) for identical materials. When |delta_t| >= delta_t,max (Table 1's
    "<" read as ">=") the contact slides: F_t = -mu_s |F_n^e| t_bar, t_bar = delta_t / |delta_t|,
    and the spring is truncated to length delta_t,max. While sticking, the total F_t^e + F_t^d
    is scaled down to mu_s |F_n^e| if it exceeds it (the damping alone can, for a fast slip on a
    fresh spring) and the contact counts as sliding; the spring is kept. mu_s = 0 (or
    delta_t,max not > 0) gives no tangential force, a zero spring and sliding False.

    Rolling: M_r,i = -mu_r r_i |F_n| w_rel / |w_rel|, M_r,j = +mu_r r_j |F_n| w_rel / |w_rel|,
    |F_n| the (clipped) total normal force; zero when w_rel = 0 or mu_r = 0.
    """
    zero3 = (0.0, 0.0, 0.0)
    if not (delta > 0.0):
        return zero3, zero3, zero3, zero3, False
    nx, ny, nz = n
    vx, vy, vz = v_rel

    # Normal force on j along +n.
    v_n = vx * nx + vy * ny + vz * nz
    root_rd = math.sqrt(r_eff * delta)
    fn_e = (4.0 / 3.0) * e_star * root_rd * delta
    fn = fn_e - c_n * math.sqrt(8.0 * m_damp * e_star * root_rd) * v_n
    if fn < 0.0 and not allow_tension:
        fn = 0.0

    # Tangential spring: rotate onto the current tangent plane, keep the length, then increment.
    vtx = vx - v_n * nx
    vty = vy - v_n * ny
    vtz = vz - v_n * nz
    sx, sy, sz = spring
    old2 = sx * sx + sy * sy + sz * sz
    s_n = sx * nx + sy * ny + sz * nz
    px = sx - s_n * nx
    py = sy - s_n * ny
    pz = sz - s_n * nz
    proj2 = px * px + py * py + pz * pz
    if old2 > 0.0 and proj2 > _PROJ_MIN2 * old2:
        scale = math.sqrt(old2 / proj2)
        sx = px * scale + vtx * dt
        sy = py * scale + vty * dt
        sz = pz * scale + vtz * dt
    else:
        sx = vtx * dt
        sy = vty * dt
        sz = vtz * dt

    ftx = 0.0
    fty = 0.0
    ftz = 0.0
    sliding = False
    den = 2.0 * (1.0 - nu)
    tan_max = 0.0
    if mu_s > 0.0 and den > 0.0:
        tan_max = mu_s * (2.0 - nu) / den * delta
    if tan_max > 0.0 and finite(tan_max):
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        if length >= tan_max:
            sliding = True
            inv = 1.0 / length
            tx = sx * inv
            ty = sy * inv
            tz = sz * inv
            f_max = mu_s * fn_e
            ftx = -f_max * tx
            fty = -f_max * ty
            ftz = -f_max * tz
            sx = tan_max * tx
            sy = tan_max * ty
            sz = tan_max * tz
        else:
            rest = 1.0 - length / tan_max
            root_rest = math.sqrt(rest)
            if length > 0.0:
                fe = mu_s * fn_e * (1.0 - rest * root_rest) / length
                ftx = -fe * sx
                fty = -fe * sy
                ftz = -fe * sz
            if c_t > 0.0:
                gt = c_t * math.sqrt(6.0 * mu_s * m_eff * fn_e * root_rest / tan_max)
                ftx -= gt * vtx
                fty -= gt * vty
                ftz -= gt * vtz
                # Coulomb bounds the whole tangential force, damping included (a stiff
                # spring and a fast slip would otherwise give many times mu_s F_n^e).
                f_max = mu_s * fn_e
                ft2 = ftx * ftx + fty * fty + ftz * ftz
                if ft2 > f_max * f_max:
                    scale = f_max / math.sqrt(ft2)
                    ftx *= scale
                    fty *= scale
                    ftz *= scale
                    sliding = True
    else:
        sx = 0.0
        sy = 0.0
        sz = 0.0

    force = (fn * nx + ftx, fn * ny + fty, fn * nz + ftz)

    mix = 0.0
    miy = 0.0
    miz = 0.0
    mjx = 0.0
    mjy = 0.0
    mjz = 0.0
    if mu_r > 0.0:
        wx, wy, wz = w_rel
        w_len = math.sqrt(wx * wx + wy * wy + wz * wz)
        if w_len > 0.0:
            c = mu_r * abs(fn) / w_len
            mix = -c * r_i * wx
            miy = -c * r_i * wy
            miz = -c * r_i * wz
            mjx = c * r_j * wx
            mjy = c * r_j * wy
            mjz = c * r_j * wz
    return force, (mix, miy, miz), (mjx, mjy, mjz), (sx, sy, sz), sliding


# A block of contacts for ``hertz_mindlin_block``: LAW_BLOCK contacts, one column of LAW_BLOCK
# doubles per quantity (structure of arrays in one flat array, so that the column offsets are
# compile-time constants and LLVM can vectorise the law across the contacts of a block).
LAW_BLOCK = 64
B_DELTA = 0
B_NX = 1  # unit normal, 3 columns
B_VX = 4  # velocity of j relative to i at the contact point, 3 columns
B_SX = 7  # tangential spring: the previous one in, the new one out, 3 columns
B_M_EFF = 10
B_M_DAMP = 11
B_R_EFF = 12
B_E_STAR = 13
B_MU_S = 14
B_C_N = 15
B_C_T = 16
B_NU = 17
B_TENSION = 18  # 1.0: allow tension
B_FX = 19  # out: force on j, 3 columns
B_FN = 22  # out: the (clipped) total normal force
B_SLIDING = 23  # out: 1.0 when the Coulomb limit is active
# Read by ``block_result`` only:
B_ROW = 24  # the contact row k (exact as a double)
B_PX = 25  # contact point, 3 columns
B_LEVER_I = B_PX  # sphere pairs (block_gather_sphere): the point's distances from the centres
B_LEVER_J = B_PX + 1
B_MU_R = 28
B_ROLL_SPRING = 29  # 1.0: the pair's rolling spring (P_ROLL_SPRING)
B_COLUMNS = 30


@jit
def hertz_mindlin_block(blk, cnt, dt):
    """``hertz_mindlin`` for the first ``cnt`` contacts of a block (columns B_*, rolling torque
    excluded: it needs only B_FN), every branch written as a selection so that the loop is
    vectorised. Same formulas, same cases; the results agree with ``hertz_mindlin`` to
    round-off (the vector code may contract and order products differently).

    blk : (B_COLUMNS * LAW_BLOCK,) float64, column c of contact t at c * LAW_BLOCK + t; inputs
    read, B_SX..B_SX+2 replaced by the new spring, B_FX.., B_FN, B_SLIDING written. Every
    contact of the block must have a positive overlap. dt : time step (s).
    """
    for t in range(cnt):
        delta = blk[B_DELTA * LAW_BLOCK + t]
        nx = blk[B_NX * LAW_BLOCK + t]
        ny = blk[(B_NX + 1) * LAW_BLOCK + t]
        nz = blk[(B_NX + 2) * LAW_BLOCK + t]
        vx = blk[B_VX * LAW_BLOCK + t]
        vy = blk[(B_VX + 1) * LAW_BLOCK + t]
        vz = blk[(B_VX + 2) * LAW_BLOCK + t]
        sx = blk[B_SX * LAW_BLOCK + t]
        sy = blk[(B_SX + 1) * LAW_BLOCK + t]
        sz = blk[(B_SX + 2) * LAW_BLOCK + t]
        m_eff = blk[B_M_EFF * LAW_BLOCK + t]
        m_damp = blk[B_M_DAMP * LAW_BLOCK + t]
        r_eff = blk[B_R_EFF * LAW_BLOCK + t]
        e_star = blk[B_E_STAR * LAW_BLOCK + t]
        mu_s = blk[B_MU_S * LAW_BLOCK + t]
        c_n = blk[B_C_N * LAW_BLOCK + t]
        c_t = blk[B_C_T * LAW_BLOCK + t]
        nu = blk[B_NU * LAW_BLOCK + t]
        tension = blk[B_TENSION * LAW_BLOCK + t] > 0.5

        v_n = vx * nx + vy * ny + vz * nz
        root_rd = math.sqrt(r_eff * delta)
        fn_e = (4.0 / 3.0) * e_star * root_rd * delta
        fn = fn_e - c_n * math.sqrt(8.0 * m_damp * e_star * root_rd) * v_n
        fn = 0.0 if (fn < 0.0) & (not tension) else fn  # a NaN stays NaN (the guard)

        vtx = vx - v_n * nx
        vty = vy - v_n * ny
        vtz = vz - v_n * nz
        old2 = sx * sx + sy * sy + sz * sz
        s_n = sx * nx + sy * ny + sz * nz
        px = sx - s_n * nx
        py = sy - s_n * ny
        pz = sz - s_n * nz
        proj2 = px * px + py * py + pz * pz
        keep = (old2 > 0.0) & (proj2 > _PROJ_MIN2 * old2)
        scale = math.sqrt(old2 / proj2) if keep else 0.0
        sx = px * scale + vtx * dt
        sy = py * scale + vty * dt
        sz = pz * scale + vtz * dt

        den = 2.0 * (1.0 - nu)
        tan_max = mu_s * (2.0 - nu) / den * delta
        tangential = (mu_s > 0.0) & (den > 0.0) & (tan_max > 0.0) & (tan_max < math.inf)
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        slides = length >= tan_max
        inv_len = 1.0 / length if length > 0.0 else 0.0
        f_max = mu_s * fn_e
        # Sticking: the Mindlin spring and the damping, capped at mu_s F_n^e when damped.
        rest = 1.0 - length / tan_max
        rest = rest if rest > 0.0 else 0.0
        root_rest = math.sqrt(rest)
        fe = f_max * (1.0 - rest * root_rest) * inv_len
        gt = c_t * math.sqrt(6.0 * mu_s * m_eff * fn_e * root_rest / tan_max)
        gt = gt if c_t > 0.0 else 0.0
        ftx = -fe * sx - gt * vtx
        fty = -fe * sy - gt * vty
        ftz = -fe * sz - gt * vtz
        ft2 = ftx * ftx + fty * fty + ftz * ftz
        capped = (c_t > 0.0) & (ft2 > f_max * f_max)
        cap = f_max / math.sqrt(ft2) if capped else 1.0
        # Sliding: mu_s F_n^e against the spring, which is truncated to delta_t,max.
        slide_f = -f_max * inv_len
        trunc = tan_max * inv_len if slides else 1.0
        # No tangential force (mu_s = 0): zeros, selected (the values above may be inf or NaN).
        ftx = (slide_f * sx if slides else ftx * cap) if tangential else 0.0
        fty = (slide_f * sy if slides else fty * cap) if tangential else 0.0
        ftz = (slide_f * sz if slides else ftz * cap) if tangential else 0.0
        blk[B_SX * LAW_BLOCK + t] = sx * trunc if tangential else 0.0
        blk[(B_SX + 1) * LAW_BLOCK + t] = sy * trunc if tangential else 0.0
        blk[(B_SX + 2) * LAW_BLOCK + t] = sz * trunc if tangential else 0.0
        blk[B_FX * LAW_BLOCK + t] = fn * nx + ftx
        blk[(B_FX + 1) * LAW_BLOCK + t] = fn * ny + fty
        blk[(B_FX + 2) * LAW_BLOCK + t] = fn * nz + ftz
        blk[B_FN * LAW_BLOCK + t] = fn
        blk[B_SLIDING * LAW_BLOCK + t] = 1.0 if tangential & (slides | capped) else 0.0


@jit(inline="always")
def _block_slot(blk, t, k, delta, nx, ny, nz, vx, vy, vz, m_eff, m_damp, r_eff, params, px, py,
                pz, hist, with_params=True):
    """Slot t of a block: contact row k's law inputs (``params`` as ``_params`` returns them;
    not stored without ``with_params``, where ``block_fill_params`` wrote them for every
    slot)."""
    e_star, mu_s, mu_r, c_n, c_t, nu, tension, cmass, roll = params
    # A view from slot t, so that every store has a constant offset: blk[c * LAW_BLOCK + t]
    # with a t that LLVM cannot prove non-negative (a caller's running count) paid numba's
    # wraparound test at each of the 25 stores (the sphere pass ran 1.15 x slower).
    slot = blk[t:]
    slot[B_DELTA * LAW_BLOCK] = delta
    slot[B_NX * LAW_BLOCK] = nx
    slot[(B_NX + 1) * LAW_BLOCK] = ny
    slot[(B_NX + 2) * LAW_BLOCK] = nz
    slot[B_VX * LAW_BLOCK] = vx
    slot[(B_VX + 1) * LAW_BLOCK] = vy
    slot[(B_VX + 2) * LAW_BLOCK] = vz
    slot[B_SX * LAW_BLOCK] = hist[k, H_SHEAR_X]
    slot[(B_SX + 1) * LAW_BLOCK] = hist[k, H_SHEAR_Y]
    slot[(B_SX + 2) * LAW_BLOCK] = hist[k, H_SHEAR_Z]
    slot[B_M_EFF * LAW_BLOCK] = m_eff
    slot[B_M_DAMP * LAW_BLOCK] = m_damp
    slot[B_R_EFF * LAW_BLOCK] = r_eff
    slot[B_ROW * LAW_BLOCK] = k
    slot[B_PX * LAW_BLOCK] = px
    slot[(B_PX + 1) * LAW_BLOCK] = py
    slot[(B_PX + 2) * LAW_BLOCK] = pz
    if with_params:
        slot[B_E_STAR * LAW_BLOCK] = e_star
        slot[B_MU_S * LAW_BLOCK] = mu_s
        slot[B_C_N * LAW_BLOCK] = c_n
        slot[B_C_T * LAW_BLOCK] = c_t
        slot[B_NU * LAW_BLOCK] = nu
        slot[B_TENSION * LAW_BLOCK] = 1.0 if tension else 0.0
        slot[B_MU_R * LAW_BLOCK] = mu_r
        slot[B_ROLL_SPRING * LAW_BLOCK] = 1.0 if roll else 0.0


@jit
def block_fill_params(blk, params):
    """The parameter columns of every slot of a block set to ``params`` (``_params``), for
    blocks whose rows all share one material pair: their gathers then skip those stores and
    the parameters' loads (``_block_slot`` without ``with_params``). Nothing else writes
    these columns, so once per block buffer suffices."""
    e_star, mu_s, mu_r, c_n, c_t, nu, tension, cmass, roll = params
    for t in range(LAW_BLOCK):
        blk[B_E_STAR * LAW_BLOCK + t] = e_star
        blk[B_MU_S * LAW_BLOCK + t] = mu_s
        blk[B_C_N * LAW_BLOCK + t] = c_n
        blk[B_C_T * LAW_BLOCK + t] = c_t
        blk[B_NU * LAW_BLOCK + t] = nu
        blk[B_TENSION * LAW_BLOCK + t] = 1.0 if tension else 0.0
        blk[B_MU_R * LAW_BLOCK + t] = mu_r
        blk[B_ROLL_SPRING * LAW_BLOCK + t] = 1.0 if roll else 0.0


@jit(inline="always")
def block_gather(blk, t, k, i, j, delta, nx, ny, nz, px, py, pz, pos, vel, omega, mass,
                 inv_inertia, r_eq, params, with_params, hist):
    """Slot t of a block: the inputs of touching particle-particle row k (overlap delta > 0,
    normal n from i to j, contact point p), as ``law_hertz_mindlin`` takes them; the
    contact-point mass from the world inverse inertia tensors (``integrate.angular_velocity``),
    where the reference law rotates into the principal frames. ``params``: the pair's
    (``_params``), stored if ``with_params`` (``_block_slot``)."""
    vix, viy, viz = _point_velocity(vel, omega, pos, i, px, py, pz)
    vjx, vjy, vjz = _point_velocity(vel, omega, pos, j, px, py, pz)
    ri = r_eq[i]
    rj = r_eq[j]
    mi = mass[i]
    mj = mass[j]
    m_red = mi * mj / (mi + mj)
    m_damp = m_red
    if params[7]:  # P_CONTACT_MASS
        m_damp = 1.0 / (_world_point_mass(pos, inv_inertia, mass, i, px, py, pz, nx, ny, nz)
                        + _world_point_mass(pos, inv_inertia, mass, j, px, py, pz, nx, ny, nz))
    _block_slot(blk, t, k, delta, nx, ny, nz, vjx - vix, vjy - viy, vjz - viz, m_red, m_damp,
                ri * rj / (ri + rj), params, px, py, pz, hist, with_params)


@jit(inline="always")
def block_gather_sphere(blk, t, k, i, j, delta, nx, ny, nz, li, lj, vel, omega, mass, r_eq,
                        params, with_params, hist):
    """``block_gather`` for a pair of spheres, whose contact point lies on the centre line at
    li from i's centre and lj from j's (origin = mass centre): the relative velocity there is
    v_j - v_i - (li omega_i + lj omega_j) x n, and the contact point's effective mass along n is
    m* (r x n = 0), so ``P_CONTACT_MASS`` changes nothing. The slot keeps li and lj where
    ``block_gather`` keeps the point (``B_LEVER_I``, ``B_LEVER_J``) for ``block_result_sphere``.
    ``params``: the pair's (``_params``), stored if ``with_params`` (``_block_slot``)."""
    ax = li * omega[i, 0] + lj * omega[j, 0]
    ay = li * omega[i, 1] + lj * omega[j, 1]
    az = li * omega[i, 2] + lj * omega[j, 2]
    cx, cy, cz = _cross(ax, ay, az, nx, ny, nz)
    ri = r_eq[i]
    rj = r_eq[j]
    mi = mass[i]
    mj = mass[j]
    m_red = mi * mj / (mi + mj)
    _block_slot(blk, t, k, delta, nx, ny, nz, vel[j, 0] - vel[i, 0] - cx,
                vel[j, 1] - vel[i, 1] - cy, vel[j, 2] - vel[i, 2] - cz, m_red, m_red,
                ri * rj / (ri + rj), params, li, lj, 0.0, hist, with_params)


@jit(inline="always")
def block_gather_wall(blk, t, k, p, w, delta, nx, ny, nz, px, py, pz, pos, vel, omega, mass,
                      inv_inertia, r_eq, material_id, wall_vel, wall_material, pair_params,
                      hist):
    """Slot t of a block: the inputs of touching particle-wall row k (particle p, wall w; normal
    from the wall into the particle), as ``law_hertz_mindlin_wall`` takes them."""
    vjx, vjy, vjz = _point_velocity(vel, omega, pos, p, px, py, pz)
    params = _params(pair_params, wall_material[w], material_id[p])
    m_damp = mass[p]
    if params[7]:  # P_CONTACT_MASS
        m_damp = 1.0 / _world_point_mass(pos, inv_inertia, mass, p, px, py, pz, nx, ny, nz)
    _block_slot(blk, t, k, delta, nx, ny, nz, vjx - wall_vel[w, 0], vjy - wall_vel[w, 1],
                vjz - wall_vel[w, 2], mass[p], m_damp, r_eq[p], params, px, py, pz, hist)


@jit(inline="always")
def _block_rolling(blk, t, k, hist, f, w_rel, ri, rj, dt):
    """Rolling torques (on i, on j) of slot t, as ``hertz_mindlin`` (Table 1's constant torque)
    or ``rolling_spring`` (the pair's spring, stored in hist) give them; zero without rolling
    friction (the callers test B_MU_R first, so as not to load omega for nothing). A wall is
    body i with ri = 0."""
    mu_r = blk[B_MU_R * LAW_BLOCK + t]
    zero = (0.0, 0.0, 0.0)
    if not mu_r > 0.0:
        return zero, zero
    if blk[B_ROLL_SPRING * LAW_BLOCK + t] > 0.5:
        r_red = blk[B_R_EFF * LAW_BLOCK + t]
        n = (blk[B_NX * LAW_BLOCK + t], blk[(B_NX + 1) * LAW_BLOCK + t],
             blk[(B_NX + 2) * LAW_BLOCK + t])
        mr = _rolling_row(k, hist, f, n, w_rel, blk[B_DELTA * LAW_BLOCK + t], r_red,
                          blk[B_E_STAR * LAW_BLOCK + t], blk[B_NU * LAW_BLOCK + t], mu_r, dt)
        return ((mr[0] * ri / r_red, mr[1] * ri / r_red, mr[2] * ri / r_red),
                (-mr[0] * rj / r_red, -mr[1] * rj / r_red, -mr[2] * rj / r_red))
    w_len = math.sqrt(w_rel[0] * w_rel[0] + w_rel[1] * w_rel[1] + w_rel[2] * w_rel[2])
    if not w_len > 0.0:
        return zero, zero
    c = mu_r * abs(blk[B_FN * LAW_BLOCK + t]) / w_len
    return ((-c * ri * w_rel[0], -c * ri * w_rel[1], -c * ri * w_rel[2]),
            (c * rj * w_rel[0], c * rj * w_rel[1], c * rj * w_rel[2]))


@jit(inline="always")
def _block_common(blk, t, hist):
    """Slot t after ``hertz_mindlin_block``: (row k, force on j (3-tuple), contact point,
    sliding), the new tangential spring stored in hist."""
    k = np.uint64(blk[B_ROW * LAW_BLOCK + t])  # unsigned: no wraparound test (kernels._jit)
    hist[k, H_SHEAR_X] = blk[B_SX * LAW_BLOCK + t]
    hist[k, H_SHEAR_Y] = blk[(B_SX + 1) * LAW_BLOCK + t]
    hist[k, H_SHEAR_Z] = blk[(B_SX + 2) * LAW_BLOCK + t]
    f = (blk[B_FX * LAW_BLOCK + t], blk[(B_FX + 1) * LAW_BLOCK + t],
         blk[(B_FX + 2) * LAW_BLOCK + t])
    point = (blk[B_PX * LAW_BLOCK + t], blk[(B_PX + 1) * LAW_BLOCK + t],
             blk[(B_PX + 2) * LAW_BLOCK + t])
    return k, f, point, blk[B_SLIDING * LAW_BLOCK + t] > 0.5


@jit(inline="always")
def _pair_rolling(blk, t, k, i, j, hist, f, omega, r_eq, dt):
    """``_block_rolling`` of pair slot t (rows k, particles i and j), omega loaded only when
    the pair has rolling friction."""
    if blk[B_MU_R * LAW_BLOCK + t] > 0.0:
        w_rel = (omega[i, 0] - omega[j, 0], omega[i, 1] - omega[j, 1],
                 omega[i, 2] - omega[j, 2])
        return _block_rolling(blk, t, k, hist, f, w_rel, r_eq[i], r_eq[j], dt)
    zero = (0.0, 0.0, 0.0)
    return zero, zero


@jit(inline="always")
def block_result(blk, t, pair_i, pair_j, pos, omega, r_eq, hist, dt):
    """Slot t of a block of particle-particle rows after ``hertz_mindlin_block``: its springs
    stored in hist, and (k, i, j, force on j, torque on i, torque on j, sliding) returned, the
    torques about the mass centres with the rolling torque included, as ``law_hertz_mindlin``
    gives them."""
    k, f, (px, py, pz), sliding = _block_common(blk, t, hist)
    i = np.uint64(pair_i[k])
    j = np.uint64(pair_j[k])
    mri, mrj = _pair_rolling(blk, t, k, i, j, hist, f, omega, r_eq, dt)
    cx, cy, cz = _cross(px - pos[i, 0], py - pos[i, 1], pz - pos[i, 2], -f[0], -f[1], -f[2])
    ti = (cx + mri[0], cy + mri[1], cz + mri[2])
    cx, cy, cz = _cross(px - pos[j, 0], py - pos[j, 1], pz - pos[j, 2], f[0], f[1], f[2])
    tj = (cx + mrj[0], cy + mrj[1], cz + mrj[2])
    return k, i, j, f, ti, tj, sliding


@jit(inline="always")
def block_result_sphere(blk, t, pair_i, pair_j, omega, r_eq, hist, dt):
    """``block_result`` for a slot of ``block_gather_sphere``: the force's torques about the
    centres are -li n x f on i and -lj n x f on j (the lever arms are li n and -lj n)."""
    k, f, (li, lj, _), sliding = _block_common(blk, t, hist)
    i = np.uint64(pair_i[k])
    j = np.uint64(pair_j[k])
    mri, mrj = _pair_rolling(blk, t, k, i, j, hist, f, omega, r_eq, dt)
    cx, cy, cz = _cross(blk[B_NX * LAW_BLOCK + t], blk[(B_NX + 1) * LAW_BLOCK + t],
                        blk[(B_NX + 2) * LAW_BLOCK + t], f[0], f[1], f[2])
    ti = (mri[0] - li * cx, mri[1] - li * cy, mri[2] - li * cz)
    tj = (mrj[0] - lj * cx, mrj[1] - lj * cy, mrj[2] - lj * cz)
    return k, i, j, f, ti, tj, sliding


@jit(inline="always")
def block_result_wall(blk, t, wall_p, pos, omega, r_eq, hist, dt):
    """Slot t of a block of particle-wall rows after ``hertz_mindlin_block``: its springs
    stored in hist, and (k, particle, force on it, torque on it, sliding) returned, as
    ``law_hertz_mindlin_wall`` gives them."""
    k, f, (px, py, pz), sliding = _block_common(blk, t, hist)
    p = np.uint64(wall_p[k])
    mrj = (0.0, 0.0, 0.0)
    if blk[B_MU_R * LAW_BLOCK + t] > 0.0:
        w_rel = (-omega[p, 0], -omega[p, 1], -omega[p, 2])
        mrj = _block_rolling(blk, t, k, hist, f, w_rel, 0.0, r_eq[p], dt)[1]
    cx, cy, cz = _cross(px - pos[p, 0], py - pos[p, 1], pz - pos[p, 2], f[0], f[1], f[2])
    return k, p, f, (cx + mrj[0], cy + mrj[1], cz + mrj[2]), sliding


@jit
def rolling_spring(spring, w_rel, fn_abs, delta, r_eff, e_star, nu, mu_r, dt):
    """Elastic-plastic rolling spring (Ai et al. 2011 model C without its dashpot; LIGGGHTS
    ``rolling_friction epsd2``), the alternative to Table 1's constant torque.

    Parameters
    ----------
    spring : 3-tuple, the spring torque of the previous step (N m, world), at radius R*.
    w_rel : 3-tuple, omega_i - omega_j (rad/s, world). fn_abs : |F_n| of this step (N).
    delta : overlap (m). r_eff : R* (m). e_star, nu : E* (Pa) and Poisson ratio of the pair.
    mu_r : rolling friction. dt : time step (s).

    Returns
    -------
    The new spring torque M (N m, 3-tuple): M <- M - k_r w_rel dt, then scaled back onto
    |M| <= mu_r R* |F_n| (full mobilisation), with k_r = k_t R*^2 and k_t = 4 E* sqrt(R* delta)
    (1 - nu) / (2 - nu) Mindlin's initial tangential stiffness (``hertz_mindlin``). The torque
    on body i is M r_i / R* and on j -M r_j / R*: fully mobilised, that is the constant torque
    mu_r r |F_n| against w_rel of Table 1. Like Table 1's torque it acts on the whole relative
    rotation, twist included. mu_r = 0 or no overlap gives a zero spring.
    """
    if not (mu_r > 0.0 and delta > 0.0):
        return 0.0, 0.0, 0.0
    k_r = 4.0 * e_star * math.sqrt(r_eff * delta) * (1.0 - nu) / (2.0 - nu) * r_eff * r_eff
    mx = spring[0] - k_r * w_rel[0] * dt
    my = spring[1] - k_r * w_rel[1] * dt
    mz = spring[2] - k_r * w_rel[2] * dt
    m_max = mu_r * r_eff * fn_abs
    m2 = mx * mx + my * my + mz * mz
    if m2 > m_max * m_max:  # then m2 > 0
        scale = m_max / math.sqrt(m2)
        mx *= scale
        my *= scale
        mz *= scale
    return mx, my, mz


@jit
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@jit
def _point_velocity(vel, omega, pos, p, px, py, pz):
    """Velocity of body p's material point at (px, py, pz): v + omega x (x - pos)."""
    cx, cy, cz = _cross(omega[p, 0], omega[p, 1], omega[p, 2], px - pos[p, 0], py - pos[p, 1],
                        pz - pos[p, 2])
    return vel[p, 0] + cx, vel[p, 1] + cy, vel[p, 2] + cz


@jit(inline="always")
def contact_point_mass(rx, ry, rz, nx, ny, nz, mass, i1, i2, i3, qw, qx, qy, qz):
    """1 / m_eff contribution of one body at a contact point along n: 1/m + (r x n) I^-1 (r x n).

    r = (rx, ry, rz): contact point minus mass centre (m, world); n unit (world); mass (kg);
    i1, i2, i3 principal moments (kg m^2); (qw, qx, qy, qz) principal frame -> world. Scalars
    only, so the hot loops inline it without passing arrays.
    """
    cx, cy, cz = _cross(rx, ry, rz, nx, ny, nz)
    c2 = cx * cx + cy * cy + cz * cz
    inv_m = 1.0 / mass
    # A normal through the mass centre (spheres, up to round-off) has no lever arm, and an
    # isotropic body has I^-1 = 1/I in every frame: neither needs the rotation.
    if c2 <= 1e-24 * (rx * rx + ry * ry + rz * rz):
        return inv_m
    if equal_moments(i1, i2, i3):
        return inv_m + c2 / i1
    bx, by, bz = rot_apply_t(quat_to_rot(qw, qx, qy, qz), cx, cy, cz)
    return inv_m + bx * bx / i1 + by * by / i2 + bz * bz / i3


@jit(inline="always")
def _body_point_mass(pos, quat, inertia, mass, k, px, py, pz, nx, ny, nz):
    return contact_point_mass(px - pos[k, 0], py - pos[k, 1], pz - pos[k, 2], nx, ny, nz,
                              mass[k], inertia[k, 0], inertia[k, 1], inertia[k, 2], quat[k, 0],
                              quat[k, 1], quat[k, 2], quat[k, 3])


@jit(inline="always")
def _world_point_mass(pos, inv_inertia, mass, k, px, py, pz, nx, ny, nz):
    """``contact_point_mass`` of body k from its world inverse inertia tensor W (xx, yy, zz,
    xy, xz, yz): 1/m + c . W c with c = (p - x_k) x n. No rotation and no branch: a lever arm
    through the mass centre (spheres) gives c = 0 up to round-off."""
    cx, cy, cz = _cross(px - pos[k, 0], py - pos[k, 1], pz - pos[k, 2], nx, ny, nz)
    wxx = inv_inertia[k, 0]
    wyy = inv_inertia[k, 1]
    wzz = inv_inertia[k, 2]
    wxy = inv_inertia[k, 3]
    wxz = inv_inertia[k, 4]
    wyz = inv_inertia[k, 5]
    return (1.0 / mass[k] + cx * (wxx * cx + wxy * cy + wxz * cz)
            + cy * (wxy * cx + wyy * cy + wyz * cz) + cz * (wxz * cx + wyz * cy + wzz * cz))


@jit
def _params(pair_params, a, b):
    """The named columns of pair_params[a, b] (law_params), tension as a bool."""
    a = np.uint64(a)  # material ids: unsigned, no wraparound test (kernels._jit)
    b = np.uint64(b)
    return (pair_params[a, b, P_ESTAR], pair_params[a, b, P_MU_S], pair_params[a, b, P_MU_R],
            pair_params[a, b, P_C_N], pair_params[a, b, P_C_T], pair_params[a, b, P_NU],
            pair_params[a, b, P_ALLOW_TENSION] > 0.5, pair_params[a, b, P_CONTACT_MASS] > 0.5,
            pair_params[a, b, P_ROLL_SPRING] > 0.5)


@jit
def _store_spring(k, hist, s):
    hist[k, H_SHEAR_X] = s[0]
    hist[k, H_SHEAR_Y] = s[1]
    hist[k, H_SHEAR_Z] = s[2]


@jit
def _rolling_row(k, hist, f, n, w_rel, delta, r_eff, e_star, nu, mu_r, dt):
    """The rolling spring of row k (``rolling_spring``) from the normal part of force f,
    stored in hist and returned."""
    fn_abs = abs(f[0] * n[0] + f[1] * n[1] + f[2] * n[2])
    m = rolling_spring((hist[k, H_ROLL_X], hist[k, H_ROLL_Y], hist[k, H_ROLL_Z]), w_rel, fn_abs,
                       delta, r_eff, e_star, nu, mu_r, dt)
    hist[k, H_ROLL_X] = m[0]
    hist[k, H_ROLL_Y] = m[1]
    hist[k, H_ROLL_Z] = m[2]
    return m


@jit(inline="always")
def clear_springs(k, hist):
    """Row k without contact: no tangential and no rolling spring."""
    hist[k, H_SHEAR_X] = 0.0
    hist[k, H_SHEAR_Y] = 0.0
    hist[k, H_SHEAR_Z] = 0.0
    hist[k, H_ROLL_X] = 0.0
    hist[k, H_ROLL_Y] = 0.0
    hist[k, H_ROLL_Z] = 0.0


@jit
def _clear_row(k, hist, out0, out1, out2):
    """A row without contact: no springs, no force, no torques."""
    clear_springs(k, hist)
    for d in range(3):
        out0[k, d] = 0.0
        out1[k, d] = 0.0
        out2[k, d] = 0.0


@jit(parallel=True)
def law_hertz_mindlin(rows, pair_i, pair_j, touch, overlap, normal, point, pos, vel, omega, quat,
                      mass, inertia, r_eq, material_id, pair_params, hist, dt, force, torque_i,
                      torque_j):
    """Hertz-Mindlin forces for particle-particle contact rows (``hertz_mindlin`` per row).

    Parameters
    ----------
    rows : (K,) int64, contact rows to evaluate.
    pair_i, pair_j : (C,) int64, particle indices of each contact row.
    touch : (C,) bool; overlap : (C,) float64 (m); normal : (C, 3) unit, from i to j;
        point : (C, 3) world contact point (m). The geometry kernels' outputs (geom_pairs).
    pos : (N, 3) mass centres (m); vel : (N, 3) (m/s); omega : (N, 3) world (rad/s);
        quat : (N, 4) principal -> world; mass : (N,) (kg); inertia : (N, 3) principal moments
        (kg m^2); r_eq : (N,) volume-equivalent radii (m); material_id : (N,) int64.
    pair_params : (M, M, N_PARAMS) float64, row [material_id[i], material_id[j]] (law_params).
    hist : (C, N_HIST) float64; columns H_SHEAR_X..Z (tangential spring, world, m) and, where
        the pair sets P_ROLL_SPRING, H_ROLL_X..Z (rolling spring, N m) are read and written;
        both are reset to zero where not touching. The other columns are not touched.
    dt : float, time step (s).
    force : (C, 3) float64, written: force on j (N); i gets the negative.
    torque_i, torque_j : (C, 3) float64, written: torques on i and j about their mass centres
        (N m): (point - pos) x (their force) plus the rolling torque.
    Rows of ``rows`` not touching (touch False or overlap <= 0) get zeros everywhere.

    Returns
    -------
    int, number of sliding contacts among ``rows``.

    R* = r_i r_j / (r_i + r_j) and m* = m_i m_j / (m_i + m_j) from r_eq and mass (paper: volume-
    equivalent radii for non-spherical bodies). Where the pair sets ``P_CONTACT_MASS`` the normal
    damping uses the effective mass of the contact point along n instead,
    1 / m_c = sum over both bodies of 1/m + (r x n) . I^-1 (r x n), r from the mass centre to the
    contact point: then the normal restitution of the contact point is the input e for any
    shape and lever arm (for spheres, r x n = 0 and m_c = m*).
    """
    n_sliding = 0
    for m in numba.prange(rows.shape[0]):
        k = rows[m]
        if not (touch[k] and overlap[k] > 0.0):
            _clear_row(k, hist, force, torque_i, torque_j)
            continue
        i = pair_i[k]
        j = pair_j[k]
        px = point[k, 0]
        py = point[k, 1]
        pz = point[k, 2]
        vix, viy, viz = _point_velocity(vel, omega, pos, i, px, py, pz)
        vjx, vjy, vjz = _point_velocity(vel, omega, pos, j, px, py, pz)
        ri = r_eq[i]
        rj = r_eq[j]
        mi = mass[i]
        mj = mass[j]
        e_star, mu_s, mu_r, c_n, c_t, nu, tension, cmass, roll = _params(
            pair_params, material_id[i], material_id[j])
        m_red = mi * mj / (mi + mj)
        nx = normal[k, 0]
        ny = normal[k, 1]
        nz = normal[k, 2]
        m_damp = m_red
        if cmass:
            m_damp = 1.0 / (_body_point_mass(pos, quat, inertia, mass, i, px, py, pz, nx, ny, nz)
                            + _body_point_mass(pos, quat, inertia, mass, j, px, py, pz, nx, ny, nz))
        w_rel = (omega[i, 0] - omega[j, 0], omega[i, 1] - omega[j, 1], omega[i, 2] - omega[j, 2])
        r_red = ri * rj / (ri + rj)
        f, mri, mrj, s, sliding = hertz_mindlin(
            overlap[k], (nx, ny, nz), (vjx - vix, vjy - viy, vjz - viz), w_rel,
            m_red, m_damp, r_red, ri, rj, e_star, mu_s, 0.0 if roll else mu_r, c_n, c_t, nu,
            (hist[k, H_SHEAR_X], hist[k, H_SHEAR_Y], hist[k, H_SHEAR_Z]), dt, tension)
        if roll:
            mr = _rolling_row(k, hist, f, (nx, ny, nz), w_rel, overlap[k], r_red, e_star,
                              nu, mu_r, dt)
            mri = (mr[0] * ri / r_red, mr[1] * ri / r_red, mr[2] * ri / r_red)
            mrj = (-mr[0] * rj / r_red, -mr[1] * rj / r_red, -mr[2] * rj / r_red)
        if sliding:
            n_sliding += 1
        _store_spring(k, hist, s)
        force[k, 0] = f[0]
        force[k, 1] = f[1]
        force[k, 2] = f[2]
        cx, cy, cz = _cross(px - pos[i, 0], py - pos[i, 1], pz - pos[i, 2], -f[0], -f[1], -f[2])
        torque_i[k, 0] = cx + mri[0]
        torque_i[k, 1] = cy + mri[1]
        torque_i[k, 2] = cz + mri[2]
        cx, cy, cz = _cross(px - pos[j, 0], py - pos[j, 1], pz - pos[j, 2], f[0], f[1], f[2])
        torque_j[k, 0] = cx + mrj[0]
        torque_j[k, 1] = cy + mrj[1]
        torque_j[k, 2] = cz + mrj[2]
    return n_sliding


@jit(parallel=True)
def law_hertz_mindlin_wall(rows, wall_p, wall_w, touch, overlap, normal, point, pos, vel, omega,
                           quat, mass, inertia, r_eq, material_id, wall_vel, wall_material,
                           pair_params, hist, dt, force, torque):
    """Hertz-Mindlin forces for particle-wall contact rows.

    The wall is body i of ``hertz_mindlin`` with infinite mass and radius: m* = mass of the
    particle, R* = its r_eq, and the wall translates rigidly (no wall rotation) with velocity
    ``wall_vel[w]``. Its own rolling torque is not computed.

    Parameters
    ----------
    rows : (K,) int64, wall-contact rows to evaluate.
    wall_p : (Cw,) int64 particle index; wall_w : (Cw,) int64 wall id of each row.
    touch : (Cw,) bool; overlap : (Cw,) float64 (m); normal : (Cw, 3) unit, from the wall into
        the particle; point : (Cw, 3) world contact point (m).
    pos, vel, omega, mass, r_eq, material_id : particle arrays as in ``law_hertz_mindlin``.
    wall_vel : (W, 3) wall velocities (m/s); wall_material : (W,) int64.
    pair_params : (M, M, N_PARAMS), row [wall_material[w], material_id[p]].
    hist : (Cw, N_HIST) float64, wall-contact history; H_SHEAR_X..Z and (P_ROLL_SPRING)
        H_ROLL_X..Z read and written as in ``law_hertz_mindlin``, other columns untouched.
    dt : float, time step (s).
    force : (Cw, 3) written: force on the particle (N); the wall gets the negative.
    torque : (Cw, 3) written: torque on the particle about its mass centre (N m),
        (point - pos) x force plus rolling.

    Returns
    -------
    int, number of sliding contacts among ``rows``.
    """
    n_sliding = 0
    for m in numba.prange(rows.shape[0]):
        k = rows[m]
        if not (touch[k] and overlap[k] > 0.0):
            _clear_row(k, hist, force, torque, torque)
            continue
        p = wall_p[k]
        w = wall_w[k]
        px = point[k, 0]
        py = point[k, 1]
        pz = point[k, 2]
        vjx, vjy, vjz = _point_velocity(vel, omega, pos, p, px, py, pz)
        e_star, mu_s, mu_r, c_n, c_t, nu, tension, cmass, roll = _params(
            pair_params, wall_material[w], material_id[p])
        nx = normal[k, 0]
        ny = normal[k, 1]
        nz = normal[k, 2]
        m_damp = mass[p]
        if cmass:
            m_damp = 1.0 / _body_point_mass(pos, quat, inertia, mass, p, px, py, pz, nx, ny, nz)
        # r_i = 0: the wall's rolling torque is discarded, and 0 avoids inf * 0.
        w_rel = (-omega[p, 0], -omega[p, 1], -omega[p, 2])
        f, mri, mrj, s, sliding = hertz_mindlin(
            overlap[k], (nx, ny, nz),
            (vjx - wall_vel[w, 0], vjy - wall_vel[w, 1], vjz - wall_vel[w, 2]),
            w_rel, mass[p], m_damp, r_eq[p], 0.0, r_eq[p], e_star,
            mu_s, 0.0 if roll else mu_r, c_n, c_t, nu,
            (hist[k, H_SHEAR_X], hist[k, H_SHEAR_Y], hist[k, H_SHEAR_Z]), dt, tension)
        if roll:
            mr = _rolling_row(k, hist, f, (nx, ny, nz), w_rel, overlap[k], r_eq[p],
                              e_star, nu, mu_r, dt)
            mrj = (-mr[0], -mr[1], -mr[2])
        if sliding:
            n_sliding += 1
        _store_spring(k, hist, s)
        force[k, 0] = f[0]
        force[k, 1] = f[1]
        force[k, 2] = f[2]
        cx, cy, cz = _cross(px - pos[p, 0], py - pos[p, 1], pz - pos[p, 2], f[0], f[1], f[2])
        torque[k, 0] = cx + mrj[0]
        torque[k, 1] = cy + mrj[1]
        torque[k, 2] = cz + mrj[2]
    return n_sliding


@jit
def reduce_forces(pair_i, pair_j, rows, force, torque_i, torque_j, force_total, torque_total):
    """Add per-contact results to particles, serially in the order of ``rows`` (deterministic).

    For each row k: force_total[i] -= force[k], force_total[j] += force[k],
    torque_total[i] += torque_i[k], torque_total[j] += torque_j[k] (i then j).

    Parameters
    ----------
    pair_i, pair_j : (C,) int64. rows : (K,) int64.
    force, torque_i, torque_j : (C, 3) float64, as written by ``law_hertz_mindlin``.
    force_total, torque_total : (N, 3) float64, accumulated into (not cleared).

    Returns
    -------
    int, number of rows added.
    """
    for m in range(rows.shape[0]):
        add_pair_row(rows[m], pair_i, pair_j, force, torque_i, torque_j, force_total,
                     torque_total)
    return rows.shape[0]


@jit
def add_pair_row(k, pair_i, pair_j, force, torque_i, torque_j, force_total, torque_total):
    """Row k of ``reduce_forces``: its force and torques added to particles i then j."""
    i = pair_i[k]
    j = pair_j[k]
    for d in range(3):
        force_total[i, d] -= force[k, d]
        force_total[j, d] += force[k, d]
        torque_total[i, d] += torque_i[k, d]
        torque_total[j, d] += torque_j[k, d]


@jit
def reduce_wall_forces(wall_p, wall_w, rows, force, torque, force_total, torque_total,
                       wall_force_total):
    """Add wall-contact results serially in the order of ``rows`` (deterministic).

    For each row k: force_total[p] += force[k], torque_total[p] += torque[k],
    wall_force_total[w] -= force[k] (the load on the wall).

    Parameters
    ----------
    wall_p, wall_w : (Cw,) int64. rows : (K,) int64.
    force, torque : (Cw, 3) float64, as written by ``law_hertz_mindlin_wall``.
    force_total, torque_total : (N, 3); wall_force_total : (W, 3); accumulated into.

    Returns
    -------
    int, number of rows added.
    """
    for m in range(rows.shape[0]):
        k = rows[m]
        p = wall_p[k]
        w = wall_w[k]
        for d in range(3):
            force_total[p, d] += force[k, d]
            torque_total[p, d] += torque[k, d]
            wall_force_total[w, d] -= force[k, d]
    return rows.shape[0]
