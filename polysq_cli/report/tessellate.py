"""Triangle meshes of poly-superquadric particles, for pictures and VTK export (NumPy only).

Contract
--------
``shape_mesh(semi_axes, n1, n2, resolution)`` gives one closed, watertight, outward-oriented
triangle mesh of a shape in its own **geometric frame** (origin O at the meeting point of the
eight octants, axes of the semi-axes), with exact outward unit normals at the vertices.
``place_meshes`` copies such meshes into the world for N particles from the trajectory state
(``pos`` = mass centre G, ``quat`` = principal frame -> world) and the static shape tables
(``centroid`` = x_c, offset of G from O in the shape frame; ``q_principal`` = V_P, principal ->
shape frame), with exactly the pose of ``kernels.pose.geometric_pose``:
A_geo = A(quat) V_P^T (shape frame -> world) and X_O = X_G - A_geo x_c.

Surface
-------
The body is {x : g(x) <= 1} with the gauge of ``kernels.shapefn``:
g = ((|x/a|^n2 + |y/b|^n2)^(n1/n2) + |z/c|^n1)^(1/n1), a = rx+ or rx- by the sign of x, and so
on (n2 shapes the x-y cross-section, n1 the profile along z). g is positively homogeneous of
degree one, so for any direction d the surface point on the ray from O is d / g(d). The mesh is a
cube-sphere projected that way: the surface of the lattice cube [-r, r]^3 (r = ``resolution``
cells per octant edge, so 2r per cube face edge), warped equiangularly (lattice coordinate i ->
tan(pi/4 i/r)) and projected radially onto the body. Why this and not the (eta, omega) angle
parametrisation: it has no poles (no degenerate triangles), vertices shared between cube faces
are welded by their integer lattice key, so the mesh is watertight by construction, and the
octant planes x = 0, y = 0, z = 0 are lattice lines, so every triangle lies in one octant and the
jumps of curvature across the octant planes fall on mesh edges. Each lattice quad is split along
the diagonal that folds outwards; all vertices lie on the convex body, so the mesh is a convex
inscribed polyhedron: its volume is a little smaller than the body's and converges as O(r^-2).

Sizes: 24 r^2 + 2 vertices and 48 r^2 triangles per particle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_RESOLUTION = 4
"""Cells per octant edge: 386 vertices, 768 triangles per particle; the mesh volume is about 2 %
short of the body's (0.5 % at resolution 8)."""

# Floor of S = u^n2 + v^n2 on the z axis, as in kernels.shapefn: S^(n1/n2 - 1) would be inf * 0.
_S_FLOOR = 1e-150


