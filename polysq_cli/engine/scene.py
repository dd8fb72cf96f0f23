"""A scene: shapes, materials, particles, walls and the contact state, as plain arrays.

Built from a case file (``scene_from_case``) or directly (``Scene.build``, used by
``polysq verify`` and the tests). Everything the kernels need lives here; a checkpoint is these
arrays on disk.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from polysq_cli.kernels.constants import N_HIST
from polysq_cli.kernels.law_params import (N_PARAMS, P_ALLOW_TENSION, P_C_N, P_C_T,
                                           P_CONTACT_MASS, P_ESTAR, P_MU_R, P_MU_S, P_NU,
                                           P_ROLL_SPRING, damping_from_restitution, effective_modulus)
from polysq_cli.shapes import Shape
from polysq_cli.state.particles import Particles
from polysq_cli.state.shapes import Shapes


@dataclass(frozen=True)
class MaterialSpec:
    """Contact-relevant material data (SI). ``restitution`` or ``normal_damping`` (raw C_n)."""

    density: float
    youngs_modulus: float
    poisson_ratio: float
    sliding_friction: float
    rolling_friction: float
    tangential_damping: float
    restitution: float | None = None
    normal_damping: float | None = None

    def damping(self, clipped: bool) -> float:
        """C_n: the raw value, or the exact value for the restitution (PHYSICS.md §7)."""
        if self.normal_damping is not None:
            return self.normal_damping
        return damping_from_restitution(self.restitution, clipped=clipped)


def pair_row(a: MaterialSpec, b: MaterialSpec, allow_tension: bool = False,
             roll_spring: bool = False, **override) -> np.ndarray:
    """Parameters of the contact between materials a and b (kernels.law_params columns).

    E* is exact for dissimilar materials; friction, rolling friction and tangential damping are
    the means of the two unless overridden (material_pairs in the case file); nu (for
    delta_t,max) is the mean; C_n is the mean of the two materials' C_n, each exact for its
    restitution under the law as it runs (clipped at zero normal force unless tension is
    allowed, PHYSICS.md §7). For one material all of this is exact. ``roll_spring`` selects the
    elastic-plastic rolling spring instead of Table 1's constant torque (``law_params``).
    """
    row = np.zeros(N_PARAMS)
    row[P_ESTAR] = effective_modulus(a.youngs_modulus, a.poisson_ratio, b.youngs_modulus,
                                     b.poisson_ratio)
    row[P_MU_S] = override.get("sliding_friction", 0.5 * (a.sliding_friction + b.sliding_friction))
    row[P_MU_R] = override.get("rolling_friction", 0.5 * (a.rolling_friction + b.rolling_friction))
    row[P_C_T] = override.get("tangential_damping",
                              0.5 * (a.tangential_damping + b.tangential_damping))
    row[P_NU] = 0.5 * (a.poisson_ratio + b.poisson_ratio)
    clipped = not allow_tension
    if "normal_damping" in override:
        row[P_C_N] = override["normal_damping"]
    elif "restitution" in override:
        row[P_C_N] = damping_from_restitution(override["restitution"], clipped=clipped)
    else:
        row[P_C_N] = 0.5 * (a.damping(clipped) + b.damping(clipped))
    row[P_ALLOW_TENSION] = 1.0 if allow_tension else 0.0
    row[P_ROLL_SPRING] = 1.0 if roll_spring else 0.0
    # Given a restitution, the contact point's own effective mass makes it exact for any shape;
    # raw C_n (the paper's runs) keeps Table 1's m*.
    given_e = "restitution" in override or (
        "normal_damping" not in override and a.normal_damping is None
        and b.normal_damping is None)
    row[P_CONTACT_MASS] = 1.0 if given_e else 0.0
    return row


@dataclass
class Planes:
    """Infinite planes: a point and a unit normal into the particles' side, per plane."""

    point: np.ndarray
    normal: np.ndarray
    active: np.ndarray
    material: np.ndarray
    velocity: np.ndarray

    @classmethod
    def empty(cls) -> "Planes":
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool), np.zeros(0, np.int64),
                   np.zeros((0, 3)))

    @classmethod
    def of(cls, points, normals, material: int = 0) -> "Planes":
        p = np.asarray(points, float).reshape(-1, 3)
        n = np.asarray(normals, float).reshape(-1, 3)
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
        return cls(p, n, np.ones(len(p), bool), np.full(len(p), material, np.int64),
                   np.zeros((len(p), 3)))


