"""The one place that sets numba options for every kernel.

``cache=True`` keeps compiled kernels between processes. fastmath is enabled without ``nnan`` and
``ninf`` because the Newton solvers test their iterates for NaN and Inf.
"""

import numba

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


def jit(func=None, **kwargs):
    """``numba.njit`` with the project's options; usable bare (``@jit``) or with overrides."""
    options = {"cache": True, "fastmath": FASTMATH, "nogil": True}
    options.update(kwargs)
    if func is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(func)
