"""The instability guard: it stops unstable runs with a one-line diagnosis and exit code 3, leaves a
diagnostic checkpoint, and never changes a stable run."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
import yaml

from polysq_cli.config import load_case
from polysq_cli.config.derive import case_rayleigh_time_step
from polysq_cli.engine.forces import StepStats
from polysq_cli.engine.scene import scene_from_case
from polysq_cli.kernels.guard import (GUARD_ESCAPED, GUARD_NOT_FINITE, GUARD_OK, GUARD_TOO_FAST,
                                      scan_energy, scan_state)
from polysq_cli.pipeline.guard import GuardStop, StateGuard
from polysq_cli.pipeline.runner import run_case, stage_hashes
from polysq_cli.state.particles import ACTIVE, DISCHARGED

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "data" / "tiny_spheres.yaml"


def short_case(tmp_path, name="g.yaml", **edits):
    """The tiny case, packing only, 0.08 s at most, written under tmp_path."""
    data = yaml.safe_load(TINY.read_text())
    data["output"]["directory"] = str(tmp_path / "runs")
    data["stages"] = data["stages"][:1]
    data["stages"][0]["stop"]["max_time"] = 0.08
    for key, value in edits.items():
        data[key] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def reference_scan(pos, vel, quat, angmom, active, lo, hi, vmax):
    """The scan in numpy: first non-finite row, else first escaped row, else the fastest."""
    state = np.concatenate([pos, vel, quat, angmom], axis=1)
    rows = np.flatnonzero(active)
    bad = rows[~np.isfinite(state[rows]).all(axis=1)]
    if bad.size:
        return GUARD_NOT_FINITE, bad[0]
    out = rows[((pos[rows] < lo) | (pos[rows] > hi)).any(axis=1)]
    if out.size:
        return GUARD_ESCAPED, out[0]
    speed = np.linalg.norm(vel[rows], axis=1)
    if speed.size and speed.max() > vmax:
        return GUARD_TOO_FAST, rows[np.argmax(speed)]
    return GUARD_OK, -1


def test_scan_matches_a_numpy_reference():
    rng = np.random.default_rng(5)
    lo = np.array([-1.0, -1.0, 0.0])
    hi = np.array([1.0, 1.0, 2.0])
    for trial in range(200):
        n = int(rng.integers(1, 40))
        pos = rng.uniform(-0.9, 0.9, (n, 3)) + [0, 0, 1]
        vel = rng.normal(0, 1, (n, 3))
        quat = rng.normal(size=(n, 4))
        angmom = rng.normal(size=(n, 3))
        active = rng.random(n) < 0.8
        for _ in range(int(rng.integers(0, 3))):
            k = int(rng.integers(n))
            kind = rng.integers(4)
            if kind == 0:
                pos[k, rng.integers(3)] = np.nan
            elif kind == 1:
                angmom[k, rng.integers(3)] = np.inf
            elif kind == 2:
                pos[k, rng.integers(3)] += rng.choice([-3.0, 3.0])
            else:
                vel[k] *= 20.0
        code, k, value, fastest, top = scan_state(pos, vel, quat, angmom, active, lo, hi, 4.0)
        ref_code, ref_k = reference_scan(pos, vel, quat, angmom, active, lo, hi, 4.0)
        assert (code, k) == (ref_code, ref_k), trial


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("guard")
    case, _ = load_case(short_case(tmp))
    return case, scene_from_case(case)


def settled_copy(case, scene):
    """The tiny scene with every particle active at rest on a lattice inside the container."""
    p = scene.particles
    c = case.geometry.container
    k = np.arange(p.n)
    p.pos[:] = np.stack([(k % 5 - 2) * 0.005, (k // 5 % 5 - 2) * 0.005,
                         c.height * 0.5 + (k // 25) * 0.005], axis=1)
    p.vel[:] = 0.0
    p.status[:] = ACTIVE
    return scene


def guard_of(case, scene):
    return StateGuard.for_stage(case.guard, scene, "packing", case_rayleigh_time_step(case))


def test_guard_names_non_finite_escaped_and_fast_particles(tiny_scene):
    case, scene = tiny_scene
    scene = settled_copy(case, scene)
    guard = guard_of(case, scene)
    guard.check(scene)  # a quiet bed passes
    p = scene.particles
    p.vel[7, 1] = np.nan
    with pytest.raises(GuardStop, match=r"packing: step \d+ .*particle 7 has a non-finite"):
        guard.check(scene)
    p.vel[7, 1] = 0.0
    p.pos[11, 0] = 0.5  # far outside the 30 mm container
    with pytest.raises(GuardStop, match=r"particle 11 left the walls' box \(x = 0.5 m.*through a"
                                         r" wall"):
        guard.check(scene)
    p.pos[11, 0] = 0.0
    p.vel[3] = (0.0, 0.0, -2.0 * guard.max_speed)
    with pytest.raises(GuardStop, match=r"particle 3 moves at .* m/s .*runaway kinetic energy"):
        guard.check(scene)


def test_overlap_limit_and_likely_cause(tiny_scene):
    case, scene = tiny_scene
    guard = guard_of(case, scene)
    stats = StepStats(max_overlap_ratio=0.15, worst_i=4, worst_j=9)
    guard.after_step(scene, stats)  # 7.5 % of d_eq < 10 %
    stats = StepStats(max_overlap_ratio=0.3, worst_i=5, worst_j=-1, worst_wall="hopper")
    with pytest.raises(GuardStop) as err:
        guard.after_step(scene, stats)
    assert "particle 5 overlaps wall 'hopper' by 15% of d_eq" in str(err.value)
    assert err.value.details["particles"] == [5]
    ratio = scene.dt / case_rayleigh_time_step(case)
    assert f"{ratio:.2g} x the Rayleigh step" in str(err.value)
    guard.dt = 2.0 * guard.rayleigh_step
    assert "likely cause: time step" in guard.likely_cause()
    guard.dt = 0.1 * guard.rayleigh_step
    guard.newton_failures = 4
    assert "4 contact solves did not converge" in guard.likely_cause()


def test_too_large_a_time_step_stops_with_exit_code_3(tmp_path):
    # The runaway itself (overlap, speed or energy), so the time-step and contact-resolution
    # stops, which would come first, are off.
    path = short_case(tmp_path, time_step={"dt": 8e-5},
                      guard={"min_contact_steps": 0, "max_time_step_ratio": 100})
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-m", "polysq_cli", "run", str(path), "--quiet"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 3, out.stderr
    lines = [x for x in out.stderr.splitlines() if not x.startswith("warning:")]
    assert len(lines) == 1 and "Traceback" not in out.stderr
    assert lines[0].startswith("guard: packing: step ")
    assert "x the Rayleigh step" in lines[0] and "rayleigh_fraction <=" in lines[0]
    sdir = next((tmp_path / "runs").iterdir()) / "01_packing"
    details = json.loads((sdir / "guard.json").read_text())
    assert details["message"] in lines[0] and details["particles"]
    with h5py.File(sdir / "guard.h5") as f:
        assert int(f.attrs["step"]) == details["step"]
    assert not (sdir / "done.json").exists()
    # The series and trajectory written up to the stop are complete files.
    assert len(pd.read_csv(sdir / "series.csv")) > 0
    with h5py.File(sdir / "trajectory.h5") as f:
        assert f["frames"]["time"].shape[0] >= 1


def test_collisions_the_step_cannot_resolve_are_stopped(tiny_scene):
    """The fastest particle's head-on Hertz contact against min_contact_steps: the closed form
    t_c = 2.8683 (m*^2 / (R* E*^2 v))^(1/5) worked out here from the case's own numbers."""
    case, scene = tiny_scene
    scene = settled_copy(case, scene)
    guard = guard_of(case, scene)
    assert guard.min_contact_steps == case.guard.min_contact_steps == 3.0
    p = scene.particles
    mat = case.materials[next(iter(case.materials))]
    e_star = mat.youngs_modulus / (2.0 * (1.0 - mat.poisson_ratio ** 2))
    m_eff, r_eff = 0.5 * p.mass[7], 0.5 * p.r_eq[7]

    def steps_at(v):
        return 2.8683 * (m_eff ** 2 / (r_eff * e_star ** 2 * v)) ** 0.2 / scene.dt

    # The speed where a contact lasts 3 steps; just below it the scan passes.
    v3 = m_eff ** 2 / (r_eff * e_star ** 2) * (2.8683 / (3.0 * scene.dt)) ** 5
    assert math.isclose(steps_at(v3), 3.0, rel_tol=1e-9)
    p.vel[7] = (0.0, 0.0, -0.99 * v3)
    guard.max_speed = 10.0 * v3
    guard.max_energy_gain = math.inf  # a particle this fast is runaway energy too
    guard.check(scene)
    p.vel[7] = (0.0, 0.0, -1.01 * v3)
    with pytest.raises(GuardStop) as err:
        guard.check(scene)
    d = err.value.details
    assert d["kind"] == "contact steps" and d["particles"] == [7]
    assert math.isclose(d["contact_steps"], steps_at(1.01 * v3), rel_tol=1e-9)
    assert "guard.min_contact_steps = 3" in str(err.value) and "dt <= " in str(err.value)
    guard.min_contact_steps = 0.0  # switched off
    guard.check(scene)