@dataclass(frozen=True)
class SurfaceMesh:
    """A closed triangle mesh of one shape in its geometric frame.

    Attributes
    ----------
    vertices : (V, 3) float64, m, shape frame, on the surface (gauge = 1).
    triangles : (T, 3) int64, vertex indices, counter-clockwise seen from outside.
    normals : (V, 3) float64, unit outward surface normals at the vertices, shape frame.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray


@dataclass(frozen=True)
class ParticleMeshes:
    """The meshes of N particles placed in the world, concatenated particle by particle.

    Attributes
    ----------
    vertices : (P, 3) float64, m, world frame.
    normals : (P, 3) float64, unit outward vertex normals, world frame.
    triangles : (T, 3) int64, indices into ``vertices``, counter-clockwise seen from outside.
    vertex_owner : (P,) int64, row of the particle (in the arrays given to ``place_meshes``).
    triangle_owner : (T,) int64, the same per triangle.
    """

    vertices: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray
    vertex_owner: np.ndarray
    triangle_owner: np.ndarray


def _octant_axes(p: np.ndarray, semi) -> np.ndarray:
    """(V, 3) semi-axes (a, b, c) of the octant of each local point, ties to the + side like
    ``kernels.shapefn.octant_axes``."""
    semi = np.asarray(semi, dtype=np.float64)
    return np.where(p >= 0.0, semi[[0, 2, 4]], semi[[1, 3, 5]])


def gauge(points, semi_axes, n1: float, n2: float) -> np.ndarray:
    """Gauge g of a poly-superquadric at local points (dimensionless; 1 on the surface).

    Parameters
    ----------
    points : (V, 3) float64, m, shape frame.
    semi_axes : (6,) rx+, rx-, ry+, ry-, rz+, rz-, m.
    n1, n2 : blockiness (n2: x-y cross-section, n1: profile along z).
    """
    p = np.asarray(points, dtype=np.float64)
    u = np.abs(p) / _octant_axes(p, semi_axes)
    S = u[:, 0] ** n2 + u[:, 1] ** n2
    return (S ** (n1 / n2) + u[:, 2] ** n1) ** (1.0 / n1)


def gauge_gradient(points, semi_axes, n1: float, n2: float) -> np.ndarray:
    """(V, 3) gradient of the gauge at local points, 1/m, shape frame (``sq_gauge_grad``)."""
    p = np.asarray(points, dtype=np.float64)
    axes = _octant_axes(p, semi_axes)
    u = np.abs(p) / axes
    sign = np.where(p >= 0.0, 1.0, -1.0)
    S = np.maximum(u[:, 0] ** n2 + u[:, 1] ** n2, _S_FLOOR)
    T = S ** (n1 / n2) + u[:, 2] ** n1
    k = T ** (1.0 / n1 - 1.0)
    q = S ** (n1 / n2 - 1.0)
    grad = np.empty_like(p)
    grad[:, 0] = k * q * u[:, 0] ** (n2 - 1.0)
    grad[:, 1] = k * q * u[:, 1] ** (n2 - 1.0)
    grad[:, 2] = k * u[:, 2] ** (n1 - 1.0)
    return grad * sign / axes


def _cube_sphere(r: int) -> tuple[np.ndarray, np.ndarray]:
    """Welded surface of the lattice cube [-r, r]^3: (V, 3) integer lattice points and (Q, 4)
    quads, counter-clockwise seen from outside."""
    side = 2 * r + 1
    grid = np.arange(-r, r + 1)
    uu, vv = np.meshgrid(grid, grid, indexing="ij")
    corner = (np.arange(side - 1)[:, None] * side + np.arange(side - 1)[None, :]).ravel()
    # Corners of each (u, v) cell, counter-clockwise in (u, v): normal along +e_axis.
    cells = np.stack([corner, corner + side, corner + side + 1, corner + 1], axis=1)
    points, quads = [], []
    for axis in range(3):
        for sign in (1, -1):
            p = np.empty((side * side, 3), dtype=np.int64)
            p[:, axis] = sign * r
            p[:, (axis + 1) % 3] = uu.ravel()
            p[:, (axis + 2) % 3] = vv.ravel()
            q = cells if sign > 0 else cells[:, ::-1]
            quads.append(q + len(points) * side * side)
            points.append(p)
    points = np.concatenate(points)
    key = ((points[:, 0] + r) * side + points[:, 1] + r) * side + points[:, 2] + r
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return points[first], inverse.ravel()[np.concatenate(quads)]


def shape_mesh(semi_axes, n1: float, n2: float,
               resolution: int = DEFAULT_RESOLUTION) -> SurfaceMesh:
    """Closed triangle mesh of a poly-superquadric in its geometric frame (module docstring).

    Parameters
    ----------
    semi_axes : (6,) rx+, rx-, ry+, ry-, rz+, rz-, m.
    n1, n2 : blockiness (n2: x-y cross-section, n1: profile along z), >= 2.
    resolution : cells per octant edge, >= 1 (24 r^2 + 2 vertices, 48 r^2 triangles).
    """
    r = int(resolution)
    if r < 1 or r != resolution:
        raise ValueError(f"resolution = {resolution!r}: must be an integer >= 1")
    semi = np.asarray(semi_axes, dtype=np.float64)
    lattice, quads = _cube_sphere(r)
    d = np.tan(0.25 * math.pi * lattice / r)
    vertices = d / gauge(d, semi, n1, n2)[:, None]
    grad = gauge_gradient(vertices, semi, n1, n2)
    normals = grad / np.linalg.norm(grad, axis=1, keepdims=True)

    # Split each quad (p0, p1, p2, p3) along p0-p2 when p3 lies inside the plane of (p0, p1, p2),
    # otherwise along p1-p3: the fold is then outwards and the polyhedron convex.
    p0, p1, p2, p3 = (vertices[quads[:, k]] for k in range(4))
    n012 = np.cross(p1 - p0, p2 - p0)
    diag02 = np.einsum("ij,ij->i", n012, p3 - p0) <= 0.0
    a = np.where(diag02[:, None], quads[:, [0, 1, 2]], quads[:, [0, 1, 3]])
    b = np.where(diag02[:, None], quads[:, [0, 2, 3]], quads[:, [1, 2, 3]])
    triangles = np.concatenate([a, b]).astype(np.int64)
    return SurfaceMesh(vertices=vertices, triangles=triangles, normals=normals)


def shape_meshes(semi_axes, blockiness, resolution: int = DEFAULT_RESOLUTION
                 ) -> list[SurfaceMesh]:
    """One mesh per row of the static shape tables.

    Parameters
    ----------
    semi_axes : (S, 6) m, the trajectory's ``static/semi_axes``.
    blockiness : (S, 2) (n1, n2), the trajectory's ``static/blockiness``.
    resolution : cells per octant edge.
    """
    semi_axes = np.atleast_2d(np.asarray(semi_axes, dtype=np.float64))
    blockiness = np.atleast_2d(np.asarray(blockiness, dtype=np.float64))
    return [shape_mesh(semi, n[0], n[1], resolution) for semi, n in zip(semi_axes, blockiness)]


def quat_to_matrix(quat) -> np.ndarray:
    """(N, 3, 3) body -> world rotation matrices of unit quaternions (N, 4) (w, x, y, z), the
    matrix of ``kernels.quat.quat_to_rot``."""
    q = np.atleast_2d(np.asarray(quat, dtype=np.float64))
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    R[:, 0, 1] = 2.0 * (x * y - w * z)
    R[:, 0, 2] = 2.0 * (x * z + w * y)
    R[:, 1, 0] = 2.0 * (x * y + w * z)
    R[:, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    R[:, 1, 2] = 2.0 * (y * z - w * x)
    R[:, 2, 0] = 2.0 * (x * z - w * y)
    R[:, 2, 1] = 2.0 * (y * z + w * x)
    R[:, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return R


def geometric_pose(pos, quat, shape_id, centroid, q_principal) -> tuple[np.ndarray, np.ndarray]:
    """Geometric origin and shape-frame rotation of each particle (``kernels.pose``).

    Parameters
    ----------
    pos : (N, 3) mass centres X_G, m, world.
    quat : (N, 4) (w, x, y, z), principal frame -> world.
    shape_id : (N,) int, row of the shape tables.
    centroid : (S, 3) x_c, offset of G from O, m, shape frame.
    q_principal : (S, 4) quaternion of V_P, principal -> shape frame.

    Returns
    -------
    origin : (N, 3) X_O = X_G - A_geo x_c, m, world.
    rot : (N, 3, 3) A_geo = A(quat) V_P^T, shape frame -> world.
    """
    shape_id = np.asarray(shape_id, dtype=np.int64)
    VP = quat_to_matrix(q_principal)[shape_id]
    A = quat_to_matrix(quat) @ np.transpose(VP, (0, 2, 1))
    c = np.asarray(centroid, dtype=np.float64).reshape(-1, 3)[shape_id]
    origin = np.asarray(pos, dtype=np.float64).reshape(-1, 3) - np.einsum("kij,kj->ki", A, c)
    return origin, A


def place_meshes(meshes: list[SurfaceMesh], shape_id, pos, quat, centroid,
                 q_principal) -> ParticleMeshes:
    """Meshes of N particles in the world (see ``geometric_pose`` for the arguments).

    ``meshes[s]`` is the mesh of shape row s; particle k gets ``meshes[shape_id[k]]`` moved to
    X_O + A_geo v. Output is in particle order, so ``vertex_owner`` is non-decreasing.
    """
    shape_id = np.asarray(shape_id, dtype=np.int64).ravel()
    n = shape_id.shape[0]
    origin, A = geometric_pose(pos, quat, shape_id, centroid, q_principal)
    nv = np.array([m.vertices.shape[0] for m in meshes], dtype=np.int64)[shape_id]
    nt = np.array([m.triangles.shape[0] for m in meshes], dtype=np.int64)[shape_id]
    v_off = np.concatenate([[0], np.cumsum(nv)])
    t_off = np.concatenate([[0], np.cumsum(nt)])
    vertices = np.empty((v_off[-1], 3))
    normals = np.empty((v_off[-1], 3))
    triangles = np.empty((t_off[-1], 3), dtype=np.int64)
    for s in np.unique(shape_id):
        mesh = meshes[s]
        rows = np.flatnonzero(shape_id == s)
        vi = v_off[rows][:, None] + np.arange(mesh.vertices.shape[0])
        ti = t_off[rows][:, None] + np.arange(mesh.triangles.shape[0])
        vertices[vi] = origin[rows, None, :] + np.einsum("kij,vj->kvi", A[rows], mesh.vertices)
        normals[vi] = np.einsum("kij,vj->kvi", A[rows], mesh.normals)
        triangles[ti] = mesh.triangles[None, :, :] + v_off[rows][:, None, None]
    return ParticleMeshes(vertices=vertices, normals=normals, triangles=triangles,
                          vertex_owner=np.repeat(np.arange(n), nv),
                          triangle_owner=np.repeat(np.arange(n), nt))


def volume_centroid(vertices, triangles) -> tuple[float, np.ndarray]:
    """Enclosed volume (m^3) and volume centroid (m) of a closed, outward-oriented triangle mesh,
    by the divergence theorem (signed tetrahedra from the coordinate origin)."""
    v = np.asarray(vertices, dtype=np.float64)
    t = np.asarray(triangles)
    p0, p1, p2 = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
    # Shift to the mean vertex first: world coordinates far from the origin would cancel badly.
    ref = v.mean(axis=0)
    p0, p1, p2 = p0 - ref, p1 - ref, p2 - ref
    vol = np.einsum("ij,ij->i", p0, np.cross(p1, p2)) / 6.0
    total = float(vol.sum())
    centroid = ref + (vol[:, None] * (p0 + p1 + p2)).sum(axis=0) / (4.0 * total)
    return total, centroid
