"""Velocity Verlet / NO_SQUISH integrator against analytic solutions and an independent RK4.

References: PHYSICS.md §8 (free asymmetric top table), Euler's equations plus the quaternion ODE
integrated here with a small-step RK4 in plain Python, closed-form motion under constant force,
constant torque and for the symmetric top.
"""

import copy
import math

import numba
import numpy as np
import pytest

from polysq_cli.kernels.integrate import (angular_velocity, cos_sin, integrate_first_half,
                                          integrate_second_half, isotropic_rotate,
                                          kinetic_energy, no_squish_rotate)
from polysq_cli.kernels.quat import equal_moments, quat_mul, quat_to_rot, rot_apply_t

ZERO_G = (0.0, 0.0, 0.0)


class Bodies:
    """A few particles with the full state, stepped by the kernels under fixed loads."""

    def __init__(self, inertia, quat, angmom, mass=None, pos=None, vel=None, force=None,
                 torque=None, active=None, gravity=ZERO_G):
        n = len(inertia)
        self.inertia = np.array(inertia, float).reshape(n, 3)
        self.quat = np.array(quat, float).reshape(n, 4)
        self.angmom = np.array(angmom, float).reshape(n, 3)
        self.mass = np.ones(n) if mass is None else np.array(mass, float)
        self.pos = np.zeros((n, 3)) if pos is None else np.array(pos, float).reshape(n, 3)
        self.vel = np.zeros((n, 3)) if vel is None else np.array(vel, float).reshape(n, 3)
        self.force = np.zeros((n, 3)) if force is None else np.array(force, float).reshape(n, 3)
        self.torque = np.zeros((n, 3)) if torque is None else np.array(torque, float).reshape(n, 3)
        self.active = np.ones(n, bool) if active is None else np.array(active, bool)
        self.gravity = gravity

    def step(self, dt):
        integrate_first_half(dt, self.pos, self.vel, self.quat, self.angmom, self.force,
                             self.torque, self.mass, self.inertia, self.active, self.gravity)
        integrate_second_half(dt, self.vel, self.angmom, self.force, self.torque, self.mass,
                              self.active, self.gravity)

    def energy(self):
        return kinetic_energy(self.vel, self.quat, self.angmom, self.mass, self.inertia,
                              self.active)


def rot(q):
    return np.array(quat_to_rot(*q)).reshape(3, 3)


def qmul(a, b):
    return np.array(quat_mul(*a, *b))


def axis_angle_quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def rotation_angle_between(qa, qb):
    """Angle of the rotation A(qa)^T A(qb), rad."""
    d = qmul(np.array([qa[0], -qa[1], -qa[2], -qa[3]]), qb)
    return 2.0 * math.atan2(np.linalg.norm(d[1:]), abs(d[0]))


def rk4_free_top(inertia, q0, lb0, t_end, n_steps):
    """Euler's equations dL_b/dt = L_b x (L_b / I) and dq/dt = q * (0, omega_b) / 2, RK4."""
    i1, i2, i3 = inertia

    def rhs(s):
        qw, qx, qy, qz, lx, ly, lz = s
        wx, wy, wz = lx / i1, ly / i2, lz / i3
        return (0.5 * (-qx * wx - qy * wy - qz * wz),
                0.5 * (qw * wx + qy * wz - qz * wy),
                0.5 * (qw * wy - qx * wz + qz * wx),
                0.5 * (qw * wz + qx * wy - qy * wx),
                ly * wz - lz * wy, lz * wx - lx * wz, lx * wy - ly * wx)

    h = t_end / n_steps
    s = tuple(q0) + tuple(lb0)
    for _ in range(n_steps):
        k1 = rhs(s)
        k2 = rhs(tuple(a + 0.5 * h * b for a, b in zip(s, k1)))
        k3 = rhs(tuple(a + 0.5 * h * b for a, b in zip(s, k2)))
        k4 = rhs(tuple(a + h * b for a, b in zip(s, k3)))
        s = tuple(a + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
                  for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4))
    q = np.array(s[:4])
    return q / np.linalg.norm(q), np.array(s[4:])


# --- (a) free asymmetric top: PHYSICS.md §8 table --------------------------------------------

I_TOP = (1.0, 2.0, 3.0)
OMEGA0 = np.array([0.4, 1.0, 0.3])


