"""Rolling friction through the engine: paper Table 1's constant directional torque
M_r = -mu_r r |F_n| w / |w| (``law_hertz_mindlin.hertz_mindlin``), and the elastic-plastic
rolling spring capped at the same torque (``law_hertz_mindlin.rolling_spring``,
``contact.rolling_model: elastic_plastic``).

A sphere rolling without slip on a plane decelerates at mu_r r F_n / (I + m r^2); on an incline
steeper than the rolling-resistance angle (tan a > mu_r) it keeps rolling at the closed-form
acceleration; both models agree there. Below that angle the sphere should stay put: the constant
torque flips omega every step and lets it creep down, the spring holds it.
"""

import math

import numpy as np
import pytest

from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
from polysq_cli.engine.step import advance, prime
from polysq_cli.shapes import Shape

E, NU, RHO, D, G = 5e8, 0.25, 2500.0, 0.005, 9.81
E_STAR = E / (2 * (1 - NU**2))
MU_R = 0.1


def sphere_on_plane(angle_deg=0.0, v0=0.0, mu_r=MU_R, spring=False):
    """One sphere (d = 5 mm) resting on a plane inclined by ``angle_deg`` about y, at the static
    overlap, rolling without slip at ``v0`` up the slope (negative: down). dt = t_Hertz / 50."""
    m = RHO * math.pi * D**3 / 6
    r = D / 2
    dt = 2.8683 * (m**2 / (r * E_STAR**2 * 0.1)) ** 0.2 / 50
    a = math.radians(angle_deg)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    up = np.array([math.cos(a), 0.0, math.sin(a)])
    material = MaterialSpec(density=RHO, youngs_modulus=E, poisson_ratio=NU,
                            sliding_friction=0.5, rolling_friction=mu_r,
                            tangential_damping=0.3, restitution=0.5)
    sc = Scene.build([Shape.preset("sphere", d_eq=D)], [material], 1, dt=dt,
                     gravity=(0.0, 0.0, -G), planes=Planes.of([0, 0, 0], n), roll_spring=spring)
    fn = m * G * math.cos(a)
    delta = (fn / (4.0 / 3.0 * E_STAR * math.sqrt(r))) ** (2.0 / 3.0)
    v = v0 * up
    sc.place(0, n * (r - delta), (1, 0, 0, 0), vel=tuple(v), omega=tuple(np.cross(n, v) / r))
    prime(sc)
    inertia = float(sc.particles.inertia[0, 0])
    return sc, m, r, fn, up, inertia


def record(sc, steps):
    """omega (steps, 3) and mass centre (steps, 3) after each of ``steps`` steps."""
    w, x = [], []

    def keep(s, _):
        w.append(s.particles.omega[0].copy())
        x.append(s.particles.pos[0].copy())
    advance(sc, steps, on_step=keep)
    return np.array(w), np.array(x)


@pytest.mark.parametrize("spring", [False, True], ids=["constant_torque", "elastic_plastic"])
def test_rolling_sphere_decelerates_at_the_closed_form_rate(spring):
    """Rolling without slip on a flat plane: I_c domega/dt = -mu_r r F_n with the moment about
    the contact point I_c = I + m r^2 (the friction force supplies the rest)."""
    v0 = 0.02
    sc, m, r, fn, up, inertia = sphere_on_plane(v0=v0, spring=spring)
    rate = MU_R * r * fn / (inertia + m * r * r)
    t_stop = v0 / r / rate
    advance(sc, 200)
    n = int(0.5 * t_stop / sc.dt)
    w, _ = record(sc, n)
    t = np.arange(n) * sc.dt
    slope = np.polyfit(t, w[:, 1], 1)[0]
    assert slope == pytest.approx(-rate, rel=1e-6)
    assert np.all(w[:, 1] > 0.0)


@pytest.mark.parametrize("spring", [False, True], ids=["constant_torque", "elastic_plastic"])
def test_sphere_on_an_incline_steeper_than_the_rolling_angle_rolls(spring):
    """tan a > mu_r: it rolls down without slip at a = g (sin a - mu_r cos a) / (1 + I / m r^2)."""
    angle = 10.0  # tan 10 deg = 0.176 > 0.1
    sc, m, r, fn, up, inertia = sphere_on_plane(angle, spring=spring)
    a = math.radians(angle)
    expected = G * (math.sin(a) - MU_R * math.cos(a)) / (1.0 + inertia / (m * r * r))
    advance(sc, 2000)
    v1 = sc.particles.vel[0] @ up
    n = 5000
    advance(sc, n)
    v2 = sc.particles.vel[0] @ up
    assert -(v2 - v1) / (n * sc.dt) == pytest.approx(expected, rel=2e-3)
    w = sc.particles.omega[0]
    assert np.linalg.norm(sc.particles.vel[0]) == pytest.approx(np.linalg.norm(w) * r, rel=1e-3)


def test_below_the_rolling_angle_the_spring_holds_the_sphere_and_the_constant_torque_creeps():
    """tan a < mu_r (4 deg: 0.070 < 0.1): gravity's moment about the contact point is below the
    rolling resistance, so the sphere should come to rest. The rolling spring takes it up after
    a few micro-radians and the sphere stops (omega decays to round-off); Table 1's constant
    torque flips omega every step and the sphere creeps downhill at a steady rate."""
    held, _, r, _, up, _ = sphere_on_plane(4.0, spring=True)
    creep, *_ = sphere_on_plane(4.0, spring=False)
    moved = {}
    for name, sc in (("spring", held), ("constant", creep)):
        advance(sc, 10000)
        x1 = sc.particles.pos[0] @ up
        advance(sc, 10000)
        moved[name] = (sc.particles.pos[0] @ up - x1) / (2 * r)
    assert abs(moved["spring"]) < 1e-12
    assert np.linalg.norm(held.particles.omega[0]) < 1e-9
    assert moved["constant"] < -1e-5  # downhill, about 5e-5 d per 10 000 steps
