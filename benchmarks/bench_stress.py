"""Stress matrix: numerical stability of the solver, one row per scenario (issue 8, part 2).

    .venv/bin/python benchmarks/bench_stress.py [--quick] [--only dt,shape,impact,pile,mix,nan]
        [--pile-steps 1000000] [--threads 1]

Every scenario runs the production step (``engine.step.advance``) with the instability guard of
the stages (``pipeline.guard.StateGuard`` with the default ``config.schema.Guard()``:
``after_step`` every step, ``check`` every ``guard.period`` steps) and is classified as

* ``stable``: ran to the end, every check below passed;
* ``guarded stop``: the guard raised ``GuardStop`` (its kind is given);
* ``warned``: an elastic landing of a flat-faced body whose only fault is an energy error above
  the tolerance, at a step above the one ``polysq validate`` advises for such bodies; validate
  warns of this case before a run (``flat_landing_error``), and the matrix reruns it at the
  advised step, where it must be stable;
* ``FAILURE``: a crash (any other exception), a hang (a scenario past its wall-clock budget), a
  NaN / Inf that the guard did not stop, tunnelling (a mass centre on the wrong side of a wall,
  or a wall point inside a body with no contact reported), an energy gain beyond the tolerances
  below, or a wrong answer (a pile at rest drifting or creeping, an impact that does not
  rebound).

Columns: ``newton fail`` is Newton failures per contact evaluation: the failures counted by the
step (``StepStats.newton_failures``: particle pairs and mesh walls) over the narrow-phase
evaluations, i.e. the particle pairs whose bounding spheres overlap (status other than
ST_SEPARATED after the step) plus the wall contacts, summed over all steps.
``energy`` is what ``energy(scene)`` measures: translational plus rotational kinetic energy, the
gravitational potential energy and the elastic Hertz energy 8/15 E* sqrt(R*) delta^(5/2) of the
normal springs of every contact (particle pairs, planes, mesh faces/edges/vertices); the
tangential spring energy is not included (it is zero for the elastic cases, which have no
friction). Energies are scaled by M g d_eq (weight of all particles times one volume-equivalent
diameter) under gravity, by the initial kinetic energy without.
For elastic cases (restitution 1, no friction, no rolling friction, a closed system) ``energy``
is the largest |E(t) - E(0)| / scale; for dissipative cases it is the largest rise of E above its
running minimum, max_t (E(t) - min_{s <= t} E(s)) / scale, which must stay below ``RISE_TOL``.
For impacts it is (E_after - E_before) / E_before, with the particle apart from the wall before
and after (no elastic energy to count). Energies are sampled every ``energy_every`` steps.
``guard rise`` (in the note of runs under gravity) is the guard's own energy criterion as it
stood at the end: the largest rise of the kinetic + gravitational energy (no spring energy)
above its lowest value at the guard's checks, and in brackets the largest change between two
checks, both / M g d_eq (``StateGuard.energy_rise_max``, ``energy_step_max``).

Scenarios (d_eq = 5 mm, E = 5e8 Pa, nu = 0.25, rho = 2500 kg/m^3, Rayleigh step 3.027e-5 s;
dissipative: restitution 0.5, friction 0.3, tangential damping 0.3):

* ``dt``: a 27-body cube-like bed (n = 6) settling from a loose lattice into a mesh box, for
  dt = 0.05 .. 1.5 (and 3, 6) x the Rayleigh step, dissipative and elastic; a sphere bed,
  elastic, at 0.05 .. 1.5 (its contact force is the exact gradient of the Hertz energy, so its
  energy error is the integrator's alone). Above ``guard.max_time_step_ratio`` (1) the default
  guard stops a bed at its first check;
* ``shape``: the same bed for blockiness n = 2 .. 10 (n = 2 also forced through the superquadric
  kernel), ellipsoids and cylinders of aspect ratio 1:2 and 1:5 (prolate and oblate), the pebble,
  the hemisphere sliver (preset "hemisphere", rx- = r0 / 600), at 0.15 x Rayleigh;
* ``impact``: a sphere, cube-like (n = 6 and 10), pebble and hemisphere body at 1, 3 and 10 m/s
  onto the face, an edge and a corner of a fixed 20 mm mesh block (and onto an analytic plane),
  no gravity, one random orientation, elastic and
  dissipative: no tunnelling (the mass centre never enters the block, no wall point inside the
  body without a reported contact, the body leaves the wall), rebound energy not above the
  impact energy. An elastic impact of a flat-faced body that fails on its energy alone (the
  one-point contact's flat-landing error, which ``polysq validate`` warns of) is run again at
  the step validate advises, ``config.checks.FLAT_FRACTION`` x the Rayleigh step;
* ``pile``: an 18-body cube-like pile (friction 0.5, rolling friction 0.05) settled at rest in a
  box, then ``--pile-steps`` steps: no drift of the centre of mass (< 1e-3 d_eq), no creep
  (largest speed below 1e-4 m/s), kinetic energy not growing; and the same pile without rolling
  friction (it keeps rocking: only the energy is checked);
* ``mix``: four each of sphere, ellipsoid, cube-like, pebble and hemisphere in one box, settling
  (dissipative) and bouncing (elastic);
* ``nan``: one particle's force and velocity (torque and angular momentum) of a cube bed set to
  NaN after a step, as a non-finite contact force would leave them: the guard must stop the run.

``--quick`` runs a reduced matrix (short beds, 10 m/s impacts of three shapes, a 2000-step pile)
in about half a minute.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from polysq_cli.config.checks import FLAT_FRACTION, FLAT_RESTITUTION, flat_faces
from polysq_cli.config.schema import Guard
from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.kernels.constants import SPHERE, SQ, ST_SEPARATED
from polysq_cli.kernels.geom_mesh import mesh_contacts
from polysq_cli.kernels.law_params import P_ESTAR
from polysq_cli.pipeline.guard import GuardStop, StateGuard
from polysq_cli.pipeline.insertion import random_quaternions
from polysq_cli.shapes import Shape
from polysq_cli.state.particles import ACTIVE
from polysq_cli.state.walls import WallMesh, Walls

D_EQ = 0.005
G = 9.81
DISSIPATIVE = MaterialSpec(density=2500.0, youngs_modulus=5e8, poisson_ratio=0.25,
                           sliding_friction=0.3, rolling_friction=0.0, tangential_damping=0.3,
                           restitution=0.5)
ELASTIC = MaterialSpec(density=2500.0, youngs_modulus=5e8, poisson_ratio=0.25,
                       sliding_friction=0.0, rolling_friction=0.0, tangential_damping=0.0,
                       restitution=1.0)
# Largest allowed rise of the total energy of a dissipative case above its running minimum, and
# largest |E(t) - E(0)| of an elastic one, as fractions of the energy scale.
RISE_TOL = 1e-3
ELASTIC_TOL = 1e-2
# A pile at rest: largest centre-of-mass displacement, as a fraction of d_eq.
DRIFT_TOL = 1e-3


def rayleigh_step(material: MaterialSpec = DISSIPATIVE, d_eq: float = D_EQ) -> float:
    """PHYSICS.md §6 with R = d_eq / 2: 3.027e-5 s for the materials above."""
    nu = material.poisson_ratio
    g = material.youngs_modulus / (2 * (1 + nu))
    return math.pi * 0.5 * d_eq * math.sqrt(material.density / g) / (0.1631 * nu + 0.8766)


# ---------------------------------------------------------------------------- shapes
def shape(name: str) -> tuple[Shape, bool]:
    """(shape at d_eq = 5 mm, force it through the superquadric kernel) for a catalogue name:
    a preset name, ``cube_n<n>`` (preset cube, blockiness n), ``cube_n2_sq`` (the n = 2 cube,
    i.e. a sphere, forced to class SQ), ``ellipsoid_<p>:<q>`` / ``cylinder_<p>:<q>`` (semi-axes
    p, p, q along x, y, z; cylinders n1 = 6, n2 = 2 with the axis along z)."""
    force_sq = name.endswith("_sq")
    base = name[:-3] if force_sq else name
    if base.startswith("cube_n"):
        s = Shape.preset("cube", blockiness=float(base[6:]))
    elif base.startswith(("ellipsoid_", "cylinder_")):
        kind, ratio = base.split("_")
        p, q = (float(x) for x in ratio.split(":"))
        n1 = 6.0 if kind == "cylinder" else 2.0
        s = Shape.superquadric(p, p, q, n1=n1, n2=2.0, name=base)
    else:
        s = Shape.preset(base)
    return s.with_d_eq(D_EQ), force_sq


# ---------------------------------------------------------------------------- walls
def _quad(p, toward) -> np.ndarray:
    """Two triangles of the planar quad p (4, 3), wound so their normal points along
    ``toward`` (into the particle domain)."""
    p = np.asarray(p, float)
    tris = np.array([[p[0], p[1], p[2]], [p[0], p[2], p[3]]])
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]).sum(axis=0)
    return tris if n @ np.asarray(toward, float) > 0 else tris[:, ::-1]


def _mesh(name: str, quads: list[np.ndarray]) -> Walls:
    t = np.concatenate(quads).reshape(-1, 3)
    return Walls.concatenate([WallMesh(name, t, np.arange(len(t)).reshape(-1, 3))])


def box_walls(half: float, height: float, lid: bool) -> Walls:
    """Container |x|, |y| <= half, 0 <= z <= height seen from inside (normals inward), with a
    floor and, if ``lid``, a ceiling."""
    h, H = half, height
    quads = [_quad([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], (0, 0, 1))]
    if lid:
        quads.append(_quad([(-h, -h, H), (h, -h, H), (h, h, H), (-h, h, H)], (0, 0, -1)))
    for sx, sy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        if sx:
            p = [(sx * h, -h, 0), (sx * h, h, 0), (sx * h, h, H), (sx * h, -h, H)]
        else:
            p = [(-h, sy * h, 0), (h, sy * h, 0), (h, sy * h, H), (-h, sy * h, H)]
        quads.append(_quad(p, (-sx, -sy, 0)))
    return _mesh("box", quads)


BLOCK_HALF = 0.010


def block_walls(a: float = BLOCK_HALF) -> Walls:
    """Closed cube |x|, |y|, |z| <= a seen from outside (normals outward): 12 convex edges and
    8 convex corners."""
    quads = []
    for axis in range(3):
        for s in (1.0, -1.0):
            u, v = [k for k in range(3) if k != axis]
            p = np.zeros((4, 3))
            p[:, axis] = s * a
            for k, (cu, cv) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
                p[k, u] = cu * a
                p[k, v] = cv * a
            out = np.zeros(3)
            out[axis] = s
            quads.append(_quad(p, out))
    return _mesh("block", quads)


# ---------------------------------------------------------------------------- energy
def _principal_frames(quat: np.ndarray) -> np.ndarray:
    """(N, 3, 3) principal -> world rotations of (N, 4) unit quaternions (w, x, y, z)."""
    w, x, y, z = quat.T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                    axis=1).reshape(-1, 3, 3)


def kinetic_energy(scene: Scene) -> float:
    """Translational plus rotational kinetic energy of the active particles, J. The rotational
    part is 1/2 sum L_b^2 / I in the principal frame, from the angular momentum at the end of the
    step (``particles.omega`` lags it by half a kick)."""
    p = scene.particles
    a = p.status == ACTIVE
    lb = np.einsum("nji,nj->ni", _principal_frames(p.quat[a]), p.angmom[a])
    return float(0.5 * (p.mass[a] * (p.vel[a] ** 2).sum(1)).sum()
                 + 0.5 * (lb ** 2 / p.inertia[a]).sum())


def _hertz(e_star, r_star, delta) -> float:
    d = np.maximum(delta, 0.0)
    return float((8.0 / 15.0 * e_star * np.sqrt(r_star) * d ** 2.5).sum())


def _sphere_rows(scene: Scene, m: int) -> np.ndarray:
    """Which of the first m pair rows join two spheres. A scene of spheres only computes their
    geometry inside the law's pass (kernels.pair_rows, ``fused``), which writes only touch: its
    overlap and status arrays are not theirs to read."""
    c = scene.contacts
    sphere = scene.shapes.shape_class[scene.particles.shape_id] == SPHERE
    return sphere[c.pair_i[:m]] & sphere[c.pair_j[:m]]


def pair_overlaps(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(rows, overlaps) of the pair rows touching at the last force evaluation: the step's
    own overlaps, and for sphere pairs the closed form r_i + r_j - |O_j - O_i| at the same
    poses."""
    c = scene.contacts
    m = c.pair_i.size
    rows = np.flatnonzero(scene.scratch["touch"][:m])
    overlap = scene.scratch["overlap"][:m][rows].copy()
    sph = _sphere_rows(scene, m)[rows]
    if sph.any():
        i, j = c.pair_i[rows[sph]], c.pair_j[rows[sph]]
        radius = scene.shapes.semi_axes[scene.particles.shape_id, 0]
        gap = np.linalg.norm(scene.origin[j] - scene.origin[i], axis=1)
        overlap[sph] = radius[i] + radius[j] - gap
    return rows, overlap


