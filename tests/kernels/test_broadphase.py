"""Broad phase against the all-pairs reference, the Verlet guarantee and the rebuild criterion.

Scenes with ties (lattices, hypothesis) use dyadic coordinates and radii, so every distance test
is exact in floating point and the kernel and the reference must agree exactly, ties included.
"""

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polysq_cli.kernels.broadphase import (broadphase_build, build_pairs, cell_size_for,
                                           needs_rebuild)
from tests.reference.allpairs import allpairs_candidates, overlapping_pairs

MM = 1e-3
SKINS = (0.0, 2.0 ** -12)  # 0 and about 0.24 mm


def scene(name, rng):
    """(centre, radius) of a named test scene, m."""
    if name == "uniform":
        n = 600
        return rng.uniform(0, 20 * MM, (n, 3)), rng.uniform(0.9, 1.1, n) * MM
    if name == "clusters":
        hubs = rng.uniform(0, 40 * MM, (4, 3))
        centre = np.concatenate([h + rng.normal(scale=2 * MM, size=(150, 3)) for h in hubs])
        return centre, rng.uniform(0.5, 1.0, len(centre)) * MM
    if name == "polydisperse_1_6":
        n = 500
        return rng.uniform(0, 50 * MM, (n, 3)), rng.uniform(1.0, 6.0, n) * MM
    if name == "few_huge":
        small = rng.uniform(0, 30 * MM, (600, 3))
        huge = rng.uniform(0, 30 * MM, (4, 3))
        radius = np.concatenate([np.full(600, 1.0), np.full(4, 10.0)]) * MM
        centre = np.concatenate([small, huge])
        order = rng.permutation(len(radius))  # huge bodies at random indices
        return centre[order], radius[order]
    if name == "on_cell_boundaries":
        n = 400
        radius = np.full(n, 1.0 * MM)
        centre = rng.uniform(0, 15 * MM, (n, 3))
        h = 2 * MM + SKINS[1]
        # Snap two coordinates of most particles onto the planes lo + k h of the default grid.
        lo = centre.min(axis=0)
        snap = rng.random(n) < 0.8
        for d in (0, 2):
            centre[snap, d] = lo[d] + np.round((centre[snap, d] - lo[d]) / h) * h
        return centre, radius
    if name == "coincident":
        spots = rng.uniform(0, 5 * MM, (10, 3))
        centre = spots[rng.integers(0, 10, 60)]
        radius = rng.choice([0.0, 0.5 * MM, 1.0 * MM], 60)
        return centre, radius
    if name == "far_apart":
        # Sparse over a large box: the bucket table is hashed.
        n = 300
        return rng.uniform(0, 5.0, (n, 3)), rng.uniform(1, 200, n) * MM
    if name == "far_clusters":
        # Two clusters 100 km apart on every axis, one of them offset from the world origin:
        # the cell edge has to grow so that cell keys stay in range.
        a = rng.uniform(0, 10 * MM, (150, 3)) + 1e3
        b = rng.uniform(0, 10 * MM, (150, 3)) + 1e5 + 1e3
        return np.concatenate([a, b]), rng.uniform(0.5, 1.5, 300) * MM
    if name == "n0":
        return np.zeros((0, 3)), np.zeros(0)
    if name == "n1":
        return np.array([[0.1, 0.2, 0.3]]), np.array([MM])
    if name == "n2_touching":
        return np.array([[0.0, 0.0, 0.0], [1.5 * MM, 0.0, 0.0]]), np.array([1.0, 0.6]) * MM
    if name == "n2_apart":
        return np.array([[0.0, 0.0, 0.0], [3 * MM, 0.0, 0.0]]), np.array([1.0, 1.0]) * MM
    raise KeyError(name)


SCENES = ("uniform", "clusters", "polydisperse_1_6", "few_huge", "on_cell_boundaries",
          "coincident", "far_apart", "far_clusters", "n0", "n1", "n2_touching", "n2_apart")
CELLS = ("default", "from_r_max", "fine", "hashed")


