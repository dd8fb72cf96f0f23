"""Property-based tests (hypothesis, derandomized) of contact geometry, the contact law and the
integrator (issue 8, part 5).

* Contact symmetry: swapping bodies i and j (random poly-superquadrics, superquadrics,
  ellipsoids and spheres in random poses) gives the same overlap and contact point and the
  opposite normal; the two orders agree on whether the bodies touch at all. Pairs are drawn up
  to the guard's overlap stop, and separately from there to overlaps above 1 d_eq.
* Invariance: a common rigid motion of both bodies keeps the overlap, rotates the normal and
  moves the contact point with the bodies.
* Hertz-Mindlin (``kernels.law_hertz_mindlin.hertz_mindlin``): Newton's third law (swapping the
  bodies negates the force and the spring and swaps the rolling torques), the normal force is
  monotone in the overlap, the Coulomb cap |F_t| <= mu |F_n^e| (with and without tangential
  damping), zero force at zero or negative overlap, and a closed
  loading-unloading cycle never gives energy to the bodies.
* Conservation: two free bodies colliding (no walls, no gravity) with friction and damping
  conserve linear momentum and angular momentum about the origin to round-off.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

from polysq_cli.api import Shape, contact
from polysq_cli.config.schema import Guard
from polysq_cli.engine.scene import MaterialSpec, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.kernels.constants import ELLIPSOID, POLYSQ, SPHERE, SQ
from polysq_cli.kernels.law_hertz_mindlin import hertz_mindlin
from polysq_cli.kernels.quat import quat_mul, quat_to_rot
from polysq_cli.kernels.shapefn import polysq_support

SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


@pytest.fixture(scope="module", autouse=True)
def one_numba_thread():
    """Thousands of tiny kernel calls: on a shared machine the thread pool's start-up per call
    costs ten times the work. The results do not depend on the thread count (DESIGN.md §3)."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


# -- strategies ---------------------------------------------------------------------------------
@st.composite
def unit_vectors(draw):
    v = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 3)))
    assume(np.linalg.norm(v) > 0.1)
    return v / np.linalg.norm(v)


@st.composite
def quaternions(draw):
    q = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 4)))
    assume(np.linalg.norm(q) > 0.1)
    return q / np.linalg.norm(q)


@st.composite
def shapes(draw):
    """Bodies of every contact class, semi-axes 0.4-1 mm, blockiness 2-8."""
    kind = draw(st.sampled_from(["polysq", "polysq", "sq", "ellipsoid", "sphere"]))
    axis = st.floats(0.4e-3, 1.0e-3)
    n = st.floats(2.0, 8.0)
    if kind == "polysq":
        a = [draw(axis) for _ in range(6)]
        return Shape.poly_superquadric(rx=(a[0], a[1]), ry=(a[2], a[3]), rz=(a[4], a[5]),
                                       n1=draw(n), n2=draw(n))
    if kind == "sq":
        return Shape.superquadric(draw(axis), draw(axis), draw(axis), n1=draw(n), n2=draw(n))
    if kind == "ellipsoid":
        return Shape.superquadric(draw(axis), draw(axis), draw(axis))
    r = draw(axis)
    return Shape.superquadric(r, r, r)


def rotation(q) -> np.ndarray:
    return np.array(quat_to_rot(*q)).reshape(3, 3)


def reach(shape: Shape, q: np.ndarray, u: np.ndarray) -> float:
    """Support value h(u) = max over the body of u . (x - O), for a body in orientation q."""
    local = rotation(q).T @ u
    return float(local @ np.array(polysq_support(*local, shape.semi_axes, shape.n1, shape.n2)))


# The guard's default overlap stop (config.schema.Guard.max_overlap), a fraction of the smaller
# body's d_eq: no run gets deeper than this without a guarded stop.
GUARD_OVERLAP = Guard().max_overlap


