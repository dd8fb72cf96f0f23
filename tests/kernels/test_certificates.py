"""Separation certificates of the Newton pair classes (kernels.geom_pairs, kernels.pose.pose_path).

A pair proven apart keeps its gap as a certificate; while the summed pose paths of its two
bodies stay below it, the pair is written as separated without a solve. Checked here: the path
increment against the closed form |dO| + r_bound 2 sin(theta / 2); certified rows are exactly
the rows a full solve finds apart (never a hidden contact) on random poses moved by random
amounts; and a
pair driven into contact step by step, whose touch sequence and overlaps equal those of the
solve without certificates.
"""

import math

import numpy as np
import pytest

from polysq_cli.api import Shape
from polysq_cli.kernels.constants import H_SEP, H_WARM, N_HIST, ST_CONVERGED, ST_SEPARATED
from polysq_cli.kernels.geom_pairs import geom_polysq_polysq, geom_sq_sq
from polysq_cli.kernels.pose import pose_path
from polysq_cli.kernels.quat import quat_mul, quat_to_rot
from polysq_cli.state.shapes import Shapes
from tests.kernels.test_contact import run_kernel

D = 0.005
SHAPES = {
    "cube": (lambda: Shape.preset("cube", d_eq=D), geom_sq_sq),
    "ellipsoid": (lambda: Shape.preset("ellipsoid", d_eq=D), geom_sq_sq),
    "pebble": (lambda: Shape.preset("pebble", d_eq=D), geom_polysq_polysq),
}


def rot(q) -> np.ndarray:
    return np.array(quat_to_rot(*q))


def axis_angle(axis, theta) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(theta / 2)], math.sin(theta / 2) * axis])


def unit_quats(rng, n) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_the_path_grows_by_the_pose_distance_and_a_jump_where_unknown():
    r_bound = np.array([0.003, 0.005])
    shape_id = np.array([0, 1, 1], np.int64)
    rng = np.random.default_rng(1)
    q0 = unit_quats(rng, 3)
    origin0 = rng.normal(size=(3, 3)) * 0.01
    path = np.full(3, np.nan)
    ref_o = np.full((3, 3), np.nan)
    ref_r = np.full((3, 9), np.nan)
    rot0 = np.array([rot(q) for q in q0])
    pose_path(origin0, rot0, shape_id, r_bound, path, ref_o, ref_r)
    # Never tracked: a jump of twice the largest bounding radius, and the reference is set.
    assert np.allclose(path, 2 * 0.005, rtol=1e-11, atol=0.0)
    assert np.array_equal(ref_o, origin0) and np.array_equal(ref_r, rot0)
    theta = np.array([1e-7, 0.3, math.pi])
    shift = rng.normal(size=(3, 3)) * 1e-4
    q1 = np.array([quat_mul(*axis_angle(rng.normal(size=3), t), *q) for t, q in zip(theta, q0)])
    before = path.copy()
    pose_path(origin0 + shift, np.array([rot(q) for q in q1]), shape_id, r_bound, path, ref_o,
              ref_r)
    exact = np.linalg.norm(shift, axis=1) + r_bound[shape_id] * 2 * np.sin(theta / 2)
    inc = path - before
    assert np.all(inc >= exact)  # rounded up, never down
    assert np.allclose(inc, exact, rtol=1e-9, atol=0.0)
    # No motion: the path still grows by its round-up only.
    again = path.copy()
    pose_path(origin0 + shift, np.array([rot(q) for q in q1]), shape_id, r_bound, path, ref_o,
              ref_r)
    assert np.all(path >= again) and np.all(path - again < 1e-15)


