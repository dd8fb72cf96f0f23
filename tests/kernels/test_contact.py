"""Particle-particle contact geometry against independent references.

References: closed forms for spheres; the minimum translational distance (MTD) from support
functions (tests/reference/contact_ref.py) for everything else; and the class ladder itself
(each fast path against the general poly-superquadric kernel on the same bodies).
"""

import math
import zlib

import numpy as np
import pytest

from polysq_cli.api import Shape, contact
from polysq_cli.kernels.constants import N_HIST, ST_CONVERGED
from polysq_cli.kernels.geom_pairs import geom_polysq_polysq, geom_sphere_sphere, geom_sq_sq
from polysq_cli.state.shapes import Shapes
from tests.reference.contact_ref import pose_at_depth, pose_with_mtd

D = 0.005


def make_rng(*key):
    """A generator seeded from the test's own parameters, so each test is reproducible alone."""
    return np.random.default_rng(zlib.crc32(repr(key).encode()))  # volume-equivalent diameter, m


def run_kernel(kernel, shapes, origins, rots, pairs, hist=None, tol=1e-12, path=None):
    """Call a pair-class kernel on explicit bodies; returns dict of outputs. ``path``: the
    particles' paths of the separation certificates (default NaN: none)."""
    table = Shapes.from_shapes(shapes)
    n = len(pairs)
    pair_i = np.array([p[0] for p in pairs], dtype=np.int64)
    pair_j = np.array([p[1] for p in pairs], dtype=np.int64)
    out = dict(touch=np.zeros(n, bool), overlap=np.zeros(n), normal=np.zeros((n, 3)),
               point=np.zeros((n, 3)), status=np.zeros(n, np.int64), iters=np.zeros(n, np.int64))
    hist = np.zeros((n, N_HIST)) if hist is None else hist
    fails = kernel(np.arange(n, dtype=np.int64), pair_i, pair_j, np.asarray(origins, float),
                   np.asarray(rots, float).reshape(-1, 9), np.arange(len(shapes), dtype=np.int64)
                   if len(shapes) == len(origins) else np.zeros(len(origins), np.int64),
                   table.semi_axes, table.blockiness, table.r_bound,
                   np.full(len(origins), np.nan) if path is None else path, hist, tol, 50,
                   out["touch"], out["overlap"], out["normal"], out["point"], out["status"],
                   out["iters"])
    out["failures"] = fails
    out["hist"] = hist
    return out


def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return q, R


def test_spheres_closed_form():
    a = Shape.superquadric(0.002, 0.002, 0.002)
    b = Shape.superquadric(0.003, 0.003, 0.003)
    u = np.array([0.3, -0.5, 0.8])
    u /= np.linalg.norm(u)
    d = 0.0049
    c = contact(a, (0.01, 0, 0), (1, 0, 0, 0), b, np.array([0.01, 0, 0]) + d * u, (0, 1, 0, 0))
    assert c.converged and c.iterations == 0
    assert c.overlap == pytest.approx(0.0001, rel=1e-12)
    assert np.allclose(c.normal, u, atol=1e-15)
    assert np.allclose(c.point, np.array([0.01, 0, 0]) + 0.4 * d * u, atol=1e-15)
    assert contact(a, (0, 0, 0), (1, 0, 0, 0), b, 0.00501 * u, (1, 0, 0, 0)) is None


LADDER = [
    # (shape as sphere-class, as sq-class twin, as polysq-class twin): same body each time.
    ("sphere", (1, 1, 1, 1, 1, 1), 2, 2),
    ("ellipsoid", (0.6, 0.6, 0.8, 0.8, 1.0, 1.0), 2, 2),
    ("sq n=4", (0.9, 0.9, 0.7, 0.7, 1.0, 1.0), 4, 4),
    ("cylinder", (1, 1, 1, 1, 1, 1), 6, 2),
    ("cube n=10", (1, 1, 1, 1, 1, 1), 10, 10),
]


