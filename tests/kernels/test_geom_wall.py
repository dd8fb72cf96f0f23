"""Particle-plane contact by the closed-form support point, against surface sampling."""

import math

import numpy as np
import pytest

from polysq_cli.api import Shape, contact_plane
from polysq_cli.kernels.constants import SPHERE
from polysq_cli.kernels.geom_wall import geom_planes, plane_candidate_lists
from polysq_cli.kernels.pose import geometric_pose
from polysq_cli.state.shapes import Shapes
from tests.kernels.test_shapefn import surface_points

rng = np.random.default_rng(8)


def rot_of(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("name", ["sphere", "ellipsoid", "cube", "pebble", "hemisphere",
                                  "eighth_cylinder"])
def test_plane_overlap_matches_the_lowest_surface_point(name):
    shape = Shape.preset(name, d_eq=0.005)
    pts = surface_points(tuple(shape.semi_axes), shape.n1, shape.n2, m=500)
    for _ in range(10):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = rot_of(q)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        origin = rng.normal(size=3) * 0.01
        world = origin + pts @ R.T
        lowest = (world @ n).min()
        depth = 1e-4
        plane_point = origin + (lowest + depth - origin @ n) * n
        c = contact_plane(shape, origin, q, plane_point, n)
        assert c is not None
        # The closed form is exact; the sampled surface is only 2e-7 m fine at this size, and
        # can only miss the lowest point, never go below it.
        assert depth - 1e-12 <= c.overlap <= depth + 2e-7
        assert np.allclose(c.normal, n)
        assert lowest - 2e-7 <= c.point @ n <= lowest + 1e-12
        assert contact_plane(shape, origin, q, plane_point - 2 * depth * n, n) is None


def test_paper_hemisphere_on_a_plane_contact_geometry():
    """PHYSICS §5: dome down at phi0 touches at local r0 (sin phi0, 0, -cos phi0)."""
    r0 = 0.006
    hemi = Shape.preset("hemisphere").scaled(r0)
    for phi in (0.0, 10.0, 30.0, 60.0, 90.0):
        p = math.radians(phi)
        q = (math.cos(p / 2), 0.0, math.sin(p / 2), 0.0)
        c = contact_plane(hemi, (0, 0, r0 - 1e-6), q, (0, 0, 0), (0, 0, 1))
        assert c.overlap == pytest.approx(1e-6, rel=1e-9)
        assert np.allclose(c.point, [0, 0, -1e-6], atol=1e-12)
    # Flat face turned to the plane (phi0 = -90 deg): the face at x = -rx- touches.
    q = (math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0)
    c = contact_plane(hemi, (0, 0, hemi.rx_minus - 1e-7), q, (0, 0, 0), (0, 0, 1))
    assert c.overlap == pytest.approx(1e-7, rel=1e-6)


def test_array_kernel_matches_the_api_and_skips_inactive():
    shapes = [Shape.preset("sphere", d_eq=0.004), Shape.preset("pebble", d_eq=0.005)]
    table = Shapes.from_shapes(shapes)
    n = 40
    pos = rng.uniform(-0.004, 0.004, size=(n, 3))
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    sid = (np.arange(n) % 2).astype(np.int64)
    origin, rot = np.zeros((n, 3)), np.zeros((n, 9))
    geometric_pose(pos, quat, sid, table.centroid, table.q_principal, origin, rot)
    active = np.ones(n, bool)
    active[3] = False
    planes_p = np.array([[0, 0, -0.001], [0.002, 0, 0]], float)
    planes_n = np.array([[0, 0, 1.0], [-1.0, 0, 0]])
    out_p, out_w = np.zeros(2 * n, np.int64), np.zeros(2 * n, np.int64)
    out_ov, out_pt = np.zeros(2 * n), np.zeros((2 * n, 3))
    # Every (particle, plane) pair as a candidate: the kernel skips the inactive particle.
    every = (np.repeat(np.arange(n), 2), np.tile(np.arange(2), n))
    args = (*every, origin, rot, sid, table.shape_class, table.semi_axes, table.blockiness,
            table.r_bound, active, planes_p, planes_n, np.array([True, True]))
    count = geom_planes(*args, out_p, out_w, out_ov, out_pt)
    assert count > 5
    assert geom_planes(*args, out_p[:count - 1], out_w, out_ov, out_pt) == -1  # too small
    # Sorted by (particle, plane), positive overlaps only; dense (N, P) view for the checks.
    keys = out_p[:count] * 2 + out_w[:count]
    assert np.all(np.diff(keys) > 0) and np.all(out_ov[:count] > 0)
    overlap = np.zeros((n, 2))
    point = np.zeros((n, 2, 3))
    overlap[out_p[:count], out_w[:count]] = out_ov[:count]
    point[out_p[:count], out_w[:count]] = out_pt[:count]
    assert np.all(overlap[3] == 0)
    from polysq_cli.kernels.quat import quat_mul
    for k in range(n):
        if k == 3:
            continue
        mp = shapes[sid[k]].mass_properties(1.0)
        # Shape-frame quaternion: A_geo = A_P V_P^T.
        qv = mp.q_principal
        qgeo = quat_mul(*quat[k], qv[0], -qv[1], -qv[2], -qv[3])
        for p in range(2):
            c = contact_plane(shapes[sid[k]], origin[k], qgeo, planes_p[p], planes_n[p])
            if c is None:
                assert overlap[k, p] == 0.0
            else:
                assert overlap[k, p] == pytest.approx(c.overlap, rel=1e-12, abs=1e-18)
                assert np.allclose(point[k, p], c.point, atol=1e-15)
    assert table.shape_class[0] == SPHERE


def test_plane_candidates_of_a_build_hold_every_contact_until_a_particle_moves_by_the_pad():
    """Candidates from the origins of a build with a pad: after every particle moved by less
    than the pad (a rebuild comes at half the skin; the stepper pads by the skin), the contacts
    among them are the contacts of every particle with every plane, row for row."""
    shapes = [Shape.preset("sphere", d_eq=0.004), Shape.preset("cube", d_eq=0.005)]
    table = Shapes.from_shapes(shapes)
    n = 400
    sid = (np.arange(n) % 2).astype(np.int64)
    build = rng.uniform(-0.01, 0.01, size=(n, 3))
    planes_p = np.array([[0, 0, -0.01], [0.01, 0, 0], [0, 0.01, 0]], float)
    planes_n = np.array([[0, 0, 1.0], [-1.0, 0, 0], [0.0, -0.6, 0.8]])
    plane_on = np.array([True, True, True])
    active = rng.random(n) < 0.9
    pad = 0.001
    cand = plane_candidate_lists(build, sid, table.r_bound, active, planes_p, planes_n,
                                 plane_on, pad)
    assert 0 < cand[0].size < 0.6 * n * 3
    keys = cand[0] * 3 + cand[1]
    assert np.all(np.diff(keys) > 0) and np.all(active[cand[0]])
    every = (np.repeat(np.arange(n), 3), np.tile(np.arange(3), n))
    for trial in range(5):
        step = rng.normal(size=(n, 3))
        step *= (pad * rng.uniform(0.0, 0.999, n) / np.linalg.norm(step, axis=1))[:, None]
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        origin, rot = np.zeros((n, 3)), np.zeros((n, 9))
        geometric_pose(build + step, quat, sid, table.centroid, table.q_principal, origin, rot)
        # (the pose's origin is the mass centre of these symmetric shapes)
        outs = []
        for pairs in (cand, every):
            out = (np.zeros(3 * n, np.int64), np.zeros(3 * n, np.int64), np.zeros(3 * n),
                   np.zeros((3 * n, 3)))
            k = geom_planes(*pairs, origin, rot, sid, table.shape_class, table.semi_axes,
                            table.blockiness, table.r_bound, active, planes_p, planes_n,
                            plane_on, *out)
            outs.append([a[:k] for a in out])
        assert outs[1][0].size > 20
        for got, want in zip(*outs):
            assert np.array_equal(got, want)
    # A plane switched off after the build has no contacts, though it has candidates.
    off = np.array([True, False, True])
    out = (np.zeros(3 * n, np.int64), np.zeros(3 * n, np.int64), np.zeros(3 * n),
           np.zeros((3 * n, 3)))
    k = geom_planes(*cand, origin, rot, sid, table.shape_class, table.semi_axes,
                    table.blockiness, table.r_bound, active, planes_p, planes_n, off, *out)
    assert k > 0 and not np.any(out[1][:k] == 1)
