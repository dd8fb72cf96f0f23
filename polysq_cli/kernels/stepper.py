"""Time steps inside one jitted call: integration, poses, contact geometry, law, reduction.

``run_steps`` advances a scene by up to ``n_steps`` velocity-Verlet / NO_SQUISH steps
(PHYSICS.md §8) without returning to Python, calling the same kernels in the same order as a
step written out in Python would:

    first half kick and drift -> omega -> geometric poses -> [neighbour list still valid?]
    -> plane geometry -> mesh geometry -> pair geometry per class -> pair law and sums
    (kernels.pair_rows) -> plane law and sums -> mesh law and sums -> second half kick.

``run_steps_serial`` is the same kernel without parallel loops (``_jit.serial_twin``), which
``engine.forces`` runs on one thread: the same results, without the cost of entering a parallel
loop.

It returns to its caller (``engine.forces``) only when the steps are done or when something
only the caller can do is needed, always at a point where calling again continues the same
step bit for bit:

* ``RUN_REBUILD``: an active particle moved more than skin / 2 since the neighbour lists were
  built (or became active, or its origin is not finite). The first half of the step is done;
  the caller rebuilds the pair list and the mesh candidates and calls again with
  ``half_done`` set.
* ``RUN_GROW_PLANES`` / ``RUN_GROW_MESH``: the plane or mesh contacts of this step do not fit
  their buffers. Nothing persistent was touched in this step's force evaluation (geometry of
  walls runs before the pairs' warm starts and springs are updated); the caller grows the
  buffers and calls again with ``half_done`` set.
* ``RUN_OVERLAP``: the step just finished has an overlap ratio above ``stop_ratio`` (the
  instability guard's per-step test); the step is complete.

Arguments are grouped in tuples of arrays (particles, shapes, pairs, ...; see ``engine.forces``
for their layout). Wall-contact lists change length every step; they live in capacity buffers
with their lengths in ``counts`` (0: plane contacts, 1: mesh contacts), the previous step's
list in the ``old`` buffers, the new one built in the ``new`` buffers and copied over once its
history has been carried.

Statistics of the last step and sums over the call go to ``stats`` (int64, ``S_*``) and
``fstats`` (float64, ``F_*``).
"""

from polysq_cli.kernels._jit import jit, serial_twin
from polysq_cli.kernels.broadphase import needs_rebuild
from polysq_cli.kernels.constants import ELLIPSOID, POLYSQ, SPHERE, SQ
from polysq_cli.kernels.geom_mesh import geom_mesh
from polysq_cli.kernels.geom_pairs import geom_polysq_polysq, geom_sphere_sphere, geom_sq_sq
from polysq_cli.kernels.geom_wall import geom_planes
from polysq_cli.kernels.history import carry_history
from polysq_cli.kernels.integrate import (angular_velocity, integrate_first_half,
                                          integrate_second_half)
from polysq_cli.kernels.pair_rows import pair_rows, wall_rows
from polysq_cli.kernels.pose import geometric_pose, pose_path, sphere_origins

RUN_DONE = 0
RUN_REBUILD = 1
RUN_GROW_PLANES = 2
RUN_GROW_MESH = 3
RUN_OVERLAP = 4

# stats (int64): the last force evaluation, then sums over the call.
S_STEPS = 0  # steps completed by this call
S_CONTACTS = 1
S_WALL_CONTACTS = 2
S_FAILURES = 3
S_ITERATIONS = 4
S_SLIDING = 5
S_WORST_I = 6
S_WORST_J = 7  # -1 for a wall contact
S_WORST_KIND = 8  # 0 none or a pair, 1 plane, 2 mesh wall
S_WORST_WALL = 9  # plane index or mesh wall id
S_SUM_FAILURES = 10
S_SUM_ITERATIONS = 11
N_STATS = 12
# fstats (float64)
F_MAX_RATIO = 0  # largest overlap / r_eq of the smaller body in the last evaluation
N_FSTATS = 1

WORST_PAIR = 0
WORST_PLANE = 1
WORST_MESH = 2

# History key of a mesh feature: kind (face, edge, vertex) above the feature index.
FEATURE_STRIDE = 1 << 40


