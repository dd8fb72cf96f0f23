"""Stable scripting API of polysq.

>>> from polysq_cli.api import Shape, mass_properties
>>> hemi = Shape.preset("hemisphere").scaled(0.006)          # paper §4.1, r0 = 6 mm
>>> props = mass_properties(hemi, density=2500.0)
>>> round(props.mass * 1e3, 4), round(props.centroid[0] * 1e3, 5)
(1.1329, 2.24625)

Everything here is SI: metres, kilograms, seconds; ``Shape`` semi-axes are in metres.
"""

from __future__ import annotations

from polysq_cli.shapes import PRESET_NAMES, MassProperties, Shape, ShapeError

__all__ = ["MassProperties", "PRESET_NAMES", "Shape", "ShapeError", "mass_properties"]


def mass_properties(shape: Shape, density: float) -> MassProperties:
    """Exact mass properties of ``shape`` at ``density`` (kg/m^3).

    Returns volume (m^3), mass (kg), centroid (3,) offset of the mass centre from the geometric
    origin (m), inertia (3x3 about the centroid, shape frame, kg m^2), principal_moments (3,),
    principal_axes (3x3, columns, shape frame), q_principal (w, x, y, z) and bounding_radius
    (about the geometric origin, m).

    >>> p = mass_properties(Shape.preset("sphere", d_eq=0.005), 2500.0)
    >>> round(p.mass, 10), round(p.principal_moments[0] / (0.4 * p.mass * 0.0025**2), 12)
    (1.636e-07, 1.0)
    """
    return shape.mass_properties(density)
