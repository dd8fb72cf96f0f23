"""Fast variants of the stress matrix (benchmarks/bench_stress.py, issue 8 part 2).

The scenarios are the script's own builders, run shorter: impacts at 10 m/s onto the face, an edge
and a corner of a mesh block; settling beds past the Rayleigh step under the instability guard;
Newton failures over blockiness 2..10 and the hemisphere sliver; a pile at rest; a mixture of all
shape classes. One numba thread (these scenes are tiny; on a shared machine a parallel kernel
waits for its slowest thread).
"""

import numba
import numpy as np
import pytest

from polysq_cli.config.schema import Guard
from polysq_cli.pipeline.stages import every
from tests.benchmarks._load import load_benchmark

bs = load_benchmark("bench_stress")


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


def assert_no_failure_kind(row, *kinds):
    for kind in kinds:
        assert kind not in row.reason, (row.scenario, row.reason)


# ---------------------------------------------------------------------------- impacts
@pytest.mark.parametrize("feature", ["face", "edge", "corner"])
@pytest.mark.parametrize("name", ["sphere", "cube", "pebble"])
def test_impact_at_10_m_s_does_not_tunnel_and_does_not_gain_energy(name, feature):
    """Dissipative (e = 0.5, mu = 0.3): the mass centre never enters the block, no wall point
    gets inside the body unreported, the body leaves the wall, and its rebound energy is below
    the impact energy."""
    row = bs.impact(name, feature, 10.0, elastic=False)
    assert row.outcome == "stable", (row.scenario, row.outcome, row.reason)
    assert row.extra["leaving"] > 0.0
    assert row.energy < 0.0                    # e = 0.5 loses energy at every feature
    assert 0.0 < row.max_overlap < 0.1         # it touched, and not deeply
    assert row.failures == 0


@pytest.mark.parametrize("feature", ["face", "edge", "corner"])
@pytest.mark.parametrize("name", ["sphere", "pebble"])
def test_elastic_impact_at_10_m_s_returns_the_impact_energy(name, feature):
    """Restitution 1, no friction: the energy after the rebound equals the energy before to
    the time-step error (measured 2e-5 for the sphere, 2e-4 for the pebble at 0.15 t_R)."""
    row = bs.impact(name, feature, 10.0, elastic=True)
    assert row.outcome == "stable", (row.scenario, row.reason)
    assert abs(row.energy) < 1e-3
    if name == "sphere":
        assert row.extra["rebound"] == pytest.approx(1.0, abs=1e-3)


def test_cube_hitting_a_wall_does_not_tunnel_even_when_the_energy_check_fails():
    """The elastic cube-like body onto a face at 10 m/s gains about 3 % energy at 0.15 t_R (its
    support point sweeps across the near-flat face within one step: PHYSICS.md §3); it must
    still rebound and never pass the wall, and a finer step must remove the gain."""
    coarse = bs.impact("cube", "face", 10.0, elastic=True)
    assert coarse.extra["leaving"] > 0.0
    assert_no_failure_kind(coarse, "tunnelling", "NaN", "crash", "hang", "did not leave")
    # The matrix marks it as the flat landing `polysq validate` warns of, not a silent failure;
    # a sphere's energy failure, or the same cube failing anything else, stays a failure.
    assert coarse.outcome == "FAILURE" and bs.flat_landing_error(coarse, "cube", True)
    assert coarse.outcome == "warned" and "validate warns" in coarse.reason
    for name, reason in (("sphere", "energy error 0.02"), ("cube", "energy error 0.02; "
                                                                   "tunnelling: ...")):
        row = bs.Row("impact", name, 0.15, outcome="FAILURE", reason=reason)
        assert not bs.flat_landing_error(row, name, True) and row.outcome == "FAILURE"
    fine = bs.impact("cube", "face", 10.0, elastic=True, dt_ratio=0.05)
    assert fine.outcome == "stable" and abs(fine.energy) < 1e-3


def test_flat_landing_errs_at_the_default_step_and_not_at_the_one_validate_advises():
    """A cube (n = 6) landing elastically at 1 m/s with a face tilted by 1 degree: the one
    contact point swings across the face as it rocks, so the default step (0.15 t_R) gains or
    loses more than 1 % of the energy (measured -3.0e-2); the step `polysq validate` advises
    for flat faces in nearly elastic contacts (config.checks.FLAT_FRACTION) keeps it within
    1e-2 (measured 4e-5; RESULTS.md, "Flat landings")."""
    from polysq_cli.config.checks import FLAT_FRACTION

    quat = load_benchmark("bench_impact_blocky").tilted(1.0)
    coarse = bs.impact("cube", "plane", 1.0, elastic=True, quat=quat)
    assert_no_failure_kind(coarse, "tunnelling", "NaN", "crash", "hang", "did not leave")
    assert abs(coarse.energy) > 1e-2, coarse.energy
    fine = bs.impact("cube", "plane", 1.0, elastic=True, quat=quat, dt_ratio=FLAT_FRACTION)
    assert fine.outcome == "stable" and abs(fine.energy) < 1e-2, (fine.reason, fine.energy)