@jit
def _note(stats, fstats, ratio, i, j, kind, wall):
    """Keep the largest overlap ratio of the evaluation (the first one on ties)."""
    if ratio > fstats[F_MAX_RATIO]:
        fstats[F_MAX_RATIO] = ratio
        stats[S_WORST_I] = i
        stats[S_WORST_J] = j
        stats[S_WORST_KIND] = kind
        stats[S_WORST_WALL] = wall


@jit
def _note_walls(k, wall_p, wall_w, overlap, r_eq, kind, stats, fstats):
    """``_note`` for the first k wall-contact rows (overlap / r_eq of the particle): one call,
    the running maximum kept in a register."""
    best = -1.0
    worst = -1
    for r in range(k):
        ratio = overlap[r] / r_eq[wall_p[r]]
        if ratio > best:
            best = ratio
            worst = r
    if worst >= 0:
        _note(stats, fstats, best, wall_p[worst], -1, kind, wall_w[worst])


@jit
def _plane_geometry(part, shp, pose, planes, pbuf):
    """Plane contacts of this step into the ``new`` plane buffers, among the candidate pairs of
    the neighbour-list build (planes[5], planes[6]); -1 when they do not fit."""
    active = part[12]
    origin, rot = pose
    shape_class, semi_axes, blockiness, r_bound = shp[0], shp[1], shp[2], shp[3]
    pl_point, pl_normal, pl_active, cand_p, cand_w = (planes[0], planes[1], planes[2],
                                                      planes[5], planes[6])
    new_p, new_w, new_ov, new_pt = pbuf[3], pbuf[4], pbuf[5], pbuf[6]
    return geom_planes(cand_p, cand_w, origin, rot, part[11], shape_class, semi_axes,
                       blockiness, r_bound, active, pl_point, pl_normal, pl_active, new_p, new_w,
                       new_ov, new_pt)


@jit(refcounted=True)
def _mesh_geometry(part, shp, pose, mesh, mbuf, tol, max_iter):
    """Mesh contacts of this step (geom_mesh) into the mesh output buffers; returns their count
    (larger than the buffers when they do not fit) and the number of failed solves."""
    origin, rot = pose
    (vertices, triangles, normals, tri_active, edges, edge_triangles, triangle_edges,
     edge_convex, vertex_convex, edge_owner, vertex_owner, vstart, vedge, region, wall_id,
     wall_vel, wall_material, cand_start, cand_tri, coplanar) = mesh
    face, slot, n_failed = mbuf[0], mbuf[1], mbuf[2]
    count = geom_mesh(cand_start, cand_tri, origin, rot, part[11], shp[0], shp[1], shp[2],
                      shp[3], shp[4], part[12], vertices, triangles, normals, tri_active, edges,
                      edge_triangles, triangle_edges, edge_convex, vertex_convex, edge_owner,
                      vertex_owner, vstart, vedge, region, coplanar[0], tol, max_iter, face,
                      slot, n_failed, mbuf[3], mbuf[4], mbuf[5], mbuf[6], mbuf[7], mbuf[8],
                      mbuf[9])
    return count, n_failed[0]


