"""Reference time step written out in Python: one kernel call per operation, NumPy glue between
them, the neighbour list rebuilt by the Python broad-phase wrapper and the mesh candidates
culled afresh every step with no skin (``geom_mesh.mesh_contacts``).

This is the step as polysq ran it before the fused kernel (kernels.stepper); the tests hold
the fused kernel to it bit for bit. It shares the per-operation kernels (that is the point: the
fused kernel must call them in the same order on the same data), not the orchestration: the
rebuild test, class dispatch, wall-contact lists and history carry here are its own.
"""

from __future__ import annotations

import numpy as np

from polysq_cli.engine.dispatch import PAIR_GEOMETRY, pair_class
from polysq_cli.engine.forces import certificate_paths
from polysq_cli.kernels.broadphase import build_pairs, needs_rebuild
from polysq_cli.kernels.constants import N_HIST, ST_CONVERGED, ST_SEPARATED
from polysq_cli.kernels.geom_mesh import mesh_contacts
from polysq_cli.kernels.geom_wall import geom_planes, plane_candidate_lists
from polysq_cli.kernels.history import carry_history
from polysq_cli.kernels.integrate import (angular_velocity, integrate_first_half,
                                          integrate_second_half)
from polysq_cli.kernels.law_hertz_mindlin import (law_hertz_mindlin, law_hertz_mindlin_wall,
                                                  reduce_forces, reduce_wall_forces)
from polysq_cli.kernels.pose import geometric_pose, pose_path
from polysq_cli.state.particles import ACTIVE

FEATURE_STRIDE = 1 << 40


def forces(scene) -> dict:
    """One force evaluation; returns the counters of kernels.stepper's statistics."""
    p = scene.particles
    n = p.n
    stats = dict(contacts=0, wall_contacts=0, failures=0, iterations=0, sliding=0, ratio=0.0)
    active = p.status == ACTIVE
    p.force[:] = 0.0
    p.torque[:] = 0.0
    angular_velocity(p.quat, p.angmom, p.inertia, p.omega, np.empty((n, 6)))
    if scene.origin is None or scene.origin.shape[0] != n:
        scene.origin = np.zeros((n, 3))
        scene.rot = np.zeros((n, 9))
    geometric_pose(p.pos, p.quat, p.shape_id, scene.shapes.centroid, scene.shapes.q_principal,
                   scene.origin, scene.rot)
    c = scene.contacts
    if c.origin_at_build is None or needs_rebuild(scene.origin, c.origin_at_build, active,
                                                  c.active_at_build, scene.skin):
        radius = scene.shapes.r_bound[p.shape_id]
        new_i, new_j = build_pairs(scene.origin, radius, active, scene.skin)
        new_hist = np.zeros((new_i.size, N_HIST))
        carry_history(c.pair_i, c.pair_j, c.hist, new_i, new_j, new_hist)
        c.pair_i, c.pair_j, c.hist = new_i, new_j, new_hist
        c.pair_class = pair_class(scene.shapes.shape_class, p.shape_id, new_i, new_j)
        c.origin_at_build = scene.origin.copy()
        c.active_at_build = active.copy()
        c.rebuilds += 1
    _pairs(scene, active, stats, _paths(scene))
    if scene.planes.point.shape[0]:
        _planes(scene, active, stats)
    if scene.walls is not None and scene.walls.triangles.shape[0]:
        _mesh(scene, active, stats)
    return stats


def _paths(scene):
    """The particles' paths for the separation certificates (the engine's arrays), advanced by
    this step's poses."""
    path, path_origin, path_rot = certificate_paths(scene)
    if path.size:
        pose_path(scene.origin, scene.rot, scene.particles.shape_id, scene.shapes.r_bound, path,
                  path_origin, path_rot)
    return path


def _note(stats, ratios):
    if ratios.size and ratios.max() > stats["ratio"]:
        stats["ratio"] = float(ratios.max())


def _pairs(scene, active, stats, path):
    p = scene.particles
    c = scene.contacts
    m = c.pair_i.size
    if m == 0:
        return
    live = None if active.all() else active[c.pair_i] & active[c.pair_j]
    touch = np.zeros(m, bool)
    overlap = np.zeros(m)
    normal = np.zeros((m, 3))
    point = np.zeros((m, 3))
    status = np.full(m, ST_SEPARATED, np.int64)
    iters = np.zeros(m, np.int64)
    sh = scene.shapes
    for klass, kernel in PAIR_GEOMETRY.items():
        rows = np.flatnonzero(c.pair_class == klass)
        if live is not None:
            rows = rows[live[rows]]
        if rows.size == 0:
            continue
        stats["failures"] += kernel(rows, c.pair_i, c.pair_j, scene.origin, scene.rot,
                                    p.shape_id, sh.semi_axes, sh.blockiness, sh.r_bound,
                                    path, c.hist,
                                    scene.newton_tol, scene.newton_max_iter, touch, overlap,
                                    normal, point, status, iters)
    stats["iterations"] += int(iters.sum())
    touch &= status == ST_CONVERGED
    rows = np.arange(m, dtype=np.int64) if live is None else np.flatnonzero(live)
    force = np.zeros((m, 3))
    torque_i = np.zeros((m, 3))
    torque_j = np.zeros((m, 3))
    stats["sliding"] += law_hertz_mindlin(rows, c.pair_i, c.pair_j, touch, overlap, normal, point,
                                          p.pos, p.vel, p.omega, p.quat, p.mass, p.inertia,
                                          p.r_eq, p.material_id, scene.pair_params, c.hist,
                                          scene.dt, force, torque_i, torque_j)
    contact_rows = np.flatnonzero(touch)
    reduce_forces(c.pair_i, c.pair_j, contact_rows, force, torque_i, torque_j, p.force, p.torque)
    stats["contacts"] += contact_rows.size
    ci, cj = c.pair_i[contact_rows], c.pair_j[contact_rows]
    _note(stats, overlap[contact_rows] / np.minimum(p.r_eq[ci], p.r_eq[cj]))


