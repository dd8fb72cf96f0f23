"""Fill numba's cache with the stepper kernels ahead of their first use.

A cold cache compiles ``stepper.run_steps_serial`` (one thread) and ``stepper.run_steps`` (more)
on first use, a few minutes each on a 2-core machine, one after the other. ``warm_in_background``
compiles them at once in background processes, each through ``engine.cached`` (which compiles a
missing kernel in a child under a lock, so a process that needs the kernel meanwhile waits for
that compile instead of repeating it). The test suite starts it at session start
(``tests/conftest.py``). What is compiled does not depend on the scene: every kernel takes the
same array types whatever the scene holds, so two spheres on a plane stand for any case.
"""

from __future__ import annotations

import subprocess
import sys

_CHILD = "import sys\nfrom polysq_cli.engine.warm import warm\nwarm(int(sys.argv[1]))\n"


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
    """Start one process per thread count that numba allows here (``warm``), output discarded;
    returns them (the caller may wait for them, or end them with ``stop``)."""
    import numba

    procs = []
    for t in thread_counts:
        if 1 <= t <= numba.config.NUMBA_NUM_THREADS:
            procs.append(subprocess.Popen([sys.executable, "-c", _CHILD, str(t)],
                                          stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, start_new_session=True))
    return procs


def stop(procs: list[subprocess.Popen]) -> None:
    """End the processes of ``warm_in_background`` and the compiles they started (each is a
    session of its own); a kernel not yet written to the cache then compiles on first use."""
    import os
    import signal

    for proc in procs:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
            except OSError:
                pass
        proc.wait()
