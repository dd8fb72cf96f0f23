"""Geometric pose (kernels.pose.geometric_pose) against numpy: A_geo = A_P V_P^T and
X_O = X_G - A_geo x_c (paper Fig. 7), for shapes that take the kernel's shortcuts (V_P = I,
centroid at the origin) and for shapes that take neither."""

import numpy as np

from polysq_cli.kernels.pose import geometric_pose, sphere_origins


def matrix(q):
    """Rotation matrix of a unit quaternion (w, x, y, z), written out independently."""
    w, x, y, z = q
    return np.array([[w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])


def test_pose_matches_the_matrix_products_with_and_without_the_shortcuts():
    rng = np.random.default_rng(7)
    tilted = rng.normal(size=4)
    tilted /= np.linalg.norm(tilted)
    # (V_P quaternion, centroid): identity and zero; identity and offset; tilted and zero;
    # tilted and offset.
    q_principal = np.array([[1.0, 0, 0, 0], [1.0, 0, 0, 0], tilted, tilted])
    centroid = np.array([[0.0, 0, 0], [1e-3, -2e-3, 5e-4], [0.0, 0, 0], [-3e-4, 1e-4, 2e-3]])
    n = 200
    pos = rng.normal(size=(n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1)[:, None]
    shape_id = rng.integers(0, 4, n)
    origin = np.zeros((n, 3))
    rot = np.zeros((n, 9))
    geometric_pose(pos, quat, shape_id, centroid, q_principal, origin, rot)
    for k in range(n):
        s = shape_id[k]
        A = matrix(quat[k]) @ matrix(q_principal[s]).T
        assert np.allclose(rot[k].reshape(3, 3), A, rtol=0, atol=1e-15)
        assert np.allclose(origin[k], pos[k] - A @ centroid[s], rtol=0, atol=1e-15)
    plain = shape_id == 0
    assert np.array_equal(origin[plain], pos[plain])  # no offset: the mass centre itself


def test_sphere_origins_copy_the_mass_centres_and_refuse_an_offset_centroid():
    """A scene of spheres only: the origins are the mass centres, the frames are not written;
    a shape whose centroid is off its origin makes the kernel refuse, writing nothing."""
    rng = np.random.default_rng(8)
    n = 37
    pos = rng.normal(size=(n, 3))
    origin = np.full((n, 3), 7.0)
    assert sphere_origins(pos, np.zeros((2, 3)), origin)
    assert np.array_equal(origin, pos)
    origin[:] = 7.0
    assert not sphere_origins(pos, np.array([[0.0, 0, 0], [0.0, 1e-9, 0]]), origin)
    assert np.all(origin == 7.0)


def test_a_scene_of_spheres_keeps_its_frames_and_a_mixed_one_updates_them():
    """In a scene of spheres only the stepper writes the origins alone (kernels.pose.
    sphere_origins), so the frames stay as they were; with one body of another class every
    particle's frame follows its quaternion, the spheres' too (their pairs with that body are
    Newton solves, which read both frames)."""
    from polysq_cli.engine.forces import advance
    from polysq_cli.engine.scene import Scene
    from polysq_cli.shapes import Shape
    from tests.engine.test_stepper import MAT, lattice

    for kinds in (("sphere",), ("sphere", "ellipsoid")):
        shapes = [Shape.preset(s, d_eq=2e-3) for s in kinds]
        n = 12
        scene = Scene.build(shapes, [MAT], n, dt=1e-6, gravity=(0, 0, -9.81),
                            shape_of=np.arange(n) % len(shapes))
        rng = np.random.default_rng(3)
        lattice(scene, n, (-0.01, -0.01, 0.0), (0.01, 0.01, 0.01), rng, speed=0.2)
        scene.particles.angmom[:] = rng.normal(scale=1e-9, size=(n, 3))
        advance(scene, 1)
        frames = scene.rot.copy()
        advance(scene, 50)
        want = np.array([matrix(q) @ matrix(scene.shapes.q_principal[s]).T
                         for q, s in zip(scene.particles.quat, scene.particles.shape_id)])
        if len(kinds) == 1:
            assert np.array_equal(scene.origin, scene.particles.pos)
            assert np.array_equal(scene.rot, frames)
            assert not np.allclose(scene.rot.reshape(n, 3, 3), want, rtol=0, atol=1e-12)
        else:
            assert np.allclose(scene.rot.reshape(n, 3, 3), want, rtol=0, atol=1e-14)
