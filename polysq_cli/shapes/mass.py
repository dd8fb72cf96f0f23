"""Exact mass properties of a poly-superquadric from Beta-function integrals (PHYSICS.md §1).

Every moment of the body is a sum over its eight octants; per axis the octant sums factorise into
Sigma1 = r+ + r-, Delta2 = r+^2 - r-^2 and Sigma3 = r+^3 + r-^3 times a unit-octant moment
M_pqs(n1, n2). The paper's background grid (``kernels.massgrid``) is kept as an independent check
and shares the final assembly step (``assemble``) with the closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from polysq_cli.kernels.massgrid import massgrid_moments


def beta(x: float, y: float) -> float:
    """Euler's Beta function B(x, y) for positive arguments."""
    return math.exp(math.lgamma(x) + math.lgamma(y) - math.lgamma(x + y))


def unit_octant_moment(p: int, q: int, s: int, n1: float, n2: float) -> float:
    """M_pqs: integral of u^p v^q w^s over the unit octant (u^n2 + v^n2)^(n1/n2) + w^n1 <= 1."""
    return (
        beta((p + 1) / n2, (q + 1) / n2)
        * beta((s + 1) / n1, (p + q + 2) / n1 + 1.0)
        / (n1 * n2 * (p + q + 2))
    )