@pytest.mark.parametrize("name,semi,n1,n2", LADDER, ids=[x[0] for x in LADDER])
def test_fast_paths_agree_with_the_general_kernel(name, semi, n1, n2):
    """Every rung of the ladder gives the same contact as the poly-superquadric kernel."""
    rng = make_rng("ladder", name)
    scale = 0.0025
    shape = Shape(*(scale * np.array(semi)), n1=n1, n2=n2)
    other = Shape(*(scale * np.array([0.8, 0.8, 1.1, 1.1, 0.9, 0.9])), n1=n1, n2=n2) \
        if name != "sphere" else Shape.superquadric(0.002, 0.002, 0.002)
    origins, rots, pairs = [], [], []
    count = 0
    while count < 200:
        bi, bj, _, _ = pose_at_depth(rng, (tuple(shape.semi_axes), n1, n2),
                                     (tuple(other.semi_axes), n1, n2),
                                     rng.uniform(0.001, 0.02) * D)
        origins += [bi[0], bj[0]]
        rots += [bi[1], bj[1]]
        pairs.append((2 * count, 2 * count + 1))
        count += 1
    shapes = [shape, other] * count
    general = run_kernel(geom_polysq_polysq, shapes, origins, rots, pairs)
    fast = run_kernel(geom_sphere_sphere if name == "sphere" else geom_sq_sq, shapes, origins,
                      rots, pairs)
    assert general["failures"] == 0 and fast["failures"] == 0
    assert np.array_equal(general["touch"], fast["touch"])
    assert general["touch"].sum() >= 8
    t = general["touch"]
    assert np.allclose(fast["overlap"][t], general["overlap"][t], rtol=1e-9, atol=0)
    assert np.allclose(fast["normal"][t], general["normal"][t], rtol=0, atol=1e-9)
    assert np.allclose(fast["point"][t], general["point"][t], rtol=0, atol=1e-9 * D)


CASES = [
    ("ellipsoids", Shape.preset("ellipsoid", d_eq=D), Shape.superquadric(1, 0.5, 0.7).with_d_eq(D)),
    ("sq n=4", Shape.preset("sphere", d_eq=D, blockiness=4), Shape.preset("cube", d_eq=D)),
    ("cubes n=6", Shape.preset("cube", d_eq=D), Shape.preset("cube", d_eq=D)),
    ("sq n=10", Shape.preset("sphere", d_eq=D, blockiness=10), Shape.preset("cylinder", d_eq=D)),
    ("rods 1:5", Shape.superquadric(1, 0.2, 0.2, 4, 4).with_d_eq(D),
     Shape.superquadric(0.2, 1, 0.2, 2, 2).with_d_eq(D)),
    ("pebbles", Shape.preset("pebble", d_eq=D), Shape.preset("pebble", d_eq=D)),
    ("pebble n=6 / eighth ellipsoid", Shape.preset("pebble", d_eq=D, blockiness=6),
     Shape.preset("eighth_ellipsoid", d_eq=D)),
    ("hemispheres", Shape.preset("hemisphere", d_eq=D), Shape.preset("hemisphere", d_eq=D)),
]


@pytest.mark.parametrize("name,si,sj", CASES, ids=[c[0] for c in CASES])
def test_overlap_and_normal_against_minimum_translational_distance(name, si, sj):
    """Small overlaps (0.1-2 % of d_eq): overlap within 5 %, normal within 2 degrees."""
    rng = make_rng("mtd", name)
    checked = 0
    for _ in range(8):
        depth = rng.uniform(0.001, 0.02) * D
        bi, bj, qi, qj, dep, u = pose_with_mtd(rng, (tuple(si.semi_axes), si.n1, si.n2),
                                               (tuple(sj.semi_axes), sj.n1, sj.n2), depth)
        c = contact(si, bi[0], qi, sj, bj[0], qj)
        assert c is not None and c.converged
        assert c.overlap == pytest.approx(dep, rel=0.05)
        angle = math.degrees(math.acos(min(1.0, float(c.normal @ u))))
        # The 0.01 mm rim of the hemisphere is a near-edge: rim-on-rim normals are set by the
        # gauges' gradients between two edges and may differ a little more from the MTD.
        assert angle < (4.0 if name == "hemispheres" else 2.0)
        # Swapping the bodies flips the normal and keeps overlap and point.
        s = contact(sj, bj[0], qj, si, bi[0], qi)
        assert s.overlap == pytest.approx(c.overlap, rel=1e-8)
        assert np.allclose(s.normal, -c.normal, atol=1e-8)
        # A rigid motion of both bodies rotates the normal and keeps the overlap.
        qr, R = random_rotation(rng)
        shift = rng.normal(size=3) * 0.01
        def moved(q, o):
            from polysq_cli.kernels.quat import quat_mul
            return quat_mul(*qr, *q), R @ o + shift
        qa, oa = moved(qi, bi[0])
        qb, ob = moved(qj, bj[0])
        m = contact(si, oa, qa, sj, ob, qb)
        assert m.overlap == pytest.approx(c.overlap, rel=1e-8)
        assert np.allclose(m.normal, R @ c.normal, atol=1e-8)
        assert np.allclose(m.point, R @ c.point + shift, atol=1e-10)
        checked += 1
    assert checked == 8


