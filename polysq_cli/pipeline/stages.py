"""Packing and discharge stages (paper §5): the time loop, its events and stop conditions.

A stage advances the scene in chunks of steps between events (insertion, discharge count,
series row, trajectory frame, checkpoint), all scheduled on the step counter so that a resumed
run hits exactly the same steps. Writers and checkpoints run after the step counter advances.
"""

from __future__ import annotations

import math
import time as wallclock
from dataclasses import dataclass, field

import numpy as np

from polysq_cli.engine.forces import StepStats
from polysq_cli.engine.scene import Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.kernels.integrate import kinetic_energy
from polysq_cli.pipeline.insertion import Box, insert_batch
from polysq_cli.state.particles import ACTIVE, DISCHARGED, WAITING

SERIES_COLUMNS = ["time_s", "step", "n_active", "n_waiting", "n_discharged",
                  "kinetic_energy_j", "max_speed_m_s", "contacts", "wall_contacts",
                  "newton_failures", "newton_iterations", "rebuilds", "max_overlap_ratio"]
DISCHARGE_COLUMNS = ["time_s", "discharged_mass_kg", "discharged_fraction", "n_discharged"]


def every(interval: float, dt: float) -> int:
    """An event period in whole steps (at least one)."""
    return max(1, int(round(interval / dt)))


@dataclass
class Counters:
    """Stage counters that a checkpoint must restore (JSON-serialisable)."""

    start_step: int = 0
    newton_failures: int = 0
    newton_iterations: int = 0
    quiet_since_step: int = -1  # packing: first step of the current run of rest
    last_discharge_step: int = -1  # discharge: step of the last discharged particle
    discharged_mass: float = 0.0
    bed_mass: float = 0.0
    finished: str = ""

    def as_dict(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, d: dict) -> "Counters":
        c = cls()
        c.__dict__.update(d)
        return c


@dataclass
class StageWriters:
    """Callbacks for output (set by the runner; tests may leave them empty)."""

    series: object | None = None      # .append(dict)
    frames: object | None = None      # .append(time, pos, quat, vel, omega, status)
    discharge: object | None = None   # .append(dict)
    checkpoint: object | None = None  # callable(scene, counters)
    progress: object | None = None    # callable(scene, counters, text)
    guard: object | None = None       # pipeline.guard.StateGuard (read-only checks)
    records: list = field(default_factory=list)  # discharge rows kept in memory for Q*


def _energy(scene: Scene) -> tuple[float, float, int]:
    p = scene.particles
    active = p.status == ACTIVE
    t, r = kinetic_energy(p.vel, p.quat, p.angmom, p.mass, p.inertia, active)
    n = int(active.sum())
    vmax = float(np.sqrt((p.vel[active] ** 2).sum(axis=1)).max()) if n else 0.0
    return t + r, vmax, n


def _series_row(scene: Scene, counters: Counters, stats: StepStats) -> dict:
    e, vmax, n = _energy(scene)
    p = scene.particles
    return dict(time_s=scene.time, step=scene.step, n_active=n,
                n_waiting=int((p.status == WAITING).sum()),
                n_discharged=int((p.status == DISCHARGED).sum()), kinetic_energy_j=e,
                max_speed_m_s=vmax, contacts=stats.contacts, wall_contacts=stats.wall_contacts,
                newton_failures=counters.newton_failures,
                newton_iterations=counters.newton_iterations,
                rebuilds=scene.contacts.rebuilds, max_overlap_ratio=stats.max_overlap_ratio)


def _frame(scene: Scene, writers: StageWriters) -> None:
    if writers.frames is not None:
        p = scene.particles
        writers.frames.append(scene.time, p.pos, p.quat, p.vel, p.omega, p.status)


def _output_periods(output, dt: float) -> dict:
    """Step periods of the events every stage has: series rows, frames, checkpoints."""
    return dict(series=every(output.series_interval, dt), frame=every(output.frame_interval, dt),
                checkpoint=every(output.checkpoint_interval, dt))


def _progress(scene: Scene, counters: Counters, writers: StageWriters, text: str,
              done_fraction: float) -> None:
    """Report to the progress display; ``done_fraction`` bounds how far the stage has got (the
    packing may settle before its time limit, so its estimate is an upper bound)."""
    if writers.progress is not None:
        writers.progress(scene, counters, text, min(max(done_fraction, 0.0), 1.0))


