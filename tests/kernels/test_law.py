"""Hertz-Mindlin law (paper Table 1, PHYSICS.md §6-§7) against independent references.

The references are written here from the physics, not from the kernel: velocity-Verlet
integrations of 1-D and oblique impacts, closed-form spring histories of a dragged block, an
exactly rotated spring, NumPy cross products, np.add.at sums and a wall emulated by a huge
particle.
"""

import math

import numpy as np
import pytest

from polysq_cli.kernels.constants import (H_ROLL_X, H_ROLL_Z, H_SHEAR_X, H_SHEAR_Z, H_WARM,
                                          N_HIST)
from polysq_cli.kernels.law_hertz_mindlin import (hertz_mindlin, law_hertz_mindlin,
                                                  law_hertz_mindlin_wall, reduce_forces,
                                                  reduce_wall_forces, rolling_spring)
from polysq_cli.kernels.law_params import (N_PARAMS, P_ALLOW_TENSION, P_C_N, P_C_T,
                                           P_CONTACT_MASS, P_ESTAR,
                                           P_MU_R, P_MU_S, P_NU, P_ROLL_SPRING,
                                           damping_from_restitution,
                                           effective_modulus, pair_param_row,
                                           restitution_from_damping)

E_STAR = 5.4945e8
NU = 0.3


def f3(a):
    return (float(a[0]), float(a[1]), float(a[2]))


def law(delta, n=(0.0, 0.0, 1.0), v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), m=1e-3, r=2e-3,
        ri=2e-3, rj=2e-3, e_star=E_STAR, mu_s=0.5, mu_r=0.0, c_n=0.0, c_t=0.0, nu=NU,
        spring=(0.0, 0.0, 0.0), dt=1e-6, tension=False):
    """hertz_mindlin with floats only (one numba specialisation) and arrays out."""
    f, mi, mj, s, sliding = hertz_mindlin(float(delta), f3(n), f3(v), f3(w), float(m), float(m),
                                          float(r),
                                          float(ri), float(rj), float(e_star), float(mu_s),
                                          float(mu_r), float(c_n), float(c_t), float(nu),
                                          f3(spring), float(dt), bool(tension))
    return np.array(f), np.array(mi), np.array(mj), np.array(s), sliding


def hertz_duration(m, r, e_star, v):
    return 2.8683 * (m * m / (r * e_star * e_star * v)) ** 0.2


def delta_t_max(mu_s, nu, delta):
    return mu_s * (2.0 - nu) / (2.0 * (1.0 - nu)) * delta


def impact_1d(c_n, tension, steps_per_contact=500):
    """Two spheres on the x axis, velocity Verlet with the force taken at the half-step velocity.

    Returns (rebound speed ratio, contact duration from interpolated zero crossings of delta).
    """
    m1, m2, r1, r2, v0 = 1.0e-3, 2.5e-3, 3.0e-3, 4.0e-3, 1.3
    m_eff = m1 * m2 / (m1 + m2)
    r_eff = r1 * r2 / (r1 + r2)
    dt = hertz_duration(m_eff, r_eff, E_STAR, v0) / steps_per_contact
    x1, x2 = 0.0, r1 + r2 + 0.37 * v0 * dt
    v1, v2 = 0.6 * v0, -0.4 * v0
    a1 = a2 = 0.0
    d_old = r1 + r2 - (x2 - x1)
    t = 0.0
    t_in = t_out = None
    for _ in range(50 * steps_per_contact):
        h1 = v1 + 0.5 * dt * a1
        h2 = v2 + 0.5 * dt * a2
        x1 += dt * h1
        x2 += dt * h2
        t += dt
        d = r1 + r2 - (x2 - x1)
        if d > 0.0:
            if t_in is None:
                t_in = t - dt * d / (d - d_old)
            f = law(d, n=(1.0, 0.0, 0.0), v=(h2 - h1, 0.0, 0.0), m=m_eff, r=r_eff, mu_s=0.0,
                    c_n=c_n, dt=dt, tension=tension)[0][0]
        else:
            f = 0.0
            if t_in is not None:
                t_out = t - dt * d / (d - d_old)
                v1, v2 = h1, h2
                break
        a1 = -f / m1
        a2 = f / m2
        v1 = h1 + 0.5 * dt * a1
        v2 = h2 + 0.5 * dt * a2
        d_old = d
    assert t_out is not None
    return (v2 - v1) / v0, t_out - t_in


# (a) restitution --------------------------------------------------------------------------------

@pytest.mark.parametrize("e", [0.3, 0.5, 0.85, 0.95])
def test_unclipped_rebound_equals_the_restitution_that_gave_c_n(e):
    e_sim, _ = impact_1d(damping_from_restitution(e), tension=True)
    assert abs(e_sim / e - 1.0) < 5e-3


def test_paper_c_n_gives_0_87128_unclipped_and_0_87464_clipped():
    e_raw, _ = impact_1d(0.04, tension=True)
    e_clip, _ = impact_1d(0.04, tension=False)
    assert abs(e_raw / 0.87128 - 1.0) < 1e-3
    assert abs(e_clip / 0.87464 - 1.0) < 1e-3