@jit(refcounted=True)
def _pairs(part, shp, pose, pairs, pscr, pair_params, tol, max_iter, dt, stats, fstats):
    """Particle-particle contacts: geometry per pair class, then law and sums in two fixed
    halves (kernels.pair_rows; sphere pairs only: the geometry too), with the counters of the
    evaluation."""
    pos, vel, quat, angmom, force_total, torque_total, omega, mass, inertia, r_eq, material_id, \
        shape_id, active, inv_inertia = part
    origin, rot = pose
    semi_axes, blockiness, r_bound = shp[1], shp[2], shp[3]
    pair_i, pair_j, hist, class_rows, class_start, law_rows, path, path_origin, path_rot, \
        common = pairs
    touch, overlap, normal, point, status, iters, spare_force, spare_torque, part_stats, \
        law_block = pscr
    # Sphere rows only: their geometry is done by pair_rows in the same pass.
    fused = class_start[1] == class_start[4]
    failures = 0
    for klass in (SPHERE, ELLIPSOID, SQ, POLYSQ):
        rows = class_rows[class_start[klass]:class_start[klass + 1]]
        if rows.shape[0] == 0 or fused:
            continue
        if klass == SPHERE:
            failures += geom_sphere_sphere(rows, pair_i, pair_j, origin, rot, shape_id,
                                           semi_axes, blockiness, r_bound, path, hist, tol,
                                           max_iter, touch, overlap, normal, point, status,
                                           iters)
        elif klass == POLYSQ:
            failures += geom_polysq_polysq(rows, pair_i, pair_j, origin, rot, shape_id,
                                           semi_axes, blockiness, r_bound, path, hist, tol,
                                           max_iter, touch, overlap, normal, point, status,
                                           iters)
        else:
            failures += geom_sq_sq(rows, pair_i, pair_j, origin, rot, shape_id, semi_axes,
                                   blockiness, r_bound, path, hist, tol, max_iter, touch,
                                   overlap, normal, point, status, iters)
    stats[S_FAILURES] += failures
    c, n_iter, sliding, best, worst = pair_rows(
        fused, law_rows, pair_i, pair_j, origin, shape_id, semi_axes, touch, overlap, normal,
        point, iters, pos, vel, omega, mass, inv_inertia, r_eq, material_id, pair_params,
        common[0], hist, dt, force_total, torque_total, spare_force, spare_torque, part_stats,
        law_block)
    if worst >= 0:
        _note(stats, fstats, best, pair_i[worst], pair_j[worst], WORST_PAIR, -1)
    stats[S_ITERATIONS] += n_iter
    stats[S_SLIDING] += sliding
    stats[S_CONTACTS] += c


@jit(refcounted=True)
def _planes(part, planes, pbuf, counts, k, pair_params, dt, stats, fstats, law_block):
    """Law and reduction of the ``k`` plane contacts in the ``new`` buffers, history carried
    from the previous step's list (both sorted by (particle, plane))."""
    pos, vel, quat, angmom, force_total, torque_total, omega, mass, inertia, r_eq, material_id, \
        shape_id, active, inv_inertia = part
    pl_point, pl_normal, pl_active, pl_material, pl_velocity = planes[:5]
    old_p, old_w, old_hist, new_p, new_w, new_ov, new_pt, new_hist, new_nrm, plane_total = pbuf
    n_old = counts[0]
    carry_history(old_p[:n_old], old_w[:n_old], old_hist[:n_old], new_p[:k], new_w[:k],
                  new_hist[:k])
    for r in range(k):
        w = new_w[r]
        for d in range(3):
            new_nrm[r, d] = pl_normal[w, d]
    plane_total[0, :, :] = 0.0
    stats[S_SLIDING] += wall_rows(k, new_p, new_w, new_ov, new_nrm, new_pt, pos, vel, omega,
                                  mass, inv_inertia, r_eq, material_id, pl_velocity, pl_material,
                                  pair_params, new_hist, dt, force_total, torque_total,
                                  plane_total, law_block)
    stats[S_WALL_CONTACTS] += k
    _note_walls(k, new_p, new_w, new_ov, r_eq, WORST_PLANE, stats, fstats)
    # The new list becomes the old one.
    for r in range(k):
        old_p[r] = new_p[r]
        old_w[r] = new_w[r]
        for h in range(old_hist.shape[1]):
            old_hist[r, h] = new_hist[r, h]
    counts[0] = k