@pytest.mark.parametrize("name,si,sj", CASES, ids=[c[0] for c in CASES])
def test_separated_bodies_never_touch(name, si, sj):
    rng = make_rng("separated", name)
    for _ in range(20):
        gap = rng.uniform(1e-6, 0.05) * D
        bi, bj, qi, qj = pose_at_depth(rng, (tuple(si.semi_axes), si.n1, si.n2),
                                       (tuple(sj.semi_axes), sj.n1, sj.n2), -gap)
        assert contact(si, bi[0], qi, sj, bj[0], qj) is None


@pytest.mark.parametrize("name,si,sj", CASES, ids=[c[0] for c in CASES])
def test_warm_start_gives_the_cold_answer_and_no_failures(name, si, sj):
    """Random near-contact poses: no failure, no NaN; a warm restart reproduces the answer."""
    rng = make_rng("warm", name)
    n = 150
    origins, rots, pairs = [], [], []
    for k in range(n):
        bi, bj, _, _ = pose_at_depth(rng, (tuple(si.semi_axes), si.n1, si.n2),
                                     (tuple(sj.semi_axes), sj.n1, sj.n2),
                                     rng.uniform(-0.02, 0.05) * D)
        origins += [bi[0], bj[0]]
        rots += [bi[1], bj[1]]
        pairs.append((2 * k, 2 * k + 1))
    shapes = [si, sj] * n
    kernel = geom_polysq_polysq if max(si.shape_class, sj.shape_class) == 3 else geom_sq_sq
    cold = run_kernel(kernel, shapes, origins, rots, pairs)
    assert cold["failures"] == 0
    assert np.all(np.isfinite(cold["overlap"])) and np.all(np.isfinite(cold["normal"]))
    warm = run_kernel(kernel, shapes, origins, rots, pairs, hist=cold["hist"].copy())
    assert np.array_equal(warm["touch"], cold["touch"])
    t = cold["touch"]
    assert np.allclose(warm["overlap"][t], cold["overlap"][t], rtol=1e-8, atol=1e-9 * D)
    assert np.allclose(warm["normal"][t], cold["normal"][t], atol=1e-8)
    assert warm["iters"][t].sum() <= cold["iters"][t].sum()
    assert np.all(cold["status"] != ST_CONVERGED + 1)


@pytest.mark.parametrize("name,si,sj", CASES, ids=[c[0] for c in CASES])
def test_overlap_is_the_support_point_overlap_at_the_default_tolerance(name, si, sj):
    """The kernels take the support points from the midway point by homogeneity (geom_sq
    ``overlap_at``); at the default tolerance (1e-8), cold and warm, the overlap is that of the
    support points of the reference (h_i(n) + h_j(-n) - n . (O_j - O_i), tests/reference) at
    the kernel's normal, to 1e-11 of d_eq (the square of the residual; 2e-12 seen)."""
    from tests.reference.contact_ref import support_value
    rng = make_rng("support overlap", name)
    n = 200
    origins, rots, pairs = [], [], []
    for k in range(n):
        bi, bj, _, _ = pose_at_depth(rng, (tuple(si.semi_axes), si.n1, si.n2),
                                     (tuple(sj.semi_axes), sj.n1, sj.n2),
                                     rng.uniform(0.0005, 0.05) * D)
        origins += [bi[0], bj[0]]
        rots += [bi[1], bj[1]]
        pairs.append((2 * k, 2 * k + 1))
    shapes = [si, sj] * n
    kernel = geom_polysq_polysq if max(si.shape_class, sj.shape_class) == 3 else geom_sq_sq
    cold = run_kernel(kernel, shapes, origins, rots, pairs, tol=1e-8)
    # Each body moved by 1e-5 of its size and turned by 1e-5 rad: a warm step.
    moved_o = [o + rng.normal(size=3) * 1e-5 * D for o in origins]
    moved_r = []
    for R in rots:
        w = rng.normal(size=3) * 1e-5
        W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        U, _, Vt = np.linalg.svd(np.asarray(R).reshape(3, 3) @ (np.eye(3) + W))
        moved_r.append(U @ Vt)
    warm = run_kernel(kernel, shapes, moved_o, moved_r, pairs, hist=cold["hist"].copy(),
                      tol=1e-8)
    for out, os_, rs in ((cold, origins, rots), (warm, moved_o, moved_r)):
        assert out["failures"] == 0
        t = out["touch"]
        assert t.sum() >= 4
        for k in np.flatnonzero(t):
            nrm = out["normal"][k][None, :]
            Ri = np.asarray(rs[2 * k]).reshape(3, 3)
            Rj = np.asarray(rs[2 * k + 1]).reshape(3, 3)
            ref = (support_value(nrm, os_[2 * k], Ri, si.semi_axes, si.n1, si.n2)[0]
                   + support_value(-nrm, os_[2 * k + 1], Rj, sj.semi_axes, sj.n1, sj.n2)[0])
            assert out["overlap"][k] == pytest.approx(ref, rel=0, abs=1e-11 * D)