@pytest.mark.parametrize("e", [0.3, 0.85])
def test_clipped_law_matches_the_clipped_closed_form(e):
    c_n = damping_from_restitution(e, clipped=True)
    assert c_n > damping_from_restitution(e)  # clipping removes the damping's pull
    e_sim, _ = impact_1d(c_n, tension=False)
    assert abs(e_sim / e - 1.0) < 5e-3
    # The exact mapping is wrong for the clipped law: e = 0.3 becomes about 0.397.
    e_wrong, _ = impact_1d(damping_from_restitution(e), tension=False)
    assert e_wrong > e * 1.004


def test_restitution_helpers_invert_each_other_and_match_physics_md():
    for e in (0.05, 0.3, 0.5, 0.85, 0.95, 0.999):
        assert abs(restitution_from_damping(damping_from_restitution(e)) - e) < 1e-13
        assert abs(restitution_from_damping(damping_from_restitution(e, True), True) - e) < 1e-12
    assert abs(damping_from_restitution(0.85) - 0.047161) < 1e-6
    assert abs(restitution_from_damping(0.04) - 0.87128) < 1e-5
    assert abs(restitution_from_damping(0.04, clipped=True) - 0.87464) < 1e-5
    assert damping_from_restitution(1.0) == 0.0 and restitution_from_damping(0.0) == 1.0
    assert restitution_from_damping(1.0) == 0.0
    assert 0.0 < restitution_from_damping(5.0, clipped=True) < restitution_from_damping(1.0, True)
    with pytest.raises(ValueError):
        damping_from_restitution(1.5)


# (b) Hertz contact duration ---------------------------------------------------------------------

def test_elastic_contact_lasts_the_hertz_time_and_returns_the_speed():
    e_sim, t_sim = impact_1d(0.0, tension=True)
    m_eff = 1.0e-3 * 2.5e-3 / 3.5e-3
    r_eff = 3.0e-3 * 4.0e-3 / 7.0e-3
    assert abs(t_sim / hertz_duration(m_eff, r_eff, E_STAR, 1.3) - 1.0) < 5e-3
    assert abs(e_sim - 1.0) < 1e-4


# (c) tangential ---------------------------------------------------------------------------------

def test_oblique_elastic_impact_sticks_and_the_spring_vanishes_at_separation():
    m, r, mu_s, vn, vt = 1e-3, 2e-3, 50.0, 1.0, 0.5
    steps = 2000
    dt = hertz_duration(m, r, E_STAR, vn) / steps
    x = np.array([0.0, 0.0, r + 0.5 * vn * dt])
    v = np.array([vt, 0.0, -vn])
    a = np.zeros(3)
    s = np.zeros(3)
    lengths, sliding = [], []
    for _ in range(3 * steps):
        h = v + 0.5 * dt * a
        x = x + dt * h
        d = r - x[2]
        if d <= 0.0:
            if lengths:
                break
            a = np.zeros(3)
        else:
            f, _, _, s, sl = law(d, v=h, m=m, r=r, mu_s=mu_s, spring=s, dt=dt)
            assert abs(s[2]) == 0.0 and np.linalg.norm(s) <= delta_t_max(mu_s, NU, d) * (1 + 1e-12)
            lengths.append(np.linalg.norm(s))
            sliding.append(sl)
            a = f / m
        v = h + 0.5 * dt * a
    lengths = np.array(lengths)
    assert abs(len(lengths) / steps - 1.0) < 0.01
    # Sticking all along, except where delta_t,max ~ delta shrinks to zero at separation.
    assert not any(sliding[: int(0.99 * len(sliding))])
    assert lengths[-1] < 0.1 * lengths.max()
    assert v[0] < 0.0  # a sticking contact reverses the tangential velocity


def test_dragged_block_reaches_coulomb_then_slides_with_a_truncated_spring():
    delta, V, dt, mu_s, m, r = 1e-5, 0.01, 1e-7, 0.4, 1e-3, 2e-3
    fn_e = 4.0 / 3.0 * E_STAR * math.sqrt(r) * delta ** 1.5
    d_max = delta_t_max(mu_s, NU, delta)
    n_slide = math.ceil(d_max / (V * dt))
    s = np.zeros(3)
    for k in range(1, n_slide + 5):
        f, _, _, s, sl = law(delta, v=(V, 0.0, 0.0), m=m, r=r, mu_s=mu_s, spring=s, dt=dt)
        assert abs(f[2] / fn_e - 1.0) < 1e-12 and f[1] == 0.0 and f[0] <= 0.0
        if k < n_slide:
            ratio = k * V * dt / d_max
            assert not sl
            assert abs(-f[0] / (mu_s * fn_e * (1.0 - (1.0 - ratio) ** 1.5)) - 1.0) < 1e-9
            assert abs(s[0] / (k * V * dt) - 1.0) < 1e-9
        else:
            assert sl
            assert abs(-f[0] / (mu_s * fn_e) - 1.0) < 1e-13
            assert abs(s[0] / d_max - 1.0) < 1e-13
    # Reversal: the truncated spring unloads elastically from delta_t,max.
    f, _, _, s, sl = law(delta, v=(-V, 0.0, 0.0), m=m, r=r, mu_s=mu_s, spring=s, dt=dt)
    ratio = (d_max - V * dt) / d_max
    assert not sl
    assert abs(-f[0] / (mu_s * fn_e * (1.0 - (1.0 - ratio) ** 1.5)) - 1.0) < 1e-9


