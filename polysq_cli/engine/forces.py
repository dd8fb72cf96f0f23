"""One force evaluation: poses, broad phase, contact geometry per pair class, contact law,
walls, reduction (DESIGN.md §3 operation list). Gravity is applied by the integrator.

Python dispatches once per pair class per step; kernels of classes absent from the scene are
never called (DESIGN.md rule 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polysq_cli.engine.dispatch import PAIR_GEOMETRY, pair_class
from polysq_cli.engine.scene import Scene
from polysq_cli.kernels.broadphase import build_pairs, needs_rebuild
from polysq_cli.kernels.constants import N_HIST, ST_CONVERGED, ST_SEPARATED
from polysq_cli.kernels.geom_mesh import mesh_contacts
from polysq_cli.kernels.geom_wall import geom_planes
from polysq_cli.kernels.history import carry_history
from polysq_cli.kernels.integrate import angular_velocity
from polysq_cli.kernels.law_hertz_mindlin import (law_hertz_mindlin, law_hertz_mindlin_wall,
                                                  reduce_forces, reduce_wall_forces)
from polysq_cli.kernels.pose import geometric_pose
from polysq_cli.state.particles import ACTIVE


@dataclass
class StepStats:
    """Counters of one force evaluation (summed into series.csv by the stages)."""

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

    def note_overlap(self, ratios: np.ndarray, i: np.ndarray, j: np.ndarray | None = None,
                     wall=None) -> None:
        """Keep the largest of ``ratios`` (overlap / r_eq of the smaller body) and its bodies:
        particles ``i[k]`` and ``j[k]``, or particle ``i[k]`` and the wall named ``wall(k)``."""
        k = int(np.argmax(ratios))
        if ratios[k] > self.max_overlap_ratio:
            self.max_overlap_ratio = float(ratios[k])
            self.worst_i = int(i[k])
            self.worst_j = int(j[k]) if j is not None else -1
            self.worst_wall = wall(k) if wall is not None else ""


def _work(scene: Scene, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
    """A work array of ``shape`` kept on the scene between steps: reallocated (with room to
    grow by half) only when a larger one is needed, so a step allocates nothing in the common
    case. Contents are whatever the last step left; callers write what they read."""
    buf = scene.scratch.get(name)
    if buf is None or buf.shape[0] < shape[0] or buf.shape[1:] != shape[1:] or \
            buf.dtype != dtype:
        buf = np.empty((max(shape[0], int(1.5 * shape[0]) + 16),) + shape[1:], dtype)
        scene.scratch[name] = buf
    return buf[:shape[0]]


def _rebuild(scene: Scene, origin: np.ndarray, active: np.ndarray) -> None:
    c = scene.contacts
    p = scene.particles
    radius = scene.shapes.r_bound[p.shape_id]
    new_i, new_j = build_pairs(origin, radius, active, scene.skin)
    new_hist = np.zeros((new_i.size, N_HIST))
    carry_history(c.pair_i, c.pair_j, c.hist, new_i, new_j, new_hist)
    c.pair_i, c.pair_j, c.hist = new_i, new_j, new_hist
    c.pair_class = pair_class(scene.shapes.shape_class, p.shape_id, new_i, new_j)
    scene.scratch.pop("class_rows", None)  # recomputed from the new list on first use
    c.origin_at_build = origin.copy()
    c.active_at_build = active.copy()
    c.rebuilds += 1


def compute_forces(scene: Scene) -> StepStats:
    """Fill particles.force / torque (and omega) for the current state."""
    p = scene.particles
    stats = StepStats()
    n = p.n
    active = p.status == ACTIVE
    p.force[:] = 0.0
    p.torque[:] = 0.0
    angular_velocity(p.quat, p.angmom, p.inertia, p.omega)
    if scene.origin is None or scene.origin.shape[0] != n:
        scene.origin = np.zeros((n, 3))
        scene.rot = np.zeros((n, 9))
    geometric_pose(p.pos, p.quat, p.shape_id, scene.shapes.centroid, scene.shapes.q_principal,
                   scene.origin, scene.rot)
    c = scene.contacts
    if c.origin_at_build is None or c.origin_at_build.shape[0] != n or needs_rebuild(
            scene.origin, c.origin_at_build, active, c.active_at_build, scene.skin):
        _rebuild(scene, scene.origin, active)
    _particle_pairs(scene, active, stats)
    if scene.planes.point.shape[0]:
        _plane_contacts(scene, active, stats)
    if scene.walls is not None and scene.walls.triangles.shape[0]:
        _mesh_contacts(scene, active, stats)
    return stats


def _particle_pairs(scene: Scene, active: np.ndarray, stats: StepStats) -> None:
    p = scene.particles
    c = scene.contacts
    m = c.pair_i.size
    if m == 0:
        return
    # Rows of each pair class, fixed until the next rebuild (or checkpoint restore).
    if "class_rows" not in scene.scratch:
        scene.scratch["class_rows"] = {klass: rows for klass in PAIR_GEOMETRY
                                       if (rows := np.flatnonzero(c.pair_class == klass)).size}
    live = None if active.all() else active[c.pair_i] & active[c.pair_j]
    touch = _work(scene, "touch", (m,), np.bool_)
    overlap = _work(scene, "overlap", (m,))
    normal = _work(scene, "normal", (m, 3))
    point = _work(scene, "point", (m, 3))
    status = _work(scene, "status", (m,), np.int64)
    iters = _work(scene, "iters", (m,), np.int64)
    touch[:] = False
    iters[:] = 0
    status[:] = ST_SEPARATED
    sh = scene.shapes
    for klass, rows in scene.scratch["class_rows"].items():
        if live is not None:
            rows = rows[live[rows]]
            if rows.size == 0:
                continue
        stats.newton_failures += PAIR_GEOMETRY[klass](
            rows, c.pair_i, c.pair_j, scene.origin, scene.rot, p.shape_id, sh.semi_axes,
            sh.blockiness, sh.r_bound, c.hist, scene.newton_tol, scene.newton_max_iter, touch,
            overlap, normal, point, status, iters)
    stats.newton_iterations += int(iters.sum())
    # Non-converged rows carry no force (counted above); stale rows of inactive particles are
    # not evaluated at all.
    touch &= status == ST_CONVERGED
    rows = np.arange(m, dtype=np.int64) if live is None else np.flatnonzero(live)
    force = _work(scene, "force", (m, 3))
    torque_i = _work(scene, "torque_i", (m, 3))
    torque_j = _work(scene, "torque_j", (m, 3))
    stats.sliding += law_hertz_mindlin(rows, c.pair_i, c.pair_j, touch, overlap, normal, point,
                                       p.pos, p.vel, p.omega, p.quat, p.mass, p.inertia, p.r_eq,
                                       p.material_id,
                                       scene.pair_params, c.hist, scene.dt, force, torque_i,
                                       torque_j)
    contact_rows = np.flatnonzero(touch)
    reduce_forces(c.pair_i, c.pair_j, contact_rows, force, torque_i, torque_j, p.force, p.torque)
    stats.contacts += contact_rows.size
    if contact_rows.size:
        ci = c.pair_i[contact_rows]
        cj = c.pair_j[contact_rows]
        stats.note_overlap(overlap[contact_rows] / np.minimum(p.r_eq[ci], p.r_eq[cj]), ci, cj)


def _plane_contacts(scene: Scene, active: np.ndarray, stats: StepStats) -> None:
    p = scene.particles
    pl = scene.planes
    sh = scene.shapes
    n, P = p.n, pl.point.shape[0]
    # Room for every particle on two walls; a corner-packed scene that needs more retries.
    cap = 2 * n
    while True:
        wp = _work(scene, "plane_p", (cap,), np.int64)
        ww = _work(scene, "plane_w", (cap,), np.int64)
        ov = _work(scene, "plane_overlap", (cap,))
        pts = _work(scene, "plane_point", (cap, 3))
        k = geom_planes(scene.origin, scene.rot, p.shape_id, sh.shape_class, sh.semi_axes,
                        sh.blockiness, sh.r_bound, active, pl.point, pl.normal, pl.active, wp,
                        ww, ov, pts)
        if k >= 0:
            break
        cap = n * P
    wp, ww, ov, pts = wp[:k].copy(), ww[:k].copy(), ov[:k], pts[:k]
    c = scene.contacts
    hist = np.zeros((k, N_HIST))
    carry_history(c.wall_p, c.wall_w, c.wall_hist, wp, ww, hist)
    c.wall_p, c.wall_w, c.wall_hist = wp, ww, hist
    if k == 0:
        return
    rows = np.arange(k, dtype=np.int64)
    touch = np.ones(k, bool)
    nrm = pl.normal[ww]
    force = np.zeros((k, 3))
    torque = np.zeros((k, 3))
    stats.sliding += law_hertz_mindlin_wall(rows, wp, ww, touch, ov, nrm, pts, p.pos, p.vel,
                                            p.omega, p.quat, p.mass, p.inertia, p.r_eq,
                                            p.material_id, pl.velocity, pl.material,
                                            scene.pair_params, hist, scene.dt, force, torque)
    wall_total = np.zeros((P, 3))
    reduce_wall_forces(wp, ww, rows, force, torque, p.force, p.torque, wall_total)
    stats.wall_contacts += k
    stats.note_overlap(ov / p.r_eq[wp], wp, wall=lambda r: f"plane {int(ww[r])}")


# History key of a mesh feature: kind (face, edge, vertex) above the feature index.
_FEATURE_STRIDE = 1 << 40


def _mesh_contacts(scene: Scene, active: np.ndarray, stats: StepStats) -> None:
    """Face, edge and vertex contacts with the triangle-mesh walls (geom_mesh); each feature is
    counted once, history is carried per (particle, feature)."""
    p = scene.particles
    walls = scene.walls
    res = mesh_contacts(walls, scene.shapes, scene.origin, scene.rot, p.shape_id, active,
                        tol=scene.newton_tol, max_iter=scene.newton_max_iter)
    stats.newton_failures += res["n_failed"]
    key = res["kind"] * _FEATURE_STRIDE + res["feature"]
    order = np.lexsort((key, res["particle"]))
    wp = res["particle"][order].astype(np.int64)
    wk = key[order].astype(np.int64)
    c = scene.contacts
    hist = np.zeros((wp.size, N_HIST))
    carry_history(c.mesh_p, c.mesh_key, c.mesh_hist, wp, wk, hist)
    c.mesh_p, c.mesh_key, c.mesh_hist = wp, wk, hist
    k = wp.size
    if k == 0:
        return
    ww = walls.wall_id[res["triangle"][order]].astype(np.int64)
    ov = res["overlap"][order]
    nrm = res["normal"][order]
    pts = res["point"][order]
    rows = np.arange(k, dtype=np.int64)
    force = np.zeros((k, 3))
    torque = np.zeros((k, 3))
    wall_material = np.full(len(walls.names), scene.wall_material, np.int64)
    stats.sliding += law_hertz_mindlin_wall(rows, wp, ww, np.ones(k, bool), ov, nrm, pts, p.pos,
                                            p.vel, p.omega, p.quat, p.mass, p.inertia, p.r_eq,
                                            p.material_id, np.asarray(walls.velocity, float),
                                            wall_material, scene.pair_params, hist, scene.dt,
                                            force, torque)
    wall_total = np.zeros((len(walls.names), 3))
    reduce_wall_forces(wp, ww, rows, force, torque, p.force, p.torque, wall_total)
    scene.wall_force = wall_total
    stats.wall_contacts += k
    stats.note_overlap(ov / p.r_eq[wp], wp, wall=lambda r: walls.names[int(ww[r])])