def cell_options(mode, radius, active, skin):
    """Keyword arguments of build_pairs for a grid mode."""
    if mode == "default":
        return {}
    if mode == "from_r_max":
        r_max = radius[active].max() if active.any() else 0.0
        return {"cell_size": 2 * r_max + skin}
    if mode == "fine":
        # Small cells: every particle searches several layers.
        return {"cell_size": 0.37 * cell_size_for(radius, active, skin)}
    if mode == "hashed":
        # Five buckets: a hashed table with many collisions.
        return {"n_buckets": 5}
    raise KeyError(mode)


def assert_same_pairs(got, want):
    gi, gj = got
    wi, wj = want
    assert gi.dtype == np.int64 and gj.dtype == np.int64
    assert np.all(gi < gj)
    np.testing.assert_array_equal(gi, wi)
    np.testing.assert_array_equal(gj, wj)


@pytest.mark.parametrize("cells", CELLS)
@pytest.mark.parametrize("skin", SKINS)
@pytest.mark.parametrize("with_inactive", [False, True])
@pytest.mark.parametrize("name", SCENES)
def test_candidates_match_all_pairs(name, with_inactive, skin, cells):
    rng = np.random.default_rng([SCENES.index(name), int(with_inactive)])
    centre, radius = scene(name, rng)
    active = rng.random(len(radius)) > 0.3 if with_inactive else np.ones(len(radius), bool)
    got = build_pairs(centre, radius, active, skin, **cell_options(cells, radius, active, skin))
    assert_same_pairs(got, allpairs_candidates(centre, radius, active, skin))


def test_scenes_are_not_trivial():
    """The random scenes have candidates, and the polydisperse ones have big-small pairs."""
    rng = np.random.default_rng(0)
    for name in ("uniform", "clusters", "polydisperse_1_6", "few_huge", "on_cell_boundaries",
                 "coincident", "n2_touching"):
        centre, radius = scene(name, rng)
        pi, pj = allpairs_candidates(centre, radius, np.ones(len(radius), bool), SKINS[1])
        assert len(pi) > 0, name
        if name == "few_huge":
            assert np.sum((radius[pi] > 5 * MM) != (radius[pj] > 5 * MM)) > 20


@pytest.mark.parametrize("cell_factor", [0.5, 1.0, 2.0, 3.0])
@pytest.mark.parametrize("skin", [0.0, 2.0 ** -12, 2.0 ** -10])
def test_lattice_on_cell_planes_with_exact_ties(skin, cell_factor):
    """Centres on the cell planes, and many pairs at exactly r_i + r_j + skin (not candidates)."""
    rng = np.random.default_rng(7)
    a = 2.0 ** -9  # lattice spacing, about 2 mm
    k = np.stack(np.meshgrid(*(np.arange(8),) * 3, indexing="ij"), -1).reshape(-1, 3)
    centre = (k - 3) * a + 2.0 ** -4
    radius = rng.choice([2.0 ** -10, 2.0 ** -11, 3 * 2.0 ** -12, 2.0 ** -10 - 2.0 ** -12],
                        len(k))
    active = rng.random(len(k)) > 0.1
    want = allpairs_candidates(centre, radius, active, skin)
    got = build_pairs(centre, radius, active, skin, cell_size=cell_factor * a)
    assert_same_pairs(got, want)
    # The strict inequality matters here: the set with <= is larger.
    d2 = np.sum((centre[want[0]] - centre[want[1]]) ** 2, axis=1)
    ties = np.triu(np.isclose(np.sum((centre[:, None] - centre[None]) ** 2, axis=-1),
                              (radius[:, None] + radius[None] + skin) ** 2, rtol=0, atol=0), 1)
    assert ties[np.ix_(active, active)].sum() > 0
    assert np.all(d2 < (radius[want[0]] + radius[want[1]] + skin) ** 2)


def test_all_inactive_and_mostly_inactive():
    rng = np.random.default_rng(3)
    centre, radius = scene("clusters", rng)
    none = np.zeros(len(radius), bool)
    pi, pj = build_pairs(centre, radius, none, SKINS[1])
    assert len(pi) == 0 and len(pj) == 0
    one = none.copy()
    one[17] = True
    assert len(build_pairs(centre, radius, one, SKINS[1])[0]) == 0
    few = rng.random(len(radius)) < 0.05
    assert_same_pairs(build_pairs(centre, radius, few, SKINS[1]),
                      allpairs_candidates(centre, radius, few, SKINS[1]))