@jit(refcounted=True)
def _mesh(part, mesh, mbuf, counts, k, pair_params, dt, stats, fstats, law_block):
    """Law and reduction of the ``k`` mesh contacts in geom_mesh's outputs: sorted by
    (particle, feature key), history carried per (particle, feature) from the last step."""
    pos, vel, quat, angmom, force_total, torque_total, omega, mass, inertia, r_eq, material_id, \
        shape_id, active, inv_inertia = part
    wall_id, wall_vel, wall_material = mesh[14], mesh[15], mesh[16]
    (face, slot, n_failed, out_particle, out_kind, out_feature, out_triangle, out_overlap,
     out_normal, out_point, order, old_p, old_key, old_hist, new_p, new_key, new_w, new_ov,
     new_nrm, new_pt, new_hist, wall_total) = mbuf
    # geom_mesh lists each particle's contacts together, particles ascending: sort each block
    # by feature key (insertion sort; a block holds a handful of rows).
    start = 0
    while start < k:
        end = start
        while end < k and out_particle[end] == out_particle[start]:
            end += 1
        for r in range(start, end):
            order[r] = r
        for r in range(start + 1, end):
            o = order[r]
            key = out_kind[o] * FEATURE_STRIDE + out_feature[o]
            q = r - 1
            while q >= start and out_kind[order[q]] * FEATURE_STRIDE + out_feature[order[q]] > key:
                order[q + 1] = order[q]
                q -= 1
            order[q + 1] = o
        start = end
    for r in range(k):
        o = order[r]
        new_p[r] = out_particle[o]
        new_key[r] = out_kind[o] * FEATURE_STRIDE + out_feature[o]
        new_w[r] = wall_id[out_triangle[o]]
        new_ov[r] = out_overlap[o]
        for d in range(3):
            new_nrm[r, d] = out_normal[o, d]
            new_pt[r, d] = out_point[o, d]
    n_old = counts[1]
    carry_history(old_p[:n_old], old_key[:n_old], old_hist[:n_old], new_p[:k], new_key[:k],
                  new_hist[:k])
    wall_total[0, :, :] = 0.0
    stats[S_SLIDING] += wall_rows(k, new_p, new_w, new_ov, new_nrm, new_pt, pos, vel, omega,
                                  mass, inv_inertia, r_eq, material_id, wall_vel, wall_material,
                                  pair_params, new_hist, dt, force_total, torque_total,
                                  wall_total, law_block)
    stats[S_WALL_CONTACTS] += k
    _note_walls(k, new_p, new_w, new_ov, r_eq, WORST_MESH, stats, fstats)
    for r in range(k):
        old_p[r] = new_p[r]
        old_key[r] = new_key[r]
        for h in range(old_hist.shape[1]):
            old_hist[r, h] = new_hist[r, h]
    counts[1] = k


@jit(refcounted=True)
def poses(part, shp, pose, pairs):
    """The geometric poses of a step: in a scene of spheres only with no certificate paths,
    the origins without the frames (``pose.sphere_origins``); otherwise origins and frames
    (``pose.geometric_pose``)."""
    pos = part[0]
    if pairs[6].shape[0] or not sphere_origins(pos, shp[4], pose[0]):
        geometric_pose(pos, part[2], part[11], shp[4], shp[5], pose[0], pose[1])


@jit(refcounted=True)
def _evaluate(part, shp, pose, pairs, pscr, planes, pbuf, mesh, mbuf, counts, build, skin,
              pair_params, tol, max_iter, dt, stats, fstats):
    """One force evaluation at the current state; returns RUN_DONE or why it could not."""
    pos, vel, quat, angmom, force_total, torque_total, omega, mass, inertia, r_eq, material_id, \
        shape_id, active, inv_inertia = part
    origin, rot = pose
    angular_velocity(quat, angmom, inertia, omega, inv_inertia)
    poses(part, shp, pose, pairs)
    if needs_rebuild(origin, build[0], active, build[1], skin):
        return RUN_REBUILD
    if pairs[6].shape[0]:
        # Bodies of the Newton classes: their separation certificates need the paths.
        pose_path(origin, rot, shape_id, shp[3], pairs[6], pairs[7], pairs[8])
    # Wall geometry first: it changes nothing persistent, so a buffer overflow can return here
    # and the call be repeated without advancing any spring or warm start twice.
    k_planes = 0
    if planes[0].shape[0]:
        k_planes = _plane_geometry(part, shp, pose, planes, pbuf)
        if k_planes < 0:
            return RUN_GROW_PLANES
    k_mesh = 0
    mesh_failures = 0
    if mesh[18].shape[0]:
        k_mesh, mesh_failures = _mesh_geometry(part, shp, pose, mesh, mbuf, tol, max_iter)
        if k_mesh > mbuf[3].shape[0]:
            return RUN_GROW_MESH
    for s in (S_CONTACTS, S_WALL_CONTACTS, S_FAILURES, S_ITERATIONS, S_SLIDING):
        stats[s] = 0
    stats[S_WORST_I] = -1
    stats[S_WORST_J] = -1
    stats[S_WORST_KIND] = WORST_PAIR
    stats[S_WORST_WALL] = -1
    fstats[F_MAX_RATIO] = 0.0
    force_total[:, :] = 0.0
    torque_total[:, :] = 0.0
    if pairs[0].shape[0]:
        _pairs(part, shp, pose, pairs, pscr, pair_params, tol, max_iter, dt, stats, fstats)
    if planes[0].shape[0]:
        _planes(part, planes, pbuf, counts, k_planes, pair_params, dt, stats, fstats,
                pscr[-1])
    else:
        counts[0] = 0
    if mesh[18].shape[0]:
        stats[S_FAILURES] += mesh_failures
        _mesh(part, mesh, mbuf, counts, k_mesh, pair_params, dt, stats, fstats, pscr[-1])
    else:
        counts[1] = 0
        mbuf[-1][0, :, :] = 0.0  # no wall is loaded
    stats[S_SUM_FAILURES] += stats[S_FAILURES]
    stats[S_SUM_ITERATIONS] += stats[S_ITERATIONS]
    return RUN_DONE


