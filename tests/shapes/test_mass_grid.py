"""The paper's background grid (Eqs. 11-17) as an independent check of the closed form.

Measured (see the issue note): at the paper's cell edge h = min(r)/8 the grid agrees with the closed
form to better than 1 % for the asymmetric poly-superquadrics of the paper, but symmetric bodies
whose surface is commensurate with the lattice (sphere, cube-like, cylinder) are off by up to 4 %
in V and 7.5 % in I; every shape converges as the cell is refined.
"""

import numpy as np
import pytest

from polysq_cli.api import Shape, mass_properties

POLY = ["pebble", "half_sphere", "quarter_sphere", "eighth_sphere", "half_cylinder",
        "quarter_cylinder", "half_ellipsoid", "quarter_ellipsoid", "eighth_ellipsoid"]
SYMMETRIC = ["sphere", "ellipsoid", "cube", "cylinder"]


def errors(shape: Shape, refine: float) -> tuple[float, float, float]:
    exact = mass_properties(shape, 2500.0)
    grid = shape.grid_mass_properties(2500.0, refine=refine)
    ev = abs(grid.volume / exact.volume - 1.0)
    ei = np.max(np.abs(grid.inertia - exact.inertia)) / np.max(np.abs(exact.inertia))
    ec = np.max(np.abs(grid.centroid - exact.centroid)) / exact.bounding_radius
    return ev, ei, ec


@pytest.mark.parametrize("name", POLY)
def test_grid_agrees_within_one_percent_at_the_paper_cell_size(name):
    ev, ei, ec = errors(Shape.preset(name, d_eq=0.005), refine=1)
    assert ev < 0.01 and ei < 0.01 and ec < 0.01


def test_grid_agrees_for_a_random_asymmetric_shape():
    s = Shape.poly_superquadric((0.005, 0.002), (0.0035, 0.0045), (0.0025, 0.005), n1=4, n2=3)
    ev, ei, ec = errors(s, refine=1)
    assert ev < 0.01 and ei < 0.01 and ec < 0.01


@pytest.mark.parametrize("name", SYMMETRIC + ["pebble", "eighth_ellipsoid"])
def test_grid_converges_under_refinement(name):
    shape = Shape.preset(name, d_eq=0.005)
    coarse = errors(shape, refine=1)
    fine = errors(shape, refine=8)
    assert fine[0] < 2e-3 and fine[1] < 2e-3
    assert fine[0] <= coarse[0] / 4 and fine[1] <= coarse[1] / 4


def test_grid_refuses_a_sliver_it_cannot_resolve():
    with pytest.raises(ValueError, match="closed form"):
        Shape.preset("hemisphere").scaled(0.006).grid_mass_properties(2500.0)


def test_grid_products_of_inertia_match_the_closed_form():
    """The grid sums the full tensor; the pebble's products of inertia are not zero."""
    s = Shape.preset("pebble", d_eq=0.005)
    exact = mass_properties(s, 2500.0)
    grid = s.grid_mass_properties(2500.0, refine=4)
    off = [(0, 1), (0, 2), (1, 2)]
    e = np.array([exact.inertia[i] for i in off])
    g = np.array([grid.inertia[i] for i in off])
    assert np.all(np.abs(g - e) < 0.05 * np.abs(e))
