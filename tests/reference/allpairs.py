"""Naive reference for the broad phase: every pair of active bounding spheres, O(N^2), NumPy only.

Independent of polysq_cli. A pair i < j is a candidate when both are active and
|c_i - c_j| < r_i + r_j + skin, evaluated as dx*dx + dy*dy + dz*dz < (r_i + r_j + skin)**2.
"""

import numpy as np


def allpairs_candidates(centre, radius, active, skin):
    """Candidate pairs (pair_i, pair_j), int64, i < j, in lexicographic order."""
    centre = np.asarray(centre, dtype=np.float64).reshape(-1, 3)
    radius = np.asarray(radius, dtype=np.float64)
    idx = np.flatnonzero(np.asarray(active, dtype=bool))
    c = centre[idx]
    r = radius[idx]
    dx = c[:, None, 0] - c[None, :, 0]
    dy = c[:, None, 1] - c[None, :, 1]
    dz = c[:, None, 2] - c[None, :, 2]
    reach = (r[:, None] + r[None, :]) + skin
    close = np.triu(dx * dx + dy * dy + dz * dz < reach * reach, k=1)
    a, b = np.nonzero(close)  # row-major, hence sorted by (a, b); idx is increasing
    return idx[a].astype(np.int64), idx[b].astype(np.int64)


def overlapping_pairs(centre, radius, active):
    """Pairs i < j of active particles whose bounding spheres overlap: |c_i - c_j| < r_i + r_j."""
    return allpairs_candidates(centre, radius, active, 0.0)