def test_tangential_damping_uses_the_stiffness_per_delta_t_max():
    delta, V, dt, mu_s, m, r, c_t = 1e-5, 0.02, 1e-7, 0.4, 1e-3, 2e-3, 0.3
    fn_e = 4.0 / 3.0 * E_STAR * math.sqrt(r) * delta ** 1.5
    d_max = delta_t_max(mu_s, NU, delta)
    spring0 = np.array([0.3 * d_max, 0.0, 0.0])
    f, _, _, s, sl = law(delta, v=(V, 0.0, 0.0), m=m, r=r, mu_s=mu_s, c_t=c_t, spring=spring0,
                         dt=dt)
    ratio = (0.3 * d_max + V * dt) / d_max
    k_t = 1.5 * mu_s * fn_e * math.sqrt(1.0 - ratio) / d_max  # N/m
    expect = mu_s * fn_e * (1.0 - (1.0 - ratio) ** 1.5) + c_t * 2.0 * math.sqrt(m * k_t) * V
    assert not sl and abs(-f[0] / expect - 1.0) < 1e-9
    # Sliding ignores damping: exactly the Coulomb force.
    f, _, _, s, sl = law(delta, v=(V, 0.0, 0.0), m=m, r=r, mu_s=mu_s, c_t=c_t,
                         spring=(d_max, 0.0, 0.0), dt=dt)
    assert sl and abs(-f[0] / (mu_s * fn_e) - 1.0) < 1e-13


def test_spring_follows_a_rotating_tangent_plane_and_keeps_its_length():
    delta, length, steps = 1e-5, 2e-7, 300
    s = np.array([length, 0.0, 0.0])
    for k in range(1, steps + 1):
        th = 0.5 * math.pi * k / steps
        n = (math.sin(th), 0.0, math.cos(th))
        f, _, _, s, sl = law(delta, n=n, mu_s=5.0, spring=s)
        assert not sl
        assert abs(np.linalg.norm(s) / length - 1.0) < 1e-12
        assert np.allclose(s, length * np.array([math.cos(th), 0.0, -math.sin(th)]), rtol=0,
                           atol=1e-9 * length)
    # Generic axis: the length is still kept and the spring stays tangent.
    n0 = np.array([0.0, 0.0, 1.0])
    axis = np.array([1.0, 0.0, 0.0])
    s = length * np.array([math.cos(0.7), math.sin(0.7), 0.0])
    for k in range(1, steps + 1):
        th = 0.5 * math.pi * k / steps
        n = n0 * math.cos(th) + np.cross(axis, n0) * math.sin(th)
        f, _, _, s, sl = law(delta, n=n, mu_s=5.0, spring=s)
        assert abs(np.linalg.norm(s) / length - 1.0) < 1e-12 and abs(s @ n) < 1e-12 * length


# (d) symmetry and torques -----------------------------------------------------------------------

def random_contact(rng):
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    delta, mu_s = rng.uniform(1e-6, 3e-5), rng.uniform(0.1, 1.0)
    spring = rng.normal(size=3)
    spring -= (spring @ n) * n
    spring *= rng.uniform(0.0, 1.5) * delta_t_max(mu_s, NU, delta) / np.linalg.norm(spring)
    return dict(delta=delta, n=n, v=rng.normal(size=3) * 0.3, w=rng.normal(size=3) * 10.0,
                m=rng.uniform(1e-4, 1e-2), r=rng.uniform(1e-3, 5e-3), ri=rng.uniform(1e-3, 5e-3),
                rj=rng.uniform(1e-3, 5e-3), mu_s=mu_s, mu_r=rng.uniform(0.0, 0.3),
                c_n=rng.uniform(0.0, 0.5), c_t=rng.uniform(0.0, 0.5), spring=spring, dt=1e-6)


def test_swapping_bodies_negates_the_force_and_swaps_the_rolling_torques():
    rng = np.random.default_rng(11)
    n_sliding = n_clipped = 0
    for _ in range(200):
        c = random_contact(rng)
        f, mi, mj, s, sl = law(**c)
        c2 = dict(c, n=-c["n"], v=-c["v"], w=-c["w"], ri=c["rj"], rj=c["ri"], spring=-c["spring"])
        f2, mi2, mj2, s2, sl2 = law(**c2)
        scale = np.linalg.norm(f)
        assert np.allclose(f2, -f, rtol=0, atol=1e-12 * scale)
        assert np.allclose(s2, -s, rtol=0, atol=1e-12 * np.linalg.norm(s))
        assert np.allclose(mi2, mj, rtol=0, atol=1e-12 * max(np.linalg.norm(mj), 1e-300))
        assert np.allclose(mj2, mi, rtol=0, atol=1e-12 * max(np.linalg.norm(mi), 1e-300))
        assert sl == sl2
        # Rolling torques oppose the relative spin with magnitude mu_r R |F_n| (clipped).
        root = math.sqrt(c["r"] * c["delta"])
        fn = max(4.0 / 3.0 * E_STAR * root * c["delta"] - c["c_n"] * math.sqrt(
            8.0 * c["m"] * E_STAR * root) * (c["v"] @ c["n"]), 0.0)
        assert abs(f @ c["n"] - fn) <= 1e-12 * np.linalg.norm(f)
        n_sliding += sl
        n_clipped += fn == 0.0
        w_hat = c["w"] / np.linalg.norm(c["w"])
        tol = 1e-12 * c["mu_r"] * max(c["ri"], c["rj"]) * np.linalg.norm(f)
        assert np.allclose(mi, -c["mu_r"] * c["ri"] * fn * w_hat, rtol=1e-12, atol=tol)
        assert np.allclose(mj, c["mu_r"] * c["rj"] * fn * w_hat, rtol=1e-12, atol=tol)
    assert 20 < n_sliding < 180 and 5 < n_clipped < 100  # the sample covers every branch