@st.composite
def pairs(draw, deepest: float = GUARD_OVERLAP, beyond: bool = False):
    """Two bodies and poses along a random direction u from i to j, placed by their overlap
    along u, h_i(u) + h_j(-u) - |O_j - O_i| (an upper bound of the penetration depth): from
    ``deepest`` x the smaller d_eq up to bounding spheres just touching (apart or barely
    touching). ``beyond``: overlaps along u from ``deepest`` d_eq up to the sum of the smallest
    semi-axes (origins at least 5 % of that sum apart), deeper than any run reaches."""
    a, b = draw(shapes()), draw(shapes())
    u = draw(unit_vectors())
    qa, qb = draw(quaternions()), draw(quaternions())
    span = reach(a, qa, u) + reach(b, qb, -u)
    limit = deepest * min(a.d_eq, b.d_eq)
    if beyond:
        smallest = a.semi_axes.min() + b.semi_axes.min()
        near = max(span - smallest, 0.05 * smallest)  # coincident sphere centres: no normal
        far = span - limit
    else:
        near = span - limit
        far = a.bounding_radius + b.bounding_radius
    frac = draw(st.one_of(st.floats(0.0, 0.2), st.floats(0.0, 1.0)))
    dist = near + frac * (far - near)
    oi = np.array(draw(st.tuples(*[st.floats(-2e-3, 2e-3)] * 3)))
    return a, oi, qa, b, oi + dist * u, qb


def size(a: Shape, b: Shape) -> float:
    return max(a.bounding_radius, b.bounding_radius)


# -- contact geometry ---------------------------------------------------------------------------
# The midway point is fixed by the Newton residual, not by the overlap. Along the normal that
# pins it to round-off, but along a tangent where both faces are flat it is fixed only weakly:
# |x|^n has no curvature at a face centre, so a residual r leaves the point free by about
# r^(1/(n-1)) there (two n2 = 6 and n2 = 3 bodies pressed face to face put the two orders'
# points 2.4e-6 L apart along the flat direction; 1.6e-8 L between two poses after 68
# iterations). Such a shift of the lever arm is far below any force tolerance.
POINT_NORMAL_TOL = 1e-9
POINT_TANGENT_TOL = 1e-3


def assert_same_point(p, q, n, L):
    d = np.asarray(p) - np.asarray(q)
    along = float(d @ n)
    assert abs(along) <= POINT_NORMAL_TOL * L, (p, q, along / L)
    assert np.linalg.norm(d - along * n) <= POINT_TANGENT_TOL * L, (p, q)


def assert_swap_symmetric(pair):
    a, oa, qa, b, ob, qb = pair
    ij = contact(a, oa, qa, b, ob, qb)
    ji = contact(b, ob, qb, a, oa, qa)
    assert (ij is None) == (ji is None), (ij, ji)
    if ij is None:
        return
    assert ij.converged and ji.converged, (ij, ji)
    L = size(a, b)
    assert ij.overlap > 0.0
    assert abs(ij.overlap - ji.overlap) <= 1e-9 * L
    assert np.allclose(ij.normal, -ji.normal, rtol=0.0, atol=1e-9)
    assert_same_point(ij.point, ji.point, ij.normal, L)
    assert abs(np.linalg.norm(ij.normal) - 1.0) < 1e-12


@settings(max_examples=120, **SETTINGS)
@given(pairs())
def test_swapping_the_bodies_flips_the_normal_and_keeps_overlap_and_point(pair):
    assert_swap_symmetric(pair)


@settings(max_examples=120, **SETTINGS)
@given(pairs(beyond=True))
def test_overlaps_beyond_the_guard_still_solve_symmetrically(pair):
    """Overlaps the guard would have stopped (0.1 d_eq up to the sum of the smallest semi-axes,
    above 1 d_eq for some pairs) converge too, with the same symmetry."""
    assert_swap_symmetric(pair)


@settings(max_examples=120, **SETTINGS)
@given(pairs(), quaternions(), st.tuples(*[st.floats(-0.05, 0.05)] * 3))
def test_a_common_rigid_motion_moves_the_contact_with_the_bodies(pair, q, shift):
    a, oa, qa, b, ob, qb = pair
    Q, t = rotation(q), np.array(shift)
    before = contact(a, oa, qa, b, ob, qb)
    after = contact(a, Q @ oa + t, quat_mul(*q, *qa), b, Q @ ob + t, quat_mul(*q, *qb))
    assert (before is None) == (after is None), (before, after)
    if before is None:
        return
    L = size(a, b)
    assert abs(before.overlap - after.overlap) <= 1e-10 * L
    assert np.allclose(Q @ before.normal, after.normal, rtol=0.0, atol=1e-10)
    assert_same_point(Q @ before.point + t, after.point, after.normal, L)


