"""Fill numba's cache with the stepper kernels ahead of their first use.

A cold cache compiles ``stepper.run_steps_serial`` (one thread) and ``stepper.run_steps`` (more)
on first use: about three minutes and one on a 2-core machine, each when the first run of its
thread count needs it, while the other core idles. ``warm_in_background`` compiles them in one
background process, one after the other (the second then loads the geometry and law kernels
that both call from the cache instead of compiling them again), through ``engine.cached``: a
missing kernel compiles in a child under a lock, so a process that needs it meanwhile waits for
that compile instead of repeating it. The test suite starts it at session start
(``tests/conftest.py``). What is compiled does not depend on the scene: every kernel takes the
same array types whatever the scene holds, so two spheres on a plane stand for any case.
"""

from __future__ import annotations

import subprocess
import sys

_CHILD = """
import sys
from polysq_cli.engine.warm import warm
for threads in sys.argv[1:]:
    warm(int(threads))
"""


def warm(threads: int) -> None:
    """Run one step of a two-sphere scene on ``threads`` numba threads (1: the serial twin),
    which loads the stepper from numba's cache, compiling it there first if it is missing."""
    import numba

    import polysq_cli  # noqa: F401  (before numba.set_num_threads: it picks the OpenMP layer)
    from polysq_cli.engine.forces import advance
    from polysq_cli.engine.scene import MaterialSpec, Planes, Scene
    from polysq_cli.shapes import Shape

    numba.set_num_threads(threads)
    material = MaterialSpec(2500.0, 5e8, 0.25, 0.4, 0.0, 0.3, restitution=0.5)
    scene = Scene.build([Shape.preset("sphere", d_eq=0.005)], [material], 2, dt=1e-6,
                        planes=Planes.of([(0.0, 0.0, 0.0)], [(0.0, 0.0, 1.0)]))
    scene.place(0, (0.0, 0.0, 0.0024), (1.0, 0.0, 0.0, 0.0))
    scene.place(1, (0.0, 0.0, 0.0073), (1.0, 0.0, 0.0, 0.0))
    advance(scene, 1)


def warm_in_background(thread_counts=(1, 2)) -> list[subprocess.Popen]:
    """Start a process that runs ``warm`` for each thread count that numba allows here, in
    order, its output discarded; returns it in a list (empty when no count is allowed), which
    the caller may wait for or end with ``stop``."""
    import numba

    counts = [str(t) for t in thread_counts if 1 <= t <= numba.config.NUMBA_NUM_THREADS]
    if not counts:
        return []
    return [subprocess.Popen([sys.executable, "-c", _CHILD, *counts], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)]


def stop(procs: list[subprocess.Popen]) -> None:
    """End the processes of ``warm_in_background`` and the compiles they started (each is a
    session of its own); a kernel not yet in the cache then compiles on first use."""
    import os
    import signal

    for proc in procs:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except OSError:
                pass
        proc.wait()