def rolling_spring_ref(m_old, w, fn_abs, delta, r, e_star, nu, mu_r, dt):
    """Elastic-plastic rolling spring from its definition: M - k_r w dt with k_r = k_t R*^2,
    k_t Mindlin's initial tangential stiffness, scaled back onto |M| <= mu_r R* |F_n|."""
    k_t = 4.0 * e_star * math.sqrt(r * delta) * (1.0 - nu) / (2.0 - nu)
    m = np.asarray(m_old, float) - k_t * r * r * np.asarray(w, float) * dt
    cap = mu_r * r * fn_abs
    size = np.linalg.norm(m)
    return m * (cap / size) if size > cap else m


def test_rolling_spring_elastic_capped_and_off():
    rng = np.random.default_rng(3)
    args = dict(delta=1e-5, r=2e-3, e_star=E_STAR, nu=NU, mu_r=0.1, dt=1e-6)
    fn = 0.7
    cap = args["mu_r"] * args["r"] * fn
    seen = set()
    for _ in range(200):
        m_old = rng.normal(size=3) * cap * rng.uniform(0.0, 1.2)
        w = rng.normal(size=3) * 10.0 ** rng.uniform(0.0, 4.0)
        got = np.array(rolling_spring(f3(m_old), f3(w), fn, args["delta"], args["r"],
                                      args["e_star"], args["nu"], args["mu_r"], args["dt"]))
        ref = rolling_spring_ref(m_old, w, fn, **args)
        assert np.allclose(got, ref, rtol=1e-13, atol=1e-15 * cap)
        seen.add(bool(np.linalg.norm(got) >= cap * (1 - 1e-12)))
    assert seen == {True, False}  # both branches: elastic and fully mobilised
    for off in (dict(args, mu_r=0.0), dict(args, delta=0.0), dict(args, delta=-1e-6)):
        assert rolling_spring((1e-6, 2e-6, 3e-6), (1.0, 0.0, 0.0), fn, off["delta"], off["r"],
                              off["e_star"], off["nu"], off["mu_r"], off["dt"]) == (0.0, 0.0, 0.0)


def two_body_scene(rng, n_bodies=6, n_rows=12):
    pos = rng.normal(size=(n_bodies, 3)) * 1e-2
    vel = rng.normal(size=(n_bodies, 3)) * 0.2
    omega = rng.normal(size=(n_bodies, 3)) * 20.0
    mass = rng.uniform(1e-4, 1e-2, n_bodies)
    r_eq = rng.uniform(1e-3, 4e-3, n_bodies)
    material_id = rng.integers(0, 2, n_bodies).astype(np.int64)
    params = np.zeros((2, 2, N_PARAMS))
    params[0, 0] = pair_param_row(E_STAR, 0.5, 0.1, 0.05, 0.2, 0.3, roll_spring=True)
    params[1, 1] = pair_param_row(2 * E_STAR, 0.3, 0.0, 0.2, 0.0, 0.25)
    params[0, 1] = params[1, 0] = pair_param_row(1.3 * E_STAR, 0.4, 0.05, 0.1, 0.1, 0.28, True)
    pi_ = rng.integers(0, n_bodies, n_rows)
    pj = (pi_ + rng.integers(1, n_bodies, n_rows)) % n_bodies
    normal = rng.normal(size=(n_rows, 3))
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    overlap = rng.uniform(1e-6, 2e-5, n_rows)
    touch = rng.random(n_rows) > 0.2
    touch[::5] = False
    touch[1] = True
    point = pos[pi_] + rng.normal(size=(n_rows, 3)) * 2e-3
    hist = rng.normal(size=(n_rows, N_HIST)) * 1e-7
    hist[:, H_SHEAR_X:H_SHEAR_Z + 1] *= 10.0 ** rng.uniform(0.5, 2.0, (n_rows, 1))
    hist[:, H_ROLL_X:H_ROLL_Z + 1] *= 10.0 ** rng.uniform(-2.0, 1.0, (n_rows, 1))  # N m
    return dict(pair_i=pi_.astype(np.int64), pair_j=pj.astype(np.int64), touch=touch,
                overlap=overlap, normal=normal, point=point, pos=pos, vel=vel, omega=omega,
                mass=mass, r_eq=r_eq, material_id=material_id, pair_params=params, hist=hist)


def unit_quats(mass):
    """Identity orientations and unit inertia (unused unless P_CONTACT_MASS is set)."""
    n = mass.shape[0]
    quat = np.zeros((n, 4))
    quat[:, 0] = 1.0
    return quat, np.ones((n, 3))


