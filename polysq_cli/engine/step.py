"""Advance a scene in time: velocity Verlet with NO_SQUISH rotation (PHYSICS.md §8).

Each step: first half kick, drift and free rotations with the forces of the previous
evaluation; a new force evaluation at the half-step velocities; the second half kick.
"""

from __future__ import annotations

from polysq_cli.engine.forces import StepStats, compute_forces
from polysq_cli.engine.scene import Scene
from polysq_cli.kernels.integrate import integrate_first_half, integrate_second_half
from polysq_cli.state.particles import ACTIVE


def prime(scene: Scene) -> StepStats:
    """Forces of the initial state (needed before the first step)."""
    return compute_forces(scene)


def advance(scene: Scene, steps: int = 1, on_step=None) -> StepStats:
    """Advance ``steps`` steps; ``on_step(scene, stats)`` is called after each one."""
    p = scene.particles
    dt = scene.dt
    g = (float(scene.gravity[0]), float(scene.gravity[1]), float(scene.gravity[2]))
    stats = StepStats()
    for _ in range(steps):
        active = p.status == ACTIVE
        integrate_first_half(dt, p.pos, p.vel, p.quat, p.angmom, p.force, p.torque, p.mass,
                             p.inertia, active, g)
        stats = compute_forces(scene)
        integrate_second_half(dt, p.vel, p.angmom, p.force, p.torque, p.mass, active, g)
        scene.step += 1
        scene.time = scene.step * dt
        if on_step is not None:
            on_step(scene, stats)
    return stats