def free_top_energy_errors(rad_per_step, n_steps):
    dt = rad_per_step / np.linalg.norm(OMEGA0)
    b = Bodies([I_TOP], [1, 0, 0, 0], [np.array(I_TOP) * OMEGA0])
    l0 = b.angmom.copy()
    e0 = b.energy()[1]
    err = np.empty(n_steps)
    dl = 0.0
    for s in range(n_steps):
        b.step(dt)
        err[s] = abs(b.energy()[1] / e0 - 1.0)
        dl = max(dl, abs(np.linalg.norm(b.angmom) / np.linalg.norm(l0) - 1.0))
    return err, dl, np.abs(b.angmom - l0).max() / np.linalg.norm(l0)


def test_free_top_energy_error_matches_physics_table():
    small, dl_small, dlv_small = free_top_energy_errors(0.01, 20000)
    large, dl_large, dlv_large = free_top_energy_errors(0.1, 20000)
    # PHYSICS.md §8: NO_SQUISH 1.1e-5 at 0.01 rad/step and 1.1e-3 at 0.1 rad/step.
    assert 0.9e-5 < small.max() < 1.3e-5
    assert 0.9e-3 < large.max() < 1.3e-3
    # Second order: ten times the step, a hundred times the error.
    assert 80.0 < large.max() / small.max() < 120.0
    for d in (dl_small, dlv_small, dl_large, dlv_large):
        assert d <= 1e-12


def test_free_top_energy_error_stays_bounded():
    err, dl, dlv = free_top_energy_errors(0.1, 50000)
    first, second = err[:25000].max(), err[25000:].max()
    assert second <= 1.05 * first
    assert dl <= 1e-12 and dlv <= 1e-12


# --- (b) convergence against an independent RK4 reference -------------------------------------

def test_orientation_converges_at_second_order_to_rk4_reference():
    t_end = 4.0
    q0 = axis_angle_quat([0.3, -0.5, 0.8], 0.7)
    lb0 = np.array(I_TOP) * OMEGA0 * 2.0
    q_ref, lb_ref = rk4_free_top(I_TOP, q0, lb0, t_end, 8000)
    errors = []
    for n in (100, 200, 400):
        b = Bodies([I_TOP], q0, rot(q0) @ lb0)
        for _ in range(n):
            b.step(t_end / n)
        errors.append(rotation_angle_between(q_ref, b.quat[0]))
        assert np.allclose(rot(b.quat[0]).T @ b.angmom[0], lb_ref, atol=5.0 * errors[-1])
    assert errors[0] < 0.05
    for coarse, fine in zip(errors, errors[1:]):
        assert 3.6 < coarse / fine < 4.4


# --- (c) symmetric top ------------------------------------------------------------------------

def test_symmetric_top_precesses_at_the_analytic_rate():
    i1, i3 = 2.0, 0.8
    omega = np.array([0.5, -0.2, 1.5])
    lb0 = np.array([i1, i1, i3]) * omega
    q0 = axis_angle_quat([1.0, 2.0, -0.5], 0.4)
    l_world = rot(q0) @ lb0
    t_end, n = 10.0, 2000
    b = Bodies([(i1, i1, i3)], q0, l_world)
    for _ in range(n):
        b.step(t_end / n)
    # World frame: the symmetry axis turns about L at |L| / I1.
    rate_world = np.linalg.norm(l_world) / i1
    axis_expect = rot(axis_angle_quat(l_world, rate_world * t_end)) @ (rot(q0)[:, 2])
    axis_got = rot(b.quat[0])[:, 2]
    assert np.linalg.norm(axis_got - axis_expect) < 3e-6
    # Body frame: L_b turns about e_3 at -omega_3 (I1 - I3) / I1.
    rate_body = omega[2] * (i1 - i3) / i1
    lb_expect = rot(axis_angle_quat([0, 0, 1], -rate_body * t_end)) @ lb0
    lb_got = rot(b.quat[0]).T @ b.angmom[0]
    assert np.linalg.norm(lb_got - lb_expect) < 5e-6 * np.linalg.norm(lb0)


# --- (d) translation --------------------------------------------------------------------------

