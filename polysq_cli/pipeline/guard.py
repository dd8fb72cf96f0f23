"""Instability guard (``guard:`` in a case file): stop a run whose state has gone unphysical.

Checked while a stage runs, without changing it (the guard only reads the state, so a guarded run
gives the same numbers as an unguarded one):

* every step, the largest overlap of the force evaluation, against ``max_overlap`` × d_eq of the
  smaller body (the force evaluation reports it anyway, so this costs one comparison);
* when a step fails with ValueError (a NaN position makes the neighbour search refuse its
  input within one step), the scan below, so the run stops with a diagnosis, not a traceback;
* at the first check, the time step against ``max_time_step_ratio`` x the Rayleigh step;
* every ``check_interval``, one pass over the particles (``kernels.guard.scan_state``): a NaN or
  Inf anywhere in the state, a mass centre outside the wall meshes' bounding box widened by
  ``domain_margin`` bounding radii (open above: containers have no lid) or more than a bounding
  radius behind an infinite plane wall
  (a particle through a wall), a speed above ``max_speed`` (runaway kinetic energy), a speed at
  which a Hertz contact lasts fewer than ``min_contact_steps`` steps (a time step too coarse for
  the collisions: the contact of the fastest particle with its own kind, head on,
  PHYSICS.md §6), and a rise of the mechanical energy above ``max_energy_gain`` x M g d_eq
  (runaway energy, below).

The energy criterion (``kernels.guard.scan_energy``, at the same scans) tracks the kinetic
(translational + rotational) plus gravitational energy of the active particles. With dissipation
and fixed walls it can rise only by the release of contact spring energy, which is not counted
(bounded by the spring energy stored at a scan; ``max_energy_gain`` covers it). Successive scans
are compared over the particles active at both, so an insertion or a removal never looks like a
gain, and no scan is skipped when the active set changes: particles inserted since the last scan
sit in the insertion region (they have not yet touched the bed), those removed fell below the
orifice. The changes are accumulated as the rise above the lowest energy seen (a running minimum
across changing sets: rise <- max(0, rise + change)), so a gain spread over many scans adds up.
The criterion is off without gravity (no M g d_eq) and when a wall has a velocity (it does work
on the particles).

A stop raises ``GuardStop`` with a one-line diagnosis naming the stage, step, time, particles and
the likely cause; the runner writes a diagnostic checkpoint and the CLI exits with code 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from polysq_cli.config.derive import RESOLVED_CONTACT_STEPS, contact_duration
from polysq_cli.kernels.guard import (GUARD_ESCAPED, GUARD_NOT_FINITE, GUARD_TOO_FAST,
                                      scan_energy, scan_state)
from polysq_cli.kernels.law_params import P_ESTAR
from polysq_cli.pipeline.stages import every
from polysq_cli.state.particles import ACTIVE

# A time step above this fraction of the Rayleigh step is named as the likely cause.
RAYLEIGH_SUSPECT = 0.5
# The fraction suggested instead (the tested default is 0.15).
RAYLEIGH_SUGGEST = 0.2


class GuardStop(Exception):
    """The guard stopped the run; ``str()`` is the one-line diagnosis, ``details`` its data."""

    def __init__(self, message: str, details: dict):
        super().__init__(message)
        self.details = details


@dataclass
class StateGuard:
    stage: str
    dt: float
    rayleigh_step: float
    max_overlap_ratio: float   # overlap / r_eq of the smaller body (2 x the d_eq fraction)
    max_speed: float           # m/s
    lo: np.ndarray             # (3,) allowed box of mass centres, m
    hi: np.ndarray
    period: int                # steps between scans
    newton_failures: int = 0   # of the stage so far (set by the stage loop)
    max_energy_gain: float = math.inf  # of M g d_eq; inf: no energy criterion
    min_contact_steps: float = 0.0  # 0: no contact-resolution criterion
    max_time_step_ratio: float = math.inf  # of the Rayleigh step
    # The energy criterion's state: the rise above the running minimum (J) and when that minimum
    # was seen (s); the largest single-scan change and the largest rise seen, as fractions of
    # M g d_eq (diagnostics, read by benchmarks/bench_stress.py).
    energy_rise: float = 0.0
    energy_min_time: float = 0.0
    energy_step_max: float = 0.0
    energy_rise_max: float = 0.0
    _e_last: np.ndarray | None = field(default=None, repr=False)
    _e_now: np.ndarray | None = field(default=None, repr=False)
    _was_active: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def for_stage(cls, settings, scene, stage: str, rayleigh_step: float,
                  floor: float | None = None, fall_time: float = 0.0) -> "StateGuard | None":
        """The guard of one stage, or None when ``settings.enabled`` is false. In a discharge,
        particles fall below the walls until the next count removes those below ``floor`` (m),
        every ``fall_time`` (s): the allowed box then reaches that far down."""
        if not settings.enabled:
            return None
        r = float(scene.shapes.r_bound.max()) if scene.shapes.r_bound.size else 0.0
        margin = settings.domain_margin * r
        if scene.walls is not None and scene.walls.vertices.shape[0]:
            lo = scene.walls.vertices.min(axis=0) - margin
            hi = scene.walls.vertices.max(axis=0) + margin
        else:
            lo = np.full(3, -np.inf)
            hi = np.full(3, np.inf)
        max_speed = settings.max_speed
        if max_speed is None:
            height = float(hi[2] - lo[2]) if np.isfinite(hi[2] - lo[2]) else 1.0
            g = float(np.linalg.norm(scene.gravity))
            wall_speed = float(np.abs(scene.walls.velocity).max()) \
                if scene.walls is not None and scene.walls.velocity.size else 0.0
            max_speed = max(3.0 * (math.sqrt(2.0 * g * height) + wall_speed), 1.0)
        if floor is not None:
            lo[2] = min(lo[2], floor - max_speed * fall_time - margin)
        # Containers are open at the top: a particle thrown above the walls has not gone
        # through one (the speed limit still bounds it).
        hi[2] = np.inf
        # Energy is pumped in by a wall with a velocity, and has no scale without gravity.
        moving = any(w is not None and w.velocity.size and bool(np.any(w.velocity != 0.0))
                     for w in (scene.walls, scene.planes))
        gain = settings.max_energy_gain \
            if np.any(scene.gravity != 0.0) and not moving else math.inf
        return cls(stage, scene.dt, rayleigh_step, 2.0 * settings.max_overlap, max_speed,
                   lo, hi, every(settings.check_interval, scene.dt), max_energy_gain=gain,
                   min_contact_steps=settings.min_contact_steps,
                   max_time_step_ratio=settings.max_time_step_ratio)

    # ------------------------------------------------------------------ checks
    def after_step(self, scene, stats) -> None:
        """The per-step check: the largest overlap of the step's force evaluation (``stats``)."""
        if stats.max_overlap_ratio > self.max_overlap_ratio:
            share = 0.5 * stats.max_overlap_ratio
            if stats.worst_j >= 0:
                what = f"particles {stats.worst_i} and {stats.worst_j} overlap"
                ids = [stats.worst_i, stats.worst_j]
            else:
                what = f"particle {stats.worst_i} overlaps wall '{stats.worst_wall}'"
                ids = [stats.worst_i]
            self._stop(scene, "overlap", f"{what} by {share:.0%} of d_eq (guard.max_overlap = "
                                         f"{0.5 * self.max_overlap_ratio:.3g})", ids,
                       overlap_fraction=share)

    def check(self, scene) -> None:
        """The periodic scan: non-finite state, escaped particles, runaway speeds, unresolved
        collisions and runaway energy."""
        if self.dt > self.max_time_step_ratio * self.rayleigh_step:
            self._stop(scene, "time step", "the time step is above guard.max_time_step_ratio = "
                                           f"{self.max_time_step_ratio:g} x the Rayleigh step",
                       [])
        p = scene.particles
        active = p.status == ACTIVE
        code, k, value, fastest, top = scan_state(p.pos, p.vel, p.quat, p.angmom, active,
                                                  self.lo, self.hi, self.max_speed)
        if code == GUARD_NOT_FINITE:
            self._stop(scene, "not finite", f"particle {k} has a non-finite position, velocity "
                                            "or orientation", [k])
        if code == GUARD_ESCAPED:
            d = int(value)
            axis = "xyz"[d]
            self._stop(scene, "escaped",
                       f"particle {k} left the walls' box ({axis} = {p.pos[k, d]:.4g} m, allowed "
                       f"{self.lo[d]:.4g} to {self.hi[d]:.4g} m): it went through a wall", [k])
        self._check_planes(scene, active)
        if code == GUARD_TOO_FAST:
            self._stop(scene, "too fast", f"particle {k} moves at {top:.3g} m/s "
                                          f"(guard.max_speed = {self.max_speed:.3g} m/s): "
                                          "runaway kinetic energy", [k], speed=top)
        self._check_contact_steps(scene, fastest, top)
        self._check_energy(scene, active)

    def _check_contact_steps(self, scene, k: int, speed: float) -> None:
        """Collisions the step cannot resolve: a head-on Hertz contact of particle k (the
        fastest) with a body of its own kind at ``speed`` lasts t_c = 2.87 (m*^2 / (R* E*^2
        v))^(1/5), m* = m / 2, R* = r_eq / 2 (PHYSICS.md §6); fewer than ``min_contact_steps``
        steps of it stop the run."""
        if not (self.min_contact_steps > 0.0 and k >= 0 and speed > 0.0):
            return
        p = scene.particles
        mat = int(p.material_id[k])
        e_star = float(scene.pair_params[mat, mat, P_ESTAR])
        t_c = contact_duration(0.5 * float(p.mass[k]), 0.5 * float(p.r_eq[k]), e_star, speed)
        steps = t_c / self.dt
        if steps < self.min_contact_steps:
            self._stop(scene, "contact steps",
                       f"particle {k} moves at {speed:.3g} m/s, where a Hertz contact lasts "
                       f"{t_c:.3g} s = {steps:.3g} steps (guard.min_contact_steps = "
                       f"{self.min_contact_steps:g}): the time step cannot resolve the "
                       f"collisions (dt <= {t_c / RESOLVED_CONTACT_STEPS:.2g} s gives "
                       f"{RESOLVED_CONTACT_STEPS} steps)", [k],
                       speed=speed, contact_steps=steps)

    def _check_energy(self, scene, active) -> None:
        """Runaway energy: the rise above the lowest mechanical energy seen, over the particles
        active at successive scans, against ``max_energy_gain`` x their M g d_eq."""
        if not math.isfinite(self.max_energy_gain):
            return
        p = scene.particles
        if self._e_last is None or self._e_last.shape[0] != p.n:
            self._e_last = np.zeros(p.n)
            self._e_now = np.zeros(p.n)
            self._was_active = np.zeros(p.n, bool)
        change, weight, top, top_kinetic = scan_energy(
            p.pos, p.vel, p.quat, p.angmom, p.mass, p.inertia, p.r_eq, scene.gravity, active,
            self._was_active, self._e_last, self._e_now)
        self._e_last, self._e_now = self._e_now, self._e_last
        self._was_active[:] = active
        if weight <= 0.0:
            return
        if self.energy_rise + change <= 0.0:
            self.energy_rise = 0.0
            self.energy_min_time = float(scene.time)
        else:
            self.energy_rise += change
        self.energy_step_max = max(self.energy_step_max, change / weight)
        share = self.energy_rise / weight
        self.energy_rise_max = max(self.energy_rise_max, share)
        if share > self.max_energy_gain:
            self._stop(scene, "energy gain",
                       f"the kinetic + gravitational energy rose by {self.energy_rise:.3g} J = "
                       f"{share:.3g} x M g d_eq since its lowest value at t = "
                       f"{self.energy_min_time:.6g} s (guard.max_energy_gain = "
                       f"{self.max_energy_gain:.3g}); particle {top} has the largest kinetic "
                       f"energy ({top_kinetic:.3g} J): runaway energy", [top],
                       energy_rise_j=self.energy_rise, energy_rise_fraction=share,
                       kinetic_energy_j=top_kinetic)

    def _check_planes(self, scene, active) -> None:
        """Infinite plane walls have no box: a mass centre more than a bounding radius behind
        an active plane went through it."""
        pl = scene.planes
        if not pl.point.shape[0] or not active.any():
            return
        p = scene.particles
        rows = np.flatnonzero(active)
        depth = np.einsum("kpd,pd->kp", p.pos[rows, None, :] - pl.point[None], pl.normal)
        depth = np.where(pl.active[None], depth, np.inf)
        reach = scene.shapes.r_bound[p.shape_id[rows]][:, None]
        behind = depth < -reach
        if behind.any():
            k, w = np.argwhere(behind)[0]
            self._stop(scene, "escaped", f"particle {rows[k]} is {-depth[k, w]:.3g} m behind "
                                         f"plane wall {w}: it went through the wall", [rows[k]])

    # ------------------------------------------------------------------ diagnosis
    def likely_cause(self) -> str:
        ratio = self.dt / self.rayleigh_step if self.rayleigh_step > 0 else math.inf
        if ratio > RAYLEIGH_SUSPECT:
            return (f"likely cause: time step {self.dt:.2g} s is {ratio:.2g} x the Rayleigh step "
                    f"{self.rayleigh_step:.2g} s; try time_step.rayleigh_fraction <= "
                    f"{RAYLEIGH_SUGGEST} (dt <= {RAYLEIGH_SUGGEST * self.rayleigh_step:.2g} s)")
        if self.newton_failures:
            return (f"likely cause: {self.newton_failures} contact solves did not converge; try "
                    "a smaller time step or a larger solver.newton_max_iterations")
        return (f"the time step is {ratio:.2g} x the Rayleigh step; check the materials "
                "(youngs_modulus, restitution) and the shapes, or raise the guard limit if this "
                "state is intended")

    def _stop(self, scene, kind: str, what: str, ids: list[int], **extra) -> None:
        message = (f"{self.stage}: step {scene.step} (t = {scene.time:.6g} s): {what}; "
                   f"{self.likely_cause()}")
        details = dict(stage=self.stage, kind=kind, step=int(scene.step),
                       time_s=float(scene.time), particles=[int(i) for i in ids],
                       dt_s=self.dt, rayleigh_step_s=self.rayleigh_step,
                       newton_failures=self.newton_failures, message=message, **extra)
        raise GuardStop(message, details)
