"""Test session set-up: stale cached kernels are dropped before any test runs.

numba checks a cached kernel only against its own source file. ``engine.forces`` refreshes the
kernel cache when it is imported (``engine.cached.refresh_kernel_cache``), but a test file that
imports kernels only, run alone after an edit of a file its kernels call, would otherwise run
the kernels compiled from the old file (seen in the eighth session: a deliberately broken
``geom_sq.contact_sq`` passed ``tests/kernels/test_certificates.py`` run alone).
"""

from polysq_cli.engine.cached import refresh_kernel_cache

refresh_kernel_cache()