def raw_moments(semi_axes, n1: float, n2: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Volume, first moments (int x dV) and second moments J_ij = int x_i x_j dV about the origin.

    Parameters
    ----------
    semi_axes : sequence of 6 floats
        rx+, rx-, ry+, ry-, rz+, rz- (m), local geometric frame.
    n1, n2 : float
        Blockiness parameters (n2: x-y cross-section, n1: profile along z).
    """
    rxp, rxm, ryp, rym, rzp, rzm = (float(r) for r in semi_axes)
    s1 = np.array([rxp + rxm, ryp + rym, rzp + rzm])
    d2 = np.array([rxp**2 - rxm**2, ryp**2 - rym**2, rzp**2 - rzm**2])
    s3 = np.array([rxp**3 + rxm**3, ryp**3 + rym**3, rzp**3 + rzm**3])
    m = {pqs: unit_octant_moment(*pqs, n1, n2) for pqs in
         [(0, 0, 0), (1, 0, 0), (0, 0, 1), (2, 0, 0), (0, 0, 2), (1, 1, 0), (1, 0, 1)]}
    # x and y are interchangeable in the unit octant; z is not (it carries n1).
    first_unit = np.array([m[1, 0, 0], m[1, 0, 0], m[0, 0, 1]])
    second_unit = np.array([m[2, 0, 0], m[2, 0, 0], m[0, 0, 2]])
    mixed_unit = {(0, 1): m[1, 1, 0], (0, 2): m[1, 0, 1], (1, 2): m[1, 0, 1]}

    volume = s1[0] * s1[1] * s1[2] * m[0, 0, 0]
    first = np.empty(3)
    J = np.empty((3, 3))
    for i in range(3):
        others = np.prod(np.delete(s1, i))
        first[i] = d2[i] * others * first_unit[i]
        J[i, i] = s3[i] * others * second_unit[i]
    for (i, j), mu in mixed_unit.items():
        k = 3 - i - j
        J[i, j] = J[j, i] = d2[i] * d2[j] * s1[k] * mu
    return volume, first, J


@dataclass(frozen=True)
class MassProperties:
    """Mass properties of one body (SI units, shape's local frame unless stated).

    Attributes
    ----------
    volume : m^3.
    mass : kg.
    density : kg/m^3.
    centroid : (3,) offset of the mass centre G from the geometric origin O, m (paper Fig. 7).
    inertia : (3, 3) inertia tensor about G in the shape frame, kg m^2 (not diagonal in general).
    principal_moments : (3,) kg m^2, in the order of the columns of ``principal_axes``.
    principal_axes : (3, 3) columns are the principal axes in the shape frame; a proper rotation
        V_P (det +1) taking principal-frame vectors to the shape frame: inertia = V_P diag V_P^T.
    q_principal : (4,) the quaternion (w, x, y, z) of V_P.
    bounding_radius : radius of the smallest sphere about O containing the body, m.
    d_eq : volume-equivalent diameter, m.
    """

    volume: float
    mass: float
    density: float
    centroid: np.ndarray
    inertia: np.ndarray
    principal_moments: np.ndarray
    principal_axes: np.ndarray
    q_principal: np.ndarray
    bounding_radius: float
    d_eq: float


def principal_frame(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments and a proper rotation V_P with inertia = V_P diag(moments) V_P^T.

    The columns are ordered and signed to stay as close as possible to the shape axes, so a tensor
    that is already diagonal gives V_P = identity and symmetric shapes keep their own frame (the
    moments are then not sorted). ``numpy.linalg.eigh`` alone would reorder and flip axes.
    """
    inertia = 0.5 * (inertia + inertia.T)
    scale = max(float(np.trace(inertia)), np.finfo(float).tiny)
    off = inertia - np.diag(np.diag(inertia))
    if np.max(np.abs(off)) <= 1e-14 * scale:
        return np.diag(inertia).copy(), np.eye(3)
    moments, vectors = np.linalg.eigh(inertia)
    # Greedy assignment of each shape axis to the eigenvector most aligned with it.
    order = [-1, -1, -1]
    weight = np.abs(vectors).copy()
    for _ in range(3):
        axis, col = np.unravel_index(np.argmax(weight), weight.shape)
        order[axis] = col
        weight[axis, :] = -1.0
        weight[:, col] = -1.0
    vectors = vectors[:, order]
    moments = moments[order]
    for k in range(3):
        if vectors[k, k] < 0.0:
            vectors[:, k] = -vectors[:, k]
    if np.linalg.det(vectors) < 0.0:
        vectors[:, 2] = -vectors[:, 2]
    return moments, vectors


def quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a proper rotation matrix (Shepperd's method)."""
    m = rot
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    cands = np.array([tr, m[0, 0], m[1, 1], m[2, 2]])
    k = int(np.argmax(cands))
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = np.array([w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w),
                      (m[1, 0] - m[0, 1]) / (4 * w)])
    else:
        i = k - 1
        j, l = (i + 1) % 3, (i + 2) % 3
        vi = 0.5 * math.sqrt(max(1.0 + 2.0 * m[i, i] - tr, 0.0))
        q = np.empty(4)
        q[0] = (m[l, j] - m[j, l]) / (4 * vi)
        q[1 + i] = vi
        q[1 + j] = (m[j, i] + m[i, j]) / (4 * vi)
        q[1 + l] = (m[l, i] + m[i, l]) / (4 * vi)
    if q[0] < 0.0:
        q = -q
    return q / np.linalg.norm(q)


def assemble(volume: float, first: np.ndarray, J: np.ndarray, density: float,
             bounding_radius: float) -> MassProperties:
    """Mass properties from raw moments about the geometric origin (shared by both methods)."""
    centroid = first / volume
    Jc = J - volume * np.outer(centroid, centroid)
    inertia = density * (np.trace(Jc) * np.eye(3) - Jc)
    moments, axes = principal_frame(inertia)
    return MassProperties(
        volume=volume,
        mass=density * volume,
        density=density,
        centroid=centroid,
        inertia=inertia,
        principal_moments=moments,
        principal_axes=axes,
        q_principal=quat_from_matrix(axes),
        bounding_radius=bounding_radius,
        d_eq=(6.0 * volume / math.pi) ** (1.0 / 3.0),
    )


def exact_mass_properties(semi_axes, n1: float, n2: float, density: float,
                          bounding_radius: float) -> MassProperties:
    """Closed-form mass properties (PHYSICS.md §1)."""
    volume, first, J = raw_moments(semi_axes, n1, n2)
    return assemble(volume, first, J, density, bounding_radius)


def grid_mass_properties(semi_axes, n1: float, n2: float, density: float,
                         bounding_radius: float, refine: float = 1.0) -> MassProperties:
    """The paper's background-grid estimate (Eqs. 11-17), cell edge min(semi-axes) / (8 refine)."""
    axes = np.asarray(semi_axes, dtype=np.float64)
    h = float(axes.min()) / (8.0 * refine)
    cells = float(np.prod(np.ceil(np.array([axes[0::2], axes[1::2]]).sum(axis=0) / h) + 1))
    if cells > 2e9:
        raise ValueError(
            f"background grid would need about {cells:.1e} cells (cell edge {h:.3g} m); "
            "use the closed form for shapes with very unequal semi-axes"
        )
    out = np.zeros(10)
    massgrid_moments(axes, float(n1), float(n2), h, out)
    first = out[1:4].copy()
    J = np.array([[out[4], out[7], out[8]], [out[7], out[5], out[9]], [out[8], out[9], out[6]]])
    return assemble(float(out[0]), first, J, density, bounding_radius)