def test_inactive_particles_may_hold_garbage():
    """Inactive rows are never read: NaN centres and radii there change nothing."""
    rng = np.random.default_rng(4)
    centre, radius = scene("uniform", rng)
    active = rng.random(len(radius)) > 0.3
    centre[~active] = np.nan
    radius[~active] = np.nan
    assert_same_pairs(build_pairs(centre, radius, active, SKINS[1]),
                      allpairs_candidates(np.nan_to_num(centre), np.nan_to_num(radius), active,
                                          SKINS[1]))


def test_build_is_deterministic_and_thread_count_independent():
    rng = np.random.default_rng(5)
    centre, radius = scene("polydisperse_1_6", rng)
    active = rng.random(len(radius)) > 0.2
    first = build_pairs(centre, radius, active, SKINS[1])
    again = build_pairs(centre, radius, active, SKINS[1])
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = build_pairs(centre, radius, active, SKINS[1])
    finally:
        numba.set_num_threads(threads)
    for other in (again, serial):
        np.testing.assert_array_equal(first[0], other[0])
        np.testing.assert_array_equal(first[1], other[1])


@pytest.mark.parametrize("capacity", [0, 1, 7])
def test_overflow_grows_the_output(capacity):
    rng = np.random.default_rng(6)
    centre, radius = scene("clusters", rng)
    active = np.ones(len(radius), bool)
    want = allpairs_candidates(centre, radius, active, SKINS[1])
    assert len(want[0]) > 1000
    assert_same_pairs(build_pairs(centre, radius, active, SKINS[1], capacity_hint=capacity), want)


def workspace(n, capacity, n_buckets):
    return dict(cell_start=np.empty(n_buckets + 1, np.int64), sorted_index=np.empty(n, np.int64),
                sorted_key=np.empty(n, np.int64), sorted_centre=np.empty((n, 3)),
                sorted_radius=np.empty(n), partner_offset=np.empty(n + 1, np.int64),
                pair_i=np.full(capacity, -7, np.int64), pair_j=np.full(capacity, -7, np.int64),
                spare_i=np.empty(capacity, np.int64), spare_j=np.empty(capacity, np.int64))


def call_kernel(centre, radius, active, skin, ws, cell_size=-1.0):
    return broadphase_build(centre, radius, active, skin, cell_size, ws["cell_start"],
                            ws["sorted_index"], ws["sorted_key"], ws["sorted_centre"],
                            ws["sorted_radius"], ws["partner_offset"], ws["pair_i"],
                            ws["pair_j"], ws["spare_i"], ws["spare_j"])


def test_kernel_reports_the_required_capacity_and_leaves_output_untouched():
    rng = np.random.default_rng(8)
    centre, radius = scene("uniform", rng)
    active = np.ones(len(radius), bool)
    want = allpairs_candidates(centre, radius, active, SKINS[1])
    ws = workspace(len(radius), 3, 8 * len(radius))
    n_pairs = call_kernel(centre, radius, active, SKINS[1], ws)
    assert n_pairs == len(want[0]) > 3
    assert np.all(ws["pair_i"] == -7) and np.all(ws["pair_j"] == -7)
    ws = workspace(len(radius), n_pairs, 8 * len(radius))
    assert call_kernel(centre, radius, active, SKINS[1], ws) == n_pairs
    assert_same_pairs((ws["pair_i"], ws["pair_j"]), want)


