"""A finiteness test that survives the project's fastmath flags.

With ``reassoc`` and ``nsz`` LLVM folds ``math.isfinite(a + b)`` to True (measured with numba
0.68: a NaN sum passes), so a NaN from a diverging solve could slip through. ``isnan`` and
``isinf`` compile to ordered compares that the flags do not remove; kernels use ``finite``.
"""

import math

from polysq_cli.kernels._jit import jit


@jit(inline="always")
def finite(x):
    """True when x is neither NaN nor infinite."""
    return not (math.isnan(x) or math.isinf(x))