def run_pp(sc, rows, dt=1e-6):
    n = sc["pair_i"].shape[0]
    force, ti, tj = np.full((n, 3), np.nan), np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    quat, inertia = unit_quats(sc["mass"])
    count = law_hertz_mindlin(rows, sc["pair_i"], sc["pair_j"], sc["touch"], sc["overlap"],
                              sc["normal"], sc["point"], sc["pos"], sc["vel"], sc["omega"], quat,
                              sc["mass"], inertia, sc["r_eq"], sc["material_id"],
                              sc["pair_params"], sc["hist"], dt, force, ti, tj)
    return count, force, ti, tj


def test_array_kernel_torques_history_and_swap():
    rng = np.random.default_rng(7)
    sc = two_body_scene(rng)
    rows = np.arange(sc["pair_i"].size, dtype=np.int64)
    hist0 = sc["hist"].copy()
    sc_sw = dict(sc, pair_i=sc["pair_j"].copy(), pair_j=sc["pair_i"].copy(),
                 normal=-sc["normal"], hist=hist0.copy())
    sc_sw["hist"][:, H_SHEAR_X:H_SHEAR_Z + 1] *= -1.0
    sc_sw["hist"][:, H_ROLL_X:H_ROLL_Z + 1] *= -1.0  # the spring is the torque on body i
    count, force, ti, tj = run_pp(sc, rows)
    count_sw, force_sw, ti_sw, tj_sw = run_pp(sc_sw, rows)
    assert count == count_sw and 0 < count < sc["touch"].sum()
    assert np.allclose(force_sw, -force, rtol=0, atol=1e-12 * np.abs(force).max())
    assert np.allclose(ti_sw, tj, rtol=0, atol=1e-12 * np.abs(tj).max())
    assert np.allclose(tj_sw, ti, rtol=0, atol=1e-12 * np.abs(ti).max())
    i, j = sc["pair_i"], sc["pair_j"]
    n_spring = 0
    for k in rows:
        if not sc["touch"][k]:
            assert np.all(force[k] == 0) and np.all(ti[k] == 0) and np.all(tj[k] == 0)
            assert np.all(sc["hist"][k, :3] == 0)
            assert np.all(sc["hist"][k, H_ROLL_X:H_ROLL_Z + 1] == 0)
            continue
        # Recompute the row with the scalar law and NumPy kinematics.
        p = sc["point"][k]
        vi = sc["vel"][i[k]] + np.cross(sc["omega"][i[k]], p - sc["pos"][i[k]])
        vj = sc["vel"][j[k]] + np.cross(sc["omega"][j[k]], p - sc["pos"][j[k]])
        mi, mj = sc["mass"][i[k]], sc["mass"][j[k]]
        ri, rj = sc["r_eq"][i[k]], sc["r_eq"][j[k]]
        prm = sc["pair_params"][sc["material_id"][i[k]], sc["material_id"][j[k]]]
        spring = prm[P_ROLL_SPRING] > 0.5
        w = sc["omega"][i[k]] - sc["omega"][j[k]]
        r_red = ri * rj / (ri + rj)
        f, mri, mrj, s, _ = law(sc["overlap"][k], n=sc["normal"][k], v=vj - vi,
                                w=w, m=mi * mj / (mi + mj),
                                r=r_red, ri=ri, rj=rj, e_star=prm[P_ESTAR],
                                mu_s=prm[P_MU_S], mu_r=0.0 if spring else prm[P_MU_R],
                                c_n=prm[P_C_N], c_t=prm[P_C_T], nu=prm[P_NU],
                                spring=hist0[k, :3], dt=1e-6, tension=prm[P_ALLOW_TENSION] > 0.5)
        roll_hist = hist0[k, H_ROLL_X:H_ROLL_Z + 1]
        if spring:
            roll_hist = rolling_spring_ref(roll_hist, w, abs(f @ sc["normal"][k]),
                                           sc["overlap"][k], r_red, prm[P_ESTAR], prm[P_NU],
                                           prm[P_MU_R], 1e-6)
            mri, mrj = roll_hist * ri / r_red, -roll_hist * rj / r_red
            n_spring += 1
        assert np.allclose(sc["hist"][k, H_ROLL_X:H_ROLL_Z + 1], roll_hist, rtol=1e-12,
                           atol=1e-14 * (np.abs(roll_hist).max() + 1e-300))
        scale = np.linalg.norm(f)
        assert np.allclose(force[k], f, rtol=0, atol=1e-12 * scale)
        arm_scale = scale * 1e-2
        assert np.allclose(ti[k], np.cross(p - sc["pos"][i[k]], -f) + mri, rtol=0,
                           atol=1e-11 * arm_scale)
        assert np.allclose(tj[k], np.cross(p - sc["pos"][j[k]], f) + mrj, rtol=0,
                           atol=1e-11 * arm_scale)
        assert np.allclose(sc["hist"][k, :3], s, rtol=0, atol=1e-20)
    # Newton columns untouched; the rows above cover both rolling models.
    assert np.array_equal(sc["hist"][:, 3:H_WARM + 1], hist0[:, 3:H_WARM + 1])
    assert 0 < n_spring < sc["touch"].sum()