def test_the_strategies_produce_touching_pairs_of_every_class():
    """The properties above are not vacuous: most drawn pairs touch, in every contact class
    (the higher class of the two bodies picks the kernel)."""
    touching = Counter()
    drawn = []

    @settings(max_examples=150, **SETTINGS)
    @given(pairs())
    def record(pair):
        a, oa, qa, b, ob, qb = pair
        drawn.append(1)
        if contact(a, oa, qa, b, ob, qb) is not None:
            touching[max(a.shape_class, b.shape_class)] += 1

    record()
    assert sorted(touching) == [SPHERE, ELLIPSOID, SQ, POLYSQ], touching
    assert min(touching.values()) >= 3 and sum(touching.values()) >= 0.5 * len(drawn), touching


# -- the contact law ----------------------------------------------------------------------------
E_STAR = 5.4945e8


def law(delta, n=(0.0, 0.0, 1.0), v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), m=1e-4, r=2e-3,
        ri=2e-3, rj=2e-3, e_star=E_STAR, mu_s=0.5, mu_r=0.0, c_n=0.0, c_t=0.0, nu=0.25,
        spring=(0.0, 0.0, 0.0), dt=1e-6, tension=False):
    """hertz_mindlin with floats only (one numba specialisation); arrays out."""
    t = lambda x: (float(x[0]), float(x[1]), float(x[2]))  # noqa: E731
    f, mi, mj, s, sliding = hertz_mindlin(float(delta), t(n), t(v), t(w), float(m), float(m),
                                          float(r), float(ri), float(rj), float(e_star),
                                          float(mu_s), float(mu_r), float(c_n), float(c_t),
                                          float(nu), t(spring), float(dt), bool(tension))
    return np.array(f), np.array(mi), np.array(mj), np.array(s), sliding


def f_normal_elastic(delta, r=2e-3, e_star=E_STAR):
    return 4.0 / 3.0 * e_star * math.sqrt(r) * delta ** 1.5


def tangent_max(mu_s, nu, delta):
    return mu_s * (2.0 - nu) / (2.0 * (1.0 - nu)) * delta


overlaps = st.floats(1e-9, 5e-5)
speeds = st.floats(-2.0, 2.0)
# Friction is off or physical: a coefficient of 1e-38 makes delta_t,max a denormal, and the
# spring's direction is then the rounding noise of v_t (not a tangent).
mus = st.one_of(st.just(0.0), st.floats(1e-4, 1.0))
dampings = st.floats(0.0, 1.0)


@st.composite
def contact_states(draw):
    """A contact of the law in a random frame: overlap, normal, relative velocities, a spring in
    the tangent plane up to 1.5 x delta_t,max long, and the pair's parameters."""
    n = draw(unit_vectors())
    delta = draw(overlaps)
    mu_s, nu = draw(mus), draw(st.floats(0.0, 0.45))
    v = np.array(draw(st.tuples(speeds, speeds, speeds))) * draw(st.sampled_from([1e-3, 1.0]))
    w = np.array(draw(st.tuples(*[st.floats(-100.0, 100.0)] * 3)))
    s = np.array(draw(st.tuples(*[st.floats(-1.0, 1.0)] * 3)))
    s -= s.dot(n) * n
    if np.linalg.norm(s) > 0:
        s *= draw(st.floats(0.0, 1.5)) * tangent_max(mu_s, nu, delta) / np.linalg.norm(s)
    return dict(delta=delta, n=n, v=v, w=w, spring=s, mu_s=mu_s, nu=nu,
                mu_r=draw(st.floats(0.0, 0.5)), c_n=draw(dampings), c_t=draw(dampings),
                ri=draw(st.floats(1e-3, 3e-3)), rj=draw(st.floats(1e-3, 3e-3)),
                dt=draw(st.sampled_from([1e-7, 1e-6, 1e-5])), tension=draw(st.booleans()))


@settings(max_examples=200, **SETTINGS)
@given(contact_states())
def test_newtons_third_law_swapping_the_bodies(c):
    """i <-> j: normal, relative velocity, relative spin and spring change sign, the radii swap;
    the force on the other body is the exact opposite and the rolling torques swap."""
    f, mi, mj, s, sl = law(c["delta"], c["n"], c["v"], c["w"], ri=c["ri"], rj=c["rj"],
                           mu_s=c["mu_s"], mu_r=c["mu_r"], c_n=c["c_n"], c_t=c["c_t"],
                           nu=c["nu"], spring=c["spring"], dt=c["dt"], tension=c["tension"])
    g, ni, nj, u, sl2 = law(c["delta"], -c["n"], -c["v"], -c["w"], ri=c["rj"], rj=c["ri"],
                            mu_s=c["mu_s"], mu_r=c["mu_r"], c_n=c["c_n"], c_t=c["c_t"],
                            nu=c["nu"], spring=-c["spring"], dt=c["dt"], tension=c["tension"])
    scale = np.abs(f).max() + 1e-300
    assert np.allclose(g, -f, rtol=0.0, atol=1e-12 * scale)
    assert np.allclose(u, -s, rtol=0.0, atol=1e-12 * (np.abs(s).max() + 1e-300))
    tscale = max(np.abs(mi).max(), np.abs(mj).max()) + 1e-300
    assert np.allclose(ni, mj, rtol=0.0, atol=1e-12 * tscale)
    assert np.allclose(nj, mi, rtol=0.0, atol=1e-12 * tscale)
    assert sl == sl2


