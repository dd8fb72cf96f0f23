"""Force evaluations and time steps of a scene, through one jitted kernel (kernels.stepper).

Python prepares the kernel's array tuples, and does what needs allocation or plain Python: the
neighbour list and mesh candidate builds (when the kernel reports that a particle moved more than
half the skin), growing the wall-contact buffers, and turning counters into ``StepStats``. The
kernel runs the steps between such events (DESIGN.md §3 operation list) and dispatches each pair
class to its own geometry kernel; kernels of classes absent from the scene are never called
(DESIGN.md rule 3). Gravity is applied by the integrator. On one numba thread the kernel's
serial twin runs (``stepper.run_steps_serial``: no parallel loop to enter, the same bits). The
kernel is called only as loaded from numba's cache (``engine.cached``), so every process runs
the same machine code and a resumed run repeats an uninterrupted one bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from polysq_cli.engine.cached import CacheLoaded, refresh_kernel_cache
from polysq_cli.engine.dispatch import pair_class
from polysq_cli.engine.scene import Scene
from polysq_cli.kernels.broadphase import build_pairs
from polysq_cli.kernels.constants import H_SEP, N_HIST, SPHERE
from polysq_cli.kernels.geom_mesh import (N_FACE_VALUES, N_SLOT_VALUES, N_SLOTS, _topology,
                                          candidate_lists)
from polysq_cli.kernels.geom_wall import plane_candidate_lists
from polysq_cli.kernels.history import carry_history
from polysq_cli.kernels.law_hertz_mindlin import B_COLUMNS, LAW_BLOCK
from polysq_cli.kernels.pair_rows import N_PART_STATS
from polysq_cli.kernels.stepper import (F_MAX_RATIO, N_FSTATS, N_STATS, RUN_DONE, RUN_GROW_MESH,
                                        RUN_GROW_PLANES, RUN_OVERLAP, RUN_REBUILD, S_CONTACTS,
                                        S_FAILURES, S_ITERATIONS, S_SLIDING, S_STEPS,
                                        S_SUM_FAILURES, S_SUM_ITERATIONS, S_WALL_CONTACTS,
                                        S_WORST_I, S_WORST_J, S_WORST_KIND, S_WORST_WALL,
                                        WORST_MESH, WORST_PLANE)
from polysq_cli.kernels.stepper import run_steps as _run_steps_kernel
from polysq_cli.kernels.stepper import run_steps_serial as _run_steps_serial_kernel
from polysq_cli.state.particles import ACTIVE

# Cached kernels compiled against since-edited callees are dropped before any runs; the step
# kernel is called only as loaded from numba's cache: the same bits in every process.
refresh_kernel_cache()
run_steps = CacheLoaded(_run_steps_kernel)
# The same kernel without parallel loops, run on one thread (kernels._jit, serial twins).
run_steps_serial = CacheLoaded(_run_steps_serial_kernel)


def _start_threads() -> None:
    """Start numba's thread pool before the first kernel call. ``run_steps`` is cached and
    calls parallel kernels; loaded from the cache it does not start the pool itself and
    segfaults in the first parallel region (numba issue #8578, open in 0.68). This is the call
    numba's own reload hook for parallel functions makes."""
    from numba.np.ufunc.parallel import _launch_threads

    _launch_threads()


@dataclass
class StepStats:
    """Counters of one force evaluation (the last of an ``advance``), plus the Newton counters
    summed over every step of that call (the stages add them to their totals)."""

    contacts: int = 0
    wall_contacts: int = 0
    newton_failures: int = 0
    newton_iterations: int = 0
    sliding: int = 0
    max_overlap_ratio: float = 0.0  # largest overlap / r_eq of the smaller body
    # Where that overlap is: particles i and j, or particle i and the wall named ``wall``.
    worst_i: int = -1
    worst_j: int = -1
    worst_wall: str = ""
    steps: int = 0  # steps completed by the call
    total_newton_failures: int = 0
    total_newton_iterations: int = 0


def _work(scene: Scene, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
    """A work array of at least ``shape`` kept on the scene between steps: reallocated (with
    room to grow by half) only when a larger one is needed, so a step allocates nothing in the
    common case. The whole buffer is returned (the kernels take capacity buffers); contents are
    whatever the last step left."""
    buf = scene.scratch.get(name)
    if buf is None or buf.shape[0] < shape[0] or buf.shape[1:] != shape[1:] or \
            buf.dtype != dtype:
        buf = np.zeros((max(shape[0], int(1.5 * shape[0]) + 16),) + shape[1:], dtype)
        scene.scratch[name] = buf
    return buf


def _rebuild(scene: Scene, active: np.ndarray) -> None:
    """New pair list (history carried) and mesh candidates at the current origins."""
    c = scene.contacts
    p = scene.particles
    origin = scene.origin
    radius = scene.shapes.r_bound[p.shape_id]
    new_i, new_j = build_pairs(origin, radius, active, scene.skin)
    new_hist = np.zeros((new_i.size, N_HIST))
    carry_history(c.pair_i, c.pair_j, c.hist, new_i, new_j, new_hist)
    c.pair_i, c.pair_j, c.hist = new_i, new_j, new_hist
    c.pair_class = pair_class(scene.shapes.shape_class, p.shape_id, new_i, new_j)
    c.origin_at_build = origin.copy()
    c.active_at_build = active.copy()
    c.rebuilds += 1


def certificate_paths(scene: Scene) -> tuple:
    """(path (N,), path_origin (N, 3), path_rot (N, 9)) of the separation certificates
    (kernels.pose.pose_path), kept on the contact state: empty when every particle is a sphere
    (no Newton-class pair exists), NaN where never tracked."""
    c = scene.contacts
    n = scene.particles.n
    shape_class = scene.shapes.shape_class[scene.particles.shape_id]
    if not (shape_class != SPHERE).any():
        c.path = c.path_origin = c.path_rot = None
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 9))
    if c.path is None or c.path.shape[0] != n:
        c.path = np.full(n, np.nan)
        c.path_origin = np.full((n, 3), np.nan)
        c.path_rot = np.full((n, 9), np.nan)
        c.hist[:, H_SEP] = 0.0  # certificates hold only against the paths they were made with
    return c.path, c.path_origin, c.path_rot


