"""Physics through the whole engine: restitution, the paper's hemisphere impact, sliding on an
incline, rest without drift, determinism."""

import math

import numpy as np
import pytest

from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.kernels.law_params import restitution_from_damping
from polysq_cli.shapes import Shape
from polysq_cli.verify import impact

E, NU, RHO = 5e8, 0.25, 2500.0
D = 0.005


def material(**kw):
    base = dict(density=RHO, youngs_modulus=E, poisson_ratio=NU, sliding_friction=0.0,
                rolling_friction=0.0, tangential_damping=0.0)
    base.update(kw)
    return MaterialSpec(**base)


def hertz_duration(m_eff, r_eff, e_star, v):
    return 2.8683 * (m_eff**2 / (r_eff * e_star**2 * v)) ** 0.2


def run_until_apart(scene, max_steps=100000):
    prime(scene)
    touched = False
    for _ in range(max_steps):
        st = advance(scene, 1)
        if st.contacts or st.wall_contacts:
            touched = True
        elif touched:
            return
    raise AssertionError("contact did not end")


# Steps per contact needed for 0.5 %: the damping force grows like delta^(1/4) at contact onset,
# so the phase of the first contact step matters most for strong damping (measured worst case
# over onset phases at 50 steps: e = 0.85: 0.1 %, e = 0.5: 0.7 %, e = 0.3: 1.2 %).
RESTITUTION_CASES = [(0.85, 50), (0.95, 50), (0.5, 100), (0.3, 200)]
ONSET_GAPS = [1e-9, 1e-6, 2.3e-6]


@pytest.mark.parametrize("e,steps", RESTITUTION_CASES[:3])
def test_sphere_sphere_normal_restitution(e, steps):
    s = Shape.preset("sphere", d_eq=D)
    e_star = E / (2 * (1 - NU**2))
    m = RHO * math.pi * D**3 / 6
    dt = hertz_duration(m / 2, D / 4, e_star, 1.0) / steps
    sc = Scene.build([s], [material(restitution=e)], 2, dt=dt, gravity=(0, 0, 0))
    sc.place(0, (0, 0, 0), (1, 0, 0, 0), vel=(0.5, 0, 0))
    sc.place(1, (D + 1e-6, 0, 0), (1, 0, 0, 0), vel=(-0.5, 0, 0))
    run_until_apart(sc)
    v = sc.particles.vel
    assert (v[1, 0] - v[0, 0]) / 1.0 == pytest.approx(e, rel=5e-3)
    assert abs(v[0, 0] + v[1, 0]) < 1e-12  # momentum


@pytest.mark.parametrize("gap", ONSET_GAPS)
@pytest.mark.parametrize("e,steps", RESTITUTION_CASES)
def test_sphere_wall_normal_restitution(e, steps, gap):
    s = Shape.preset("sphere", d_eq=D)
    e_star = E / (2 * (1 - NU**2))
    m = RHO * math.pi * D**3 / 6
    dt = hertz_duration(m, D / 2, e_star, 1.0) / steps
    sc = Scene.build([s], [material(restitution=e)], 1, dt=dt, gravity=(0, 0, 0),
                     planes=Planes.of([0, 0, 0], [0, 0, 1]))
    sc.place(0, (0, 0, D / 2 + gap), (1, 0, 0, 0), vel=(0, 0, -1.0))
    run_until_apart(sc)
    assert sc.particles.vel[0, 2] == pytest.approx(e, rel=5e-3)


def test_hemisphere_impact_matches_eqs_27_28_within_0_02():
    """Paper Fig. 8c-d for phi0 = 0..90 deg (e = 0.85 given, exact at the contact point)."""
    for phi, w, wa, v, va, tc in impact.table(range(0, 91, 10), "restitution", 1e-6):
        assert abs(w - wa) < 0.02 and abs(v - va) < 0.02, phi
        assert 1.45e-4 < tc < 1.85e-4  # PHYSICS.md §5: 0.15-0.18 ms


def test_analytic_table_is_physics_md_section_5():
    ref = {0: (-1.73445, -0.19958), 30: (-1.64683, -0.31518), 60: (-1.17779, -0.62916),
           90: (0.0, -0.85)}
    for phi, (w, v) in ref.items():
        aw, av = impact.analytic(phi)
        assert aw == pytest.approx(w, abs=1e-4) and av == pytest.approx(v, abs=1e-4)