@settings(max_examples=200, **SETTINGS)
@given(overlaps, overlaps, st.floats(1e6, 1e11), st.floats(1e-4, 1e-2), unit_vectors())
def test_normal_force_grows_with_the_overlap(d1, d2, e_star, r, n):
    assume(d1 != d2)
    lo, hi = sorted((d1, d2))
    f_lo = law(lo, n, e_star=e_star, r=r)[0].dot(n)
    f_hi = law(hi, n, e_star=e_star, r=r)[0].dot(n)
    assert 0.0 < f_lo < f_hi
    assert f_hi == pytest.approx(f_normal_elastic(hi, r, e_star), rel=1e-12)


@settings(max_examples=200, **SETTINGS)
@given(contact_states())
def test_coulomb_cap_of_the_elastic_tangential_force(c):
    """Without tangential damping, |F_t| <= mu_s |F_n^e| for every spring and velocity."""
    f, _, _, s, sliding = law(c["delta"], c["n"], c["v"], mu_s=c["mu_s"], c_n=c["c_n"], c_t=0.0,
                              nu=c["nu"], spring=c["spring"], dt=c["dt"], tension=c["tension"])
    n = c["n"]
    ft = f - f.dot(n) * n
    cap = c["mu_s"] * f_normal_elastic(c["delta"])
    rounding = 1e-14 * np.linalg.norm(f)  # of removing the normal part in this frame
    assert np.linalg.norm(ft) <= cap * (1.0 + 1e-12) + rounding
    assert np.linalg.norm(s) <= tangent_max(c["mu_s"], c["nu"], c["delta"]) * (1.0 + 1e-12)
    if sliding:
        assert np.linalg.norm(ft) == pytest.approx(cap, rel=1e-12, abs=rounding)


@settings(max_examples=200, phases=[Phase.explicit, Phase.generate], **SETTINGS)
@given(contact_states())
def test_coulomb_cap_with_tangential_damping(c):
    f, _, _, _, _ = law(c["delta"], c["n"], c["v"], mu_s=c["mu_s"], c_n=c["c_n"], c_t=c["c_t"],
                        nu=c["nu"], spring=c["spring"], dt=c["dt"], tension=c["tension"])
    n = c["n"]
    ft = f - f.dot(n) * n
    assert np.linalg.norm(ft) <= (c["mu_s"] * f_normal_elastic(c["delta"]) * (1.0 + 1e-12)
                                  + 1e-14 * np.linalg.norm(f))


@settings(max_examples=100, **SETTINGS)
@given(contact_states(), st.sampled_from([0.0, -0.0, -1e-9, -1e-3, float("nan")]))
def test_no_force_and_no_spring_without_overlap(c, delta):
    f, mi, mj, s, sliding = law(delta, c["n"], c["v"], c["w"], mu_s=c["mu_s"], mu_r=c["mu_r"],
                                c_n=c["c_n"], c_t=c["c_t"], nu=c["nu"], spring=c["spring"],
                                dt=c["dt"], tension=c["tension"])
    for arr in (f, mi, mj, s):
        assert np.array_equal(arr, np.zeros(3))
    assert not sliding


@settings(max_examples=60, **SETTINGS)
@given(st.floats(1e-7, 3e-5), st.floats(0.0, 3.0), mus, dampings, dampings, unit_vectors(),
       st.booleans(), st.integers(200, 2000))