@jit(refcounted=True)
def run_steps(n_steps, half_done, dt, gravity, stop_ratio, part, shp, pose, pairs, pscr, planes,
              pbuf, mesh, mbuf, counts, build, skin, pair_params, tol, max_iter, stats, fstats):
    """Advance up to ``n_steps`` steps (module docstring); ``n_steps = 0`` evaluates the forces
    of the current state only (no integration). Returns a RUN_* code; ``stats[S_STEPS]`` counts
    the steps completed by this call.

    Parameters
    ----------
    n_steps : int. half_done : bool, the first half of the first step was done by an earlier
    call that returned RUN_REBUILD or RUN_GROW_*. dt : float, s. gravity : 3-tuple, m/s^2.
    stop_ratio : float, return RUN_OVERLAP after a step whose largest overlap / r_eq exceeds it.
    part, shp, pose, pairs, pscr, planes, pbuf, mesh, mbuf : array tuples (engine.forces).
    counts : (2,) int64, lengths of the previous plane and mesh contact lists, read and written.
    build : (origin_at_build (N, 3), active_at_build (N,)) of the neighbour lists; skin : m.
    pair_params : (M, M, N_PARAMS). tol, max_iter : Newton settings.
    stats : (N_STATS,) int64, fstats : (N_FSTATS,) float64, written (sums start from zero).
    """
    pos, vel, quat, angmom, force_total, torque_total, omega, mass, inertia, r_eq, material_id, \
        shape_id, active, inv_inertia = part
    stats[S_STEPS] = 0
    stats[S_SUM_FAILURES] = 0
    stats[S_SUM_ITERATIONS] = 0
    if n_steps == 0:
        return _evaluate(part, shp, pose, pairs, pscr, planes, pbuf, mesh, mbuf, counts, build,
                         skin, pair_params, tol, max_iter, dt, stats, fstats)
    for step in range(n_steps):
        if not (step == 0 and half_done):
            integrate_first_half(dt, pos, vel, quat, angmom, force_total, torque_total, mass,
                                 inertia, active, gravity)
        code = _evaluate(part, shp, pose, pairs, pscr, planes, pbuf, mesh, mbuf, counts, build,
                         skin, pair_params, tol, max_iter, dt, stats, fstats)
        if code != RUN_DONE:
            return code
        integrate_second_half(dt, vel, angmom, force_total, torque_total, mass, active, gravity)
        stats[S_STEPS] += 1
        if fstats[F_MAX_RATIO] > stop_ratio:
            return RUN_OVERLAP
    return RUN_DONE


# run_steps compiled without parallel loops, for one thread (kernels._jit, serial twins).
run_steps_serial = serial_twin(run_steps)
