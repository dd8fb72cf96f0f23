"""Advance a scene in time: velocity Verlet with NO_SQUISH rotation (PHYSICS.md §8).

Each step: first half kick, drift and free rotations with the forces of the previous
evaluation; a new force evaluation at the half-step velocities; the second half kick. The steps
run inside one jitted kernel between events (``engine.forces.advance``).
"""

from __future__ import annotations

from polysq_cli.engine.forces import StepStats, advance, compute_forces
from polysq_cli.engine.scene import Scene

__all__ = ["StepStats", "advance", "prime"]


def prime(scene: Scene) -> StepStats:
    """Forces of the initial state (needed before the first step)."""
    return compute_forces(scene)
