"""Parameter table of the Hertz-Mindlin law and the plain-Python helpers that fill it.

The law kernels (``law_hertz_mindlin``) read one row ``pair_params[mi, mj]`` of a
(M, M, N_PARAMS) float64 table per contact, ``mi``/``mj`` the material ids of body i and body j
(for a wall contact: ``[material of the wall, material of the particle]``). The table must be
symmetric in its first two indices. Columns:

========================  ==================================================================
``P_ESTAR``               effective modulus E* (Pa), see ``effective_modulus``
``P_MU_S``                sliding friction coefficient mu_s (-)
``P_MU_R``                rolling friction coefficient mu_r (-)
``P_C_N``                 normal damping coefficient C_n (-), see ``damping_from_restitution``
``P_C_T``                 tangential damping coefficient C_t (-)
``P_NU``                  Poisson ratio nu of the pair (-), used by delta_t,max
``P_CONTACT_MASS``        0.0 (default): the normal damping uses m* (Table 1); 1.0: it uses the
                          effective mass of the contact point along the normal, including the
                          rotational inertia, so that the normal restitution of the contact
                          point equals the input e for any shape (used when e is given)
``P_ALLOW_TENSION``       0.0 (default): the total normal force is clipped at zero, so damping
                          never pulls the bodies together (no cohesion); 1.0: the raw force is
                          kept, the 1-D model then reproduces e(C_n) exactly
``P_ROLL_SPRING``         0.0 (default): rolling friction is the constant directional torque of
                          Table 1 (LIGGGHTS ``cdt``); 1.0: an elastic-plastic rolling spring
                          capped at the same torque (LIGGGHTS ``epsd2``), which can hold a static
                          rolling moment (``law_hertz_mindlin.rolling_spring``)
========================  ==================================================================

A zero-filled row is therefore the clipped, frictionless, undamped default for every flag.

The helpers are plain Python (math and numpy only), for orchestration code and tests; they are
never called from a kernel. Derivations: PHYSICS.md §7.
"""

import math

import numpy as np

P_ESTAR = 0
P_MU_S = 1
P_MU_R = 2
P_C_N = 3
P_C_T = 4
P_NU = 5
P_ALLOW_TENSION = 6
P_CONTACT_MASS = 7
P_ROLL_SPRING = 8
N_PARAMS = 9

# Above this C_n the unclipped 1-D contact is overdamped (gamma^2 = 6 C_n^2 >= 5) and never
# rebounds: e = 0.
C_N_CRITICAL = math.sqrt(5.0 / 6.0)


def effective_modulus(E1, nu1, E2, nu2):
    """E* = 1 / ((1 - nu1^2) / E1 + (1 - nu2^2) / E2) in Pa.

    For identical materials this is E / (2 (1 - nu^2)), the paper's Table 1 expression (which
    presumes identical materials, walls included).
    """
    if not (E1 > 0.0 and E2 > 0.0):
        raise ValueError(f"Young's moduli must be > 0, got {E1!r} and {E2!r}")
    for nu in (nu1, nu2):
        if not -1.0 < nu <= 0.5:
            raise ValueError(f"Poisson ratio must lie in (-1, 0.5], got {nu!r}")
    return 1.0 / ((1.0 - nu1 * nu1) / E1 + (1.0 - nu2 * nu2) / E2)


def _e_unclipped(c_n):
    gamma = math.sqrt(6.0) * c_n
    if gamma * gamma >= 5.0:
        return 0.0
    return math.exp(-math.pi * gamma / math.sqrt(5.0 - gamma * gamma))


def _e_clipped(c_n):
    """Exact e of the 1-D contact with the total force clipped at zero.

    With gamma = sqrt(6) C_n, time s (dt = x^(-1/4) ds) and w = x^(5/4), the 1-D contact is the
    linear oscillator w'' + gamma w' + 5/4 w = 0, w' = 5/4 xdot (PHYSICS.md §7). The clipped
    force x^(3/2) + gamma x^(1/4) xdot vanishes when w + 4/5 gamma w' = 0; from then on the
    bodies separate freely, so e = -xdot there. With w(0) = 0, w'(0) = 5/4 (unit impact speed)
    that first root s* and the exit speed are closed-form in each damping regime.
    """
    gamma = math.sqrt(6.0) * c_n
    if gamma == 0.0:
        return 1.0
    a = 0.5 * gamma
    d = 5.0 - gamma * gamma
    if abs(d) < 1e-12:
        s = 0.8 * gamma / (0.4 * gamma * gamma - 1.0)
        return -(1.0 - a * s) * math.exp(-a * s)
    if d > 0.0:
        om = 0.5 * math.sqrt(d)
        theta = math.atan2(-0.8 * gamma * om, 1.0 - 0.4 * gamma * gamma) % math.pi
        if theta <= 0.0:
            theta = math.pi
        s = theta / om
        return -math.exp(-a * s) * (math.cos(om * s) - (a / om) * math.sin(om * s))
    lam = 0.5 * math.sqrt(-d)
    s = math.atanh(0.8 * gamma * lam / (0.4 * gamma * gamma - 1.0)) / lam
    return -math.exp(-a * s) * (math.cosh(lam * s) - (a / lam) * math.sinh(lam * s))