def _planes(scene, active, stats):
    p = scene.particles
    pl = scene.planes
    sh = scene.shapes
    cap = p.n * pl.point.shape[0]
    wp = np.zeros(cap, np.int64)
    ww = np.zeros(cap, np.int64)
    ov = np.zeros(cap)
    pts = np.zeros((cap, 3))
    cand = plane_candidate_lists(scene.origin, p.shape_id, sh.r_bound, active, pl.point,
                                 pl.normal, pl.active, 0.0)
    k = geom_planes(*cand, scene.origin, scene.rot, p.shape_id, sh.shape_class, sh.semi_axes,
                    sh.blockiness, sh.r_bound, active, pl.point, pl.normal, pl.active, wp, ww, ov,
                    pts)
    wp, ww, ov, pts = wp[:k], ww[:k], ov[:k], pts[:k]
    c = scene.contacts
    hist = np.zeros((k, N_HIST))
    carry_history(c.wall_p, c.wall_w, c.wall_hist, wp, ww, hist)
    c.wall_p, c.wall_w, c.wall_hist = wp, ww, hist
    if k == 0:
        return
    rows = np.arange(k, dtype=np.int64)
    force = np.zeros((k, 3))
    torque = np.zeros((k, 3))
    stats["sliding"] += law_hertz_mindlin_wall(rows, wp, ww, np.ones(k, bool), ov,
                                               pl.normal[ww], pts, p.pos, p.vel, p.omega, p.quat,
                                               p.mass, p.inertia, p.r_eq, p.material_id,
                                               pl.velocity, pl.material, scene.pair_params, hist,
                                               scene.dt, force, torque)
    reduce_wall_forces(wp, ww, rows, force, torque, p.force, p.torque, np.zeros((len(pl.point), 3)))
    stats["wall_contacts"] += k
    _note(stats, ov / p.r_eq[wp])


def _mesh(scene, active, stats):
    p = scene.particles
    walls = scene.walls
    res = mesh_contacts(walls, scene.shapes, scene.origin, scene.rot, p.shape_id, active,
                        tol=scene.newton_tol, max_iter=scene.newton_max_iter)
    stats["failures"] += res["n_failed"]
    key = res["kind"] * FEATURE_STRIDE + res["feature"]
    order = np.lexsort((key, res["particle"]))
    wp = res["particle"][order].astype(np.int64)
    wk = key[order].astype(np.int64)
    c = scene.contacts
    hist = np.zeros((wp.size, N_HIST))
    carry_history(c.mesh_p, c.mesh_key, c.mesh_hist, wp, wk, hist)
    c.mesh_p, c.mesh_key, c.mesh_hist = wp, wk, hist
    k = wp.size
    total = np.zeros((len(walls.names), 3))
    if k:
        ww = walls.wall_id[res["triangle"][order]].astype(np.int64)
        ov = res["overlap"][order]
        rows = np.arange(k, dtype=np.int64)
        force = np.zeros((k, 3))
        torque = np.zeros((k, 3))
        material = np.full(len(walls.names), scene.wall_material, np.int64)
        stats["sliding"] += law_hertz_mindlin_wall(
            rows, wp, ww, np.ones(k, bool), ov, res["normal"][order], res["point"][order], p.pos,
            p.vel, p.omega, p.quat, p.mass, p.inertia, p.r_eq, p.material_id,
            np.asarray(walls.velocity, float), material, scene.pair_params, hist, scene.dt, force,
            torque)
        reduce_wall_forces(wp, ww, rows, force, torque, p.force, p.torque, total)
        stats["wall_contacts"] += k
        _note(stats, ov / p.r_eq[wp])
    scene.wall_force = total


def advance(scene, steps: int) -> dict:
    """``steps`` velocity-Verlet / NO_SQUISH steps; the counters of the last one."""
    p = scene.particles
    g = tuple(float(x) for x in scene.gravity)
    stats = {}
    for _ in range(steps):
        active = p.status == ACTIVE
        integrate_first_half(scene.dt, p.pos, p.vel, p.quat, p.angmom, p.force, p.torque, p.mass,
                             p.inertia, active, g)
        stats = forces(scene)
        integrate_second_half(scene.dt, p.vel, p.angmom, p.force, p.torque, p.mass, active, g)
        scene.step += 1
        scene.time = scene.step * scene.dt
    return stats