@pytest.mark.parametrize("name", ["clusters", "polydisperse_1_6"])
def test_one_search_and_the_second_search_give_the_same_list(name):
    """With room to spare every chunk of searchers writes its pairs to its share of the
    scratch rows (one search); with exactly the rows needed, the chunks holding more than an
    equal share of the pairs overflow theirs and a second search writes the list. Both give
    the all-pairs list, in the same order, on one thread and on all of them."""
    rng = np.random.default_rng(12)
    centre, radius = scene(name, rng)
    active = rng.random(len(radius)) > 0.1
    want = allpairs_candidates(centre, radius, active, SKINS[1])
    n_pairs = len(want[0])
    threads = numba.get_num_threads()
    lists = []
    try:
        for t in sorted({1, threads}):
            numba.set_num_threads(t)
            for capacity in (n_pairs, 4 * n_pairs):
                ws = workspace(len(radius), capacity, 8 * len(radius))
                assert call_kernel(centre, radius, active, SKINS[1], ws) == n_pairs
                lists.append((ws["pair_i"][:n_pairs].copy(), ws["pair_j"][:n_pairs].copy()))
    finally:
        numba.set_num_threads(threads)
    for got in lists:
        assert_same_pairs(got, want)
        np.testing.assert_array_equal(got[0], lists[0][0])
        np.testing.assert_array_equal(got[1], lists[0][1])


def test_kernel_workspace_can_be_reused_across_scenes():
    """Stale scratch from a previous build does not leak into the next (the engine reuses it)."""
    rng = np.random.default_rng(9)
    ws = workspace(604, 20000, 64)
    for name in ("few_huge", "uniform", "coincident", "clusters"):
        centre, radius = scene(name, rng)
        n = len(radius)
        centre = np.concatenate([centre, np.zeros((604 - n, 3))])
        radius = np.concatenate([radius, np.zeros(604 - n)])
        active = np.arange(604) < n
        n_pairs = call_kernel(centre, radius, active, SKINS[1], ws)
        assert_same_pairs((ws["pair_i"][:n_pairs], ws["pair_j"][:n_pairs]),
                          allpairs_candidates(centre, radius, active, SKINS[1]))


def test_bad_input_is_rejected():
    centre = np.zeros((3, 3))
    radius = np.ones(3) * MM
    active = np.ones(3, bool)
    with pytest.raises(ValueError, match="centre"):
        build_pairs(np.zeros((3, 2)), radius, active, 0.0)
    with pytest.raises(ValueError, match="radius and active"):
        build_pairs(centre, np.ones(2), active, 0.0)
    with pytest.raises(ValueError, match="skin"):
        build_pairs(centre, radius, active, -1e-4)
    bad = centre.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        build_pairs(bad, radius, active, 0.0)
    with pytest.raises(ValueError, match="radii"):
        build_pairs(centre, -radius, active, 0.0)


# --- rebuild criterion and the Verlet guarantee -------------------------------------------------

def test_rebuild_fires_exactly_past_half_the_skin():
    skin = 0.625  # dyadic, so that the thresholds below are exact
    c0 = np.zeros((4, 3))
    on = np.ones(4, bool)
    c = c0.copy()
    c[2] = [3 / 16, 4 / 16, 0.0]  # |d| = 5/16 = skin/2 exactly
    assert not needs_rebuild(c, c0, on, on, skin)
    c[2, 0] = np.nextafter(3 / 16, 1.0)
    assert needs_rebuild(c, c0, on, on, skin)
    c[2] = [0.0, 0.0, -0.3125]
    assert not needs_rebuild(c, c0, on, on, skin)
    c[2, 2] = np.nextafter(-0.3125, -1.0)
    assert needs_rebuild(c, c0, on, on, skin)


def test_rebuild_criterion_and_activation():
    skin = 0.5
    c0 = np.zeros((5, 3))
    on = np.ones(5, bool)
    assert not needs_rebuild(c0, c0, on, on, skin)
    assert not needs_rebuild(c0, c0, on, on, 0.0)
    c = c0.copy()
    c[1, 0] = 1e-12
    assert needs_rebuild(c, c0, on, on, 0.0)  # no skin: any motion
    # An inactive particle that moved far does not count; nor does one deactivated since.
    was = on.copy()
    now = on.copy()
    now[3] = False
    c = c0.copy()
    c[3] = [10.0, 0.0, 0.0]
    assert not needs_rebuild(c, c0, now, was, skin)
    # A particle activated after the build does, even without moving.
    was = on.copy()
    was[4] = False
    assert needs_rebuild(c0, c0, on, was, skin)
    # A NaN centre forces a rebuild, whose input check then reports it.
    c = c0.copy()
    c[0, 1] = np.nan
    assert needs_rebuild(c, c0, on, on, skin)
    assert not needs_rebuild(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool),
                             np.zeros(0, bool), skin)