@pytest.mark.parametrize("gravity", [(0.0, -3.0, -9.81), np.array([0.0, -3.0, -9.81])])
def test_constant_force_gives_the_exact_parabola(gravity):
    rng = np.random.default_rng(1)
    n = 5
    mass = rng.uniform(0.5, 3.0, n)
    x0, v0, force = rng.normal(size=(3, n, 3))
    b = Bodies(np.ones((n, 3)), np.tile([1.0, 0, 0, 0], n), np.zeros((n, 3)), mass=mass,
               pos=x0, vel=v0, force=force, gravity=gravity)
    dt, steps = 1e-3, 3000
    for _ in range(steps):
        b.step(dt)
    t = dt * steps
    acc = force / mass[:, None] + np.asarray(gravity)
    assert np.allclose(b.pos, x0 + v0 * t + 0.5 * acc * t * t, rtol=1e-12, atol=1e-12)
    assert np.allclose(b.vel, v0 + acc * t, rtol=1e-12, atol=1e-12)


def test_gravity_acts_as_mass_times_g():
    g = np.array([0.2, 0.0, -9.81])
    mass = np.array([0.3, 7.0])
    with_g = Bodies(np.ones((2, 3)), np.tile([1.0, 0, 0, 0], 2), np.zeros((2, 3)), mass=mass,
                    gravity=g)
    as_force = Bodies(np.ones((2, 3)), np.tile([1.0, 0, 0, 0], 2), np.zeros((2, 3)),
                      mass=mass, force=mass[:, None] * g)
    for _ in range(500):
        with_g.step(1e-3)
        as_force.step(1e-3)
    assert np.allclose(with_g.pos, as_force.pos, rtol=1e-14, atol=0.0)
    assert np.allclose(with_g.vel, as_force.vel, rtol=1e-14, atol=0.0)


# --- (e) constant torque ----------------------------------------------------------------------

def test_constant_torque_about_a_principal_axis():
    q0 = axis_angle_quat([0.2, 1.0, -0.3], 1.1)
    e2 = rot(q0)[:, 1]
    i2 = 2.0
    l0, tau = 0.5, 0.3
    b = Bodies([(1.0, i2, 3.0)], q0, l0 * e2, torque=tau * e2)
    dt, steps = 1e-3, 4000
    for _ in range(steps):
        b.step(dt)
    t = dt * steps
    assert np.abs(b.angmom[0] - (l0 + tau * t) * e2).max() < 1e-12
    # The spin angle integrates the kicked L exactly: phi = (L0 t + tau t^2 / 2) / I2.
    phi = (l0 * t + 0.5 * tau * t * t) / i2
    q_expect = qmul(q0, axis_angle_quat([0, 1, 0], phi))
    assert rotation_angle_between(q_expect, b.quat[0]) < 1e-11


def test_any_constant_torque_adds_to_world_angular_momentum_exactly():
    l0 = np.array([0.3, -0.2, 0.9])
    tau = np.array([0.7, 0.1, -0.4])
    b = Bodies([(1.0, 2.0, 3.0)], axis_angle_quat([1, 1, 0], 0.3), l0, torque=tau)
    dt, steps = 1e-3, 2000
    for _ in range(steps):
        b.step(dt)
    assert np.abs(b.angmom[0] - (l0 + tau * dt * steps)).max() < 1e-12


# --- (f) inactive particles -------------------------------------------------------------------

def random_bodies(rng, n, active=None):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    return Bodies(rng.uniform(0.5, 3.0, (n, 3)), q, rng.normal(size=(n, 3)),
                  mass=rng.uniform(0.5, 2.0, n), pos=rng.normal(size=(n, 3)),
                  vel=rng.normal(size=(n, 3)), force=rng.normal(size=(n, 3)),
                  torque=rng.normal(size=(n, 3)), active=active, gravity=(0.0, 0.0, -9.81))


def test_inactive_particles_do_not_move():
    rng = np.random.default_rng(2)
    active = np.array([True, False, True, False, False, True])
    b = random_bodies(rng, active.size, active)
    before = [a.copy() for a in (b.pos, b.vel, b.quat, b.angmom)]
    for _ in range(50):
        b.step(1e-2)
    for old, new in zip(before, (b.pos, b.vel, b.quat, b.angmom)):
        assert np.array_equal(old[~active], new[~active])
        assert np.all(np.any(old[active] != new[active], axis=1))
    # kinetic_energy counts only the active particles.
    e_trans, e_rot = b.energy()
    b.active[:] = True
    assert e_trans < b.energy()[0] and e_rot < b.energy()[1]


# --- (g) unit quaternions ---------------------------------------------------------------------

def test_quaternions_stay_unit_over_1e5_steps():
    rng = np.random.default_rng(3)
    b = random_bodies(rng, 4)
    b.force[:] = 0.0
    b.gravity = ZERO_G
    worst = 0.0
    for s in range(100000):
        b.step(0.05)
        if s % 1000 == 999:
            worst = max(worst, np.abs(np.linalg.norm(b.quat, axis=1) - 1.0).max())
    assert worst <= 1e-14


