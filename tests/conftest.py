"""Test session set-up: stale cached kernels are dropped before any test runs, and the two
stepper kernels are compiled in the background from the start (``engine.warm``).

numba checks a cached kernel only against its own source file. ``engine.forces`` refreshes the
kernel cache when it is imported (``engine.cached.refresh_kernel_cache``), but a test file that
imports kernels only, run alone after an edit of a file its kernels call, would otherwise run
the kernels compiled from the old file (seen in the eighth session: a deliberately broken
``geom_sq.contact_sq`` passed ``tests/kernels/test_certificates.py`` run alone).

On a cold cache the steppers' compiles would otherwise start only when the first test of their
thread count needs them; in the background the parallel one compiles while the tests go on, and
a test that needs a stepper being compiled waits for it (``engine.cached`` compiles under a
lock). With a warm cache the background process only loads the kernels and ends.
"""

from polysq_cli.engine.cached import refresh_kernel_cache
from polysq_cli.engine.warm import stop, warm_in_background

refresh_kernel_cache()
_WARMING = warm_in_background()


def pytest_sessionfinish(session, exitstatus):
    stop(_WARMING)