# (e) units --------------------------------------------------------------------------------------

def test_normal_force_scales_like_hertz():
    delta, r = 1e-5, 2e-3
    f1 = law(delta, r=r)[0][2]
    assert abs(f1 / (4.0 / 3.0 * E_STAR * math.sqrt(r) * delta ** 1.5) - 1.0) < 1e-13
    assert abs(law(delta, r=r, e_star=2 * E_STAR)[0][2] / f1 - 2.0) < 1e-13
    assert abs(law(2 * delta, r=r)[0][2] / f1 - 2.0 ** 1.5) < 1e-13
    assert abs(law(delta, r=4 * r)[0][2] / f1 - 2.0) < 1e-13
    # Damping: C_n sqrt(8 m* E* sqrt(R* delta)) delta_dot, in N for delta_dot in m/s.
    m, c_n, vn = 2e-3, 0.1, -0.7
    fd = law(delta, v=(0.0, 0.0, vn), m=m, r=r, c_n=c_n)[0][2] - f1
    assert abs(fd / (c_n * math.sqrt(8 * m * E_STAR * math.sqrt(r * delta)) * -vn) - 1.0) < 1e-12


def test_effective_modulus():
    E, nu = 1e9, 0.3
    assert abs(effective_modulus(E, nu, E, nu) / (E / (2 * (1 - nu * nu))) - 1.0) < 1e-15
    assert abs(effective_modulus(E, nu, 1e30, 0.0) / (E / (1 - nu * nu)) - 1.0) < 1e-12
    assert abs(effective_modulus(1e9, 0.3, E, nu) - 5.4945e8) < 1e4  # PHYSICS.md §6
    with pytest.raises(ValueError):
        effective_modulus(-1.0, 0.3, E, nu)


# (f) edge cases ---------------------------------------------------------------------------------

def test_edge_cases_give_finite_zeros():
    v = (0.3, -0.2, -0.5)
    w = (3.0, 1.0, -2.0)
    s_old = (1e-7, 2e-7, 0.0)
    # mu_s = 0: frictionless, no spring, no NaN.
    f, mi, mj, s, sl = law(1e-5, v=v, w=w, mu_s=0.0, mu_r=0.1, c_t=0.5, spring=s_old)
    assert np.all(np.isfinite(f)) and f[0] == 0.0 and f[1] == 0.0 and f[2] > 0.0
    assert np.all(s == 0.0) and not sl and np.linalg.norm(mi) > 0.0
    # mu_r = 0: no rolling torque.
    f, mi, mj, s, sl = law(1e-5, v=v, w=w, mu_r=0.0)
    assert np.all(mi == 0.0) and np.all(mj == 0.0)
    # At rest: the Hertz force only, no spring, no torque.
    f, mi, mj, s, sl = law(1e-5, mu_r=0.2)
    assert f[0] == 0.0 and f[1] == 0.0 and np.all(mi == 0.0) and np.all(s == 0.0) and not sl
    # No overlap (or NaN): everything zero.
    for d in (0.0, -1e-6, float("nan")):
        f, mi, mj, s, sl = law(d, v=v, w=w, mu_r=0.2, spring=s_old)
        assert np.all(f == 0.0) and np.all(mi == 0.0) and np.all(s == 0.0) and not sl
    # A spring along the new normal has no tangential part left: dropped, not blown up.
    f, mi, mj, s, sl = law(1e-5, spring=(0.0, 0.0, 1e-7))
    assert np.all(s == 0.0) and np.all(np.isfinite(f))
    # Degenerate Poisson ratio and a vanishing overlap stay finite.
    for kw in (dict(nu=1.0), dict(nu=0.5), dict(delta=1e-300)):
        args = dict(delta=1e-5, v=v, w=w, mu_r=0.1, c_n=0.3, c_t=0.3, spring=s_old)
        args.update(kw)
        out = law(**args)
        assert all(np.all(np.isfinite(a)) for a in out[:4])


def test_separating_damping_is_clipped_unless_tension_is_allowed():
    fast = (0.0, 0.0, 5.0)
    f, mi, mj, s, sl = law(1e-7, v=fast, w=(1.0, 0.0, 0.0), mu_r=0.3, c_n=0.5)
    assert f[2] == 0.0 and np.all(mi == 0.0)
    f, mi, mj, s, sl = law(1e-7, v=fast, w=(1.0, 0.0, 0.0), mu_r=0.3, c_n=0.5, tension=True)
    assert f[2] < 0.0 and mi[0] < 0.0  # |F_n| still drives the rolling torque


# (g) wall = huge particle -----------------------------------------------------------------------