def test_a_time_step_too_coarse_for_the_collisions_stops_before_anything_else(tmp_path):
    """1.5 x the Rayleigh step: the fall from the container lasts a few steps per contact;
    the run stops with the contact-resolution diagnosis and exit code 3."""
    case, _ = load_case(short_case(tmp_path))
    path = short_case(tmp_path, time_step={"dt": 1.5 * case_rayleigh_time_step(case)},
                      guard={"max_time_step_ratio": 2.0})
    case, _ = load_case(path)
    with pytest.raises(GuardStop) as err:
        run_case(case)
    d = err.value.details
    assert d["kind"] == "contact steps", str(err.value)
    assert d["contact_steps"] < case.guard.min_contact_steps
    assert "x the Rayleigh step" in str(err.value)


def test_a_time_step_above_the_rayleigh_step_stops_at_the_first_check(tmp_path):
    case, _ = load_case(short_case(tmp_path))
    t_r = case_rayleigh_time_step(case)
    path = short_case(tmp_path, time_step={"dt": 1.2 * t_r})
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-m", "polysq_cli", "run", str(path), "--quiet"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 3, out.stderr
    warn = [x for x in out.stderr.splitlines() if x.startswith("warning:")]
    assert any("the guard will stop the run (guard.max_time_step_ratio = 1)" in x for x in warn)
    lines = [x for x in out.stderr.splitlines() if not x.startswith("warning:")]
    assert len(lines) == 1 and lines[0].startswith("guard: packing: step 0 (t = 0 s): the time "
                                                   "step is above guard.max_time_step_ratio = 1")
    assert "1.2 x the Rayleigh step" in lines[0] and "rayleigh_fraction <=" in lines[0]
    sdir = next((tmp_path / "runs").iterdir()) / "01_packing"
    assert json.loads((sdir / "guard.json").read_text())["kind"] == "time step"
    # At the limit itself the run goes on (the damping-instability test runs at 1.0).
    (tmp_path / "at").mkdir()
    case, _ = load_case(short_case(tmp_path / "at", time_step={"dt": t_r}))
    scene = scene_from_case(case)
    StateGuard.for_stage(case.guard, scene, "packing", t_r).check(scene)