def elastic_energy(scene: Scene) -> float:
    """Hertz energy 8/15 E* sqrt(R*) delta^(5/2) of every normal spring of the last force
    evaluation, J (R* = r_i r_j / (r_i + r_j) of the r_eq, the particle's r_eq at a wall).
    Particle pairs (``pair_overlaps``) and planes read the step's own work arrays; mesh walls
    are re-evaluated at the same poses."""
    p = scene.particles
    c = scene.contacts
    mat = p.material_id
    total = 0.0
    m = c.pair_i.size
    if m and "touch" in scene.scratch:
        rows, overlap = pair_overlaps(scene)
        i, j = c.pair_i[rows], c.pair_j[rows]
        r = p.r_eq[i] * p.r_eq[j] / (p.r_eq[i] + p.r_eq[j])
        total += _hertz(scene.pair_params[mat[i], mat[j], P_ESTAR], r, overlap)
    k = c.wall_p.size
    if k:
        w, q = c.wall_w, c.wall_p
        total += _hertz(scene.pair_params[scene.planes.material[w], mat[q], P_ESTAR],
                        p.r_eq[q], scene.scratch["plane_overlap"][:k])
    if scene.walls is not None and scene.origin is not None:
        res = mesh_contacts(scene.walls, scene.shapes, scene.origin, scene.rot, p.shape_id,
                            p.status == ACTIVE, tol=scene.newton_tol,
                            max_iter=scene.newton_max_iter)
        q = res["particle"]
        total += _hertz(scene.pair_params[scene.wall_material, mat[q], P_ESTAR], p.r_eq[q],
                        res["overlap"])
    return total


