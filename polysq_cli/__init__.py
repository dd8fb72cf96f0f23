"""polysq: discrete element method for poly-superquadric particles (Wang & Ji, 2021)."""

import os as _os
import sys as _sys

__version__ = "0.1.0"

# Thread pool of the parallel kernels: OpenMP first. With Debian's libtbb 2021.8 present (it comes
# with liggghts, yade and many other packages) numba picks TBB, and every parallel loop then cost
# about 0.7 ms to launch on a 2-core machine against 2 us with libgomp (benchmarks/RESULTS.md,
# "Threading layer"). Set here, before any kernel runs, and inherited by the processes of a
# sweep; NUMBA_THREADING_LAYER or NUMBA_THREADING_LAYER_PRIORITY in the environment still decide.
if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(_os.environ):
    _os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = "omp tbb workqueue"
    if "numba" in _sys.modules:
        _sys.modules["numba"].config.THREADING_LAYER_PRIORITY = ["omp", "tbb", "workqueue"]
