"""``finite`` must catch NaN and Inf in values computed under the project's fastmath flags (where
``math.isfinite`` of a sum is folded to True)."""

import numpy as np
import pytest

from polysq_cli.kernels._jit import jit
from polysq_cli.kernels.finite import finite


@jit
def _sum_is_finite(a):
    return finite(a[0] + a[1] + a[2])


@jit
def _difference_is_finite(a):
    return finite(a[0] - a[1])


@pytest.mark.parametrize("values,expected", [((1.0, 2.0, 3.0), True), ((np.nan, 1.0, 0.0), False),
                                             ((np.inf, 1.0, 0.0), False),
                                             ((1.0, -np.inf, 0.0), False),
                                             ((np.inf, -np.inf, 0.0), False)])
def test_finite_of_computed_values(values, expected):
    a = np.array(values)
    assert _sum_is_finite(a) is expected
    assert _difference_is_finite(a) is bool(np.isfinite(a[0] - a[1]))
