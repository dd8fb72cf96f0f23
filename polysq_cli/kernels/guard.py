"""State scan of the instability guard: non-finite values, the fastest particle, escapes.

One pass over the active particles; no allocation. The overlap check needs no kernel (the force
evaluation already reports the largest overlap ratio of every step).
"""

import math

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite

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