def test_body_box_certificate_agrees_with_sampled_boxes():
    """bodies_separated says "disjoint" exactly when one of the 15 SAT axes, tested by brute
    force on the eight corners of each whole-body box, separates them, and its gap is the
    widest separation along the six face normals."""
    from polysq_cli.kernels.obb import bodies_separated
    rng = make_rng("body-box")
    found = 0
    gapped = 0
    for _ in range(300):
        si = tuple(rng.uniform(0.2, 1.0, 6))
        sj = tuple(rng.uniform(0.2, 1.0, 6))
        Ri = random_rotation(rng)[1]
        Rj = random_rotation(rng)[1]
        Oj = tuple(rng.uniform(-2.5, 2.5, 3))
        sep, gap = bodies_separated((0.0, 0.0, 0.0), tuple(Ri.ravel()), si, Oj,
                                    tuple(Rj.ravel()), sj)

        def corners(semi, R, O):
            xs = [semi[0], -semi[1]]
            ys = [semi[2], -semi[3]]
            zs = [semi[4], -semi[5]]
            c = np.array([(x, y, z) for x in xs for y in ys for z in zs])
            return c @ R.T + np.asarray(O)

        ci = corners(si, Ri, (0.0, 0.0, 0.0))
        cj = corners(sj, Rj, Oj)
        axes = [Ri[:, a] for a in range(3)] + [Rj[:, b] for b in range(3)]
        axes += [np.cross(Ri[:, a], Rj[:, b]) for a in range(3) for b in range(3)]
        apart = any(np.linalg.norm(ax) > 1e-9 and (
            (ci @ ax).max() < (cj @ ax).min() or (cj @ ax).max() < (ci @ ax).min())
            for ax in axes)
        assert sep == apart
        found += sep
        # The gap is the widest slab between the boxes along a face normal (brute force).
        face = [max((cj @ ax).min() - (ci @ ax).max(), (ci @ ax).min() - (cj @ ax).max())
                for ax in axes[:6]]
        assert gap >= 0.0 and (gap == 0.0) == (max(face) <= 0.0)
        if gap > 0.0:
            assert gap <= max(face) + 1e-12 and gap >= max(face) - 1e-9
            gapped += 1
    assert 30 < found < 270 and gapped > 20