def _class_rows(scene: Scene, active: np.ndarray, all_active: bool):
    """(rows sorted by pair class, class offsets (5,), rows the law evaluates): all rows, or
    those of two active particles (stale rows of removed particles are not evaluated)."""
    c = scene.contacts
    cached = scene.scratch.get("class_rows")
    if cached is None or cached[0] is not c.pair_class:
        order = np.argsort(c.pair_class, kind="stable").astype(np.int64)
        start = np.zeros(5, np.int64)
        np.cumsum(np.bincount(c.pair_class, minlength=4)[:4], out=start[1:])
        cached = (c.pair_class, order, start, np.arange(c.pair_i.size, dtype=np.int64))
        scene.scratch["class_rows"] = cached
    _, order, start, every = cached
    if all_active:
        return order, start, every
    live = active[c.pair_i] & active[c.pair_j]
    keep = live[order]
    counts = np.bincount(c.pair_class[order[keep]], minlength=4)[:4]
    start = np.zeros(5, np.int64)
    np.cumsum(counts, out=start[1:])
    return np.ascontiguousarray(order[keep]), start, np.flatnonzero(live).astype(np.int64)


def _mesh_tuple(scene: Scene):
    """The walls' arrays and candidate triangles (``mesh`` tuple of kernels.stepper): the
    candidates are the triangles within r_bound + skin of each particle's origin at the last
    neighbour build, valid while the pair list is (a particle moving less than skin / 2 cannot
    reach a triangle left out); recomputed when the walls' activity changes."""
    walls = scene.walls
    c = scene.contacts
    n = scene.particles.n
    topo = _topology(walls)
    tri_active, vstart, vedge, coplanar_cos, region = topo
    cached = scene.scratch.get("mesh_candidates")
    if cached is None or cached[0] is not topo or cached[1] is not c.origin_at_build:
        if c.origin_at_build is None or c.origin_at_build.shape[0] != n:
            cand = (np.zeros(n + 1, np.int64), np.zeros(0, np.int64))  # a rebuild comes first
        else:
            cand = candidate_lists(walls, c.origin_at_build,
                                   scene.particles.shape_id, scene.shapes.r_bound,
                                   c.active_at_build, pad=scene.skin)
        cached = (topo, c.origin_at_build, cand)
        scene.scratch["mesh_candidates"] = cached
    cand_start, cand_tri = cached[2]
    wall_material = scene.scratch.get("wall_material")
    if wall_material is None or wall_material.shape[0] != len(walls.names) or \
            wall_material[0] != scene.wall_material:
        wall_material = np.full(len(walls.names), scene.wall_material, np.int64)
        scene.scratch["wall_material"] = wall_material
    return (walls.vertices, walls.triangles, walls.normals, tri_active, walls.edges,
            walls.edge_triangles, walls.triangle_edges, walls.edge_convex, walls.vertex_convex,
            walls.edge_owner, walls.vertex_owner, vstart, vedge, region,
            np.ascontiguousarray(walls.wall_id, np.int64),
            np.ascontiguousarray(walls.velocity, np.float64), wall_material, cand_start,
            cand_tri, np.array([coplanar_cos]))


