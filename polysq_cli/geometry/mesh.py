"""Container, hopper and gate of a case as triangle meshes (paper §5, Fig. 10; DESIGN.md §8).

Contract
--------
``build_walls(geometry)`` turns the validated ``config.schema.Geometry`` into one welded ``Walls``
with the walls, in this order, "container", "hopper" (absent when ``geometry.hopper`` is None)
and "gate" (only with a hopper and ``geometry.gate.enabled``). SI units. Every planar quad is two
triangles; normals point into the particle domain.

Frame and shapes (L0, W0, H: container; L1, W1: orifice; theta: base angle; t = tan(theta))
    container: four vertical walls x = +-L0/2, y = +-W0/2 for z in [0, H]; without a hopper also
    a closed floor at z = 0. The top z = H is open.
    hopper: four walls at theta to the horizontal from the container's bottom edges at z = 0 down
    to a centred L1 x W1 orifice. The x-walls (at x = +-L0/2) need a drop h_x = (L0 - L1)/2 t to
    reach the orifice edge x = +-L1/2, the y-walls h_y = (W0 - W1)/2 t. The orifice is at
    z = -h, h = max(h_x, h_y). When h_x != h_y (a rectangular case) all four walls slope at theta
    down to z = -min(h_x, h_y); there the pair with the smaller drop has reached its orifice edge
    and continues as two vertical strips (trapezoids in x = +-L1/2 or y = +-W1/2) down to z = -h,
    while the other pair continues at theta (a parallelogram coplanar with its upper trapezoid).
    So every wall keeps the base angle and the orifice stays exactly L1 x W1; the vertical strips
    add the kink edges z = -min(h_x, h_y) (convex ridges seen from the particles). theta = 0 gives
    a flat floor at z = 0 with the L1 x W1 hole: four coplanar trapezoids round the hole.
    gate: the rectangle L1 x W1 at z = -h, exactly covering the opening and sharing its four rim
    edges with the hopper, so the hopper is closed while the gate is active.
"""

from __future__ import annotations

import math

import numpy as np

from polysq_cli.config.schema import Geometry
from polysq_cli.state.walls import DEFAULT_ANGLE_TOL, WallMesh, Walls

CONTAINER, HOPPER, GATE = "container", "hopper", "gate"

# Sides of a rectangular ring as (outward x, outward y); a quad's inward reference is
# (-sx, -sy, 1), which has a positive dot product with the inward normal of every generated wall
# (vertical, sloped at theta < 90 degrees, or flat).
_SIDES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def hopper_drops(geometry: Geometry) -> tuple[float, float]:
    """(h_x, h_y): the drop in m that the x-walls and the y-walls need at the base angle to reach
    the orifice edges; (0, 0) for a flat bottom or no hopper."""
    hop = geometry.hopper
    if hop is None or hop.base_angle_deg == 0.0:
        return 0.0, 0.0
    box = geometry.container
    t = math.tan(math.radians(hop.base_angle_deg))
    return 0.5 * (box.length - hop.orifice_length) * t, 0.5 * (box.width - hop.orifice_width) * t


def orifice_z(geometry: Geometry) -> float:
    """z of the orifice plane in m: -max(h_x, h_y) (0 for a flat bottom). ``ValueError`` when the
    geometry has no hopper and hence no orifice."""
    if geometry.hopper is None:
        raise ValueError("geometry.hopper is not set: the container has a closed floor and no "
                         "orifice")
    return 0.0 - max(hopper_drops(geometry))  # 0.0 - x: a flat bottom gives +0.0, not -0.0


