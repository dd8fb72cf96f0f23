"""The fused step kernel (kernels.stepper through engine.forces) against the step written out
in Python (tests/reference/step_ref.py): the same states, contact lists and counters, with
neighbour rebuilds, inactive particles, every pair class, planes, mesh walls and a wall switched
off mid-run.

Not bit for bit: under the kernels' fastmath flags (``contract``, ``reassoc``) a kernel inlined
into the fused one may fuse or reorder a product differently from the same kernel called on its
own (the pebble's geometric origin differs in the last bit). States agree to 1e-9 of each
array's scale, contact lists and contact counts exactly. Within the fused kernel, results do not
depend on how the steps are split into calls (bit for bit, last test).
"""

import copy

import numpy as np
import pytest

from polysq_cli.config.schema import Container, Gate, Geometry, Hopper
from polysq_cli.engine.forces import advance, compute_forces
from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
from polysq_cli.geometry.mesh import build_walls
from polysq_cli.kernels.law_params import P_CONTACT_MASS
from polysq_cli.pipeline.insertion import random_quaternions
from polysq_cli.shapes import Shape
from polysq_cli.state.particles import DISCHARGED
from tests.reference import step_ref

D = 0.004
# No rolling friction: its torque follows w_rel / |w_rel|, which a last-bit difference can
# turn round near rest, so the two steps would not stay within tolerance.
MAT = MaterialSpec(2500.0, 5e8, 0.25, 0.4, 0.0, 0.3, restitution=0.5)
SHAPES = ("sphere", "ellipsoid", "cube", "pebble")
DT = 2e-6


def lattice(scene, n, lo, hi, rng, speed=0.3):
    """Particles on a jittered lattice filling the box lo..hi, random orientations, random
    velocities of up to ``speed`` and spins."""
    r = float(scene.shapes.r_bound.max())
    a = 2.02 * r
    counts = np.maximum(1, ((np.asarray(hi) - np.asarray(lo)) / a).astype(int))
    quats = random_quaternions(rng, n)
    k = 0
    for iz in range(counts[2]):
        for iy in range(counts[1]):
            for ix in range(counts[0]):
                if k == n:
                    return
                origin = np.asarray(lo) + a * (np.array([ix, iy, iz]) + 0.5)
                scene.place(k, origin + rng.uniform(-0.01, 0.01, 3) * r, quats[k],
                            vel=rng.uniform(-speed, speed, 3), omega=rng.uniform(-50, 50, 3))
                k += 1
    assert k == n, "box too small for the particles"


def mixed_box(n=48, seed=1, kinds=SHAPES):
    shapes = [Shape.preset(s, d_eq=D) for s in kinds]
    half = 0.008
    planes = Planes.of([(0, 0, 0), (-half, 0, 0), (half, 0, 0), (0, -half, 0), (0, half, 0)],
                       [(0, 0, 1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)])
    rng = np.random.default_rng(seed)
    scene = Scene.build(shapes, [MAT], n, dt=DT, gravity=(0, 0, -98.1), planes=planes,
                        shape_of=rng.integers(0, len(shapes), n))
    lattice(scene, n, (-half, -half, 0.0), (half, half, 0.05), rng)
    return scene


def hopper_scene(n=40, seed=2, kinds=("sphere", "cube")):
    geometry = Geometry(container=Container(length=0.024, width=0.024, height=0.03),
                        hopper=Hopper(base_angle_deg=45.0, orifice_length=0.012,
                                      orifice_width=0.012), gate=Gate(enabled=True))
    shapes = [Shape.preset(s, d_eq=D) for s in kinds]
    rng = np.random.default_rng(seed)
    scene = Scene.build(shapes, [MAT], n, dt=DT, gravity=(0, 0, -98.1),
                        shape_of=rng.integers(0, len(shapes), n))
    scene.walls = build_walls(geometry)
    lo = scene.walls.vertices.min(axis=0)
    hi = scene.walls.vertices.max(axis=0)
    lattice(scene, n, lo + (0.0, 0.0, 0.002), (hi[0], hi[1], hi[2] + 0.03), rng, speed=0.5)
    return scene