# --- (h) unsorted moments and non-identity orientation ----------------------------------------

def test_unsorted_moments_describe_the_same_body():
    # Body B labels A's principal axes e3, e1, e2 as its e1, e2, e3: I_B = (3, 1, 2), and
    # A_B = A_A P with P = [e3 e1 e2], the quaternion p below.
    p = np.array([0.5, -0.5, -0.5, -0.5])
    assert np.allclose(rot(p), [[0, 1, 0], [0, 0, 1], [1, 0, 0]], atol=1e-15)
    q_a = axis_angle_quat([0.3, -0.5, 0.8], 0.7)
    q_b = qmul(q_a, p)
    l_world = rot(q_a) @ (np.array(I_TOP) * OMEGA0 * 2.0)
    t_end = 4.0
    q_ref, _ = rk4_free_top(I_TOP, q_a, rot(q_a).T @ l_world, t_end, 8000)
    q_ref_b = qmul(q_ref, p)
    gaps, errors_b = [], []
    for n in (200, 400):
        b = Bodies([I_TOP, (3.0, 1.0, 2.0)], [q_a, q_b], [l_world, l_world])
        e0 = b.energy()[1]
        assert abs(kinetic_energy(b.vel[:1], b.quat[:1], b.angmom[:1], b.mass[:1],
                                  b.inertia[:1], b.active[:1])[1] - e0 / 2) < 1e-15
        for _ in range(n):
            b.step(t_end / n)
        gaps.append(rotation_angle_between(qmul(b.quat[0], p), b.quat[1]))
        errors_b.append(rotation_angle_between(q_ref_b, b.quat[1]))
        assert abs(b.energy()[1] / e0 - 1.0) < 1e-3
    # Both labellings are second-order schemes for the same motion; they differ by O(dt^2).
    assert errors_b[0] < 0.05 and gaps[0] < 0.05
    assert 3.6 < errors_b[0] / errors_b[1] < 4.4
    assert 3.6 < gaps[0] / gaps[1] < 4.4


def test_rotated_world_gives_the_rotated_motion():
    # NO_SQUISH is equivariant under a rotation r of the world: (q, L, x) -> (r q, R L, R x).
    rng = np.random.default_rng(4)
    a = random_bodies(rng, 3)
    a.gravity = ZERO_G
    r = axis_angle_quat([0.4, -1.0, 0.6], 2.1)
    R = rot(r)
    b = Bodies(a.inertia, [qmul(r, q) for q in a.quat], a.angmom @ R.T, mass=a.mass,
               pos=a.pos @ R.T, vel=a.vel @ R.T, force=a.force @ R.T, torque=a.torque @ R.T,
               gravity=ZERO_G)
    assert not np.allclose(b.quat, a.quat)
    for _ in range(2000):
        a.step(0.01)
        b.step(0.01)
    for k in range(3):
        assert rotation_angle_between(qmul(r, a.quat[k]), b.quat[k]) < 1e-11
    assert np.allclose(b.angmom, a.angmom @ R.T, rtol=0.0, atol=1e-11)
    assert np.allclose(b.pos, a.pos @ R.T, rtol=0.0, atol=1e-10)


# --- angular velocity, energy, determinism ----------------------------------------------------

