"""Random insertion: inside the box, no bounding-sphere overlap, uniform orientations,
deterministic."""

import numpy as np

from polysq_cli.engine.scene import MaterialSpec, Scene
from polysq_cli.kernels.pose import geometric_pose
from polysq_cli.pipeline.insertion import Box, insert_batch, random_quaternions
from polysq_cli.shapes import Shape
from polysq_cli.state.particles import ACTIVE, WAITING

MAT = MaterialSpec(2500.0, 5e8, 0.25, 0.3, 0.0, 0.3, restitution=0.5)


def make(n=300):
    shapes = [Shape.preset("pebble", d_eq=0.005), Shape.preset("sphere", d_eq=0.003)]
    sc = Scene.build(shapes, [MAT], n, dt=1e-6, shape_of=np.arange(n) % 2)
    sc.particles.status[:] = WAITING
    return sc


def test_inserted_particles_do_not_overlap_and_stay_in_the_box():
    sc = make()
    box = Box(np.array([-0.0375, -0.0375, 0.05]), np.array([0.0375, 0.0375, 0.18]))
    rng = np.random.default_rng(3)
    first = insert_batch(sc, rng, box, 200)
    second = insert_batch(sc, rng, box, 200)
    p = sc.particles
    assert first == 200 and second == 100
    assert np.all(p.status == ACTIVE)
    origin, rot = np.zeros((p.n, 3)), np.zeros((p.n, 9))
    geometric_pose(p.pos, p.quat, p.shape_id, sc.shapes.centroid, sc.shapes.q_principal, origin,
                   rot)
    r = sc.shapes.r_bound[p.shape_id]
    d = np.linalg.norm(origin[:, None] - origin[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert np.all(d >= r[:, None] + r[None] - 1e-12)
    assert np.all(origin - r[:, None] >= box.lo - 1e-12)
    assert np.all(origin + r[:, None] <= box.hi + 1e-12)
    assert np.allclose(np.linalg.norm(p.quat, axis=1), 1.0)


def test_a_full_box_stops_the_batch_and_insertion_is_deterministic():
    def run():
        sc = make(2000)
        box = Box(np.array([-0.01, -0.01, 0.0]), np.array([0.01, 0.01, 0.02]))
        n = insert_batch(sc, np.random.default_rng(9), box, 2000, max_attempts=50)
        return n, sc.particles.pos.copy()
    n1, pos1 = run()
    n2, pos2 = run()
    assert 0 < n1 < 2000 and n1 == n2
    assert np.array_equal(pos1, pos2)


def test_random_quaternions_are_uniform():
    q = random_quaternions(np.random.default_rng(1), 200000)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    # Uniform rotations: the body z axis is uniform on the sphere (mean ~ 0, <z_z^2> = 1/3).
    w, x, y, z = q.T
    zz = 1 - 2 * (x * x + y * y)
    assert abs(zz.mean()) < 0.01 and abs((zz**2).mean() - 1 / 3) < 0.005