def potential_energy(scene: Scene) -> float:
    p = scene.particles
    a = p.status == ACTIVE
    return float(-(p.mass[a] * (p.pos[a] @ scene.gravity)).sum())


def energy(scene: Scene) -> float:
    """Kinetic + gravitational + elastic (normal Hertz) energy, J."""
    return kinetic_energy(scene) + potential_energy(scene) + elastic_energy(scene)


def energy_scale(scene: Scene) -> float:
    """M g d_eq under gravity, else the kinetic energy now (J)."""
    g = float(np.linalg.norm(scene.gravity))
    if g > 0.0:
        return float(scene.particles.mass.sum() * g * D_EQ)
    return kinetic_energy(scene)


# ---------------------------------------------------------------------------- running
class Hang(Exception):
    """A scenario ran past its wall-clock budget."""


class Tunnelled(Exception):
    """A particle passed a wall."""


@dataclass
class Monitor:
    """The ``on_step`` callback: guard checks, counters, energy samples, NaN watch."""

    scene: Scene
    guard: StateGuard | None
    energy_every: int = 1
    budget_s: float = 1800.0
    failures: int = 0
    evaluations: int = 0
    contacts: int = 0
    max_overlap: float = 0.0     # overlap / r_eq of the smaller body (StepStats), largest seen
    energies: list = field(default_factory=list)
    track_speed: bool = False    # keep the largest particle speed of every step in ``vmax``
    vmax: float = 0.0
    nan_step: int = -1           # first step that left a non-finite state (-1: none)
    inject: object = None        # optional inject(scene), first thing after every step
    started: float = field(default_factory=time.perf_counter)

    def __call__(self, scene: Scene, stats) -> None:
        if self.inject is not None:
            self.inject(scene)
        self.failures += stats.newton_failures
        m = scene.contacts.pair_i.size
        # Rows whose bounding spheres overlap; a sphere's is itself, and its status is not
        # written (_sphere_rows).
        evaluated = 0
        if m:
            sph = _sphere_rows(scene, m)
            evaluated = int((scene.scratch["status"][:m][~sph] != ST_SEPARATED).sum()
                            + scene.scratch["touch"][:m][sph].sum())
        self.evaluations += evaluated + stats.wall_contacts
        self.contacts += stats.contacts + stats.wall_contacts
        if math.isfinite(stats.max_overlap_ratio):
            self.max_overlap = max(self.max_overlap, stats.max_overlap_ratio)
        # The guard exactly as the stage loop runs it (pipeline.stages._run_loop): the overlap
        # check every step, the state scan every ``period`` steps.
        if self.guard is not None:
            self.guard.newton_failures = self.failures
            self.guard.after_step(scene, stats)
            if scene.step % self.guard.period == 0:
                self.guard.check(scene)
        finite = self.finite()
        if not finite and self.nan_step < 0:
            self.nan_step = scene.step
        if self.track_speed and finite:
            v = scene.particles.vel
            self.vmax = max(self.vmax, math.sqrt(float((v * v).sum(axis=1).max())))
        if scene.step % self.energy_every == 0 and finite:
            self.sample()
        if time.perf_counter() - self.started > self.budget_s:
            raise Hang(f"past the wall-clock budget of {self.budget_s:.0f} s at step "
                       f"{scene.step}")

    def finite(self) -> bool:
        """Whether the active particles' state is finite (one sum: a NaN or Inf spreads)."""
        p = self.scene.particles
        a = p.status == ACTIVE
        return math.isfinite(float(p.pos[a].sum() + p.vel[a].sum() + p.angmom[a].sum()
                                   + p.quat[a].sum()))

    def sample(self) -> None:
        self.energies.append(energy(self.scene))

    @property
    def failure_rate(self) -> float:
        return self.failures / self.evaluations if self.evaluations else 0.0


@dataclass
class Row:
    group: str
    scenario: str
    dt_ratio: float
    steps: int = 0
    outcome: str = "stable"
    reason: str = ""
    failure_rate: float = 0.0
    failures: int = 0
    evaluations: int = 0
    energy: float = math.nan
    energy_kind: str = ""
    max_overlap: float = 0.0    # fraction of d_eq of the smaller body
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)

    def fail(self, reason: str) -> None:
        if self.outcome != "FAILURE":
            self.outcome = "FAILURE"
            self.reason = reason
        else:
            self.reason += "; " + reason