def domain_bounds(geometry: Geometry, below: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box (lo, hi), each (3,) m, holding every wall: x in [-L0/2, L0/2], y in
    [-W0/2, W0/2], z from the orifice plane (or the floor, 0) to H. ``below`` >= 0 extends the
    box downwards, e.g. by ``cut_below_orifice`` for the discharge region."""
    if below < 0.0:
        raise ValueError(f"below must be >= 0, got {below}")
    box = geometry.container
    z0 = 0.0 if geometry.hopper is None else orifice_z(geometry)
    lo = np.array([-0.5 * box.length, -0.5 * box.width, z0 - below])
    hi = np.array([0.5 * box.length, 0.5 * box.width, box.height])
    return lo, hi


def build_walls(geometry: Geometry, weld_tol: float | None = None,
                angle_tol: float = DEFAULT_ANGLE_TOL) -> Walls:
    """Container, hopper and gate of ``geometry`` as one ``Walls`` (see the module docstring)."""
    box = geometry.container
    hop = geometry.hopper
    L0, W0, H = box.length, box.width, box.height
    meshes = [_loft(CONTAINER, [(L0 / 2, W0 / 2, H), (L0 / 2, W0 / 2, 0.0)])]
    if hop is None:
        meshes.append(_flat_rect(CONTAINER, L0 / 2, W0 / 2, 0.0))
        return Walls.concatenate(meshes, weld_tol=weld_tol, angle_tol=angle_tol)

    L1, W1 = hop.orifice_length, hop.orifice_width
    if not (L1 < L0 and W1 < W0):
        raise ValueError(f"the orifice {L1:g} x {W1:g} m must be smaller than the container's "
                         f"{L0:g} x {W0:g} m cross-section")
    h_x, h_y = hopper_drops(geometry)
    h = max(h_x, h_y)
    levels = [(L0 / 2, W0 / 2, 0.0)]
    if hop.base_angle_deg > 0.0:
        h_min = min(h_x, h_y)
        if h - h_min > 1e-12 * h:
            t = math.tan(math.radians(hop.base_angle_deg))
            levels.append((max(L1 / 2, L0 / 2 - h_min / t), max(W1 / 2, W0 / 2 - h_min / t),
                           -h_min))
    levels.append((L1 / 2, W1 / 2, -h))
    meshes.append(_loft(HOPPER, levels))
    if geometry.gate.enabled:
        meshes.append(_flat_rect(GATE, L1 / 2, W1 / 2, -h))
    return Walls.concatenate(meshes, weld_tol=weld_tol, angle_tol=angle_tol)


def _quad(p: np.ndarray, inward: np.ndarray) -> np.ndarray:
    """Two triangles (2, 3, 3) of the planar quad p (4, 3) given in cyclic order, wound so that
    their normals have a positive component along ``inward``."""
    tris = np.array([[p[0], p[1], p[2]], [p[0], p[2], p[3]]])
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]).sum(axis=0)
    if n @ inward < 0.0:
        tris = tris[:, ::-1]
    return tris


def _soup(name: str, tris: list[np.ndarray]) -> WallMesh:
    t = np.concatenate(tris).reshape(-1, 3)
    return WallMesh(name, t, np.arange(len(t), dtype=np.int64).reshape(-1, 3))


def _loft(name: str, levels: list[tuple[float, float, float]]) -> WallMesh:
    """The four side quads between consecutive centred rectangles (half-length, half-width, z)."""
    tris = []
    for (xa, ya, za), (xb, yb, zb) in zip(levels[:-1], levels[1:]):
        for sx, sy in _SIDES:
            if sx:
                p = [(sx * xa, -ya, za), (sx * xa, ya, za), (sx * xb, yb, zb), (sx * xb, -yb, zb)]
            else:
                p = [(-xa, sy * ya, za), (xa, sy * ya, za), (xb, sy * yb, zb), (-xb, sy * yb, zb)]
            tris.append(_quad(np.array(p, dtype=np.float64), np.array([-sx, -sy, 1.0])))
    return _soup(name, tris)


def _flat_rect(name: str, hx: float, hy: float, z: float) -> WallMesh:
    """Horizontal rectangle |x| <= hx, |y| <= hy at height z, normal +z (particles above)."""
    p = np.array([(-hx, -hy, z), (hx, -hy, z), (hx, hy, z), (-hx, hy, z)], dtype=np.float64)
    return _soup(name, [_quad(p, np.array([0.0, 0.0, 1.0]))])