def test_hemisphere_sliver_does_not_let_a_block_corner_through():
    row = bs.impact("hemisphere", "corner", 3.0, elastic=True)
    assert_no_failure_kind(row, "tunnelling")
    assert row.outcome == "stable", row.reason


def test_the_missed_contact_check_can_fire():
    """The reference the tunnelling check uses: a block corner inside a body has gauge < 1."""
    s, _ = bs.shape("cube")
    semi = s.semi_axes
    inside = bs.gauge(np.array([[0.9 * semi[0], 0.0, 0.0], [0.0, 0.0, 0.0]]), semi, s.n1, s.n2)
    outside = bs.gauge(np.array([[1.01 * semi[0], 0.0, 0.0]]), semi, s.n1, s.n2)
    assert np.all(inside < 1.0) and np.all(outside > 1.0)
    pts = bs.surface_samples((bs.BLOCK_HALF,) * 3, 1e-3, 1e-4)
    assert np.all(np.isclose(np.abs(pts).max(axis=1), bs.BLOCK_HALF))  # on the surface
    assert np.any(np.all(np.isclose(pts, bs.BLOCK_HALF), axis=1))      # the corner itself


# ---------------------------------------------------------------------------- time step
# The time-step limit and the contact-resolution check stop these beds at their first checks;
# raised and off, the runaway criteria themselves are tested.
RUNAWAY_ONLY = {"max_time_step_ratio": 100.0, "min_contact_steps": 0.0}


@pytest.mark.parametrize("ratio", [1.5, 3.0])
def test_a_bed_past_the_rayleigh_step_stops_at_the_first_check(ratio):
    row = bs.run_bed("dt", "cube x27", ["cube"], 27, ratio, False, 0.01)
    assert row.outcome == "guarded stop", (row.outcome, row.reason)
    assert row.reason.split(" at step")[0] == "time step"
    # The first check: one guard period (check_interval) into the run.
    assert row.steps == every(Guard().check_interval, ratio * bs.rayleigh_step())


@pytest.mark.parametrize("ratio", [3.0, 6.0])
def test_guard_stops_a_bed_far_past_the_rayleigh_step(ratio):
    """The script's beds at 3 and 6 x the Rayleigh step blow up; the guard must stop them (a
    GuardStop naming an overlap, a runaway speed or energy gain, an escape or a non-finite
    state) before any NaN goes unnoticed."""
    row = bs.run_bed("dt", "cube x27", ["cube"], 27, ratio, False, 0.03,
                     guard_settings=RUNAWAY_ONLY)
    assert row.outcome == "guarded stop", (row.outcome, row.reason)
    assert row.reason.split(" at step")[0] in ("overlap", "too fast", "escaped", "not finite",
                                               "energy gain")


def test_bed_at_1_5_rayleigh_steps_is_never_nan_without_a_stop():
    """Past the time-step limit, at 1.5 t_R, the cube bed is not stopped by the runaway
    criteria (it gains a few % of M g d_eq at contact onsets, which the script records); it
    must not crash, tunnel or go NaN."""
    row = bs.run_bed("dt", "cube x27", ["cube"], 27, 1.5, False, 0.02,
                     guard_settings=RUNAWAY_ONLY)
    assert_no_failure_kind(row, "NaN", "crash", "tunnelling", "hang")
    if row.outcome != "guarded stop":
        # it ran to the end with a finite energy everywhere
        assert row.steps == int(round(0.02 / (1.5 * bs.rayleigh_step())))
        assert np.isfinite(row.energy)


def test_bed_at_the_default_step_conserves_energy_when_elastic():
    row = bs.run_bed("dt", "cube x27", ["cube"], 27, 0.15, True, 0.01)
    assert row.outcome == "stable", row.reason
    assert row.energy < 1e-3
    assert row.evaluations > 100  # the bed has contacts to conserve energy through


# ---------------------------------------------------------------------------- shapes
@pytest.mark.parametrize("name", ["cube_n2_sq", "cube_n3", "cube_n4", "cube_n6", "cube_n8",
                                  "cube_n10", "hemisphere"])
