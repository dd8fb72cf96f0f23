"""Stable scripting API of polysq.

>>> from polysq_cli.api import Shape, mass_properties
>>> hemi = Shape.preset("hemisphere").scaled(0.006)          # paper §4.1, r0 = 6 mm
>>> props = mass_properties(hemi, density=2500.0)
>>> round(float(props.mass) * 1e3, 4), round(float(props.centroid[0]) * 1e3, 5)
(1.1329, 2.24625)

Everything here is SI: metres, kilograms, seconds; ``Shape`` semi-axes are in metres.
"""

from __future__ import annotations

from dataclasses import dataclass as _dataclass

import numpy as _np

from polysq_cli.shapes import PRESET_NAMES, MassProperties, Shape, ShapeError

__all__ = ["Contact", "MassProperties", "PRESET_NAMES", "PlaneContact", "Shape", "ShapeError",
           "contact", "contact_plane", "mass_properties"]


def mass_properties(shape: Shape, density: float) -> MassProperties:
    """Exact mass properties of ``shape`` at ``density`` (kg/m^3).

    Returns volume (m^3), mass (kg), centroid (3,) offset of the mass centre from the geometric
    origin (m), inertia (3x3 about the centroid, shape frame, kg m^2), principal_moments (3,),
    principal_axes (3x3, columns, shape frame), q_principal (w, x, y, z) and bounding_radius
    (about the geometric origin, m).

    >>> p = mass_properties(Shape.preset("sphere", d_eq=0.005), 2500.0)
    >>> round(float(p.mass), 10), round(float(p.principal_moments[0] / (0.4 * p.mass * 0.0025**2)), 12)
    (0.0001636246, 1.0)
    """
    return shape.mass_properties(density)


# -- contact geometry ---------------------------------------------------------------------------

@_dataclass(frozen=True)
class Contact:
    """Result of ``contact``: overlap (m, > 0), unit ``normal`` from body i to body j, ``point``
    (the midway contact point, world frame, m), ``converged`` and Newton ``iterations``.
    When ``converged`` is False the solve failed and overlap, normal and point are NaN."""

    overlap: float
    normal: _np.ndarray
    point: _np.ndarray
    converged: bool
    iterations: int


@_dataclass(frozen=True)
class PlaneContact:
    """Result of ``contact_plane``: overlap (m, > 0), ``normal`` (= the plane normal, from the
    wall into the particle's side) and ``point`` (the particle's deepest point, m)."""

    overlap: float
    normal: _np.ndarray
    point: _np.ndarray


def _rotation(quat) -> _np.ndarray:
    from polysq_cli.kernels.quat import quat_to_rot

    q = _np.asarray(quat, dtype=_np.float64)
    if q.shape != (4,) or not _np.all(_np.isfinite(q)) or not _np.linalg.norm(q) > 0:
        raise ValueError(f"quat = {quat!r}: give a unit quaternion (w, x, y, z)")
    q = q / _np.linalg.norm(q)
    return _np.array(quat_to_rot(*q))


def _vector(value, name: str) -> _np.ndarray:
    v = _np.asarray(value, dtype=_np.float64)
    if v.shape != (3,) or not _np.all(_np.isfinite(v)):
        raise ValueError(f"{name} = {value!r}: give three finite numbers (m)")
    return v


def contact(shape_i: Shape, origin_i, quat_i, shape_j: Shape, origin_j, quat_j,
            tol: float = 1e-12, max_iter: int = 50) -> Contact | None:
    """Contact between two bodies, with the simulator's own kernels.

    ``origin`` is the geometric origin O (where the octants meet, paper Fig. 7), in m; ``quat`` a
    unit quaternion (w, x, y, z) with x_world = origin + R(quat) @ x_shape. Returns None when the
    bodies do not overlap.

    >>> a = Shape.preset("sphere", d_eq=0.01)
    >>> c = contact(a, (0, 0, 0), (1, 0, 0, 0), a, (0.0099, 0, 0), (1, 0, 0, 0))
    >>> round(c.overlap, 12), c.normal.round(12).tolist(), round(float(c.point[0]), 12)
    (0.0001, [1.0, 0.0, 0.0], 0.00495)
    """
    from polysq_cli.engine.dispatch import PAIR_GEOMETRY
    from polysq_cli.kernels.constants import N_HIST, ST_CONVERGED, ST_SEPARATED
    from polysq_cli.state.shapes import Shapes

    table = Shapes.from_shapes([shape_i, shape_j])
    origin = _np.array([_vector(origin_i, "origin_i"), _vector(origin_j, "origin_j")])
    rot = _np.array([_rotation(quat_i), _rotation(quat_j)])
    shape_id = _np.array([0, 1], dtype=_np.int64)
    rows = _np.zeros(1, dtype=_np.int64)
    pair_i, pair_j = _np.zeros(1, dtype=_np.int64), _np.ones(1, dtype=_np.int64)
    hist = _np.zeros((1, N_HIST))
    touch = _np.zeros(1, dtype=_np.bool_)
    overlap, normal, point = _np.zeros(1), _np.zeros((1, 3)), _np.zeros((1, 3))
    status, iters = _np.zeros(1, dtype=_np.int64), _np.zeros(1, dtype=_np.int64)
    kernel = PAIR_GEOMETRY[int(table.shape_class.max())]
    no_path = _np.full(2, _np.nan)  # no separation certificates: every call solves
    kernel(rows, pair_i, pair_j, origin, rot, shape_id, table.semi_axes, table.blockiness,
           table.r_bound, no_path, hist, float(tol), int(max_iter), touch, overlap, normal,
           point, status, iters)
    if status[0] not in (ST_CONVERGED, ST_SEPARATED):
        nan = _np.full(3, _np.nan)
        return Contact(float("nan"), nan, nan.copy(), False, int(iters[0]))
    if not touch[0]:
        return None
    return Contact(float(overlap[0]), normal[0].copy(), point[0].copy(), True, int(iters[0]))


def contact_plane(shape: Shape, origin, quat, plane_point, plane_normal) -> PlaneContact | None:
    """Contact of a body with the infinite plane through ``plane_point`` with unit
    ``plane_normal`` pointing from the wall into the particle's side; None when apart.

    >>> cube = Shape.superquadric(0.001, 0.001, 0.001, n1=6, n2=6)
    >>> c = contact_plane(cube, (0, 0, 0.0009), (1, 0, 0, 0), (0, 0, 0), (0, 0, 1))
    >>> round(c.overlap, 12), c.point.round(12).tolist()
    (0.0001, [0.0, 0.0, -0.0001])
    """
    from polysq_cli.kernels.constants import SPHERE
    from polysq_cli.kernels.geom_wall import plane_contact

    O = _vector(origin, "origin")
    R = _rotation(quat)
    P = _vector(plane_point, "plane_point")
    n = _vector(plane_normal, "plane_normal")
    if not _np.linalg.norm(n) > 0:
        raise ValueError("plane_normal must be non-zero")
    n = n / _np.linalg.norm(n)
    ov, x, y, z = plane_contact(tuple(O), tuple(R.ravel()), tuple(shape.semi_axes), shape.n1,
                                shape.n2, shape.shape_class == SPHERE, *P, *n)
    if not ov > 0.0:
        return None
    return PlaneContact(float(ov), n, _np.array([x, y, z]))