def test_wall_kernel_equals_a_huge_particle():
    rng = np.random.default_rng(21)
    n_p, n_w, n_c = 8, 3, 20
    sc = two_body_scene(rng, n_bodies=n_p)
    wall_vel = rng.normal(size=(n_w, 3)) * 0.1
    wall_material = rng.integers(0, 2, n_w).astype(np.int64)
    wp = rng.integers(0, n_p, n_c).astype(np.int64)
    ww = rng.integers(0, n_w, n_c).astype(np.int64)
    normal = rng.normal(size=(n_c, 3))
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    overlap = rng.uniform(1e-6, 2e-5, n_c)
    touch = rng.random(n_c) > 0.15
    point = sc["pos"][wp] + rng.normal(size=(n_c, 3)) * 2e-3
    hist_w = rng.normal(size=(n_c, N_HIST)) * 1e-7
    hist_w[:, H_SHEAR_X:H_SHEAR_Z + 1] *= 10.0 ** rng.uniform(0.5, 2.0, (n_c, 1))
    # Particle emulation: particle n_p + w is wall w, 1e12 times heavier and larger.
    big = 1e12
    pos = np.vstack([sc["pos"], rng.normal(size=(n_w, 3))])
    vel = np.vstack([sc["vel"], wall_vel])
    omega = np.vstack([sc["omega"], np.zeros((n_w, 3))])
    mass = np.concatenate([sc["mass"], np.full(n_w, big * sc["mass"].max())])
    r_eq = np.concatenate([sc["r_eq"], np.full(n_w, big * sc["r_eq"].max())])
    mat = np.concatenate([sc["material_id"], wall_material])
    pair_i = (n_p + ww).astype(np.int64)
    hist_p = hist_w.copy()
    rows = rng.permutation(n_c).astype(np.int64)
    for step in range(4):
        fw, tw = np.full((n_c, 3), np.nan), np.full((n_c, 3), np.nan)
        qw, iw = unit_quats(sc["mass"])
        cw = law_hertz_mindlin_wall(rows, wp, ww, touch, overlap, normal, point, sc["pos"],
                                    sc["vel"], sc["omega"], qw, sc["mass"], iw, sc["r_eq"],
                                    sc["material_id"], wall_vel, wall_material,
                                    sc["pair_params"], hist_w, 1e-6, fw, tw)
        fp, ti, tj = (np.full((n_c, 3), np.nan) for _ in range(3))
        qp, ip = unit_quats(mass)
        cp = law_hertz_mindlin(rows, pair_i, wp, touch, overlap, normal, point, pos, vel, omega,
                               qp, mass, ip, r_eq, mat, sc["pair_params"], hist_p, 1e-6, fp, ti,
                               tj)
        assert cw == cp and (step > 0 or 0 < cw < touch.sum())
        assert np.allclose(fw, fp, rtol=0, atol=1e-9 * np.abs(fp).max())
        assert np.allclose(tw, tj, rtol=0, atol=1e-9 * np.abs(tj).max())
        assert np.allclose(hist_w, hist_p, rtol=0, atol=1e-9 * np.abs(hist_p[:, :3]).max())
        overlap *= 1.1
    assert np.all(hist_w[~touch, :3] == 0.0)


# (h) reductions ---------------------------------------------------------------------------------

def test_reduce_matches_add_at_exactly_and_is_repeatable():
    rng = np.random.default_rng(5)
    n, c = 30, 400
    pair_i = rng.integers(0, n, c).astype(np.int64)
    pair_j = rng.integers(0, n, c).astype(np.int64)
    rows = rng.permutation(c)[:300].astype(np.int64)
    force, ti, tj = (rng.normal(size=(c, 3)) * 10.0 ** rng.uniform(-6, 2, (c, 1))
                     for _ in range(3))
    base_f, base_t = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    results = []
    for _ in range(2):
        ft, tt = base_f.copy(), base_t.copy()
        assert reduce_forces(pair_i, pair_j, rows, force, ti, tj, ft, tt) == rows.size
        results.append((ft, tt))
    idx = np.stack([pair_i[rows], pair_j[rows]], 1).ravel()
    ref_f, ref_t = base_f.copy(), base_t.copy()
    np.add.at(ref_f, idx, np.stack([-force[rows], force[rows]], 1).reshape(-1, 3))
    np.add.at(ref_t, idx, np.stack([ti[rows], tj[rows]], 1).reshape(-1, 3))
    for ft, tt in results:
        assert np.array_equal(ft, ref_f) and np.array_equal(tt, ref_t)

    n_w = 4
    wp = rng.integers(0, n, c).astype(np.int64)
    ww = rng.integers(0, n_w, c).astype(np.int64)
    outs = []
    for _ in range(2):
        ft, tt, wt = base_f.copy(), base_t.copy(), np.ones((n_w, 3))
        assert reduce_wall_forces(wp, ww, rows, force, ti, ft, tt, wt) == rows.size
        outs.append((ft, tt, wt))
    ref_f, ref_t, ref_w = base_f.copy(), base_t.copy(), np.ones((n_w, 3))
    np.add.at(ref_f, wp[rows], force[rows])
    np.add.at(ref_t, wp[rows], ti[rows])
    np.add.at(ref_w, ww[rows], -force[rows])
    for ft, tt, wt in outs:
        assert np.array_equal(ft, ref_f) and np.array_equal(tt, ref_t)
        assert np.array_equal(wt, ref_w)


