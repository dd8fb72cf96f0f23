"""Scenes built from case files: masses, contact table, overrides, time step."""

import numpy as np
import pytest

from polysq_cli.config import derive, load_case, parse_case
from polysq_cli.engine.scene import scene_from_case
from polysq_cli.kernels.law_params import (P_C_N, P_CONTACT_MASS, P_ESTAR, P_MU_S,
                                           P_ROLL_SPRING, damping_from_restitution)
from polysq_cli.state.particles import WAITING

TWO_MATERIALS = """
name: two
materials:
  glass: {restitution: 0.5, sliding_friction: 0.3}
  steel: {density: 7800, youngs_modulus: 2.0e11, poisson_ratio: 0.3, normal_damping: 0.2}
material_pairs:
  - {materials: [steel, glass], sliding_friction: 0.45}
species:
  - {name: a, shape: {preset: pebble}, d_eq: 0.005, count: 5, material: glass}
  - {name: b, shape: {preset: cube}, d_eq: 0.004, count: 3, material: steel}
geometry: {wall_material: steel}
stages: [{kind: packing}]
"""


def test_scene_from_the_quickstart():
    case, _ = load_case("configs/quickstart.yaml")
    scene = scene_from_case(case)
    p = scene.particles
    assert p.n == 300 and np.all(p.status == WAITING)
    props = derive.species_shape(case.species[0]).mass_properties(2500.0)
    assert np.allclose(p.mass, props.mass, rtol=1e-14)
    assert np.allclose(p.inertia, props.principal_moments, rtol=1e-14)
    assert scene.dt == pytest.approx(derive.resolved_time_step(case))
    assert np.allclose(p.r_eq, 0.0025, rtol=1e-13)
    row = scene.pair_params[0, 0]
    assert row[P_C_N] == pytest.approx(damping_from_restitution(0.5, clipped=True))
    assert row[P_CONTACT_MASS] == 1.0
    assert row[P_ROLL_SPRING] == 0.0  # Table 1's constant torque by default


def test_the_rolling_model_reaches_every_row_overrides_included():
    case, _ = parse_case(TWO_MATERIALS + "contact: {rolling_model: elastic_plastic}\n")
    assert np.all(scene_from_case(case).pair_params[..., P_ROLL_SPRING] == 1.0)
    case, _ = parse_case(TWO_MATERIALS)
    assert np.all(scene_from_case(case).pair_params[..., P_ROLL_SPRING] == 0.0)


def test_two_materials_pairs_and_overrides():
    case, _ = parse_case(TWO_MATERIALS)
    scene = scene_from_case(case)
    t = scene.pair_params
    assert np.array_equal(t, t.transpose(1, 0, 2))
    e_glass = 5e8 / (2 * (1 - 0.25**2))
    assert t[0, 0, P_ESTAR] == pytest.approx(e_glass)
    mixed = 1 / ((1 - 0.25**2) / 5e8 + (1 - 0.3**2) / 2e11)
    assert t[0, 1, P_ESTAR] == pytest.approx(mixed)
    assert t[0, 1, P_MU_S] == 0.45 and t[0, 0, P_MU_S] == 0.3
    assert t[1, 1, P_C_N] == 0.2 and t[1, 1, P_CONTACT_MASS] == 0.0
    assert scene.wall_material == 1
    assert list(scene.particles.material_id) == [0] * 5 + [1] * 3
    assert list(scene.particles.shape_id) == [0] * 5 + [1] * 3
    assert scene.particles.mass[5] == pytest.approx(
        7800 * derive.species_shape(case.species[1]).volume)