def test_rebuild_criterion_matches_numpy_on_random_motions():
    rng = np.random.default_rng(10)
    n = 200
    skin = 2e-4
    c0 = rng.uniform(0, 0.01, (n, 3))
    fired = 0
    for trial in range(300):
        active = rng.random(n) > 0.1
        was = active & (rng.random(n) > 0.001)
        moving = rng.random((n, 1)) < 0.02
        c = c0 + rng.normal(scale=skin * rng.uniform(0.02, 0.3), size=(n, 3)) * moving
        disp = np.sqrt(np.sum((c - c0) ** 2, axis=1))
        want = bool(np.any(active & ((disp > skin / 2) | ~was)))
        assert needs_rebuild(c, c0, active, was, skin) == want, trial
        fired += want
    assert 30 < fired < 270


@pytest.mark.parametrize("name", ["polydisperse_1_6", "few_huge", "clusters"])
def test_verlet_guarantee_under_random_motion(name):
    """Between rebuilds every overlapping pair of bounding spheres is in the list.

    Particles random-walk (the bounding-sphere centre of a spinning off-centre body does too).
    Now and then one is switched off or on, and the rebuild criterion decides when to rebuild.
    """
    rng = np.random.default_rng(11 + len(name))
    centre, radius = scene(name, rng)
    n = len(radius)
    # Pack the scene tighter so that many pairs overlap and many more come within the skin.
    centre = centre * 0.7
    skin = 0.4 * MM
    active = rng.random(n) > 0.1
    build_centre, build_active = centre.copy(), active.copy()
    pi, pj = build_pairs(centre, radius, active, skin)
    rebuilds = checked = 0
    for step in range(120):
        centre = centre + rng.normal(scale=skin / 25, size=centre.shape)
        if step % 17 == 5:
            flip = rng.integers(n)
            active[flip] = not active[flip]
        want = np.sqrt(np.sum((centre - build_centre) ** 2, axis=1)) > skin / 2
        want = bool(np.any(active & (want | ~build_active)))
        assert needs_rebuild(centre, build_centre, active, build_active, skin) == want
        if want:
            build_centre, build_active = centre.copy(), active.copy()
            pi, pj = build_pairs(centre, radius, active, skin)
            rebuilds += 1
        oi, oj = overlapping_pairs(centre, radius, active)
        listed = set(zip(pi.tolist(), pj.tolist()))
        missing = [p for p in zip(oi.tolist(), oj.tolist()) if p not in listed]
        assert not missing, (step, missing[:5])
        checked += len(oi)
    assert 3 <= rebuilds <= 60
    assert checked > 1000


# --- property test -------------------------------------------------------------------------------

# Coordinates k/64 m and radii k/128 m: every distance test is exact, ties included.
coordinate = st.integers(-40, 40).map(lambda k: k / 64)


@st.composite
def small_scenes(draw):
    n = draw(st.integers(0, 24))
    centre = np.array(draw(st.lists(st.tuples(coordinate, coordinate, coordinate),
                                    min_size=n, max_size=n)), dtype=np.float64).reshape(n, 3)
    radius = np.array(draw(st.lists(st.integers(0, 24), min_size=n, max_size=n)),
                      dtype=np.float64) / 128
    active = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)), dtype=bool)
    skin = draw(st.integers(0, 8)) / 128
    cell_size = draw(st.sampled_from([None, 1 / 32, 1 / 8, 1.0]))
    n_buckets = draw(st.sampled_from([None, 1, 3, 64]))
    return centre, radius, active, skin, cell_size, n_buckets


@settings(derandomize=True, max_examples=150, deadline=None)
@given(small_scenes())
def test_property_small_scenes_match_all_pairs(case):
    centre, radius, active, skin, cell_size, n_buckets = case
    got = build_pairs(centre, radius, active, skin, cell_size=cell_size, n_buckets=n_buckets)
    assert_same_pairs(got, allpairs_candidates(centre, radius, active, skin))