def call(kernel, shape, origin, rots, path, hist, pair_i, pair_j):
    """One body shape for all particles; the kernel's outputs (``run_kernel``)."""
    return run_kernel(kernel, [shape], origin, rots, list(zip(pair_i, pair_j)), hist, path=path)


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_certified_pairs_are_apart_after_random_motions(name):
    """Pairs of bodies in random poses with bounding spheres overlapping; after a first solve,
    every body moves by a random amount (some within, some beyond the certificates' slack). The
    certified rows are apart by the full solve (path NaN: no certificate), with no solve and
    their history untouched; the other rows are solved as without certificates."""
    make, kernel = SHAPES[name]
    shape = make()
    table = Shapes.from_shapes([shape])
    r = shape.bounding_radius
    rng = np.random.default_rng(7)
    pairs = 300
    n = 2 * pairs
    pair_i = np.arange(0, n, 2, dtype=np.int64)
    pair_j = pair_i + 1
    u = rng.normal(size=(pairs, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    origin = np.zeros((n, 3))
    origin[1::2] = u * rng.uniform(1.0, 2.0, (pairs, 1)) * r
    quats = unit_quats(rng, n)
    rots = np.array([rot(q) for q in quats])
    path = np.zeros(n)
    hist = np.zeros((pairs, N_HIST))
    call(kernel, shape, origin, rots, path, hist, pair_i, pair_j)
    held = hist[:, H_SEP] > 0.0
    assert held.sum() >= 0.1 * pairs, held.sum()
    # Move every body: a translation and a rotation with a random share of the slack each.
    slack = np.where(held, hist[:, H_SEP], 0.0)
    scale = np.repeat(slack * rng.uniform(0.0, 3.0, pairs), 2) + 1e-4 * r
    step = rng.normal(size=(n, 3))
    step /= np.linalg.norm(step, axis=1, keepdims=True)
    share = rng.uniform(0.0, 1.0, n)
    origin2 = origin + step * (share * scale)[:, None] * rng.uniform(0.5, 1.5, (n, 1))
    theta = (1.0 - share) * scale / r
    quats2 = np.array([quat_mul(*axis_angle(rng.normal(size=3), t), *q)
                       for t, q in zip(theta, quats)])
    rots2 = np.array([rot(q) for q in quats2])
    ref_o, ref_r = origin.copy(), rots.copy()
    pose_path(origin2, rots2, np.zeros(n, np.int64), table.r_bound, path, ref_o, ref_r)
    certified = hist[:, H_SEP] > path[pair_i] + path[pair_j]
    assert 0 < certified.sum() < held.sum()  # both kinds occur
    with_cert = call(kernel, shape, origin2, rots2, path, hist.copy(), pair_i, pair_j)
    expected_hist = hist.copy()
    full = call(kernel, shape, origin2, rots2, np.full(n, np.nan), hist.copy(), pair_i, pair_j)
    assert not full["touch"][certified].any()
    assert full["touch"][held & ~certified].any()  # some moved past their slack into contact
    assert np.array_equal(with_cert["touch"], full["touch"])
    assert np.array_equal(with_cert["overlap"], full["overlap"])
    # Apart by their bounding spheres now (ST_SEPARATED), or by the certificate: no solve, the
    # history (warm start, certificate) left as it was.
    assert np.all(np.isin(with_cert["status"][certified], (ST_CONVERGED, ST_SEPARATED)))
    assert np.all(with_cert["iters"][certified] == 0)
    kept = certified & (with_cert["status"] == ST_CONVERGED)
    assert kept.any()
    assert np.array_equal(with_cert["hist"][kept], expected_hist[kept])


def _spinning_pair(seed, distances):
    """Two bodies spinning about random axes (5e-4 rad per step), body j at each distance in
    turn along a random direction from body i: yields (step, distance, origins, rotations)."""
    rng = np.random.default_rng(seed)
    quats = unit_quats(rng, 2)
    spin = [axis_angle(rng.normal(size=3), 5e-4) for _ in range(2)]
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    for k, d in enumerate(distances):
        quats = np.array([quat_mul(*spin[m], *quats[m]) for m in range(2)])
        yield k, d, np.array([np.zeros(3), d * u]), np.array([rot(q) for q in quats])


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_a_pair_driven_into_contact_is_never_hidden(name):
    """Body j approaches body i in 400 small steps while both spin; each step updates the
    paths and solves with and without certificates (each with its own history): the same touch
    at every step and the same overlap to 1e-9 relative, and the certificates were used."""
    make, kernel = SHAPES[name]
    shape = make()
    table = Shapes.from_shapes([shape])
    r = shape.bounding_radius
    pair_i, pair_j = np.array([0], np.int64), np.array([1], np.int64)
    path = np.full(2, np.nan)
    ref_o, ref_r = np.full((2, 3), np.nan), np.full((2, 9), np.nan)
    h_cert, h_full = np.zeros((1, N_HIST)), np.zeros((1, N_HIST))
    used = touched = 0
    for k, d, origin, rots in _spinning_pair(3, (2.3 - 0.9 * np.arange(400) / 399) * r):
        pose_path(origin, rots, np.zeros(2, np.int64), table.r_bound, path, ref_o, ref_r)
        used += bool(h_cert[0, H_SEP] > path.sum())
        a = call(kernel, shape, origin, rots, path, h_cert, pair_i, pair_j)
        b = call(kernel, shape, origin, rots, np.full(2, np.nan), h_full, pair_i, pair_j)
        assert a["touch"][0] == b["touch"][0], k
        touched += bool(a["touch"][0])
        assert math.isclose(a["overlap"][0], b["overlap"][0], rel_tol=1e-9, abs_tol=1e-18), k
        if a["touch"][0]:
            assert h_cert[0, H_SEP] == 0.0 and h_cert[0, H_WARM] == 1.0
    assert used >= 20 and touched >= 20, (used, touched)


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_a_warm_pair_driven_apart_is_found_apart_as_a_cold_one(name):
    """Body j leaves body i in 400 small steps while both spin. A warm-started pair skips the
    no-contact certificates and must find the separation through its midway point: at every step
    the same touch and overlap (1e-9 relative) as a cold solve (fresh history, the certificates
    first), and the warm path was taken on both sides of the separation."""
    make, kernel = SHAPES[name]
    shape = make()
    r = shape.bounding_radius
    pair_i, pair_j = np.array([0], np.int64), np.array([1], np.int64)
    no_path = np.full(2, np.nan)
    h_warm = np.zeros((1, N_HIST))
    warm_touching = warm_apart = 0
    for k, d, origin, rots in _spinning_pair(5, (1.0 + 1.3 * np.arange(400) / 399) * r):
        was_warm = h_warm[0, H_WARM] == 1.0
        a = call(kernel, shape, origin, rots, no_path, h_warm, pair_i, pair_j)
        b = call(kernel, shape, origin, rots, no_path, np.zeros((1, N_HIST)), pair_i, pair_j)
        assert a["touch"][0] == b["touch"][0], k
        assert math.isclose(a["overlap"][0], b["overlap"][0], rel_tol=1e-9, abs_tol=1e-18), k
        if was_warm:
            warm_touching += bool(a["touch"][0])
            warm_apart += not a["touch"][0] and d < 2.0 * r
    assert warm_touching >= 20 and warm_apart >= 5, (warm_touching, warm_apart)