def restitution_from_damping(c_n, clipped=False):
    """Coefficient of restitution e of a 1-D Hertz impact with damping coefficient C_n.

    clipped=False (the force law with ``P_ALLOW_TENSION`` = 1): the exact
    e = exp(-pi gamma / sqrt(5 - gamma^2)), gamma = sqrt(6) C_n, and e = 0 for
    C_n >= sqrt(5/6). clipped=True (the default law, total normal force clipped at zero): the
    exact closed form of ``_e_clipped``; it is larger (C_n = 0.04: 0.87464 against 0.87128).
    e depends on C_n only, not on the impact speed, masses, radii or modulus.
    """
    c_n = float(c_n)
    if not (c_n >= 0.0) or math.isinf(c_n):
        raise ValueError(f"damping coefficient must be finite and >= 0, got {c_n!r}")
    return _e_clipped(c_n) if clipped else _e_unclipped(c_n)


def damping_from_restitution(e, clipped=False):
    """Damping coefficient C_n that gives the coefficient of restitution e (0 <= e <= 1).

    clipped=False: the exact C_n = sqrt(5/6) |ln e| / sqrt(ln^2 e + pi^2) (PHYSICS.md §7), the
    inverse of ``restitution_from_damping``; e = 0 gives the critical sqrt(5/6). Use it with
    ``P_ALLOW_TENSION`` = 1. clipped=True: the C_n for the clipped law, found by bisection on
    the exact clipped e(C_n) (monotone); e = 0 is unreachable there and raises ValueError.
    """
    e = float(e)
    if not (0.0 <= e <= 1.0):
        raise ValueError(f"coefficient of restitution must lie in [0, 1], got {e!r}")
    if e == 1.0:
        return 0.0
    if not clipped:
        if e == 0.0:
            return C_N_CRITICAL
        log_e = abs(math.log(e))
        return math.sqrt(5.0 / 6.0) * log_e / math.sqrt(log_e * log_e + math.pi * math.pi)
    if e == 0.0:
        raise ValueError("the clipped law never gives e = 0")
    lo, hi = 0.0, 1.0
    while _e_clipped(hi) > e:
        hi *= 2.0
        if hi > 1e12:
            raise ValueError(f"coefficient of restitution {e!r} too small for the clipped law")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _e_clipped(mid) > e:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    return 0.5 * (lo + hi)


def pair_param_row(e_star, mu_s, mu_r, c_n, c_t, nu, allow_tension=False, contact_mass=False,
                   roll_spring=False):
    """One validated (N_PARAMS,) float64 row of ``pair_params``; see the module docstring."""
    row = np.zeros(N_PARAMS)
    checks = ((e_star, "e_star", e_star > 0.0), (mu_s, "mu_s", mu_s >= 0.0),
              (mu_r, "mu_r", mu_r >= 0.0), (c_n, "c_n", c_n >= 0.0), (c_t, "c_t", c_t >= 0.0),
              (nu, "nu", -1.0 < nu <= 0.5))
    for value, name, ok in checks:
        if not (ok and math.isfinite(value)):
            raise ValueError(f"invalid {name}: {value!r}")
    row[P_ESTAR] = e_star
    row[P_MU_S] = mu_s
    row[P_MU_R] = mu_r
    row[P_C_N] = c_n
    row[P_C_T] = c_t
    row[P_NU] = nu
    row[P_ALLOW_TENSION] = 1.0 if allow_tension else 0.0
    row[P_CONTACT_MASS] = 1.0 if contact_mass else 0.0
    row[P_ROLL_SPRING] = 1.0 if roll_spring else 0.0
    return row