def test_quadratic_solve_agrees_with_the_general_solve():
    """The midway solve of two quadratic pieces in body i's frame (``_quadratic_midway``, used
    for ellipsoids and the octants of poly-ellipsoids) against the general solve in the world
    frame (``_general_midway``, whose n = 2 pieces go through ``_q_world``'s quadratic form):
    same point, multiplier and gauges from cold starts at the segment point, for well-shaped
    and sliver octants (the hemisphere's 1/600 rim)."""
    from polysq_cli.kernels.geom_sq import (CONVERGED, _general_midway, _quadratic_midway,
                                            piece_axes, segment_guess)
    rng = make_rng("quadratic solve")
    pieces = [(0.5, 0.4, 0.3), (0.3, 0.3, 0.3), (0.5, 0.5, 0.5 / 600.0), (0.2, 0.6, 0.35)]
    both = 0
    for trial in range(200):
        si = tuple(float(v) for v in np.repeat(pieces[trial % 4], 2))
        sj = tuple(float(v) for v in np.repeat(pieces[(trial // 4) % 4], 2))
        Ri = tuple(random_rotation(rng)[1].ravel())
        Rj = tuple(random_rotation(rng)[1].ravel())
        u = rng.normal(size=3)
        Oi = (0.0, 0.0, 0.0)
        Oj = tuple(float(v) for v in u / np.linalg.norm(u) * rng.uniform(0.2, 0.9))
        X0 = segment_guess(Oi, Ri, si, 2.0, 2.0, Oj, Rj, sj, 2.0, 2.0)
        a = _quadratic_midway(Oi, Ri, *piece_axes(0.0, 0.0, 0.0, si, 0), Oj, Rj,
                              *piece_axes(0.0, 0.0, 0.0, sj, 0), X0, -1.0, 1e-10, 50)
        b = _general_midway(Oi, Ri, si, 2.0, 2.0, 0, Oj, Rj, sj, 2.0, 2.0, 0, X0, -1.0, 0.0,
                            1e-10, 50)
        sliver = 2 in (trial % 4, (trial // 4) % 4)
        if not sliver:
            assert a[0] == CONVERGED and b[0] == CONVERGED, (trial, a[0], b[0])
        if a[0] != CONVERGED or b[0] != CONVERGED:
            # A cold start on the sliver can need more than 50 iterations (the contact kernels
            # then go on to the rescue); both solves must then fail alike.
            assert a[0] == b[0], (trial, a[0], b[0])
            continue
        both += 1
        assert np.allclose(a[1], b[1], rtol=0.0, atol=1e-9), trial
        assert math.isclose(a[2], b[2], rel_tol=1e-7), trial
        assert math.isclose(a[3], b[3], rel_tol=1e-9) and math.isclose(a[6], b[6], rel_tol=1e-9)
        ga, gb = np.array(a[5]), np.array(b[5])
        assert np.allclose(ga / np.linalg.norm(ga), gb / np.linalg.norm(gb), atol=1e-8), trial
        assert abs(a[4] - b[4]) <= 2, (trial, a[4], b[4])
    assert both >= 180


@pytest.mark.parametrize("n", [6.0, 3.0, 2.5])
def test_warm_gauge_gives_the_same_solve(n):
    """A warm general solve given the last common gauge (its first roots by the series of
    ``shapefn._root``) against the same solve without it (pow): the same contact to round-off
    and the same iterations; for n = 2.5 (not whole) the gauge is not used at all."""
    from polysq_cli.kernels.geom_sq import contact_sq
    rng = make_rng("warm gauge", n)
    semi = (0.45, 0.45, 0.35, 0.35, 0.3, 0.3)
    solved = 0
    for _ in range(60):
        Ri = tuple(random_rotation(rng)[1].ravel())
        Rj = np.array(random_rotation(rng)[1])
        u = rng.normal(size=3)
        Oj = u / np.linalg.norm(u) * rng.uniform(0.3, 0.8)
        args = ((0.0, 0.0, 0.0), Ri, semi, n, n)
        cold = contact_sq(*args, tuple(Oj), tuple(Rj.ravel()), semi, n, n, False,
                          (0.0, 0.0, 0.0), -1.0, 0.0, 1e-12, 50)
        if not (cold[0] == ST_CONVERGED and cold[1]):
            continue
        assert 0.0 < cold[10] < 1.0
        # One step: j turned by 1e-5 rad about a random axis and shifted by 1e-6.
        w = rng.normal(size=3) * 1e-5
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        Rj2 = tuple(((np.eye(3) + K) @ Rj).ravel())
        Oj2 = tuple(Oj + rng.normal(size=3) * 1e-6)
        ref = contact_sq(*args, Oj2, Rj2, semi, n, n, True, cold[6], cold[7], 0.0, 1e-12, 50)
        near = contact_sq(*args, Oj2, Rj2, semi, n, n, True, cold[6], cold[7], cold[10],
                          1e-12, 50)
        assert near[0] == ref[0] == ST_CONVERGED and near[1] and ref[1]
        assert near[8] == ref[8] <= 2
        assert np.allclose(near[6], ref[6], rtol=0, atol=1e-13)
        assert np.allclose(near[3:6], ref[3:6], rtol=0, atol=1e-12)
        assert abs(near[2] - ref[2]) <= 1e-13 + 1e-9 * abs(ref[2])
        assert abs(near[10] - ref[10]) <= 1e-14
        if n == 2.5:
            assert near == ref
        solved += 1
    assert solved >= 20