def test_paper_damping_variant_shows_the_documented_discrepancy():
    """C_n = 0.04 with m* = m: at phi0 = 90 deg the rebound is the clipped 1-D e(0.04) = 0.8746,
    not 0.85; the table deviates by about 0.02 (PHYSICS.md §5, §7)."""
    rows = impact.table([0, 90], "paper", 1e-6)
    assert rows[1][3] == pytest.approx(-restitution_from_damping(0.04, clipped=True), abs=2e-3)
    assert max(abs(r[1] - r[2]) for r in rows) < 0.03
    assert max(abs(r[3] - r[4]) for r in rows) < 0.03


def test_contact_duration_at_90_degrees_is_hertz():
    """Dome down, no lever arm: t_c = 2.8683 (m^2 / (R_eq E*^2 v))^(1/5) (PHYSICS.md §6)."""
    r = impact.simulate(90.0, "restitution", 1e-6)
    assert r.contact_duration_s == pytest.approx(1.768e-4, rel=0.02)


@pytest.mark.parametrize("mu,angle", [(0.2, 20.0), (0.5, 35.0)])
def test_block_slides_down_an_incline_at_the_coulomb_acceleration(mu, angle):
    """A cube-like block (n = 10) on an inclined plane: a = g (sin a - mu cos a)."""
    block = Shape.superquadric(D / 2, D / 2, D / 2, n1=10, n2=10)
    a = math.radians(angle)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    g = 9.81
    e_star = E / (2 * (1 - NU**2))
    m = RHO * block.volume
    dt = hertz_duration(m, D / 2, e_star, 0.1) / 50
    sc = Scene.build([block], [material(restitution=0.3, sliding_friction=mu,
                                        tangential_damping=0.3)], 1, dt=dt,
                     gravity=(0, 0, -g), planes=Planes.of([0, 0, 0], n))
    q = (math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0)  # face parallel to the incline
    sc.place(0, n * (D / 2 - 2e-7), q)
    prime(sc)
    advance(sc, int(0.02 / dt))  # settle
    along = np.array([math.cos(a), 0.0, math.sin(a)])
    v0 = sc.particles.vel[0] @ along
    t = 0.03
    advance(sc, int(t / dt))
    acc = (sc.particles.vel[0] @ along - v0) / (int(t / dt) * dt)
    expected = -g * (math.sin(a) - mu * math.cos(a))  # down the slope is -along
    assert acc == pytest.approx(expected, rel=0.02)


def test_sphere_at_rest_on_a_plane_does_not_drift():
    s = Shape.preset("sphere", d_eq=D)
    e_star = E / (2 * (1 - NU**2))
    m = RHO * math.pi * D**3 / 6
    dt = hertz_duration(m, D / 2, e_star, 0.1) / 50
    sc = Scene.build([s], [material(restitution=0.5, sliding_friction=0.3,
                                    tangential_damping=0.3)], 1, dt=dt, gravity=(0, 0, -9.81),
                     planes=Planes.of([0, 0, 0], [0, 0, 1]))
    # Start at the static overlap: m g = 4/3 E* sqrt(R) delta^1.5.
    delta = (m * 9.81 / (4 / 3 * e_star * math.sqrt(D / 2))) ** (2 / 3)
    sc.place(0, (0.001, -0.002, D / 2 - delta), (1, 0, 0, 0))
    start = sc.particles.pos[0].copy()
    prime(sc)
    advance(sc, 100_000)
    p = sc.particles
    assert np.linalg.norm(p.pos[0] - start) < 1e-3 * delta
    assert np.linalg.norm(p.vel[0]) < 1e-8
    assert np.linalg.norm(p.omega[0]) < 1e-6


def test_same_scene_gives_the_same_numbers():
    def run():
        sc = Scene.build([Shape.preset("pebble", d_eq=D)], [material(restitution=0.6,
                                                                     sliding_friction=0.4)],
                         3, dt=2e-6, gravity=(0, 0, -9.81), planes=Planes.of([0, 0, 0], [0, 0, 1]))
        for k in range(3):
            sc.place(k, (k * 0.0045, 0.0003 * k, 0.004 + 0.003 * k), (0.9, 0.1 * k, 0.3, 0.2))
        prime(sc)
        advance(sc, 3000)
        return np.concatenate([sc.particles.pos.ravel(), sc.particles.angmom.ravel()])
    assert np.array_equal(run(), run())
