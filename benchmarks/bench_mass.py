"""Run time against error for mass properties: the exact closed form vs the paper's grid.

    .venv/bin/python benchmarks/bench_mass.py

Prints, per shape, the time of one evaluation and the largest relative error in V and in the
inertia tensor at grid refinements 1 (the paper's cell, min(r)/8), 2, 4 and 8.
"""

import time

import numpy as np

from polysq_cli.api import Shape, mass_properties

SHAPES = ["sphere", "cube", "cylinder", "pebble", "half_sphere", "eighth_ellipsoid"]


def timed(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return out, best


def main():
    Shape.preset("sphere").grid_mass_properties(1.0)  # JIT warm-up
    print(f"{'shape':18s} {'method':10s} {'time [s]':>10s} {'err V':>9s} {'err I':>9s}")
    for name in SHAPES:
        shape = Shape.preset(name, d_eq=0.005)
        exact, t_exact = timed(lambda: mass_properties(shape, 2500.0), repeat=20)
        print(f"{name:18s} {'exact':10s} {t_exact:10.2e} {0.0:9.1e} {0.0:9.1e}")
        for refine in (1, 2, 4, 8):
            grid, t = timed(lambda: shape.grid_mass_properties(2500.0, refine=refine))
            ev = abs(grid.volume / exact.volume - 1)
            ei = np.max(np.abs(grid.inertia - exact.inertia)) / np.max(np.abs(exact.inertia))
            print(f"{name:18s} {'grid x' + str(refine):10s} {t:10.2e} {ev:9.1e} {ei:9.1e}")


if __name__ == "__main__":
    main()
