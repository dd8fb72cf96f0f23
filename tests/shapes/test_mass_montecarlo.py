"""Hypothesis: random poly-superquadrics (n1, n2 in [2, 10], semi-axes up to 1:20) against
Monte-Carlo integration of the raw moments, within 5 standard errors."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from polysq_cli.api import Shape, mass_properties
from tests.reference.mass_mc import monte_carlo_moments

N_POINTS = 500_000
radius = st.floats(min_value=0.05, max_value=1.0)
blockiness = st.floats(min_value=2.0, max_value=10.0)


def raw_from_public(props):
    """Recover V, int x dV and int x x^T dV (about O) from the public mass properties."""
    rho = props.density
    V = props.volume
    first = V * props.centroid
    Jc = np.trace(props.inertia) / (2 * rho) * np.eye(3) - props.inertia / rho
    return V, first, Jc + V * np.outer(props.centroid, props.centroid)


@settings(max_examples=30, deadline=None, derandomize=True)
@given(axes=st.tuples(*[radius] * 6), n1=blockiness, n2=blockiness,
       seed=st.integers(0, 2**32 - 1))
def test_exact_moments_agree_with_monte_carlo(axes, n1, n2, seed):
    shape = Shape(*axes, n1=n1, n2=n2)
    V, first, J = raw_from_public(mass_properties(shape, 1800.0))
    mc, sig = monte_carlo_moments(axes, n1, n2, N_POINTS, seed)
    # 5 sigma plus a round-off floor; 10 moments per example, 30 examples.
    size = max(axes)
    assert abs(V - mc["V"]) <= 5 * sig["V"] + 1e-12 * size**3
    assert np.all(np.abs(first - mc["first"]) <= 5 * sig["first"] + 1e-12 * size**4)
    assert np.all(np.abs(J - mc["second"]) <= 5 * sig["second"] + 1e-12 * size**5)