def _output_event(kind: str, scene: Scene, counters: Counters, writers: StageWriters) -> None:
    """The events every stage shares: trajectory frames and checkpoints."""
    if kind == "frame":
        _frame(scene, writers)
    elif kind == "checkpoint" and writers.checkpoint is not None:
        writers.checkpoint(scene, counters)


def _run_loop(scene: Scene, counters: Counters, writers: StageWriters, periods: dict,
              on_event, done) -> None:
    """Advance until ``done(scene, counters)``; ``on_event(kind)`` runs at each event step.

    Forces are evaluated afresh only at the very first step of a run: a resumed stage, or a stage
    that continues the previous one, starts from the forces stored with the state (a second
    evaluation would advance the tangential springs twice and break bit-identical resumes).
    """
    guard = writers.guard
    stop_overlap = math.inf
    if guard is not None:
        periods = dict(periods, guard=guard.period)
        stop_overlap = guard.max_overlap_ratio

    stats = prime(scene) if scene.step == 0 else StepStats()
    if guard is not None:
        guard.check(scene)
    while True:
        step = scene.step
        nxt = min(((step // k) + 1) * k for k in periods.values())
        try:
            # The steps up to the next event in one kernel call; it returns early after a step
            # whose overlap the guard refuses.
            stats = advance(scene, nxt - step, stop_overlap=stop_overlap)
        except ValueError:
            if guard is not None:
                guard.check(scene)  # a non-finite state raises GuardStop with a diagnosis
            raise
        counters.newton_failures += stats.total_newton_failures
        counters.newton_iterations += stats.total_newton_iterations
        if guard is not None:
            guard.newton_failures = counters.newton_failures
            guard.after_step(scene, stats)
        for kind, k in periods.items():
            if scene.step % k == 0:
                if kind == "guard":
                    guard.check(scene)
                else:
                    on_event(kind, stats)
        if done(scene, counters):
            if scene.step % periods["frame"]:
                _frame(scene, writers)  # the last frame is the final state
            return


def run_packing(scene: Scene, stage, box: Box, rng: np.random.Generator, counters: Counters,
                writers: StageWriters, output) -> Counters:
    """Insert all particles in batches and let them settle (paper Fig. 9).

    Stops when nothing waits and the kinetic energy per particle and the largest speed stay
    below the thresholds for ``settle_time`` ("settled"), or at ``max_time`` ("time limit").
    """
    dt = scene.dt
    stop = stage.stop
    periods = dict(insert=every(stage.insertion.interval, dt), **_output_periods(output, dt))
    settle_steps = every(stop.settle_time, dt)
    max_steps = counters.start_step + every(stop.max_time, dt)
    if scene.step == counters.start_step and not (scene.particles.status == ACTIVE).any():
        insert_batch(scene, rng, box, stage.insertion.batch_size, stage.insertion.max_attempts)
        _frame(scene, writers)

    def on_event(kind, stats):
        if kind == "insert":
            insert_batch(scene, rng, box, stage.insertion.batch_size,
                         stage.insertion.max_attempts)
        elif kind == "series":
            row = _series_row(scene, counters, stats)
            if writers.series is not None:
                writers.series.append(row)
            n = max(row["n_active"], 1)
            calm = (row["n_waiting"] == 0 and row["kinetic_energy_j"] / n
                    < stop.kinetic_energy_per_particle and row["max_speed_m_s"] < stop.max_speed)
            if calm and counters.quiet_since_step < 0:
                counters.quiet_since_step = scene.step
            elif not calm:
                counters.quiet_since_step = -1
            _progress(scene, counters, writers, f"{row['n_active']} inserted, KE/particle "
                                                f"{row['kinetic_energy_j'] / n:.2e} J",
                      (scene.step - counters.start_step) / (max_steps - counters.start_step))
        else:
            _output_event(kind, scene, counters, writers)

    def done(sc, c):
        if c.quiet_since_step >= 0 and sc.step - c.quiet_since_step >= settle_steps:
            c.finished = "settled"
        elif sc.step >= max_steps:
            c.finished = "time limit"
        return bool(c.finished)

    _run_loop(scene, counters, writers, periods, on_event, done)
    return counters


@dataclass(frozen=True)
class FlowRate:
    q_star: float        # kg/s
    window: tuple[float, float]  # discharged fractions
    t_window: tuple[float, float]  # s
    r2: float
    points: int


def flow_rate(records: list[dict], window: tuple[float, float]) -> FlowRate:
    """Q*: slope of a least-squares line through discharged mass against time over the rows
    whose discharged fraction lies in ``window``; NaN when fewer than 3 rows fall in it."""
    t = np.array([r["time_s"] for r in records])
    m = np.array([r["discharged_mass_kg"] for r in records])
    f = np.array([r["discharged_fraction"] for r in records])
    sel = (f >= window[0]) & (f <= window[1])
    if sel.sum() < 3:
        return FlowRate(math.nan, window, (math.nan, math.nan), math.nan, int(sel.sum()))
    slope, icept = np.polyfit(t[sel], m[sel], 1)
    resid = m[sel] - (slope * t[sel] + icept)
    ss = float(((m[sel] - m[sel].mean()) ** 2).sum())
    r2 = 1.0 - float((resid**2).sum()) / ss if ss > 0 else math.nan
    return FlowRate(float(slope), window, (float(t[sel][0]), float(t[sel][-1])), r2,
                    int(sel.sum()))


def run_discharge(scene: Scene, stage, z_cut: float, counters: Counters, writers: StageWriters,
                  output) -> Counters:
    """Open the gate; count particles whose mass centre falls below ``z_cut`` as discharged and
    remove them. Stops at the discharged fraction, at ``max_time``, or when nothing has been
    discharged for ``jam_time`` ("jammed")."""
    p = scene.particles
    dt = scene.dt
    stop = stage.stop
    if scene.walls is not None and "gate" in scene.walls.names:
        scene.walls.set_active("gate", False)
    if counters.bed_mass == 0.0:
        counters.bed_mass = float(p.mass[p.status == ACTIVE].sum())
        counters.last_discharge_step = scene.step
        rec = dict(time_s=0.0, discharged_mass_kg=0.0, discharged_fraction=0.0, n_discharged=0)
        writers.records.append(rec)
        if writers.discharge is not None:
            writers.discharge.append(rec)
    periods = dict(record=every(stage.record_interval, dt), **_output_periods(output, dt))
    jam_steps = every(stop.jam_time, dt)
    max_steps = counters.start_step + every(stop.max_time, dt)

    def on_event(kind, stats):
        if kind == "record":
            out = np.flatnonzero((p.status == ACTIVE) & (p.pos[:, 2] < z_cut))
            if out.size:
                p.status[out] = DISCHARGED
                p.vel[out] = 0.0
                p.angmom[out] = 0.0
                counters.discharged_mass += float(p.mass[out].sum())
                counters.last_discharge_step = scene.step
            rec = dict(time_s=(scene.step - counters.start_step) * dt,
                       discharged_mass_kg=counters.discharged_mass,
                       discharged_fraction=counters.discharged_mass / counters.bed_mass,
                       n_discharged=int((p.status == DISCHARGED).sum()))
            writers.records.append(rec)
            if writers.discharge is not None:
                writers.discharge.append(rec)
        elif kind == "series":
            row = _series_row(scene, counters, stats)
            if writers.series is not None:
                writers.series.append(row)
            frac = counters.discharged_mass / counters.bed_mass
            _progress(scene, counters, writers, f"{row['n_discharged']} discharged, {frac:.1%}",
                      max(frac / stop.discharged_fraction,
                          (scene.step - counters.start_step) / (max_steps - counters.start_step)))
        else:
            _output_event(kind, scene, counters, writers)

    def done(sc, c):
        if c.discharged_mass >= stop.discharged_fraction * c.bed_mass * (1 - 1e-12):
            c.finished = "discharged"
        elif sc.step - c.last_discharge_step >= jam_steps:
            c.finished = "jammed"
        elif sc.step >= max_steps:
            c.finished = "time limit"
        return bool(c.finished)

    _run_loop(scene, counters, writers, periods, on_event, done)
    return counters
