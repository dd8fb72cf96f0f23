"""Hard configurations: face-to-face cubes, edge-to-edge, corner-to-face, and the paper's
hemisphere (rx- = 0.01 mm) touching with its flat face, its rim and its dome."""

import math

import numpy as np
import pytest

from polysq_cli.api import Shape, contact
from tests.reference.contact_ref import mtd

A = 0.0025  # cube half-size, m


def placed(si, qi, sj, qj, direction, depth):
    """Origin of body j along ``direction`` from body i (at 0) with MTD depth ``depth``."""
    from tests.reference.contact_ref import place_at_depth

    body_i = (np.zeros(3), rot(np.asarray(qi, float)), tuple(si.semi_axes), si.n1, si.n2)
    return place_at_depth(body_i, rot(np.asarray(qj, float)), (tuple(sj.semi_axes), sj.n1, sj.n2),
                          direction, depth)


def quat_axis(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    h = math.radians(deg) / 2
    return np.array([math.cos(h), *(math.sin(h) * axis)])


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def rot(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def against_mtd(si, oi, qi, sj, oj, qj, rel=0.05, deg=2.0):
    c = contact(si, oi, qi, sj, oj, qj)
    ref, u = mtd((np.asarray(oi, float), rot(np.asarray(qi, float)), tuple(si.semi_axes), si.n1,
                  si.n2),
                 (np.asarray(oj, float), rot(np.asarray(qj, float)), tuple(sj.semi_axes), sj.n1,
                  sj.n2), 20000)
    assert ref > 0 and c is not None and c.converged
    assert c.overlap == pytest.approx(ref, rel=rel)
    assert math.degrees(math.acos(min(1.0, float(c.normal @ u)))) < deg
    return c


@pytest.mark.parametrize("n", [4, 6, 10])
@pytest.mark.parametrize("twist,shift", [(0.0, 0.0), (30.0, 0.0), (0.0, 0.6), (17.0, 0.4)])
def test_face_to_face_cubes(n, twist, shift):
    """Stacked cubes. Centred, the overlap is exactly the interpenetration of the face centres;
    shifted sideways the faces are curved (finite n) and the MTD is the reference."""
    cube = Shape.superquadric(A, A, A, n1=n, n2=n)
    delta = 2e-5
    q = quat_axis((0, 0, 1), twist)
    if shift == 0.0:
        c = contact(cube, (0, 0, 0), (1, 0, 0, 0), cube, (0.0, 0.0, 2 * A - delta), q)
        assert c.converged
        assert c.overlap == pytest.approx(delta, rel=1e-6)
        assert np.allclose(c.normal, [0, 0, 1], atol=1e-6)
    else:
        c = against_mtd(cube, (0, 0, 0), (1, 0, 0, 0), cube,
                        placed(cube, (1, 0, 0, 0), cube, q, (shift, 0.0, 2.0), delta), q)
    assert 0.0 < c.point[2] < 2 * A


@pytest.mark.parametrize("n", [4, 6, 10])
def test_edge_to_edge_cubes(n):
    """Two cubes whose edges cross at right angles (rotated 45 deg about x and about y)."""
    cube = Shape.superquadric(A, A, A, n1=n, n2=n)
    qa = quat_axis((1, 0, 0), 45)
    qb = quat_axis((0, 1, 0), 45)
    top_a = contact_plane_height(cube, qa, (0, 0, 1))
    bottom_b = contact_plane_height(cube, qb, (0, 0, -1))
    delta = 2e-5
    c = against_mtd(cube, (0, 0, 0), qa, cube, (0, 0, top_a + bottom_b - delta), qb)
    assert c.overlap == pytest.approx(delta, rel=0.05)
    assert np.allclose(c.normal, [0, 0, 1], atol=0.03)


def contact_plane_height(shape, q, direction):
    """Support value of the body (origin at 0) along a world direction."""
    from tests.reference.contact_ref import support_value

    d = np.asarray(direction, float)
    return float(support_value(d[None], np.zeros(3), rot(np.asarray(q, float)),
                               tuple(shape.semi_axes), shape.n1, shape.n2)[0])


@pytest.mark.parametrize("n", [4, 6, 10])
def test_corner_to_face(n):
    """A cube standing on its corner above a flat face of another cube."""
    cube = Shape.superquadric(A, A, A, n1=n, n2=n)
    # Turn the body diagonal (1, 1, 1) to point straight down.
    axis = np.cross([1, 1, 1], [0, 0, -1])
    angle = math.degrees(math.acos(-1 / math.sqrt(3)))
    q = quat_axis(axis, angle)
    corner = contact_plane_height(cube, q, (0, 0, -1))
    delta = 1e-5
    c = against_mtd(cube, (0, 0, 0), (1, 0, 0, 0), cube, (0.0, 0.0, A + corner - delta), q)
    assert c.overlap == pytest.approx(delta, rel=0.05)


R0 = 0.006
HEMI = Shape.preset("hemisphere").scaled(R0)  # rx+ = 6 mm, rx- = 0.01 mm, paper §4.1
SPHERE = Shape.superquadric(0.003, 0.003, 0.003)


def test_hemisphere_flat_face_on_flat_face():
    """Two hemispheres pressed flat face to flat face (their x- faces)."""
    flip = quat_axis((0, 0, 1), 180)
    delta = 2e-6
    gap = HEMI.rx_minus * 2 - delta
    c = contact(HEMI, (0, 0, 0), (1, 0, 0, 0), HEMI, (-gap, 0.0, 0.0), flip)
    assert c.converged
    assert c.overlap == pytest.approx(delta, rel=1e-6)
    assert np.allclose(c.normal, [-1, 0, 0], atol=1e-6)


def test_hemisphere_flat_face_on_a_sphere():
    against_mtd(HEMI, (0, 0, 0), (1, 0, 0, 0), SPHERE,
                placed(HEMI, (1, 0, 0, 0), SPHERE, (1, 0, 0, 0), (-2.0, 0.8, 0.0), 2e-5),
                (1, 0, 0, 0))


@pytest.mark.parametrize("tilt", [0.0, 20.0, 45.0])
def test_hemisphere_rim_on_a_sphere(tilt):
    """The 0.01 mm rim pressed into a sphere: the ray through the midway point would miss the
    deepest rim point; the support-point overlap does not."""
    q = quat_axis((0, 0, 1), tilt)
    rim = rot(q) @ np.array([0.0, R0, 0.0])  # a rim point, local (0, r0, 0)
    outward = rot(q) @ np.array([np.sin(np.radians(10)), np.cos(np.radians(10)), 0.0])
    delta = 2e-5
    centre = rim + outward * (0.003 - delta)
    against_mtd(HEMI, (0, 0, 0), q, SPHERE, centre, (1, 0, 0, 0), rel=0.02)


@pytest.mark.parametrize("phi", [10.0, 45.0, 80.0])
def test_hemisphere_dome_on_dome(phi):
    q = quat_axis((0, 1, 0), phi)
    qb = qmul(quat_axis((0, 0, 1), 180), quat_axis((0, 1, 0), 30))
    against_mtd(HEMI, (0, 0, 0), qb, HEMI, placed(HEMI, qb, HEMI, q, (0.1, 0.0, 1.0), 3e-5), q)


def test_hemisphere_rim_on_rim_converges():
    """Rims crossing at right angles: the hardest case of the sliver; converged, no NaN, and the
    overlap is that of the MTD."""
    qa = quat_axis((0, 1, 0), 90)            # flat face up: rim in the plane z = -rx-
    qb = qmul(quat_axis((1, 0, 0), 90), quat_axis((0, 1, 0), -90))
    top = contact_plane_height(HEMI, qb, (0, 0, -1))
    bottom = contact_plane_height(HEMI, qa, (0, 0, 1))
    against_mtd(HEMI, (0, 0, 0), qa, HEMI, (0.0, 0.0, bottom + top - 1e-5), qb, rel=0.05,
                deg=4.0)