def close(x, y, rel=1e-9):
    x, y = np.asarray(x, float), np.asarray(y, float)
    assert x.shape == y.shape
    return np.allclose(x, y, rtol=0.0, atol=rel * max(float(np.abs(y).max(initial=0.0)), 1e-300))


def same_state(a, b, exact=False):
    agree = (lambda x, y: np.array_equal(x, y)) if exact else close
    pa, pb = a.particles, b.particles
    for name in ("pos", "vel", "quat", "angmom", "force", "torque", "omega"):
        assert agree(getattr(pa, name), getattr(pb, name)), name
    ca, cb = a.contacts, b.contacts
    for name in ("pair_i", "pair_j", "wall_p", "wall_w", "mesh_p", "mesh_key"):
        assert np.array_equal(getattr(ca, name), getattr(cb, name)), name
    for name in ("hist", "wall_hist", "mesh_hist", "origin_at_build"):
        assert agree(getattr(ca, name), getattr(cb, name)), name
    assert ca.rebuilds == cb.rebuilds
    assert a.step == b.step and a.time == b.time


def same_counters(stats, ref):
    assert stats.contacts == ref["contacts"]
    assert stats.wall_contacts == ref["wall_contacts"]
    assert stats.newton_failures == ref["failures"]
    assert abs(stats.newton_iterations - ref["iterations"]) <= 0.01 * ref["iterations"]
    assert stats.sliding == ref["sliding"]
    assert stats.max_overlap_ratio == pytest.approx(ref["ratio"], rel=1e-6)


def run_both(scene, chunks, between=None):
    fused, ref = copy.deepcopy(scene), copy.deepcopy(scene)
    same_counters(compute_forces(fused), step_ref.forces(ref))
    same_state(fused, ref)
    seen = 0
    for k, steps in enumerate(chunks):
        if between is not None:
            between(k, fused)
            between(k, ref)
        stats = advance(fused, steps)
        r = step_ref.advance(ref, steps)
        same_state(fused, ref)
        same_counters(stats, r)
        seen += stats.contacts + stats.wall_contacts
    return fused, seen


def test_mixed_classes_in_a_plane_box_match_the_python_step():
    scene = mixed_box()

    def remove_some(k, sc):
        if k == 2:  # two particles leave: their stale pairs must not be evaluated
            sc.particles.status[[3, 17]] = DISCHARGED

    fused, seen = run_both(scene, [1, 150, 400, 449], remove_some)
    assert fused.contacts.rebuilds >= 3
    assert seen > 0
    assert fused.particles.pos[:, 2].min() > -0.001  # stayed in the box


def test_spheres_only_take_the_fused_pass_and_match_the_python_step():
    """Sphere rows only: geometry, law and sums in one pass (kernels.pair_rows), also
    with removed particles, whose rows split the halves unevenly."""
    scene = mixed_box(n=60, seed=3, kinds=("sphere",))

    def remove_some(k, sc):
        if k == 2:
            sc.particles.status[[0, 1, 2, 40]] = DISCHARGED

    fused, seen = run_both(scene, [1, 150, 400, 449], remove_some)
    assert seen > 0 and fused.contacts.rebuilds >= 2
    # The fused pass leaves the general path's per-row normals unwritten.
    assert not fused.scratch["normal"].any()


