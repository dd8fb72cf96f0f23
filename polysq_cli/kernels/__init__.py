"""Numba kernels: functions of arrays and scalars only, SI units, no classes, no I/O.

Nothing in this package imports from the rest of ``polysq_cli`` (tests/test_kernel_border.py
enforces it), so kernels stay cacheable and reusable from a future GPU path.
"""