def test_the_guard_never_changes_a_stable_run(tmp_path):
    (tmp_path / "on").mkdir()
    (tmp_path / "off").mkdir()
    on, _ = load_case(short_case(tmp_path / "on", "on.yaml"))
    off, _ = load_case(short_case(tmp_path / "off", "off.yaml", guard={"enabled": False}))
    assert stage_hashes(on) == stage_hashes(off)  # guard settings are not physics
    loose, _ = load_case(short_case(tmp_path, "loose.yaml", guard={"max_energy_gain": 5.0}))
    assert stage_hashes(loose) == stage_hashes(on)
    run_case(on)
    run_case(off)
    (a,) = (tmp_path / "on" / "runs").iterdir()
    (b,) = (tmp_path / "off" / "runs").iterdir()
    assert (a / "01_packing" / "series.csv").read_bytes() == \
        (b / "01_packing" / "series.csv").read_bytes()
    with h5py.File(a / "01_packing" / "final.h5") as fa, \
            h5py.File(b / "01_packing" / "final.h5") as fb:
        for key in ("pos", "vel", "quat", "angmom"):
            assert np.array_equal(fa["particles"][key][:], fb["particles"][key][:])


def test_plane_walls_and_a_nan_velocity_are_caught(tiny_scene):
    """Scenes of infinite planes have no wall box: a centre behind a plane is an escape; a NaN
    angular momentum (which leaves a sphere's position finite) is caught by the scan."""
    from polysq_cli.engine.scene import Planes
    case, scene = tiny_scene
    scene = settled_copy(case, scene)
    walls, planes = scene.walls, scene.planes
    try:
        scene.walls = None
        scene.planes = Planes.of([(0.0, 0.0, 0.0)], [(0.0, 0.0, 1.0)])
        guard = guard_of(case, scene)
        guard.check(scene)
        scene.particles.pos[9, 2] = -0.01
        with pytest.raises(GuardStop, match=r"particle 9 is 0.01 m behind plane wall 0"):
            guard.check(scene)
        scene.particles.pos[9, 2] = 0.02
        scene.particles.angmom[4, 0] = np.inf
        with pytest.raises(GuardStop, match="particle 4 has a non-finite"):
            guard.check(scene)
    finally:
        scene.walls, scene.planes = walls, planes
        scene.particles.angmom[4, 0] = 0.0