def test_pair_param_row_layout_and_validation():
    row = pair_param_row(1e8, 0.3, 0.01, 0.05, 0.1, 0.25, allow_tension=True, contact_mass=True,
                         roll_spring=True)
    assert row.shape == (N_PARAMS,)
    assert (row[P_ESTAR], row[P_MU_S], row[P_MU_R], row[P_C_N], row[P_C_T], row[P_NU],
            row[P_ALLOW_TENSION], row[P_CONTACT_MASS], row[P_ROLL_SPRING]) == (
        1e8, 0.3, 0.01, 0.05, 0.1, 0.25, 1.0, 1.0, 1.0)
    assert len({P_ESTAR, P_MU_S, P_MU_R, P_C_N, P_C_T, P_NU, P_ALLOW_TENSION,
                P_CONTACT_MASS, P_ROLL_SPRING}) == N_PARAMS
    with pytest.raises(ValueError):
        pair_param_row(1e8, -0.1, 0.0, 0.0, 0.0, 0.3)


def test_block_law_equals_the_scalar_law_in_every_case():
    """hertz_mindlin_block (the vectorised law of a block of contacts) against hertz_mindlin,
    contact by contact, over random contacts that take every branch: sticking and sliding,
    damped and undamped (C_t = 0, where no cap applies), no friction (mu_s = 0), zero springs,
    springs along the normal (dropped), tension allowed or clipped."""
    from polysq_cli.kernels import law_hertz_mindlin as L

    B = L.LAW_BLOCK
    rng = np.random.default_rng(1)
    seen = {"sliding": 0, "capped": 0, "no friction": 0, "clipped": 0}
    for trial in range(60):
        n = B if trial % 3 else int(rng.integers(1, B))
        cols = np.zeros((L.B_COLUMNS, B))
        cols[L.B_DELTA, :n] = 10 ** rng.uniform(-8, -4, n)
        nn = rng.normal(size=(3, n))
        nn /= np.linalg.norm(nn, axis=0)
        cols[L.B_NX:L.B_NX + 3, :n] = nn
        cols[L.B_VX:L.B_VX + 3, :n] = rng.normal(size=(3, n)) * 10 ** rng.uniform(-4, 1, n)
        spring = rng.normal(size=(3, n)) * 10 ** rng.uniform(-9, -4, n)
        spring[:, rng.random(n) < 0.15] = 0.0
        along = rng.random(n) < 0.1
        spring[:, along] = nn[:, along] * 1e-6
        cols[L.B_SX:L.B_SX + 3, :n] = spring
        cols[L.B_M_EFF, :n] = 10 ** rng.uniform(-6, -3, n)
        cols[L.B_M_DAMP, :n] = cols[L.B_M_EFF, :n] * rng.uniform(0.5, 1.0, n)
        cols[L.B_R_EFF, :n] = 10 ** rng.uniform(-4, -2, n)
        cols[L.B_E_STAR, :n] = 10 ** rng.uniform(6, 10, n)
        cols[L.B_MU_S, :n] = np.where(rng.random(n) < 0.15, 0.0, rng.uniform(0, 1, n))
        cols[L.B_C_N, :n] = rng.uniform(0, 1, n)
        cols[L.B_C_T, :n] = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0, 1, n))
        cols[L.B_NU, :n] = rng.uniform(0, 0.49, n)
        cols[L.B_TENSION, :n] = (rng.random(n) < 0.3) * 1.0
        dt = 10 ** rng.uniform(-7, -4)
        blk = cols.ravel().copy()
        L.hertz_mindlin_block(blk, n, dt)
        out = blk.reshape(L.B_COLUMNS, B)
        assert not out[L.B_FX:, n:].any()  # slots beyond cnt are not touched
        for t in range(n):
            c = cols[:, t]
            f, _, _, s, sliding = hertz_mindlin(
                c[L.B_DELTA], tuple(c[L.B_NX:L.B_NX + 3]), tuple(c[L.B_VX:L.B_VX + 3]),
                (0.0, 0.0, 0.0), c[L.B_M_EFF], c[L.B_M_DAMP], c[L.B_R_EFF], 1.0, 1.0,
                c[L.B_E_STAR], c[L.B_MU_S], 0.0, c[L.B_C_N], c[L.B_C_T], c[L.B_NU],
                tuple(c[L.B_SX:L.B_SX + 3]), dt, c[L.B_TENSION] > 0.5)
            f_scale = max(np.abs(f).max(), 1e-300)
            assert np.allclose(out[L.B_FX:L.B_FX + 3, t], f, rtol=0, atol=1e-13 * f_scale)
            s_scale = max(np.abs(s).max(), 1e-300)
            assert np.allclose(out[L.B_SX:L.B_SX + 3, t], s, rtol=0, atol=1e-13 * s_scale)
            fn = float(np.dot(f, c[L.B_NX:L.B_NX + 3]))  # the normal part of the force
            assert out[L.B_FN, t] == pytest.approx(fn, rel=1e-12, abs=1e-13 * f_scale)
            assert bool(out[L.B_SLIDING, t]) == sliding
            seen["sliding"] += sliding
            length = np.linalg.norm(s)
            tan_max = c[L.B_MU_S] * (2 - c[L.B_NU]) / (2 * (1 - c[L.B_NU])) * c[L.B_DELTA]
            seen["capped"] += sliding and length < tan_max * (1 - 1e-9)
            seen["no friction"] += c[L.B_MU_S] == 0.0
            seen["clipped"] += out[L.B_FN, t] == 0.0
    assert all(v > 20 for v in seen.values()), seen
