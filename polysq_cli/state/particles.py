"""Particle state as a structure of arrays (DESIGN.md §3).

Positions are mass centres; ``quat`` rotates the principal frame to the world; rotation is
carried as the world angular momentum ``angmom`` (NO_SQUISH, PHYSICS.md §8), ``omega`` is
derived from it each step for the contact law. SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

# status codes
ACTIVE = 0
WAITING = 1  # not inserted yet
DISCHARGED = 2


@dataclass
class Particles:
    pos: np.ndarray       # (N, 3) m, mass centre
    vel: np.ndarray       # (N, 3) m/s
    quat: np.ndarray      # (N, 4) principal -> world, (w, x, y, z)
    angmom: np.ndarray    # (N, 3) kg m^2/s, world, about the mass centre
    omega: np.ndarray     # (N, 3) rad/s, world (derived from angmom)
    force: np.ndarray     # (N, 3) N, total of the current step
    torque: np.ndarray    # (N, 3) N m, about the mass centre
    mass: np.ndarray      # (N,) kg
    inertia: np.ndarray   # (N, 3) kg m^2, principal moments
    r_eq: np.ndarray      # (N,) m, volume-equivalent radius (R* of the contact law)
    shape_id: np.ndarray  # (N,) int64
    material_id: np.ndarray  # (N,) int64
    status: np.ndarray    # (N,) int64, ACTIVE / WAITING / DISCHARGED

    @classmethod
    def empty(cls, n: int) -> "Particles":
        quat = np.zeros((n, 4))
        quat[:, 0] = 1.0
        return cls(pos=np.zeros((n, 3)), vel=np.zeros((n, 3)), quat=quat,
                   angmom=np.zeros((n, 3)), omega=np.zeros((n, 3)), force=np.zeros((n, 3)),
                   torque=np.zeros((n, 3)), mass=np.zeros(n), inertia=np.zeros((n, 3)),
                   r_eq=np.zeros(n), shape_id=np.zeros(n, np.int64),
                   material_id=np.zeros(n, np.int64), status=np.full(n, ACTIVE, np.int64))

    @property
    def n(self) -> int:
        return self.pos.shape[0]

    @property
    def active(self) -> np.ndarray:
        return self.status == ACTIVE

    def arrays(self) -> dict[str, np.ndarray]:
        """All arrays by name (for checkpoints)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
