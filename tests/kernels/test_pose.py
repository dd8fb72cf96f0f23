"""Geometric pose (kernels.pose.geometric_pose) against numpy: A_geo = A_P V_P^T and
X_O = X_G - A_geo x_c (paper Fig. 7), for shapes that take the kernel's shortcuts (V_P = I,
centroid at the origin) and for shapes that take neither."""

import numpy as np

from polysq_cli.kernels.pose import geometric_pose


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