def test_fused_spheres_of_two_materials_match_the_python_step():
    """Particles of two materials: the fused pass takes each row's own parameters (with one
    material it writes the block's parameter columns once, kernels.pair_rows); the contacts
    of unlike spheres differ from those of like ones, so a wrong row of the table shows."""
    soft = MaterialSpec(1200.0, 5e7, 0.35, 0.2, 0.0, 0.1, restitution=0.8)
    half = 0.008
    planes = Planes.of([(0, 0, 0), (-half, 0, 0), (half, 0, 0), (0, -half, 0), (0, half, 0)],
                       [(0, 0, 1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)])
    rng = np.random.default_rng(5)
    n = 60
    scene = Scene.build([Shape.preset("sphere", d_eq=D)], [MAT, soft], n, dt=DT,
                        gravity=(0, 0, -98.1), planes=planes, material_of=rng.integers(0, 2, n))
    lattice(scene, n, (-half, -half, 0.0), (half, half, 0.05), rng)
    fused, seen = run_both(scene, [1, 300, 500])
    assert seen > 0
    one = copy.deepcopy(scene)
    one.particles.material_id[:] = 0
    one.particles.mass[:] = scene.particles.mass[scene.particles.material_id == 0][0]
    one.particles.inertia[:] = scene.particles.inertia[scene.particles.material_id == 0][0]
    other, _ = run_both(one, [1, 300, 500])
    assert not np.allclose(other.particles.pos, fused.particles.pos, rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("roll_spring", [False, True])
def test_fused_spheres_with_rolling_friction_match_the_python_step(roll_spring):
    """Rolling friction on the fused pass: Table 1's constant torque and the rolling spring,
    with contact-point damping mass, over a short run of spinning spheres (the constant
    torque's direction follows w_rel / |w_rel|, which a last-bit difference can turn round
    near rest, so the run stops while the spins are large)."""
    mat = MaterialSpec(2500.0, 5e8, 0.25, 0.4, 0.2, 0.3, restitution=0.5)
    shapes = [Shape.preset("sphere", d_eq=D)]
    half = 0.008
    planes = Planes.of([(0, 0, 0), (-half, 0, 0), (half, 0, 0), (0, -half, 0), (0, half, 0)],
                       [(0, 0, 1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)])
    rng = np.random.default_rng(11)
    scene = Scene.build(shapes, [mat], 48, dt=DT, gravity=(0, 0, -98.1), planes=planes,
                        roll_spring=roll_spring)
    scene.pair_params[..., P_CONTACT_MASS] = 1.0
    lattice(scene, 48, (-half, -half, 0.0), (half, half, 0.05), rng, speed=0.5)
    scene.particles.pos *= 0.985  # close packed, so that they touch while still spinning
    fused, seen = run_both(scene, [1, 40, 40])
    assert seen > 0


@pytest.mark.parametrize("remove", [False, True])
def test_fused_pass_clears_the_springs_of_a_pair_come_apart_between_calls(remove):
    """The fused sphere pass clears a row's springs only where the row touched at its last
    evaluation (kernels.pair_rows); a new call must not take a row that touched for one that
    did not, also when removed particles leave rows out of the evaluation."""
    scene = mixed_box(n=60, seed=3, kinds=("sphere",))
    advance(scene, 400)
    c = scene.contacts
    p = scene.particles
    shear = np.abs(c.hist[:, 0:3]).sum(axis=1)
    d = np.linalg.norm(p.pos[c.pair_j] - p.pos[c.pair_i], axis=1)
    gap = d - scene.shapes.r_bound[p.shape_id[c.pair_i]] - scene.shapes.r_bound[
        p.shape_id[c.pair_j]]
    k = int(np.argmax(np.where(gap < 0.0, shear, 0.0)))
    assert shear[k] > 0.0 and gap[k] < 0.0  # a touching row with a spring
    i, j = int(c.pair_i[k]), int(c.pair_j[k])
    if remove:
        p.status[[m for m in range(p.n) if m not in (i, j)][0]] = DISCHARGED
    n = (p.pos[j] - p.pos[i]) / d[k]
    p.pos[j] += n * (-gap[k] + 1e-7)  # just apart: no neighbour rebuild
    rebuilds = c.rebuilds
    advance(scene, 1)
    assert c.rebuilds == rebuilds
    assert (c.pair_i[k], c.pair_j[k]) == (i, j)
    assert not c.hist[k, 0:3].any()


def test_hopper_mesh_with_the_gate_removed_matches_the_python_step():
    scene = hopper_scene()

    def open_gate(k, sc):
        if k == 2:
            sc.walls.set_active("gate", False)

    fused, seen = run_both(scene, [300, 700, 500, 500], open_gate)
    assert fused.contacts.mesh_p.size > 0 or seen > 0
    assert fused.contacts.rebuilds >= 2


def test_steps_one_at_a_time_equal_one_call_and_the_overlap_stop():
    scene = mixed_box(seed=5)
    a, b = copy.deepcopy(scene), copy.deepcopy(scene)
    compute_forces(a)
    compute_forces(b)
    ratios = []
    advance(a, 1200, on_step=lambda sc, st: ratios.append(st.max_overlap_ratio))
    total = advance(b, 1200)
    same_state(a, b, exact=True)
    assert total.steps == 1200 and len(ratios) == 1200
    assert max(ratios) > 0.0
    # A stop ratio below the largest overlap ends the call right after the first step above it.
    limit = 0.5 * max(ratios)
    first = next(k for k, r in enumerate(ratios) if r > limit)
    c = copy.deepcopy(scene)
    compute_forces(c)
    stopped = advance(c, 1200, stop_overlap=limit)
    assert stopped.steps == first + 1 and c.step == first + 1
    assert stopped.max_overlap_ratio == ratios[first]
    assert stopped.worst_i >= 0


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("kinds", [("sphere", "cube"), ("sphere",), ("ellipsoid", "pebble")])
def test_thread_count_does_not_change_the_result(threads, kinds):
    """On one thread the stepper's serial twin runs (kernels._jit): the same bits as the
    parallel compile on any number of threads."""
    import numba

    from polysq_cli.engine import forces

    scene = hopper_scene(seed=4, kinds=kinds)
    ref = copy.deepcopy(scene)
    old = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        compute_forces(ref)
        advance(ref, 400)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        compute_forces(scene)
        advance(scene, 400)
    finally:
        numba.set_num_threads(old)
    same_state(scene, ref, exact=True)
    if threads == 1:
        assert forces.run_steps_serial.dispatcher.overloads


def test_the_serial_twin_replaces_every_parallel_kernel_but_geom_mesh():
    from polysq_cli.kernels import geom_mesh, geom_pairs, integrate, pair_rows, pose, stepper

    twin = stepper.run_steps_serial
    assert twin is not stepper.run_steps
    assert twin.py_func.__code__ is stepper.run_steps.py_func.__code__
    env = twin.py_func.__globals__
    assert env["integrate_first_half"] is integrate.integrate_first_half_serial
    assert env["_evaluate"] is stepper._evaluate_serial
    evaluate = stepper._evaluate_serial.py_func.__globals__
    assert evaluate["angular_velocity"] is integrate.angular_velocity_serial
    assert evaluate["poses"] is stepper.poses_serial
    assert stepper.poses_serial.py_func.__globals__["geometric_pose"] is \
        pose.geometric_pose_serial
    assert evaluate["_mesh_geometry"] is stepper._mesh_geometry  # geom_mesh stays parallel
    pairs = stepper._pairs_serial.py_func.__globals__
    assert pairs["pair_rows"] is pair_rows.pair_rows_serial
    assert pairs["geom_sq_sq"] is geom_pairs.geom_sq_sq_serial
    kernels = [integrate.integrate_first_half_serial, integrate.integrate_second_half_serial,
               integrate.angular_velocity_serial, pose.geometric_pose_serial,
               pose.pose_path_serial, pair_rows.pair_rows_serial, pair_rows.wall_rows_serial,
               geom_pairs.geom_sphere_sphere_serial, geom_pairs._newton_chunks_serial]
    assert all(not k.targetoptions.get("parallel") for k in kernels)
    assert geom_mesh.geom_mesh.targetoptions["parallel"]
    assert not hasattr(geom_mesh, "geom_mesh_serial")
    # Options other than parallel are the kernel's own.
    assert (pair_rows.pair_rows_serial.targetoptions["fastmath"]
            == pair_rows.pair_rows.targetoptions["fastmath"])