def test_angular_velocity_and_energy_against_the_inertia_tensor():
    rng = np.random.default_rng(5)
    b = random_bodies(rng, 7, rng.random(7) < 0.6)
    omega = np.full((7, 3), np.nan)
    inv_inertia = np.full((7, 6), np.nan)
    angular_velocity(b.quat, b.angmom, b.inertia, omega, inv_inertia)
    e_trans = e_rot = 0.0
    for k in range(7):
        A = rot(b.quat[k])
        tensor = A @ np.diag(b.inertia[k]) @ A.T
        assert np.allclose(tensor @ omega[k], b.angmom[k], rtol=1e-13, atol=1e-14)
        # The world inverse inertia tensor (xx, yy, zz, xy, xz, yz) against numpy's inverse.
        inv = np.linalg.inv(tensor)
        want = inv[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        assert np.allclose(inv_inertia[k], want, rtol=0.0, atol=1e-12 * np.abs(inv).max())
        if b.active[k]:
            e_trans += 0.5 * b.mass[k] * b.vel[k] @ b.vel[k]
            e_rot += 0.5 * omega[k] @ b.angmom[k]
    got = b.energy()
    assert got[0] == pytest.approx(e_trans, rel=1e-14)
    assert got[1] == pytest.approx(e_rot, rel=1e-13)


def test_same_bits_on_one_and_many_threads():
    finals = []
    for threads in (1, numba.config.NUMBA_NUM_THREADS):
        numba.set_num_threads(threads)
        try:
            b = random_bodies(np.random.default_rng(6), 2000)
            for _ in range(20):
                b.step(1e-2)
        finally:
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        finals.append((b.pos, b.vel, b.quat, b.angmom))
    for x, y in zip(*finals):
        assert np.array_equal(x, y)


def test_cos_sin_matches_libm_on_both_sides_of_its_series_range():
    """The series below |x| = 0.1 and libm above agree with math.cos / math.sin to round-off
    (a dropped or wrong series term shows at 1e-12 and larger)."""
    xs = np.concatenate([np.linspace(-0.3, 0.3, 6001), np.geomspace(1e-12, 0.1, 500),
                         -np.geomspace(1e-12, 0.1, 500), [0.0, 0.0999999, 0.1000001, 2.0]])
    for x in xs:
        c, s = cos_sin(x)
        assert abs(c - math.cos(x)) <= 2.3e-16
        assert abs(s - math.sin(x)) <= 2.3e-16 * max(abs(math.sin(x)), 1e-300)


@numba.njit
def _first_half_per_particle(dt, pos, vel, quat, angmom, force, torque, mass, inertia, active,
                             g):
    """The first half written per particle with the scalar functions (the old kernel's body):
    the reference of the vectorised one."""
    h = 0.5 * dt
    for k in range(pos.shape[0]):
        if not active[k]:
            continue
        for d in range(3):
            vel[k, d] += h * (force[k, d] / mass[k] + g[d])
            pos[k, d] += dt * vel[k, d]
            angmom[k, d] += h * torque[k, d]
        q = (quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3])
        lx, ly, lz = angmom[k, 0], angmom[k, 1], angmom[k, 2]
        if equal_moments(inertia[k, 0], inertia[k, 1], inertia[k, 2]):
            q = isotropic_rotate(dt, q[0], q[1], q[2], q[3], lx, ly, lz, inertia[k, 0])
        else:
            bx, by, bz = rot_apply_t(quat_to_rot(q[0], q[1], q[2], q[3]), lx, ly, lz)
            r = no_squish_rotate(dt, q[0], q[1], q[2], q[3], bx, by, bz, inertia[k, 0],
                                 inertia[k, 1], inertia[k, 2])
            q = (r[0], r[1], r[2], r[3])
        for d in range(4):
            quat[k, d] = q[d]


@pytest.mark.parametrize("turn", [1e-3, 0.5])
def test_vectorised_first_half_matches_the_scalar_functions(turn):
    """Every path of the chunked, vectorised first half (kernels.integrate._first_half_range):
    isotropic and not, sub-rotations inside the series range and beyond it (turn: about the
    angle per step, rad), inactive particles, over several chunks and a partial last one."""
    rng = np.random.default_rng(9)
    n = 1300
    b = random_bodies(rng, n, rng.random(n) < 0.85)
    iso = rng.random(n) < 0.5
    b.inertia[iso] = b.inertia[iso, :1]
    # About `turn` rad per step: dt |L| / I.
    b.angmom *= (turn / 0.01 * b.inertia.min(axis=1) / np.linalg.norm(b.angmom, axis=1))[:, None]
    if turn > 0.1:
        b.angmom[::7] *= 1e-3  # some still inside the series range
    ref = copy.deepcopy(b)
    for _ in range(3):
        b.step(0.01)
        _first_half_per_particle(0.01, ref.pos, ref.vel, ref.quat, ref.angmom, ref.force,
                                 ref.torque, ref.mass, ref.inertia, ref.active,
                                 np.array(ref.gravity))
        integrate_second_half(0.01, ref.vel, ref.angmom, ref.force, ref.torque, ref.mass,
                              ref.active, ref.gravity)
    for name in ("pos", "vel", "angmom", "quat"):
        x, y = getattr(b, name), getattr(ref, name)
        assert np.allclose(x, y, rtol=0.0, atol=1e-14 * np.abs(y).max()), name
        assert np.array_equal(x[~b.active], y[~b.active])
    assert np.abs(np.linalg.norm(b.quat, axis=1) - 1.0).max() < 1e-15 * 4