@dataclass
class ContactState:
    """Particle-particle candidate pairs (broad phase) with their history and the last step's
    geometry; wall contacts keyed by (particle, plane) with their own history."""

    pair_i: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pair_j: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pair_class: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    hist: np.ndarray = field(default_factory=lambda: np.zeros((0, N_HIST)))
    origin_at_build: np.ndarray | None = None
    active_at_build: np.ndarray | None = None
    # Summed pose distances (N,) and the pose at the last sum, (N, 3) and (N, 9), for the
    # separation certificates (kernels.pose.pose_path); None when every particle is a sphere.
    path: np.ndarray | None = None
    path_origin: np.ndarray | None = None
    path_rot: np.ndarray | None = None
    wall_p: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    wall_w: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    wall_hist: np.ndarray = field(default_factory=lambda: np.zeros((0, N_HIST)))
    mesh_p: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    mesh_key: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    mesh_hist: np.ndarray = field(default_factory=lambda: np.zeros((0, N_HIST)))
    rebuilds: int = 0


@dataclass
class Scene:
    shapes: Shapes
    particles: Particles
    pair_params: np.ndarray  # (M, M, N_PARAMS)
    planes: Planes
    dt: float
    gravity: np.ndarray
    skin: float
    newton_tol: float = 1e-8  # the case-file default (config.schema.Solver)
    newton_max_iter: int = 50
    contacts: ContactState = field(default_factory=ContactState)
    time: float = 0.0
    step: int = 0
    # Geometric origins (N, 3) and shape-frame rotations (N, 9) of the last evaluation; in a
    # scene of spheres only, the rotations are those of the insertion (kernels.pose.
    # sphere_origins: no kernel reads a sphere's frame there).
    origin: np.ndarray | None = None
    rot: np.ndarray | None = None
    wall_material: int = 0
    walls: object | None = None  # state.walls.Walls (triangle meshes)
    wall_force: np.ndarray | None = None  # (W, 3) load on each mesh wall, N
    # Work arrays of the force evaluation, reused between steps (engine.forces); never saved.
    scratch: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def build(cls, shapes: list[Shape], materials: list[MaterialSpec], n: int, dt: float,
              gravity=(0.0, 0.0, -9.81), skin: float | None = None, planes: Planes | None = None,
              allow_tension: bool = False, shape_of=None, material_of=None,
              roll_spring: bool = False) -> "Scene":
        """A scene of ``n`` particles; particle k has shape ``shape_of[k]`` and material
        ``material_of[k]`` (default 0), mass and inertia from the shape and the density;
        ``allow_tension`` and ``roll_spring`` as in ``pair_row``."""
        table = Shapes.from_shapes(shapes)
        p = Particles.empty(n)
        p.shape_id[:] = 0 if shape_of is None else np.asarray(shape_of, np.int64)
        p.material_id[:] = 0 if material_of is None else np.asarray(material_of, np.int64)
        rho = np.array([materials[m].density for m in p.material_id])
        p.mass[:] = rho * table.volume[p.shape_id]
        p.inertia[:] = rho[:, None] * table.principal_unit[p.shape_id]
        p.r_eq[:] = 0.5 * (6.0 * table.volume[p.shape_id] / np.pi) ** (1.0 / 3.0)
        m = len(materials)
        params = np.zeros((m, m, N_PARAMS))
        for a in range(m):
            for b in range(m):
                params[a, b] = pair_row(materials[a], materials[b], allow_tension, roll_spring)
        if skin is None:
            skin = 0.1 * float(table.r_bound.min()) if len(shapes) else 0.0
        return cls(shapes=table, particles=p, pair_params=params,
                   planes=planes if planes is not None else Planes.empty(), dt=float(dt),
                   gravity=np.asarray(gravity, float), skin=float(skin))

    def place(self, k: int, origin, quat_geo, vel=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
        """Put particle k with its geometric origin at ``origin`` and shape-frame orientation
        ``quat_geo`` (w, x, y, z); stores the mass-centre state (paper Fig. 7)."""
        from polysq_cli.kernels.quat import quat_mul, quat_to_rot

        p = self.particles
        s = p.shape_id[k]
        qg = np.asarray(quat_geo, float) / np.linalg.norm(quat_geo)
        A = np.array(quat_to_rot(*qg)).reshape(3, 3)
        p.pos[k] = np.asarray(origin, float) + A @ self.shapes.centroid[s]
        p.quat[k] = quat_mul(*qg, *self.shapes.q_principal[s])
        p.vel[k] = vel
        AP = np.array(quat_to_rot(*p.quat[k])).reshape(3, 3)
        p.angmom[k] = AP @ (p.inertia[k] * (AP.T @ np.asarray(omega, float)))


def material_spec(m) -> MaterialSpec:
    """MaterialSpec from a case-file ``config.schema.Material``."""
    return MaterialSpec(density=m.density, youngs_modulus=m.youngs_modulus,
                        poisson_ratio=m.poisson_ratio, sliding_friction=m.sliding_friction,
                        rolling_friction=m.rolling_friction,
                        tangential_damping=m.tangential_damping, restitution=m.restitution,
                        normal_damping=m.normal_damping)


def pair_table(case) -> tuple[list[str], np.ndarray]:
    """Material names and the (M, M, N_PARAMS) contact table of a case, with the
    ``material_pairs`` overrides applied symmetrically and the case's rolling model in every
    row."""
    names = list(case.materials)
    specs = [material_spec(case.materials[n]) for n in names]
    spring = case.contact.rolling_model == "elastic_plastic"
    m = len(names)
    table = np.zeros((m, m, N_PARAMS))
    for a in range(m):
        for b in range(m):
            table[a, b] = pair_row(specs[a], specs[b], roll_spring=spring)
    for pair in case.material_pairs:
        a, b = (names.index(x) for x in pair.materials)
        override = {k: v for k, v in pair.model_dump().items()
                    if k != "materials" and v is not None}
        table[a, b] = table[b, a] = pair_row(specs[a], specs[b], roll_spring=spring, **override)
    return names, table


def scene_from_case(case) -> Scene:
    """The scene of a validated case: one shape per species, every particle WAITING (the
    packing stage inserts them), the case's time step, gravity and contact table."""
    from polysq_cli.config import derive
    from polysq_cli.state.particles import WAITING

    names, table = pair_table(case)
    shapes = [derive.species_shape(sp) for sp in case.species]
    shape_of = np.concatenate([np.full(sp.count, s, np.int64)
                               for s, sp in enumerate(case.species)])
    material_of = np.concatenate([np.full(sp.count, names.index(
        derive.species_material_name(case, sp)), np.int64) for sp in case.species])
    specs = [material_spec(case.materials[n]) for n in names]
    scene = Scene.build(shapes, specs, int(shape_of.size), dt=derive.resolved_time_step(case),
                        gravity=case.gravity, shape_of=shape_of, material_of=material_of)
    scene.pair_params = table
    scene.newton_tol = case.solver.newton_tolerance
    scene.newton_max_iter = case.solver.newton_max_iterations
    scene.skin = case.solver.skin * float(scene.shapes.r_bound.min())
    scene.particles.status[:] = WAITING
    scene.wall_material = names.index(derive.wall_material_name(case))
    from polysq_cli.geometry.mesh import build_walls

    scene.walls = build_walls(case.geometry)
    return scene