def _no_mesh():
    z3 = np.zeros((0, 3))
    zi = np.zeros(0, np.int64)
    zi2 = np.zeros((0, 2), np.int64)
    zb = np.zeros(0, np.bool_)
    return (z3, np.zeros((0, 3), np.int64), z3, zb, zi2, zi2, np.zeros((0, 3), np.int64), zb,
            zb, zi, zi, np.zeros(1, np.int64), zi, zi, zi, z3, zi, np.zeros(1, np.int64), zi,
            np.zeros(1))


class _Run:
    """The kernel's argument tuples for one ``advance`` / ``compute_forces`` call, and the
    bookkeeping between its kernel calls."""

    def __init__(self, scene: Scene):
        _start_threads()
        self.scene = scene
        p = scene.particles
        n = p.n
        self.active = np.ascontiguousarray(p.status == ACTIVE)
        self.all_active = bool(self.active.all())
        if scene.origin is None or scene.origin.shape[0] != n:
            scene.origin = np.zeros((n, 3))
            scene.rot = np.zeros((n, 9))
        # The world inverse inertia tensors, written with omega at each evaluation (kernels.
        # integrate.angular_velocity) for the law's contact-point masses.
        self.part = (p.pos, p.vel, p.quat, p.angmom, p.force, p.torque, p.omega, p.mass,
                     p.inertia, p.r_eq, p.material_id, p.shape_id, self.active,
                     np.zeros((n, 6)))
        sh = scene.shapes
        self.shp = (np.ascontiguousarray(sh.shape_class, np.int64), sh.semi_axes, sh.blockiness,
                    sh.r_bound, sh.centroid, sh.q_principal)
        self.pose = (scene.origin, scene.rot)
        pl = scene.planes
        self.planes = (pl.point, pl.normal, np.ascontiguousarray(pl.active, np.bool_),
                       np.ascontiguousarray(pl.material, np.int64), pl.velocity)
        self.has_mesh = scene.walls is not None and len(scene.walls.triangles) > 0
        self.counts = np.zeros(2, np.int64)
        self.stats = np.zeros(N_STATS, np.int64)
        self.fstats = np.zeros(N_FSTATS)
        self.plane_cap = 2 * n
        self.mesh_cap = 2 * n + 16
        # The material every particle has, or -1 (kernels.pair_rows): fixed for the call.
        mat = p.material_id
        self.common_material = np.array([int(mat[0]) if n and np.all(mat == mat[0]) else -1],
                                        np.int64)
        self._load_walls_lists()
        self._pairs_changed()

    # -- the pair list --------------------------------------------------------------------------
    def _pairs_changed(self) -> None:
        s = self.scene
        c = s.contacts
        n = s.particles.n
        m = c.pair_i.size
        if c.origin_at_build is None or c.origin_at_build.shape[0] != n:
            # Never built: "moved infinitely far, nothing active at the build" asks for one.
            self.build = (np.full((n, 3), np.nan), np.zeros(n, np.bool_))
        else:
            self.build = (c.origin_at_build, np.ascontiguousarray(c.active_at_build, np.bool_))
        # The (particle, plane) pairs within reach until the next rebuild (none before a
        # first build, which the first evaluation asks for).
        pl = s.planes
        if c.origin_at_build is None or c.origin_at_build.shape[0] != n:
            cand = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        else:
            cand = plane_candidate_lists(c.origin_at_build, s.particles.shape_id,
                                         s.shapes.r_bound, c.active_at_build, pl.point,
                                         pl.normal, pl.active, s.skin)
        self.planes = self.planes[:5] + cand
        rows, start, law_rows = _class_rows(s, self.active, self.all_active)
        self.pairs = (c.pair_i, c.pair_j, c.hist, rows, start, law_rows) + \
            certificate_paths(s) + (self.common_material,)
        self.pscr = (_work(s, "touch", (m,), np.bool_), _work(s, "overlap", (m,)),
                     _work(s, "normal", (m, 3)), _work(s, "point", (m, 3)),
                     _work(s, "status", (m,), np.int64), _work(s, "iters", (m,), np.int64),
                     _work(s, "reduce_spare_force", (n, 3)),
                     _work(s, "reduce_spare_torque", (n, 3)),
                     _work(s, "reduce_part_stats", (2, N_PART_STATS)),
                     _work(s, "law_block", (2, B_COLUMNS * LAW_BLOCK)))
        # Every row counts as touching until it is evaluated: the fused sphere pass clears the
        # springs of a row it finds apart only if the row touched before (kernels.pair_rows).
        # (Rows of removed particles are never evaluated, and nothing reads their flags.)
        self.pscr[0][:m] = True
        self.mesh = _mesh_tuple(s) if self.has_mesh else _no_mesh()
        self._mesh_buffers()

    # -- wall-contact lists ---------------------------------------------------------------------
    def _load_walls_lists(self) -> None:
        c = self.scene.contacts
        kp = c.wall_p.size
        km = c.mesh_p.size
        self.plane_cap = max(self.plane_cap, kp)
        self.mesh_cap = max(self.mesh_cap, km)
        self._plane_buffers()
        self.pbuf[0][:kp] = c.wall_p
        self.pbuf[1][:kp] = c.wall_w
        self.pbuf[2][:kp] = c.wall_hist
        self.counts[0] = kp
        self._mesh_buffers()
        self.mbuf[11][:km] = c.mesh_p
        self.mbuf[12][:km] = c.mesh_key
        self.mbuf[13][:km] = c.mesh_hist
        self.counts[1] = km

    def _plane_buffers(self) -> None:
        s = self.scene
        k = self.plane_cap
        n_planes = s.planes.point.shape[0]
        self.pbuf = (_work(s, "plane_old_p", (k,), np.int64),
                     _work(s, "plane_old_w", (k,), np.int64),
                     _work(s, "plane_old_hist", (k, N_HIST)),
                     _work(s, "plane_p", (k,), np.int64), _work(s, "plane_w", (k,), np.int64),
                     _work(s, "plane_overlap", (k,)), _work(s, "plane_point", (k, 3)),
                     _work(s, "plane_hist", (k, N_HIST)), _work(s, "plane_normal", (k, 3)),
                     np.zeros((2, n_planes, 3)))

    def _grow_planes(self) -> None:
        """Room for every particle on every plane (always enough), keeping the old list."""
        s = self.scene
        k = self.counts[0]
        old = (self.pbuf[0][:k].copy(), self.pbuf[1][:k].copy(), self.pbuf[2][:k].copy())
        self.plane_cap = max(self.plane_cap + 1, s.particles.n * s.planes.point.shape[0])
        self._plane_buffers()
        for buf, arr in zip(self.pbuf[:3], old):
            buf[:k] = arr

    def _mesh_buffers(self) -> None:
        s = self.scene
        k = self.mesh_cap
        n_cand = self.mesh[18].shape[0] if hasattr(self, "mesh") else 0
        n_walls = len(s.walls.names) if self.has_mesh else 0
        self.mbuf = (_work(s, "mesh_face", (n_cand, N_FACE_VALUES)),
                     _work(s, "mesh_slot", (n_cand, N_SLOTS, N_SLOT_VALUES)),
                     _work(s, "mesh_failed", (1,), np.int64),
                     _work(s, "mesh_out_p", (k,), np.int64),
                     _work(s, "mesh_out_kind", (k,), np.int64),
                     _work(s, "mesh_out_feature", (k,), np.int64),
                     _work(s, "mesh_out_tri", (k,), np.int64), _work(s, "mesh_out_overlap", (k,)),
                     _work(s, "mesh_out_normal", (k, 3)), _work(s, "mesh_out_point", (k, 3)),
                     _work(s, "mesh_order", (k,), np.int64),
                     _work(s, "mesh_old_p", (k,), np.int64),
                     _work(s, "mesh_old_key", (k,), np.int64),
                     _work(s, "mesh_old_hist", (k, N_HIST)),
                     _work(s, "mesh_p", (k,), np.int64), _work(s, "mesh_key", (k,), np.int64),
                     _work(s, "mesh_w", (k,), np.int64), _work(s, "mesh_overlap", (k,)),
                     _work(s, "mesh_normal", (k, 3)), _work(s, "mesh_point", (k, 3)),
                     _work(s, "mesh_hist", (k, N_HIST)), np.zeros((2, n_walls, 3)))

    def _grow_mesh(self) -> None:
        k = self.counts[1]
        old = (self.mbuf[11][:k].copy(), self.mbuf[12][:k].copy(), self.mbuf[13][:k].copy())
        self.mesh_cap = 2 * self.mesh_cap
        self._mesh_buffers()
        for buf, arr in zip(self.mbuf[11:14], old):
            buf[:k] = arr

    def _store_walls_lists(self) -> None:
        c = self.scene.contacts
        kp, km = int(self.counts[0]), int(self.counts[1])
        c.wall_p = self.pbuf[0][:kp].copy()
        c.wall_w = self.pbuf[1][:kp].copy()
        c.wall_hist = self.pbuf[2][:kp].copy()
        c.mesh_p = self.mbuf[11][:km].copy()
        c.mesh_key = self.mbuf[12][:km].copy()
        c.mesh_hist = self.mbuf[13][:km].copy()
        if self.has_mesh:
            self.scene.wall_force = self.mbuf[-1][0].copy()

    # -- running --------------------------------------------------------------------------------
    def call(self, n_steps: int, stop_ratio: float) -> tuple[int, int, int, int]:
        """Run the kernel until its ``n_steps`` are done (0: one force evaluation) or a step
        exceeds ``stop_ratio``, handling rebuilds and buffer growth. Returns (steps done, code,
        Newton failures and iterations summed over the steps)."""
        s = self.scene
        g = (float(s.gravity[0]), float(s.gravity[1]), float(s.gravity[2]))
        done = failures = iterations = 0
        half_done = False
        kernel = run_steps_serial if numba.get_num_threads() == 1 else run_steps
        while True:
            code = kernel(n_steps - done if n_steps else 0, half_done, s.dt, g, stop_ratio,
                          self.part, self.shp, self.pose, self.pairs, self.pscr, self.planes,
                          self.pbuf, self.mesh, self.mbuf, self.counts, self.build, s.skin,
                          s.pair_params, s.newton_tol, s.newton_max_iter, self.stats,
                          self.fstats)
            steps = int(self.stats[S_STEPS])
            done += steps
            failures += int(self.stats[S_SUM_FAILURES])
            iterations += int(self.stats[S_SUM_ITERATIONS])
            if code in (RUN_DONE, RUN_OVERLAP):
                break
            # Mid-step: the first half of the next step is done, the evaluation was not.
            half_done = n_steps > 0
            if code == RUN_REBUILD:
                _rebuild(s, self.active)
                self._pairs_changed()
            elif code == RUN_GROW_PLANES:
                self._grow_planes()
            elif code == RUN_GROW_MESH:
                self._grow_mesh()
        self._store_walls_lists()
        s.step += done
        s.time = s.step * s.dt
        return done, code, failures, iterations

    def stats_of(self, steps: int, failures: int, iterations: int) -> StepStats:
        st = self.stats
        kind = int(st[S_WORST_KIND])
        w = int(st[S_WORST_WALL])
        wall = ""
        if kind == WORST_PLANE:
            wall = f"plane {w}"
        elif kind == WORST_MESH:
            wall = self.scene.walls.names[w]
        return StepStats(contacts=int(st[S_CONTACTS]), wall_contacts=int(st[S_WALL_CONTACTS]),
                         newton_failures=int(st[S_FAILURES]),
                         newton_iterations=int(st[S_ITERATIONS]), sliding=int(st[S_SLIDING]),
                         max_overlap_ratio=float(self.fstats[F_MAX_RATIO]),
                         worst_i=int(st[S_WORST_I]), worst_j=int(st[S_WORST_J]),
                         worst_wall=wall, steps=steps, total_newton_failures=failures,
                         total_newton_iterations=iterations)


def compute_forces(scene: Scene) -> StepStats:
    """Fill particles.force / torque (and omega) for the current state; the tangential springs
    and warm starts advance as in a step."""
    run = _Run(scene)
    done, _, failures, iterations = run.call(0, math.inf)
    return run.stats_of(done, failures, iterations)


def advance(scene: Scene, steps: int = 1, on_step=None, stop_overlap: float = math.inf
            ) -> StepStats:
    """Advance ``steps`` steps and return the counters of the last one (``StepStats``, with the
    Newton counters summed over all of them). ``on_step(scene, stats)``, if given, is called
    after each step (the steps then go through the kernel one at a time). The call returns
    early, after the step, when a step's largest overlap / r_eq exceeds ``stop_overlap``."""
    if steps <= 0:
        return StepStats()
    if on_step is None:
        run = _Run(scene)
        done, _, failures, iterations = run.call(steps, stop_overlap)
        return run.stats_of(done, failures, iterations)
    stats = StepStats()
    for _ in range(steps):
        run = _Run(scene)  # the callback may change the state, statuses included
        done, code, failures, iterations = run.call(1, stop_overlap)
        stats = run.stats_of(done, failures, iterations)
        on_step(scene, stats)
        if code == RUN_OVERLAP:
            break
    return stats