def test_a_closed_loading_unloading_cycle_never_gives_energy(depth, loop, mu_s, c_n, c_t, n,
                                                             tension, steps):
    """The relative displacement of j runs a closed loop: the overlap rises from 0 to ``depth``
    and back to 0 while the tangential displacement circles ``loop`` x depth and returns. The
    work of the contact force on the relative motion, W = sum F . v_rel dt (midpoint rule), must
    be <= 0 (up to the quadrature error of the conservative part): the contact may store and
    dissipate energy, never create it."""
    n = np.asarray(n)
    t1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    period = 1e-4
    dt = period / steps

    def disp(t):  # j relative to i: -delta along n, a closed tangential loop
        ph = math.pi * t / period
        return (-depth * math.sin(ph) * n
                + loop * depth * (math.sin(2 * ph) * t1 + (1.0 - math.cos(2 * ph)) * t2))

    spring = np.zeros(3)
    work = 0.0
    f_max = 0.0
    for k in range(steps):
        t_mid = (k + 0.5) * dt
        v = (disp((k + 1) * dt) - disp(k * dt)) / dt
        delta = -disp(t_mid).dot(n)
        f, _, _, spring, _ = law(delta, n, v, mu_s=mu_s, c_n=c_n, c_t=c_t, spring=spring,
                                 dt=dt, tension=tension)
        work += f.dot(v) * dt
        f_max = max(f_max, np.linalg.norm(f))
    travel = depth * (2.0 + 4.0 * loop)
    assert work <= 1e-6 * f_max * travel, (work, f_max * travel)


# -- conservation in a free two-body collision ----------------------------------------------------
MATERIAL = dict(density=2500.0, youngs_modulus=5e7, poisson_ratio=0.25, rolling_friction=0.0,
                tangential_damping=0.3)


def momenta(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    p = scene.particles
    linear = (p.mass[:, None] * p.vel).sum(axis=0)
    angular = (np.cross(p.pos, p.mass[:, None] * p.vel) + p.angmom).sum(axis=0)
    return linear, angular


@settings(max_examples=30, **SETTINGS)
@given(shapes(), shapes(), unit_vectors(), quaternions(), quaternions(),
       st.tuples(*[st.floats(-5e-3, 5e-3)] * 3), st.floats(0.2, 1.5), st.floats(0.0, 0.8),
       st.floats(0.2, 0.95), st.tuples(*[st.floats(-300.0, 300.0)] * 6),
       st.tuples(*[st.floats(-0.2, 0.2)] * 3))
def test_two_free_bodies_conserve_momentum_and_angular_momentum(a, b, u, qa, qb, centre, speed,
                                                                mu_s, e, spins, drift):
    a, b = a.with_d_eq(0.004), b.with_d_eq(0.003)
    material = MaterialSpec(sliding_friction=mu_s, restitution=e, **MATERIAL)
    g = material.youngs_modulus / (2.0 * (1.0 + material.poisson_ratio))
    dt = 0.1 * math.pi * 0.0015 * math.sqrt(material.density / g) / (0.1631 * 0.25 + 0.8766)
    scene = Scene.build([a, b], [material], 2, dt, gravity=(0.0, 0.0, 0.0), shape_of=[0, 1])
    u, centre, drift = np.asarray(u), np.asarray(centre), np.asarray(drift)
    gap = 1.02 * (a.bounding_radius + b.bounding_radius)
    scene.place(0, centre - 0.5 * gap * u, qa, vel=0.5 * speed * u + drift, omega=spins[:3])
    scene.place(1, centre + 0.5 * gap * u, qb, vel=-0.5 * speed * u + drift, omega=spins[3:])
    prime(scene)
    p0, l0 = momenta(scene)
    relative0 = scene.particles.vel[1] - scene.particles.vel[0]
    touching = []
    # Until the origins could have met (the surfaces meet sooner), then 2 ms (e ~ 1 contacts
    # last ~0.1 ms here).
    steps = int((gap / speed + 2e-3) / dt)
    advance(scene, steps, on_step=lambda sc, stats: touching.append(stats.contacts))
    p1, l1 = momenta(scene)
    p_scale = scene.particles.mass.sum() * (speed + 0.4)
    l_scale = p_scale * (np.linalg.norm(centre) + gap) + np.abs(l0).max()
    assert np.abs(p1 - p0).max() <= 1e-13 * p_scale, (p1, p0)
    assert np.abs(l1 - l0).max() <= 1e-11 * l_scale, (l1, l0)
    # They did collide: steps in contact that changed their relative velocity.
    assert any(touching)
    change = scene.particles.vel[1] - scene.particles.vel[0] - relative0
    assert np.linalg.norm(change) > 1e-3 * speed