def test_no_newton_failures_for_blockiness_2_to_10_and_the_hemisphere_sliver(name):
    row = bs.run_bed("shape", name, [name], 27, 0.15, False, 0.012)
    assert row.outcome == "stable", row.reason
    assert row.failures == 0
    assert row.evaluations > 200  # pairs and walls really went through the narrow phase
    assert row.energy < bs.RISE_TOL


def test_mixture_of_all_shape_classes_settles_without_failures():
    row = bs.run_bed("mix", "mixture", bs.MIX, 20, 0.15, False, 0.012)
    assert row.outcome == "stable", row.reason
    assert row.failures == 0 and row.evaluations > 100
    assert row.energy < bs.RISE_TOL
    assert row.extra["energy_change"] < 0.0  # it settles: energy is lost


@pytest.mark.parametrize("array", ["vel", "angmom"])
def test_guard_stops_a_run_that_went_non_finite(array):
    row = bs.injected_nan(array)
    assert row.outcome == "guarded stop", row.reason
    assert row.reason.startswith("not finite")


# ---------------------------------------------------------------------------- rest
@pytest.mark.parametrize("model", ["constant_torque", "elastic_plastic"])
def test_pile_at_rest_does_not_drift_or_gain_kinetic_energy(model):
    row = bs.pile("cube", 3000, rolling_model=model)
    assert row.outcome == "stable", row.reason
    assert row.extra["drift"] < 1e-3                 # centre of mass, in d_eq
    assert row.extra["ke_tail"] <= 1.5 * max(row.extra["ke_head"], 1e-12)
    assert row.extra["vmax"] < bs.CREEP_SPEED
    assert row.steps == 3000


# ---------------------------------------------------------------------------- the measures
def test_energy_measure_counts_the_hertz_spring_of_a_wall_contact():
    """A sphere pressed into the floor at rest: the elastic energy is 8/15 E* sqrt(R) delta^2.5
    exactly, and the failure-rate denominator counts the wall contact."""
    b = bs.bed(["sphere"], 1, 0.15, bs.ELASTIC)
    sc = b.scene
    delta = 2e-6
    r = 0.5 * bs.D_EQ
    sc.place(0, (0.0, 0.0, r - delta), (1.0, 0.0, 0.0, 0.0))
    row = bs.Row("t", "t", 0.15)
    mon = bs.run_steps(sc, 1, row, None)
    e_star = sc.pair_params[0, 0, bs.P_ESTAR]
    assert mon.evaluations == 1 and mon.contacts == 1
    z = sc.particles.pos[0, 2]  # the pose after the step, where the contact was evaluated
    expected = 8.0 / 15.0 * e_star * np.sqrt(r) * (r - z) ** 2.5
    assert bs.elastic_energy(sc) == pytest.approx(expected, rel=1e-9)


def test_energy_measure_counts_the_hertz_spring_of_a_sphere_pair():
    """Two spheres pressed together in a scene of spheres only, whose pair geometry is done
    inside the law's pass (kernels.pair_rows, fused) and leaves no overlap behind: the elastic
    energy is 8/15 E* sqrt(r / 2) delta^2.5, and the failure-rate denominator counts the pair."""
    b = bs.bed(["sphere"], 2, 0.15, bs.ELASTIC)
    sc = b.scene
    r = 0.5 * bs.D_EQ
    delta = 2e-6
    z = 4.0 * r
    sc.place(0, (-r + 0.5 * delta, 0.0, z), (1.0, 0.0, 0.0, 0.0))
    sc.place(1, (r - 0.5 * delta, 0.0, z), (1.0, 0.0, 0.0, 0.0))
    row = bs.Row("t", "t", 0.15)
    mon = bs.run_steps(sc, 1, row, None)
    assert mon.evaluations == 1 and mon.contacts == 1
    x = sc.particles.pos
    gap = 2.0 * r - np.linalg.norm(x[1] - x[0])
    assert 0.5 * delta < gap <= delta
    e_star = sc.pair_params[0, 0, bs.P_ESTAR]
    expected = 8.0 / 15.0 * e_star * np.sqrt(0.5 * r) * gap ** 2.5
    assert bs.elastic_energy(sc) == pytest.approx(expected, rel=1e-9)


def test_elastic_sphere_bed_conserves_energy():
    """The sphere's contact force is the exact gradient of the Hertz energy, so the bouncing
    bed's energy error is the integrator's alone (measured 1e-5 of M g d_eq at 0.15 t_R). The
    measure itself once read stale overlaps in a scene of spheres only and reported 1e-2."""
    row = bs.run_bed("dt", "sphere x27", ["sphere"], 27, 0.15, True, 0.01)
    assert row.outcome == "stable", row.reason
    assert row.energy < 1e-4, row.energy
    assert row.evaluations > 100