def make_guard(scene: Scene, stage: str, **overrides) -> StateGuard:
    return StateGuard.for_stage(Guard(**overrides), scene, stage, rayleigh_step())


def run_steps(scene: Scene, steps: int, row: Row, guard: StateGuard | None,
              energy_every: int = 1, budget_s: float = 1800.0, chunk: int = 1000,
              after_chunk=None, track_speed: bool = False, inject=None) -> Monitor:
    """Advance ``steps`` steps under the guard; fill ``row`` with the outcome and counters.
    ``after_chunk(scene, monitor)`` (optional) runs every ``chunk`` steps and may call
    ``row.fail``. ``inject(scene)`` (optional) runs after every step before anything else reads
    the state. Exceptions end the run and are classified, never re-raised."""
    mon = Monitor(scene, guard, energy_every=energy_every, budget_s=budget_s,
                  track_speed=track_speed, inject=inject)
    start = scene.step
    t0 = time.perf_counter()
    try:
        if scene.step == 0:  # a continued scene keeps its forces (a second evaluation would
            prime(scene)     # add one more increment to the tangential springs)
        if mon.finite():
            mon.sample()
        else:
            mon.nan_step = scene.step
        done = 0
        while done < steps:
            n = min(chunk, steps - done)
            try:
                advance(scene, n, on_step=mon)
            except ValueError:  # as the stage loop: a non-finite state stops with a diagnosis
                if guard is not None:
                    guard.check(scene)
                raise
            done += n
            if after_chunk is not None:
                after_chunk(scene, mon)
        if guard is not None:
            guard.check(scene)
        if mon.nan_step >= 0:
            row.fail(f"NaN without a guarded stop (non-finite from step {mon.nan_step - start})")
    except GuardStop as stop:
        row.outcome = "guarded stop"
        row.reason = f"{stop.details['kind']} at step {stop.details['step'] - start}"
        if mon.nan_step >= 0:
            row.reason += f" (non-finite from step {mon.nan_step - start})"
    except Hang as exc:
        row.fail(f"hang: {exc}")
    except Tunnelled as exc:
        row.fail(f"tunnelling: {exc}")
    except Exception as exc:  # noqa: BLE001 - any other exception is a crash to report
        nan = (f"NaN without a guarded stop (non-finite from step {mon.nan_step - start}), then "
               if mon.nan_step >= 0 else "")
        row.fail(f"{nan}crash at step {scene.step - start}: {type(exc).__name__}: {exc}")
    row.steps = scene.step - start
    row.wall_s = time.perf_counter() - t0
    row.failures = mon.failures
    row.evaluations = mon.evaluations
    row.failure_rate = mon.failure_rate
    row.max_overlap = 0.5 * mon.max_overlap
    if guard is not None and math.isfinite(guard.max_energy_gain):
        row.extra["guard_rise"] = guard.energy_rise_max
        row.extra["guard_step"] = guard.energy_step_max
    return mon


def energy_verdict(row: Row, mon: Monitor, scale: float, elastic: bool) -> None:
    """Energy column and the energy checks of a bed (see the module docstring)."""
    e = np.asarray(mon.energies)
    if e.size < 2 or not np.all(np.isfinite(e)):
        return
    if elastic:
        row.energy = float(np.abs(e - e[0]).max() / scale)
        row.energy_kind = "|dE|"
        if row.outcome == "stable" and row.energy > ELASTIC_TOL:
            row.fail(f"energy error {row.energy:.2g} > {ELASTIC_TOL:g} of M g d_eq")
    else:
        row.energy = float((e - np.minimum.accumulate(e)).max() / scale)
        row.energy_kind = "rise"
        if row.outcome == "stable" and row.energy > RISE_TOL:
            row.fail(f"energy rose by {row.energy:.2g} > {RISE_TOL:g} of M g d_eq")
    row.extra["energy_change"] = float((e[-1] - e[0]) / scale)


# ---------------------------------------------------------------------------- beds
@dataclass
class Bed:
    scene: Scene
    half: float     # container half-width, m
    height: float   # container height, m


