"""State scan of the instability guard: non-finite values, the fastest particle, escapes, and
the mechanical energy.

One pass over the active particles each; no allocation. The overlap check needs no kernel (the
force evaluation already reports the largest overlap ratio of every step).
"""

import math

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite
from polysq_cli.kernels.integrate import rotational_energy

# Scan outcome codes (the first problem found, in this order of severity).
GUARD_OK = 0
GUARD_NOT_FINITE = 1
GUARD_ESCAPED = 2
GUARD_TOO_FAST = 3


@jit
def scan_state(pos, vel, quat, angmom, active, lo, hi, max_speed):
    """Scan the active particles for the first sign of an unstable state.

    Parameters
    ----------
    pos, vel, angmom : (N, 3) float64, mass centres (m), velocities (m/s), angular momenta
        (kg m^2/s), world frame. quat : (N, 4) float64.
    active : (N,) bool, particles to scan.
    lo, hi : (3,) float64, corners of the allowed box for mass centres (m).
    max_speed : float, m/s.

    Returns
    -------
    (code, particle, value, fastest, top_speed): ``code`` is GUARD_NOT_FINITE for the first
    particle with a NaN or Inf anywhere in its state, else GUARD_ESCAPED for the first mass centre
    outside [lo, hi] (``value`` the offending coordinate axis 0..2), else GUARD_TOO_FAST when the
    largest speed exceeds ``max_speed`` (``particle`` the fastest), else GUARD_OK. ``fastest`` and
    ``top_speed`` always describe the fastest finite particle (-1, 0.0 when none).
    """
    n = pos.shape[0]
    fastest = -1
    top2 = 0.0
    escaped = -1
    axis = -1
    for k in range(n):
        if not active[k]:
            continue
        s = (pos[k, 0] + pos[k, 1] + pos[k, 2] + vel[k, 0] + vel[k, 1] + vel[k, 2]
             + angmom[k, 0] + angmom[k, 1] + angmom[k, 2]
             + quat[k, 0] + quat[k, 1] + quat[k, 2] + quat[k, 3])
        if not finite(s):  # a NaN or Inf anywhere makes the sum NaN or Inf
            return GUARD_NOT_FINITE, k, 0.0, fastest, math.sqrt(top2)
        v2 = vel[k, 0] * vel[k, 0] + vel[k, 1] * vel[k, 1] + vel[k, 2] * vel[k, 2]
        if v2 > top2:
            top2 = v2
            fastest = k
        if escaped < 0:
            for d in range(3):
                if pos[k, d] < lo[d] or pos[k, d] > hi[d]:
                    escaped = k
                    axis = d
                    break
    top = math.sqrt(top2)
    if escaped >= 0:
        return GUARD_ESCAPED, escaped, float(axis), fastest, top
    if top > max_speed:
        return GUARD_TOO_FAST, fastest, top, fastest, top
    return GUARD_OK, -1, 0.0, fastest, top


@jit
def scan_energy(pos, vel, quat, angmom, mass, inertia, r_eq, gravity, active, was_active,
                e_last, e_now):
    """Mechanical energy of each active particle, and its change since the last scan.

    The energy of particle k is its kinetic energy, translational m |v|^2 / 2 and rotational
    sum_a L_b,a^2 / (2 I_a) (L_b the angular momentum in the principal frame), plus its
    gravitational potential energy -m g . x relative to the origin. Contact (spring) energy is
    not counted. Sums run serially in index order.

    Parameters
    ----------
    pos, vel, angmom : (N, 3) float64, mass centres (m), velocities (m/s), angular momenta about
        the mass centre (kg m^2/s), world frame. quat : (N, 4) float64, unit quaternions
        (w, x, y, z), principal frame -> world.
    mass : (N,) float64, kg. inertia : (N, 3) float64, principal moments, kg m^2, > 0.
    r_eq : (N,) float64, volume-equivalent radii, m.
    gravity : (3,) float64, m/s^2.
    active : (N,) bool, particles active now; was_active : (N,) bool, at the last scan.
    e_last : (N,) float64, the energies of the last scan (J; read where ``was_active``).
    e_now : (N,) float64, written: the energy of each active particle now (J), 0 elsewhere.

    Returns
    -------
    (change, weight, top, top_kinetic): ``change`` the sum of e_now - e_last over the particles
    active at both scans (J), ``weight`` the sum of m |g| 2 r_eq over the same particles (their
    M g d_eq, J), ``top`` the active particle with the largest kinetic energy (-1 when none) and
    ``top_kinetic`` that energy (J).
    """
    g = math.sqrt(gravity[0] * gravity[0] + gravity[1] * gravity[1] + gravity[2] * gravity[2])
    change = 0.0
    weight = 0.0
    top = -1
    top_kinetic = 0.0
    for k in range(pos.shape[0]):
        if not active[k]:
            e_now[k] = 0.0
            continue
        kinetic = (0.5 * mass[k] * (vel[k, 0] * vel[k, 0] + vel[k, 1] * vel[k, 1]
                                    + vel[k, 2] * vel[k, 2])
                   + rotational_energy(quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3],
                                       angmom[k, 0], angmom[k, 1], angmom[k, 2],
                                       inertia[k, 0], inertia[k, 1], inertia[k, 2]))
        if kinetic > top_kinetic or top < 0:
            top = k
            top_kinetic = kinetic
        e = kinetic - mass[k] * (gravity[0] * pos[k, 0] + gravity[1] * pos[k, 1]
                                 + gravity[2] * pos[k, 2])
        e_now[k] = e
        if was_active[k]:
            # Per-particle differences: the potential energies of a tall bed are large and
            # nearly cancel, a sum of differences keeps the small change accurate.
            change += e - e_last[k]
            weight += mass[k] * g * 2.0 * r_eq[k]
    return change, weight, top, top_kinetic