# ---------------------------------------------------------------------------- energy criterion
def reference_energy(pos, vel, quat, angmom, mass, inertia, gravity):
    """Kinetic (translation + rotation about the principal axes) plus gravitational energy of
    each particle, J, in numpy: L_b = R^T L with R the principal -> world rotation."""
    w, x, y, z = quat.T
    rot = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
                   axis=1).reshape(-1, 3, 3)
    lb = np.einsum("nji,nj->ni", rot, angmom)
    return (0.5 * mass * (vel ** 2).sum(axis=1) + 0.5 * (lb ** 2 / inertia).sum(axis=1)
            - mass * (pos @ gravity))


def test_energy_scan_matches_a_numpy_reference():
    rng = np.random.default_rng(8)
    gravity = np.array([0.0, 0.0, -9.81])
    for trial in range(100):
        n = int(rng.integers(1, 40))
        pos = rng.uniform(-0.05, 0.05, (n, 3)) + [0, 0, 0.1]
        vel = rng.normal(0, 0.5, (n, 3))
        quat = rng.normal(size=(n, 4))
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        angmom = rng.normal(0, 1e-7, (n, 3))
        mass = rng.uniform(1e-5, 1e-3, n)
        inertia = rng.uniform(1e-10, 1e-8, (n, 3))
        r_eq = rng.uniform(1e-3, 5e-3, n)
        active = rng.random(n) < 0.8
        was_active = rng.random(n) < 0.8
        e_last = rng.normal(0, 1e-4, n)
        e_now = np.full(n, np.nan)
        change, weight, top, top_kinetic = scan_energy(pos, vel, quat, angmom, mass, inertia,
                                                        r_eq, gravity, active, was_active,
                                                        e_last, e_now)
        e = reference_energy(pos, vel, quat, angmom, mass, inertia, gravity)
        both = active & was_active
        assert np.allclose(e_now, np.where(active, e, 0.0), rtol=1e-12, atol=0.0), trial
        assert change == pytest.approx((e - e_last)[both].sum(), rel=1e-9, abs=1e-18), trial
        assert weight == pytest.approx((mass * 9.81 * 2 * r_eq)[both].sum(), rel=1e-12), trial
        kinetic = np.where(active, e + mass * (pos @ gravity), -np.inf)
        assert top == (int(np.argmax(kinetic)) if active.any() else -1), trial
        if active.any():
            assert top_kinetic == pytest.approx(kinetic.max(), rel=1e-12), trial