def bed(names: list[str], n: int, dt_ratio: float, material: MaterialSpec, seed: int = 1,
        lid: bool = False, side: int | None = None,
        spacing: float = 2.05, roll_spring: bool = False) -> Bed:
    """``n`` bodies (cycling through the shapes ``names``) in random orientations on a loose
    cubic lattice (``spacing`` largest bounding radii, ``side`` columns per side) in a mesh box
    twice as high as the lattice; dt = ``dt_ratio`` x the Rayleigh step; ``roll_spring``: the
    elastic-plastic rolling model instead of the constant torque."""
    shapes, force = zip(*(shape(nm) for nm in names))
    shape_of = np.arange(n) % len(shapes)
    r = max(s.bounding_radius for s in shapes)
    a = spacing * r
    if side is None:
        side = max(2, int(round((n / 4.0) ** (1.0 / 3.0) * 1.6)))
    layers = -(-n // side**2)
    half = 0.5 * side * a
    height = 2.0 * layers * a
    scene = Scene.build(list(shapes), [material], n, dt=dt_ratio * rayleigh_step(),
                        gravity=(0.0, 0.0, -G), shape_of=shape_of, roll_spring=roll_spring)
    for k, f in enumerate(force):
        if f:
            scene.shapes.shape_class[k] = SQ
    scene.walls = box_walls(half, height, lid)
    rng = np.random.default_rng(seed)
    quats = random_quaternions(rng, n)
    for k in range(n):
        ix, iy, iz = k % side, (k // side) % side, k // side**2
        origin = (-half + a * (ix + 0.5), -half + a * (iy + 0.5), a * (iz + 0.5))
        scene.place(k, np.add(origin, rng.uniform(-0.02, 0.02, 3) * r), quats[k])
    return Bed(scene, half, height)


def escaped(b: Bed, lid: bool) -> np.ndarray:
    """Indices of active particles whose mass centre lies outside the box (tunnelled)."""
    p = b.scene.particles
    x = p.pos[p.status == ACTIVE]
    out = (np.abs(x[:, 0]) > b.half) | (np.abs(x[:, 1]) > b.half) | (x[:, 2] < 0.0)
    if lid:
        out |= x[:, 2] > b.height
    return np.flatnonzero(out)


def run_bed(group: str, label: str, names: list[str], n: int, dt_ratio: float, elastic: bool,
            seconds: float, seed: int = 1, samples: int = 3000,
            guard_settings: dict | None = None) -> Row:
    """A bed settling (dissipative) or bouncing (elastic, closed by a lid) for ``seconds``;
    ``guard_settings``: fields of ``config.schema.Guard`` other than the defaults."""
    material = ELASTIC if elastic else DISSIPATIVE
    b = bed(names, n, dt_ratio, material, seed=seed, lid=elastic)
    scene = b.scene
    row = Row(group, label + (" elastic" if elastic else ""), dt_ratio)
    steps = max(1, int(round(seconds / scene.dt)))
    scale = energy_scale(scene)

    def walls_hold(sc, mon):
        bad = escaped(b, elastic)
        if bad.size:
            raise Tunnelled(f"particle {int(bad[0])} passed a wall at step {sc.step}")

    try:
        guard = make_guard(scene, group, **(guard_settings or {}))
        mon = run_steps(scene, steps, row, guard, energy_every=max(1, steps // samples),
                        chunk=max(1, min(500, steps // 20)), after_chunk=walls_hold)
    except Exception as exc:  # noqa: BLE001 - scene or guard construction
        row.fail(f"crash before stepping: {type(exc).__name__}: {exc}")
        return row
    energy_verdict(row, mon, scale, elastic)
    return row


# ---------------------------------------------------------------------------- impacts
FEATURES = {
    # target point on the block and the unit approach normal (from the block to the body)
    "face": ((0.0, 0.0, BLOCK_HALF), (0.0, 0.0, 1.0)),
    "edge": ((BLOCK_HALF, 0.0, BLOCK_HALF), (1.0, 0.0, 1.0)),
    "corner": ((BLOCK_HALF, BLOCK_HALF, BLOCK_HALF), (1.0, 1.0, 1.0)),
    "plane": ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # analytic plane z = 0 instead of the block
}


def inside_block(x: np.ndarray, a: float = BLOCK_HALF) -> bool:
    return bool(np.all(np.abs(x) < a))


def block_distance(x: np.ndarray, a: float = BLOCK_HALF) -> tuple[float, np.ndarray]:
    """Distance (m) from a point outside the block to the block, and its unit gradient."""
    d = np.sign(x) * np.maximum(np.abs(x) - a, 0.0)
    dist = float(np.linalg.norm(d))
    return dist, (d / dist if dist > 0.0 else np.zeros(3))


def gauge(local: np.ndarray, semi: np.ndarray, n1: float, n2: float) -> np.ndarray:
    """Shape function F + 1 of a poly-superquadric at (M, 3) points of its geometric frame
    (PHYSICS.md §0; inside where < 1), with the octant's semi-axes per point."""
    x, y, z = np.abs(local).T
    a = np.where(local[:, 0] >= 0.0, semi[0], semi[1])
    b = np.where(local[:, 1] >= 0.0, semi[2], semi[3])
    c = np.where(local[:, 2] >= 0.0, semi[4], semi[5])
    return ((x / a) ** n2 + (y / b) ** n2) ** (n1 / n2) + (z / c) ** n1


def surface_samples(target, r: float, h: float, a: float = BLOCK_HALF) -> np.ndarray:
    """Points of the block's surface (all faces, with their edges and corners) within 2 r of
    ``target`` (each coordinate), spacing about ``h``: the reference for a missed contact."""
    t = np.asarray(target, float)
    pts = []
    for axis in range(3):
        for side in (1.0, -1.0):
            u, v = [k for k in range(3) if k != axis]
            lo_u, hi_u = max(-a, t[u] - 2 * r), min(a, t[u] + 2 * r)
            lo_v, hi_v = max(-a, t[v] - 2 * r), min(a, t[v] + 2 * r)
            if abs(side * a - t[axis]) > 2 * r or lo_u > hi_u or lo_v > hi_v:
                continue
            gu = np.linspace(lo_u, hi_u, max(2, int((hi_u - lo_u) / h) + 1))
            gv = np.linspace(lo_v, hi_v, max(2, int((hi_v - lo_v) / h) + 1))
            q = np.zeros((gu.size * gv.size, 3))
            q[:, u] = np.repeat(gu, gv.size)
            q[:, v] = np.tile(gv, gu.size)
            q[:, axis] = side * a
            pts.append(q)
    return np.concatenate(pts)


def impact_scene(shape_name: str, feature: str, speed: float, elastic: bool, dt_ratio: float,
                 seed: int, quat=None) -> tuple[Scene, np.ndarray]:
    """The scene of ``impact`` and the approach normal: one body in orientation ``seed`` (a
    random quaternion), or ``quat`` (w, x, y, z) where given, its bounding sphere 0.2 bounding
    radii clear of the feature's target point, moving at ``speed`` against the normal; the plane
    z = 0 or the block's mesh; no gravity."""
    s, force = shape(shape_name)
    plane = feature == "plane"
    scene = Scene.build([s], [ELASTIC if elastic else DISSIPATIVE], 1,
                        dt=dt_ratio * rayleigh_step(), gravity=(0.0, 0.0, 0.0),
                        planes=Planes.of([0, 0, 0], [0, 0, 1]) if plane else None)
    if force:
        scene.shapes.shape_class[0] = SQ
    if not plane:
        scene.walls = block_walls()
    target, normal = FEATURES[feature]
    n = np.asarray(normal) / np.linalg.norm(normal)
    q = random_quaternions(np.random.default_rng(seed), 1)[0] if quat is None \
        else np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    scene.place(0, np.asarray(target) + n * 1.2 * s.bounding_radius, q, vel=-speed * n)
    return scene, n


def impact(shape_name: str, feature: str, speed: float, elastic: bool, dt_ratio: float = 0.15,
           seed: int = 3, quat=None) -> Row:
    """One body at ``speed`` along the approach normal onto a feature of the block, no gravity
    (orientation: ``impact_scene``'s ``seed`` or ``quat``).

    The body starts with its bounding sphere 0.2 bounding radii clear of the target point and
    runs until, after a contact, it is in free flight away from the wall for good: no contact,
    its mass centre's distance to the wall larger than the bounding radius about the mass centre
    (r_bound + |x_c|) and growing (at most 20 r_bound / speed + 100 Hertz durations). Checks,
    every step: the mass centre never enters the block (the plane: never below it), and no
    surface point of the block near the target (a grid of spacing r_bound / 40 on the faces, so
    edges and corners included) lies inside the body (gauge < 1 - 1e-3) at a step that reports no
    wall contact (a missed contact: the wall is passing through the body). At the end: the body
    left the wall (v_G . grad dist > 0), E_after <= E_before (elastic: |E_after / E_before - 1|
    <= ELASTIC_TOL).
    """
    scene, n = impact_scene(shape_name, feature, speed, elastic, dt_ratio, seed, quat)
    plane = feature == "plane"
    target = FEATURES[feature][0]
    r = float(scene.shapes.r_bound[0])
    r_g = r + float(np.linalg.norm(scene.shapes.centroid[0]))  # bounding radius about G
    row = Row("impact", f"{shape_name} -> {feature} {speed:g} m/s"
              + (" elastic" if elastic else ""), dt_ratio)
    p = scene.particles
    e_before = kinetic_energy(scene)
    e_star = scene.pair_params[0, 0, P_ESTAR]
    t_c = 2.8683 * (p.mass[0] ** 2 / (0.5 * D_EQ * e_star ** 2 * speed)) ** 0.2
    max_steps = int((20 * r / speed + 100 * t_c) / scene.dt)
    samples = None if plane else surface_samples(target, r, r / 40.0)
    semi = scene.shapes.semi_axes[0]
    n1, n2 = scene.shapes.blockiness[0]
    state = dict(touched=False, missed=0)

    def distance(x):
        return (float(x[2]), np.array([0.0, 0.0, 1.0])) if plane else block_distance(x)

    def watch(sc, mon):
        x = sc.particles.pos[0]
        if (x[2] < 0.0) if plane else inside_block(x):
            raise Tunnelled(f"mass centre inside the wall at step {sc.step}")
        touching = mon.contacts_this_step > 0
        state["touched"] |= touching
        if samples is not None and not touching:
            o = sc.origin[0]
            near = samples[np.einsum("ij,ij->i", samples - o, samples - o) < r * r]
            if near.size:
                local = (near - o) @ sc.rot[0].reshape(3, 3)  # rows: R^T (X - O)
                g = gauge(local, semi, n1, n2)
                if g.min() < 1.0 - 1e-3:
                    raise Tunnelled(f"missed contact at step {sc.step}: a wall point is "
                                    f"inside the body (gauge {g.min():.3g}) and no wall "
                                    "contact is reported")
        if state["touched"] and not touching:
            dist, grad = distance(x)
            if dist > r_g and sc.particles.vel[0] @ grad > 0.0:
                raise _Done

    guard = make_guard(scene, "impact", max_speed=1.5 * speed, domain_margin=4.0)
    mon = _ImpactMonitor(scene, guard, watch)
    t0 = time.perf_counter()
    try:
        prime(scene)
        advance(scene, max_steps, on_step=mon)
        guard.check(scene)
        if not state["touched"]:
            row.fail(f"never touched in {max_steps} steps")
    except _Done:
        try:
            guard.check(scene)
        except GuardStop as stop:
            row.outcome = "guarded stop"
            row.reason = f"{stop.details['kind']} at step {stop.details['step']}"
    except GuardStop as stop:
        row.outcome = "guarded stop"
        row.reason = f"{stop.details['kind']} at step {stop.details['step']}"
    except Tunnelled as exc:
        row.fail(f"tunnelling: {exc}")
    except Exception as exc:  # noqa: BLE001
        row.fail(f"crash at step {scene.step}: {type(exc).__name__}: {exc}")
    row.steps = scene.step
    row.wall_s = time.perf_counter() - t0
    row.failures = mon.failures
    row.evaluations = mon.evaluations
    row.failure_rate = mon.failure_rate
    row.max_overlap = 0.5 * mon.max_overlap
    x, v = p.pos[0], p.vel[0]
    if mon.finite():
        e_after = kinetic_energy(scene)
        row.energy = (e_after - e_before) / e_before
        row.energy_kind = "dE/E0"
        dist, grad = distance(x)
        row.extra.update(rebound=float(v @ n) / speed, leaving=float(v @ grad) / speed)
        if row.outcome == "stable":
            if not v @ grad > 0.0:
                row.fail(f"did not leave the wall: v . grad dist = {v @ grad:.3g} m/s "
                         f"after {max_steps} steps")
            if elastic and abs(row.energy) > ELASTIC_TOL:
                row.fail(f"energy error {row.energy:.2g}")
            if not elastic and row.energy > 0.0:
                row.fail(f"rebound energy {row.energy:.2g} above the impact energy")
    elif row.outcome == "stable":
        row.fail("non-finite state without a guarded stop")
    return row


class _Done(Exception):
    """An impact is over."""


class _ImpactMonitor(Monitor):
    """Monitor without energy sampling; ``watch(scene, monitor)`` after every step."""

    def __init__(self, scene, guard, watch):
        super().__init__(scene, guard, energy_every=1 << 62)
        self.watch = watch
        self.contacts_this_step = 0

    def __call__(self, scene, stats):
        self.contacts_this_step = stats.contacts + stats.wall_contacts
        super().__call__(scene, stats)
        self.watch(scene, self)


# ---------------------------------------------------------------------------- pile at rest
PILE_MATERIAL = MaterialSpec(density=2500.0, youngs_modulus=5e8, poisson_ratio=0.25,
                             sliding_friction=0.5, rolling_friction=0.05,
                             tangential_damping=0.3, restitution=0.5)
# Creep: the largest speed allowed during the rest phase, m/s (2 % of d_eq per second).
CREEP_SPEED = 1e-4


def pile(shape_name: str, steps: int, settle_s: float = 0.15, n: int = 18, seed: int = 2,
         dt_ratio: float = 0.15, rolling_friction: float = 0.05, max_settle_s: float = 1.0,
         expect_rest: bool = True, rolling_model: str = "constant_torque") -> Row:
    """An ``n``-body pile settled in a 3 x 3 column box, then ``steps`` steps at rest.

    Friction 0.5, rolling friction ``rolling_friction`` (0.05 by default: without it a convex
    body rocking on another without slip has nothing to damp it, and an 18-cube pile keeps
    a rocking mode of a few mm/s for ever; ``expect_rest=False`` runs that variant), applied as
    ``rolling_model`` (``constant_torque``, Table 1, or ``elastic_plastic``).
    Settling: ``settle_s`` s, then on in 2000-step chunks until the largest speed is below
    CREEP_SPEED (at most ``max_settle_s`` s more). The rest phase is then measured: centre-of-mass
    displacement (/ d_eq), largest speed (every step), kinetic energy at the start, its largest
    value over the first and over the last tenth of the run (sampled after every chunk) and at
    the end, and the largest displacement of any one particle (/ d_eq, reported). Wrong answers:
    an energy rise above RISE_TOL and, when ``expect_rest``, a centre-of-mass displacement above
    DRIFT_TOL d_eq, a largest kinetic energy in the last tenth above 1.5 max(largest in the first
    tenth, 1e-12 M g d_eq) (it grew) or a speed above CREEP_SPEED. (The two largest values are
    taken over as many samples each: a pile at rest keeps a kinetic energy of round-off size
    that fluctuates by a factor of ten from sample to sample, so one sample at the start is no
    yardstick for the largest of several.)
    """
    material = dataclasses.replace(PILE_MATERIAL, rolling_friction=rolling_friction)
    b = bed([shape_name], n, dt_ratio, material, seed=seed, side=3,
            roll_spring=rolling_model == "elastic_plastic")
    scene = b.scene
    model = "" if rolling_model == "constant_torque" else f" {rolling_model}"
    row = Row("pile", f"{shape_name} x{n} at rest, mu_r {rolling_friction:g}{model}", dt_ratio)
    guard = make_guard(scene, "pile")
    settle = Row("pile", "settle", dt_ratio)
    t0 = time.perf_counter()
    run_steps(scene, int(settle_s / scene.dt), settle, guard, energy_every=1 << 62)
    p = scene.particles
    extra_steps = 0
    while (settle.outcome == "stable" and np.abs(p.vel).max() > CREEP_SPEED
           and extra_steps * scene.dt < max_settle_s):
        run_steps(scene, 2000, settle, guard, energy_every=1 << 62)
        extra_steps += 2000
    row.extra["settle_s"] = scene.time
    row.extra["settle_wall_s"] = time.perf_counter() - t0
    if settle.outcome != "stable":
        row.outcome, row.reason = settle.outcome, "while settling: " + settle.reason
        return row
    row.extra["settle_speed"] = float(np.linalg.norm(p.vel, axis=1).max())
    com0 = (p.mass @ p.pos) / p.mass.sum()
    ke0 = kinetic_energy(scene)
    scale = energy_scale(scene)
    tail = max(1, steps // 10)
    start = scene.step
    track = dict(ke_head=ke0, ke_tail=0.0, drift=0.0, creep=0.0)
    pos0 = p.pos.copy()

    def measure(sc, mon):
        com = (sc.particles.mass @ sc.particles.pos) / sc.particles.mass.sum()
        track["drift"] = max(track["drift"], float(np.linalg.norm(com - com0)) / D_EQ)
        track["creep"] = max(track["creep"], float(np.linalg.norm(sc.particles.pos - pos0,
                                                                   axis=1).max()) / D_EQ)
        if sc.step - start <= tail:
            track["ke_head"] = max(track["ke_head"], kinetic_energy(sc))
        if sc.step - start >= steps - tail:
            track["ke_tail"] = max(track["ke_tail"], kinetic_energy(sc))

    mon = run_steps(scene, steps, row, guard, energy_every=max(1, steps // 3000),
                    chunk=max(1, min(1000, steps // 50)), after_chunk=measure,
                    track_speed=True)
    energy_verdict(row, mon, scale, elastic=False)
    ke1 = kinetic_energy(scene) if row.outcome != "FAILURE" else math.nan
    row.extra.update(drift=track["drift"], creep=track["creep"], vmax=mon.vmax,
                     ke_start=ke0 / scale, ke_head=track["ke_head"] / scale,
                     ke_tail=track["ke_tail"] / scale, ke_end=ke1 / scale)
    if row.outcome == "stable":
        if expect_rest and track["drift"] > DRIFT_TOL:
            row.fail(f"centre of mass drifted {track['drift']:.2g} d_eq")
        if expect_rest and track["ke_tail"] > 1.5 * max(track["ke_head"], 1e-12 * scale):
            row.fail(f"kinetic energy grew from {track['ke_head'] / scale:.2g} to "
                     f"{track['ke_tail'] / scale:.2g} M g d_eq (largest in the first and "
                     "last tenth)")
        if expect_rest and mon.vmax > CREEP_SPEED:
            row.fail(f"creep: speed {mon.vmax:.2g} m/s")
    if not expect_rest:
        row.reason = "not expected at rest" + (f"; {row.reason}" if row.reason else "")
    return row


# ---------------------------------------------------------------------------- NaN
def injected_nan(array: str = "vel", particle: int = 13, at_step: int = 100) -> Row:
    """The guard's last line: a cube bed whose force (``array`` = "vel") or torque ("angmom")
    on one particle turns NaN at step ``at_step``, as a non-finite contact force would leave the
    state after that step's kick (force and velocity, or torque and angular momentum, NaN). The
    run goes on under the guard as the stage loop runs it, for two guard periods; the only
    acceptable outcome is a guarded stop ("not finite")."""
    b = bed(["cube"], 27, 0.15, DISSIPATIVE)
    scene = b.scene
    guard = make_guard(scene, "nan")
    load = {"vel": "force", "angmom": "torque"}[array]
    row = Row("nan", f"NaN {load} of p{particle} at step {at_step}", 0.15)

    def inject(sc):
        if sc.step == at_step:
            getattr(sc.particles, load)[particle] = np.nan
            getattr(sc.particles, array)[particle] = np.nan

    run_steps(scene, at_step + 2 * guard.period, row, guard, inject=inject)
    return row


# ---------------------------------------------------------------------------- matrix
MIX = ["sphere", "ellipsoid", "cube", "pebble", "hemisphere"]


def flat_landing_error(row: Row, shape_name: str, elastic: bool) -> bool:
    """Whether ``row`` failed on its energy alone, as an elastic landing of a flat-faced body at
    a step above the one ``polysq validate`` advises for it (config.checks: flat faces and
    restitution >= 0.8). Such a row becomes ``warned``: the one-point contact's flat-landing
    error, which the pre-run check tells the user of (with the step that removes it), not a
    silent wrong answer. The matrix then runs the same impact at that step (FLAT_FRACTION),
    where it must pass."""
    if not (elastic and row.outcome == "FAILURE" and row.reason.startswith("energy error")
            and "; " not in row.reason and row.dt_ratio > FLAT_FRACTION
            and flat_faces(shape(shape_name)[0]) is not None):
        return False
    row.outcome = "warned"
    row.reason += (f" > {ELASTIC_TOL:g}: polysq validate warns of flat faces at e >= "
                   f"{FLAT_RESTITUTION:g} and advises {FLAT_FRACTION:g} t_R (next row)")
    return True


def matrix(quick: bool, groups: set[str], pile_steps: int):
    """Yield the rows of the matrix (reduced with ``quick``)."""
    bed_s = 0.02 if quick else 0.05
    if "dt" in groups:
        ratios = [0.15, 1.0, 1.5, 3.0] if quick else [0.05, 0.15, 0.3, 0.5, 0.8, 1.0, 1.5, 3.0, 6.0]
        for elastic in (False, True):
            for f in ratios:
                yield run_bed("dt", "cube x27", ["cube"], 27, f, elastic, bed_s)
        if not quick:  # the sphere's contact is exactly conservative: the integrator alone
            for f in (0.05, 0.15, 0.5, 1.0, 1.5):
                yield run_bed("dt", "sphere x27", ["sphere"], 27, f, True, bed_s)
    if "shape" in groups:
        names = (["cube_n2_sq", "cube_n4", "cube_n10", "ellipsoid_1:5", "cylinder_1:5",
                  "hemisphere"] if quick else
                 ["cube_n2", "cube_n2_sq", "cube_n3", "cube_n4", "cube_n6", "cube_n8",
                  "cube_n10", "ellipsoid_1:2", "ellipsoid_1:5", "ellipsoid_5:1", "cylinder_1:2",
                  "cylinder_1:5", "cylinder_5:1", "pebble", "hemisphere"])
        for nm in names:
            yield run_bed("shape", f"{nm} x27", [nm], 27, 0.15, False, bed_s)
        if not quick:
            for nm in ("cube_n10", "cylinder_1:5", "hemisphere"):
                yield run_bed("shape", f"{nm} x27", [nm], 27, 0.15, True, bed_s)
    if "impact" in groups:
        shapes = ["sphere", "cube", "pebble"] + ([] if quick else ["cube_n10", "hemisphere"])
        speeds = [10.0] if quick else [1.0, 3.0, 10.0]
        features = ["face", "edge", "corner"] + ([] if quick else ["plane"])
        for nm in shapes:
            for feat in features:
                for v in speeds:
                    for elastic in ((True,) if quick else (True, False)):
                        row = impact(nm, feat, v, elastic)
                        again = flat_landing_error(row, nm, elastic)
                        yield row
                        if again:
                            yield impact(nm, feat, v, elastic, dt_ratio=FLAT_FRACTION)
    if "pile" in groups:
        yield pile("cube", 2000 if quick else pile_steps)
        yield pile("cube", 2000 if quick else pile_steps, rolling_model="elastic_plastic")
        if not quick:
            yield pile("cube", max(1, pile_steps // 10), rolling_friction=0.0,
                       max_settle_s=0.2, expect_rest=False)
    if "mix" in groups:
        yield run_bed("mix", "mixture x20", MIX, 20, 0.15, False, bed_s)
        yield run_bed("mix", "mixture x20", MIX, 20, 0.15, True, bed_s)
    if "nan" in groups:
        yield injected_nan("vel")
        if not quick:
            yield injected_nan("angmom")


HEADER = (f"{'group':6s} {'scenario':34s} {'dt/tR':>5s} {'steps':>8s} {'outcome':13s} "
          f"{'newton fail':>11s} {'energy':>16s} {'ovl/d':>6s} {'s':>6s}  note")


def format_row(r: Row) -> str:
    fail = f"{r.failure_rate:.1e}" if r.failures else "0"
    en = f"{r.energy_kind} {r.energy:+.1e}" if math.isfinite(r.energy) else "-"
    note = r.reason
    if r.group == "pile" and "drift" in r.extra:
        x = r.extra
        note = (f"COM {x['drift']:.1e} d, one body {x['creep']:.1e} d, vmax {x['vmax']:.1e} "
                f"m/s, KE start/head/tail {x['ke_start']:.1e}/{x['ke_head']:.1e}/"
                f"{x['ke_tail']:.1e}"
                + (f"; {note}" if note else ""))
    if "guard_rise" in r.extra:
        note = (f"guard rise {r.extra['guard_rise']:.1e} (one check {r.extra['guard_step']:.1e})"
                + (f"; {note}" if note else ""))
    if r.group == "impact" and "rebound" in r.extra:
        note = f"v+.n/v- {r.extra['rebound']:.3f}" + (f"; {note}" if note else "")
    if r.failures:
        note = f"{r.failures}/{r.evaluations} failed" + (f"; {note}" if note else "")
    return (f"{r.group:6s} {r.scenario:34s} {r.dt_ratio:5.3g} {r.steps:8d} {r.outcome:13s} "
            f"{fail:>11s} {en:>16s} {r.max_overlap:6.3f} {r.wall_s:6.1f}  {note}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="reduced matrix (about a minute)")
    ap.add_argument("--only", default="dt,shape,impact,pile,mix,nan",
                    help="comma-separated groups: dt, shape, impact, pile, mix, nan")
    ap.add_argument("--pile-steps", type=int, default=1_000_000)
    ap.add_argument("--threads", type=int, default=1,
                    help="numba threads (default 1: these scenes are small, and on a shared "
                         "machine a parallel kernel waits for its slowest thread)")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads; Rayleigh step "
          f"{rayleigh_step():.4g} s; ovl/d = largest overlap / d_eq; energy: see the docstring")
    print(HEADER, flush=True)
    rows = []
    t0 = time.perf_counter()
    for row in matrix(args.quick, set(args.only.split(",")), args.pile_steps):
        rows.append(row)
        print(format_row(row), flush=True)
    counts = {k: sum(r.outcome == k for r in rows) for k in ("stable", "guarded stop",
                                                             "warned", "FAILURE")}
    print(f"\n{len(rows)} scenarios: {counts['stable']} stable, {counts['guarded stop']} "
          f"guarded stops, {counts['warned']} warned, {counts['FAILURE']} failures; "
          f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
