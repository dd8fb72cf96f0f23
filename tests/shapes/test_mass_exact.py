"""Closed-form mass properties against textbook formulas, the paper and PHYSICS.md values."""

import math

import numpy as np
import pytest

from polysq_cli.api import Shape, mass_properties
from polysq_cli.kernels.constants import ELLIPSOID, POLYSQ, SPHERE, SQ
from tests.reference.mass_mc import jaklic_superquadric

R0 = 0.006
RHO = 2500.0


def quat_matrix(q):
    """Hamilton body->world matrix of (w, x, y, z), written out independently of the package."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def test_paper_hemisphere_section_4_1():
    """Paper §4.1: r0 = 6 mm, rx- = 0.01 mm, rho = 2500 gives m = 1.131e-3 kg, Iyy = 1.056e-8."""
    hemi = Shape.poly_superquadric(rx=(R0, 1e-5), ry=(R0, R0), rz=(R0, R0), n1=2, n2=2)
    p = mass_properties(hemi, RHO)
    assert p.mass == pytest.approx(1.131e-3, rel=2.5e-3)
    assert p.principal_moments[1] == pytest.approx(1.056e-8, rel=2.5e-3)
    # The actual sliver body, to the digits of PHYSICS.md §1.
    assert p.mass == pytest.approx(1.132858e-3, rel=1e-6)
    assert p.principal_moments[1] == pytest.approx(1.058359e-8, rel=1e-6)
    assert p.centroid[0] == pytest.approx(3 * (R0 - 1e-5) / 8, rel=1e-12)
    assert p.centroid[1:] == pytest.approx([0.0, 0.0], abs=1e-18)
    assert np.allclose(p.principal_axes, np.eye(3))
    # The preset is the same body.
    preset = Shape.preset("hemisphere").scaled(R0)
    assert mass_properties(preset, RHO).mass == pytest.approx(p.mass, rel=1e-12)


def test_ideal_hemisphere_limit():
    """rx- -> 0 gives the textbook hemisphere: c0 = 3 r0 / 8, Iyy = 83/320 m r0^2, Ixx = 2/5 m r0^2."""
    hemi = Shape.poly_superquadric(rx=(R0, R0 * 1e-9), ry=(R0, R0), rz=(R0, R0))
    p = mass_properties(hemi, RHO)
    m = 2.0 / 3.0 * math.pi * RHO * R0**3
    assert p.mass == pytest.approx(m, rel=1e-8)
    assert p.mass == pytest.approx(1.130973e-3, rel=1e-6)
    assert p.centroid[0] == pytest.approx(3 * R0 / 8, rel=1e-8)
    assert p.principal_moments == pytest.approx([0.4 * m * R0**2, 83 / 320 * m * R0**2,
                                                 83 / 320 * m * R0**2], rel=1e-8)
    assert p.principal_moments[1] == pytest.approx(1.056046e-8, rel=1e-6)


def test_sphere_and_ellipsoid_textbook():
    s = mass_properties(Shape.superquadric(0.002, 0.002, 0.002), RHO)
    m = RHO * 4 / 3 * math.pi * 0.002**3
    assert s.mass == pytest.approx(m, rel=1e-13)
    assert s.principal_moments == pytest.approx([0.4 * m * 0.002**2] * 3, rel=1e-13)
    assert np.allclose(s.inertia, np.diag(s.principal_moments), rtol=0, atol=1e-30)
    a, b, c = 0.003, 0.004, 0.005
    e = mass_properties(Shape.superquadric(a, b, c), RHO)
    m = RHO * 4 / 3 * math.pi * a * b * c
    assert e.mass == pytest.approx(m, rel=1e-13)
    assert e.principal_moments == pytest.approx(
        [m * (b * b + c * c) / 5, m * (a * a + c * c) / 5, m * (a * a + b * b) / 5], rel=1e-13)
    assert e.bounding_radius == c
    assert e.d_eq == pytest.approx(2 * (a * b * c) ** (1 / 3), rel=1e-13)


@pytest.mark.parametrize("n1,n2", [(2, 2), (2, 6), (6, 2), (6, 6), (3.5, 8), (10, 10)])
def test_symmetric_superquadric_matches_jaklic(n1, n2):
    a, b, c = 1.0, 0.7, 1.6
    p = mass_properties(Shape.superquadric(a, b, c, n1=n1, n2=n2), 1.0)
    volume, moments = jaklic_superquadric(a, b, c, n1, n2)
    assert p.volume == pytest.approx(volume, rel=1e-13)
    assert p.principal_moments == pytest.approx(moments, rel=1e-12)
    assert np.allclose(p.centroid, 0.0, atol=1e-16)


def test_cube_and_cylinder_limits():
    """Large blockiness tends to the box (n1 = n2 -> inf) and the cylinder (n1 -> inf, n2 = 2)."""
    a, b, c = 1.0, 2.0, 3.0
    box_m = 8 * a * b * c
    box_i = box_m / 3 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    errors = []
    for n in (10, 40, 160):
        p = mass_properties(Shape.superquadric(a, b, c, n1=n, n2=n), 1.0)
        errors.append((abs(p.mass / box_m - 1), np.max(np.abs(p.principal_moments / box_i - 1))))
    assert errors[-1][0] < 0.02 and errors[-1][1] < 0.03
    assert errors[0][0] > errors[1][0] > errors[2][0]
    assert errors[0][1] > errors[1][1] > errors[2][1]
    cyl_m = 2 * math.pi * a * a * c
    cyl_i = cyl_m * np.array([a * a / 4 + c * c / 3, a * a / 4 + c * c / 3, a * a / 2])
    p = mass_properties(Shape.superquadric(a, a, c, n1=400, n2=2), 1.0)
    assert p.mass == pytest.approx(cyl_m, rel=5e-3)
    assert p.principal_moments == pytest.approx(cyl_i, rel=1e-2)


def test_paper_pebble_physics_md_values():
    """PHYSICS.md §1: pebble ratios 0.7/0.4/0.5 with r- = 1, n = 2, per unit density."""
    p = mass_properties(Shape.preset("pebble"), 1.0)
    assert p.volume == pytest.approx(1.869248, abs=5e-7)
    assert p.centroid == pytest.approx([-0.1125, -0.225, -0.1875], abs=1e-12)
    assert [p.inertia[0, 1], p.inertia[0, 2], p.inertia[1, 2]] == pytest.approx(
        [0.00448, 0.00373, 0.00746], abs=1e-5)
    assert sorted(p.principal_moments) == pytest.approx([0.40373, 0.45924, 0.48873], abs=1e-5)


@pytest.mark.parametrize("name", ["pebble", "eighth_ellipsoid", "quarter_cylinder",
                                  "half_sphere", "sphere", "cube"])
def test_principal_frame_is_a_proper_rotation_diagonalising_inertia(name):
    p = mass_properties(Shape.preset(name, d_eq=0.005), RHO)
    V = p.principal_axes
    assert np.allclose(V.T @ V, np.eye(3), atol=1e-14)
    assert np.linalg.det(V) == pytest.approx(1.0, abs=1e-14)
    scale = np.max(np.abs(p.inertia))
    assert np.allclose(V @ np.diag(p.principal_moments) @ V.T, p.inertia, atol=1e-13 * scale)
    assert np.allclose(quat_matrix(p.q_principal), V, atol=1e-14)
    assert np.linalg.norm(p.q_principal) == pytest.approx(1.0, abs=1e-15)


def test_products_of_inertia_follow_the_asymmetry_rule():
    """PHYSICS §1: the central tensor is diagonal iff at most one axis is asymmetric."""
    one = mass_properties(Shape.poly_superquadric((1.0, 0.3), (0.8, 0.8), (0.6, 0.6), 4, 3), 1.0)
    assert np.allclose(one.inertia, np.diag(np.diag(one.inertia)), atol=1e-15)
    assert np.allclose(one.principal_axes, np.eye(3))
    two = mass_properties(Shape.poly_superquadric((1.0, 0.3), (0.8, 0.5), (0.6, 0.6), 4, 3), 1.0)
    assert abs(two.inertia[0, 1]) > 1e-4 and two.inertia[0, 2] == two.inertia[1, 2] == 0.0
    assert not np.allclose(two.principal_axes, np.eye(3))


def test_mirror_symmetry():
    """Swapping rx+ and rx- mirrors the body in x: x-centroid and x-products change sign."""
    s = Shape.poly_superquadric((1.0, 0.4), (0.8, 0.5), (0.6, 0.9), 3, 5)
    m = Shape.poly_superquadric((0.4, 1.0), (0.8, 0.5), (0.6, 0.9), 3, 5)
    ps, pm = mass_properties(s, 1.0), mass_properties(m, 1.0)
    flip = np.diag([-1.0, 1.0, 1.0])
    assert pm.volume == pytest.approx(ps.volume, rel=1e-14)
    assert pm.centroid == pytest.approx(flip @ ps.centroid, rel=1e-13)
    assert np.allclose(pm.inertia, flip @ ps.inertia @ flip, rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("name", ["sphere", "cube", "cylinder", "pebble", "eighth_ellipsoid"])
def test_equal_volume_scaling_is_exact(name):
    d = 0.005
    s = Shape.preset(name, d_eq=d)
    assert s.d_eq == pytest.approx(d, rel=1e-14)
    base = mass_properties(Shape.preset(name), 1.0)
    scaled = mass_properties(s, 1.0)
    k = s.semi_axes[0] / Shape.preset(name).semi_axes[0]
    assert scaled.volume == pytest.approx(base.volume * k**3, rel=1e-13)
    assert np.allclose(scaled.inertia, base.inertia * k**5, rtol=1e-12, atol=1e-30)


def test_physics_md_scaled_semi_axes_for_5mm():
    mm = lambda name: Shape.preset(name, d_eq=0.005).semi_axes * 1e3  # noqa: E731
    assert mm("sphere") == pytest.approx([2.5] * 6, rel=1e-13)
    assert mm("cube") == pytest.approx([2.086274] * 6, abs=1e-6)
    assert mm("cylinder") == pytest.approx([2.233599] * 6, abs=1e-6)
    assert mm("pebble") == pytest.approx([2.29005, 3.2715, 1.3086, 3.2715, 1.63575, 3.2715],
                                         abs=2e-5)


@pytest.mark.parametrize("axes,n1,n2", [
    ((1.0, 0.3, 0.8, 0.5, 0.6, 0.9), 2, 2), ((1.0, 1.0, 1.0, 1.0, 1.0, 1.0), 6, 6),
    ((0.5, 1.0, 0.7, 0.2, 1.3, 0.4), 3, 8), ((1.0, 0.05, 1.0, 0.05, 0.4, 1.0), 10, 4),
])
def test_bounding_radius_against_dense_surface_sampling(axes, n1, n2):
    """The exact bounding radius about O bounds every surface point and is attained."""
    s = Shape(*axes, n1=n1, n2=n2)
    u = np.linspace(-np.pi / 2, np.pi / 2, 801)
    v = np.linspace(-np.pi, np.pi, 1601)
    U, W = np.meshgrid(u, v)
    spow = lambda t, e: np.sign(t) * np.abs(t) ** e  # noqa: E731
    cx, cy = spow(np.cos(U), 2 / n1) * spow(np.cos(W), 2 / n2), spow(np.cos(U), 2 / n1) * spow(np.sin(W), 2 / n2)
    cz = spow(np.sin(U), 2 / n1)
    x = np.where(cx >= 0, axes[0], axes[1]) * cx
    y = np.where(cy >= 0, axes[2], axes[3]) * cy
    z = np.where(cz >= 0, axes[4], axes[5]) * cz
    far = np.sqrt(x * x + y * y + z * z).max()
    assert far <= s.bounding_radius * (1 + 1e-12)
    assert far >= s.bounding_radius * (1 - 2e-3)


def test_shape_class_ladder():
    assert Shape.preset("sphere").shape_class == SPHERE
    assert Shape.preset("ellipsoid").shape_class == ELLIPSOID
    assert Shape.preset("cube").shape_class == SQ
    assert Shape.preset("cylinder").shape_class == SQ
    assert Shape.superquadric(1, 1, 1, n1=2, n2=3).shape_class == SQ
    assert Shape.preset("pebble").shape_class == POLYSQ
    assert Shape.preset("sphere", blockiness=4).shape_class == SQ
    assert Shape.poly_superquadric((1, 1), (1, 1), (1, 1 + 1e-15)).shape_class == POLYSQ


@pytest.mark.parametrize("kwargs,match", [
    (dict(rx=(1.0, 0.0), ry=(1, 1), rz=(1, 1)), "rx_minus"),
    (dict(rx=(1.0, -1.0), ry=(1, 1), rz=(1, 1)), "rx_minus"),
    (dict(rx=(1.0, 1.0), ry=(float("nan"), 1), rz=(1, 1)), "ry_plus"),
    (dict(rx=(1.0, 1.0), ry=(1, 1), rz=(1, 1), n1=1.5), "n1"),
    (dict(rx=(1.0, 1.0), ry=(1, 1), rz=(1, 1), n2=float("inf")), "n2"),
    (dict(rx=1.0, ry=(1, 1), rz=(1, 1)), "rx"),
])
def test_invalid_shapes_are_refused_with_the_parameter_named(kwargs, match):
    from polysq_cli.api import ShapeError

    with pytest.raises(ShapeError, match=match):
        Shape.poly_superquadric(**kwargs)