def test_energy_gain_stops_with_the_rise_and_the_most_energetic_particle(tiny_scene):
    """A rise of the kinetic + gravitational energy above its lowest value is a stop: the bed
    sinks by half a diameter (a loss: the new minimum) and comes back up (0.5 M g d_eq)."""
    case, scene = tiny_scene
    scene = settled_copy(case, scene)
    guard = guard_of(case, scene)
    assert guard.max_energy_gain == case.guard.max_energy_gain
    p = scene.particles
    d = 2.0 * p.r_eq[0]
    weight = float((p.mass * 9.81 * 2.0 * p.r_eq).sum())
    guard.check(scene)  # the reference
    p.pos[:, 2] -= 0.5 * d
    guard.check(scene)
    p.pos[:, 2] += 0.5 * d
    p.vel[17] = (0.0, 0.0, 0.05)
    with pytest.raises(GuardStop) as err:
        guard.check(scene)
    message = str(err.value)
    assert "\n" not in message
    assert re.match(r"packing: step \d+ \(t = [0-9.e+-]+ s\): the kinetic \+ gravitational "
                    r"energy rose by [0-9.e+-]+ J = 0\.5\d* x M g d_eq since its lowest value "
                    r"at t = [0-9.e+-]+ s \(guard.max_energy_gain = 0.1\); particle 17 has the "
                    r"largest kinetic energy \([0-9.e+-]+ J\): runaway energy; ", message)
    assert message.endswith(guard.likely_cause())
    details = err.value.details
    assert details["kind"] == "energy gain" and details["particles"] == [17]
    kinetic = 0.5 * p.mass[17] * 0.05 ** 2
    assert details["energy_rise_j"] == pytest.approx(0.5 * weight + kinetic, rel=1e-9)
    assert details["energy_rise_fraction"] == pytest.approx(0.5 + kinetic / weight, rel=1e-9)
    assert details["kinetic_energy_j"] == pytest.approx(kinetic, rel=1e-12)


def test_energy_gains_add_up_and_insertion_or_removal_is_no_gain(tiny_scene):
    """Particles that leave or arrive between two checks are not compared (a batch inserted
    high above the bed brings potential energy, a removal takes it away); small gains at
    successive checks add up to a stop."""
    case, scene = tiny_scene
    scene = settled_copy(case, scene)
    guard = guard_of(case, scene)
    p = scene.particles
    d = 2.0 * p.r_eq[0]
    guard.check(scene)
    p.status[:20] = DISCHARGED
    guard.check(scene)
    p.status[:20] = ACTIVE
    p.pos[:20, 2] += 10.0 * d  # inserted 10 d_eq higher: 3 M g d_eq of the whole bed
    guard.check(scene)
    assert guard.energy_rise == 0.0
    lift = 0.4 * guard.max_energy_gain * d
    for _ in range(2):
        p.pos[:, 2] += lift
        guard.check(scene)  # 0.4, then 0.8 x the limit
    p.pos[:, 2] += lift
    with pytest.raises(GuardStop, match=r"energy rose by .* = 0.12 x M g d_eq"):
        guard.check(scene)


def test_energy_criterion_is_off_without_gravity_or_with_a_moving_wall(tiny_scene):
    case, scene = tiny_scene
    scene = settled_copy(case, scene)
    gravity = scene.gravity
    velocity = scene.walls.velocity.copy()
    try:
        scene.gravity = np.zeros(3)
        assert guard_of(case, scene).max_energy_gain == math.inf
        scene.gravity = gravity
        scene.walls.velocity[0] = (0.1, 0.0, 0.0)
        guard = guard_of(case, scene)
        assert guard.max_energy_gain == math.inf
        guard.check(scene)
        scene.particles.pos[:, 2] += 0.01
        guard.check(scene)  # no stop: the wall may have done that work
    finally:
        scene.gravity = gravity
        scene.walls.velocity[:] = velocity
    assert guard_of(case, scene).max_energy_gain == case.guard.max_energy_gain


def test_a_damping_instability_is_stopped_by_the_energy_criterion(tmp_path):
    """Restitution 0.1 at the Rayleigh step: the strong normal damping, integrated explicitly
    over a few steps per contact, pumps energy into the bed (measured: 3.4 M g d_eq in 0.08 s,
    no particle faster than the speed limit and no overlap above the limit). The energy
    criterion stops it, with the time-step advice, a guard.json and no done.json."""
    path = short_case(tmp_path, materials={"glass": {"restitution": 0.1,
                                                     "sliding_friction": 0.3}},
                      time_step={"rayleigh_fraction": 1.0})
    case, _ = load_case(path)
    with pytest.raises(GuardStop) as err:
        run_case(case)
    assert err.value.details["kind"] == "energy gain", str(err.value)
    assert err.value.details["energy_rise_fraction"] > case.guard.max_energy_gain
    assert "x the Rayleigh step" in str(err.value) and "rayleigh_fraction <=" in str(err.value)
    sdir = next((tmp_path / "runs").iterdir()) / "01_packing"
    assert json.loads((sdir / "guard.json").read_text())["kind"] == "energy gain"
    assert (sdir / "guard.h5").is_file() and not (sdir / "done.json").exists()
