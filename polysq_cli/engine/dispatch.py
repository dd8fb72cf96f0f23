"""Pair-class dispatch (DESIGN.md §4): a pair uses the kernel of the higher of its two classes.

Ellipsoids use the superquadric kernel, whose shape functions take an integer-power branch when
n1 = n2 = 2; spheres paired with anything else are valid poly-superquadrics or superquadrics and
go to that kernel.
"""

from __future__ import annotations

import numpy as np

from polysq_cli.kernels.constants import ELLIPSOID, POLYSQ, SHAPE_CLASS_NAMES, SPHERE, SQ
from polysq_cli.kernels.geom_pairs import geom_polysq_polysq, geom_sphere_sphere, geom_sq_sq

PAIR_GEOMETRY = {
    SPHERE: geom_sphere_sphere,
    ELLIPSOID: geom_sq_sq,
    SQ: geom_sq_sq,
    POLYSQ: geom_polysq_polysq,
}


def pair_class(shape_class: np.ndarray, shape_id: np.ndarray, pair_i: np.ndarray,
               pair_j: np.ndarray) -> np.ndarray:
    """Class of each candidate pair: the higher class of its two bodies."""
    return np.maximum(shape_class[shape_id[pair_i]], shape_class[shape_id[pair_j]])


def describe() -> dict[str, str]:
    """The dispatch table in words, for the manifest."""
    return {SHAPE_CLASS_NAMES[c]: fn.__name__ for c, fn in PAIR_GEOMETRY.items()}
