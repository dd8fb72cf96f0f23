"""The shape table of a scene (structure of arrays, DESIGN.md §3)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polysq_cli.shapes import Shape


@dataclass
class Shapes:
    """S shapes. Geometry only: mass and inertia scale with each species' density.

    shape_class : (S,) int64, kernels.constants class id (demotion ladder).
    semi_axes : (S, 6) float64, rx+, rx-, ry+, ry-, rz+, rz-, m.
    blockiness : (S, 2) float64, n1, n2.
    centroid : (S, 3) float64, centroid offset from the geometric origin, m, shape frame.
    q_principal : (S, 4) float64, quaternion of the principal axes (principal -> shape frame).
    principal_unit : (S, 3) float64, principal moments per unit density, m^5.
    volume : (S,) float64, m^3.
    r_bound : (S,) float64, bounding radius about the geometric origin, m.
    """

    shape_class: np.ndarray
    semi_axes: np.ndarray
    blockiness: np.ndarray
    centroid: np.ndarray
    q_principal: np.ndarray
    principal_unit: np.ndarray
    volume: np.ndarray
    r_bound: np.ndarray

    @classmethod
    def from_shapes(cls, shapes: list[Shape]) -> "Shapes":
        props = [s.mass_properties(1.0) for s in shapes]
        return cls(
            shape_class=np.array([s.shape_class for s in shapes], dtype=np.int64),
            semi_axes=np.array([s.semi_axes for s in shapes], dtype=np.float64).reshape(-1, 6),
            blockiness=np.array([[s.n1, s.n2] for s in shapes], dtype=np.float64).reshape(-1, 2),
            centroid=np.array([p.centroid for p in props], dtype=np.float64).reshape(-1, 3),
            q_principal=np.array([p.q_principal for p in props],
                                 dtype=np.float64).reshape(-1, 4),
            principal_unit=np.array([p.principal_moments for p in props],
                                    dtype=np.float64).reshape(-1, 3),
            volume=np.array([p.volume for p in props], dtype=np.float64),
            r_bound=np.array([s.bounding_radius for s in shapes], dtype=np.float64),
        )
