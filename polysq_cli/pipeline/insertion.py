"""Random insertion without overlap (paper §5: bounding spheres decide, as in the paper).

Waiting particles are placed in index order at uniformly random positions in the insertion box
and uniformly random orientations, at rest; a candidate is kept when its bounding sphere clears
every active particle's and the box walls. Deterministic for a given generator state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polysq_cli.engine.scene import Scene
from polysq_cli.kernels.pose import geometric_pose
from polysq_cli.state.particles import ACTIVE, WAITING


@dataclass(frozen=True)
class Box:
    """Axis-aligned insertion region (m): lo and hi corners."""

    lo: np.ndarray
    hi: np.ndarray


def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniformly distributed unit quaternions (Shoemake), w >= 0."""
    u1, u2, u3 = rng.random((3, n))
    a = np.sqrt(1.0 - u1)
    b = np.sqrt(u1)
    q = np.stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                  b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)], axis=1)
    q[q[:, 0] < 0] *= -1.0
    return q


def insert_batch(scene: Scene, rng: np.random.Generator, box: Box, count: int,
                 max_attempts: int = 100, velocity=(0.0, 0.0, 0.0)) -> int:
    """Insert up to ``count`` waiting particles; returns how many were inserted.

    Each particle gets ``max_attempts`` random tries; a particle that finds no room ends the
    batch (the next batch tries again once the bed has fallen).
    """
    p = scene.particles
    waiting = np.flatnonzero(p.status == WAITING)[:count]
    if waiting.size == 0:
        return 0
    if scene.origin is None or scene.origin.shape[0] != p.n:
        scene.origin = np.zeros((p.n, 3))
        scene.rot = np.zeros((p.n, 9))
    geometric_pose(p.pos, p.quat, p.shape_id, scene.shapes.centroid, scene.shapes.q_principal,
                   scene.origin, scene.rot)
    active = np.flatnonzero(p.status == ACTIVE)
    radius = scene.shapes.r_bound[p.shape_id]
    centres = [scene.origin[active]]
    radii = [radius[active]]
    placed = 0
    for k in waiting:
        r = radius[k]
        lo = box.lo + r
        hi = box.hi - r
        if np.any(hi <= lo):
            break
        ok = False
        for _ in range(max_attempts):
            c = lo + (hi - lo) * rng.random(3)
            cs = np.concatenate(centres) if len(centres) > 1 else centres[0]
            rs = np.concatenate(radii) if len(radii) > 1 else radii[0]
            if cs.shape[0] == 0 or np.all(np.sum((cs - c) ** 2, axis=1) >= (rs + r) ** 2):
                ok = True
                break
        if not ok:
            break
        q = random_quaternions(rng, 1)[0]
        scene.place(int(k), c, q, vel=velocity)
        p.status[k] = ACTIVE
        centres = [cs, c[None]]
        radii = [rs, np.array([r])]
        placed += 1
    return placed
