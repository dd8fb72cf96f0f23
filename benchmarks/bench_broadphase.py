"""Broad-phase build rate: monodisperse packed beds and a polydisperse bed with a few large bodies.

    .venv/bin/python benchmarks/bench_broadphase.py

Prints, per scene and N, the best time of one ``build_pairs`` call (input check, workspace and
output allocation included), builds/s, pairs per particle and the cell edge used, then the cost
of one ``needs_rebuild`` check. The packed beds are FCC lattices with nearest-neighbour distance
2.1 r (solid fraction 0.64, random close packing) and a small jitter, radius 2.5 mm, skin 0.5 mm.
The polydisperse bed has 1 mm particles with 0.1 % (by number) of 6 mm ones mixed in, small
particles inside a large one removed. It is built once with the
default cell edge (2 median(r) + skin) and once with cells sized from the largest radius
(2 r_max + skin), for comparison.
"""

import time

import numba
import numpy as np

from polysq_cli.kernels.broadphase import build_pairs, cell_size_for, needs_rebuild


def fcc_bed(n, radius, rng, spacing=2.1, jitter=0.02):
    """``n`` centres on an FCC lattice of nearest-neighbour distance ``spacing * radius``."""
    a = spacing * radius * np.sqrt(2.0)
    m = int(np.ceil((n / 4) ** (1 / 3)))
    g = np.stack(np.meshgrid(*(np.arange(m),) * 3, indexing="ij"), -1).reshape(-1, 3)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    pts = (g[:, None, :] + basis[None]).reshape(-1, 3)[:n] * a
    return pts + rng.normal(scale=jitter * radius, size=pts.shape)


def timed(fn, repeat):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return out, best


def report(label, n, centre, radius, skin, cell_size=None):
    active = np.ones(n, dtype=bool)
    repeat = 20 if n <= 16384 else 7
    (pi, _), t = timed(lambda: build_pairs(centre, radius, active, skin, cell_size=cell_size),
                       repeat)
    h = cell_size_for(radius, active, skin) if cell_size is None else cell_size
    print(f"{label:28s} {n:7d} {t * 1e3:9.2f} {1 / t:9.1f} {len(pi):9d} {len(pi) / n:7.2f}"
          f" {h * 1e3:7.2f}")


def main():
    rng = np.random.default_rng(1)
    skin = 5e-4
    c = fcc_bed(64, 2.5e-3, rng)
    build_pairs(c, np.full(64, 2.5e-3), np.ones(64, bool), skin)  # JIT warm-up
    print(f"numba threads: {numba.get_num_threads()}")
    print(f"{'scene':28s} {'N':>7s} {'ms/build':>9s} {'builds/s':>9s} {'pairs':>9s}"
          f" {'pairs/N':>7s} {'h [mm]':>7s}")
    for n in (1024, 4096, 16384, 65536):
        report("packed r = 2.5 mm", n, fcc_bed(n, 2.5e-3, rng), np.full(n, 2.5e-3), skin)
    for n in (16384, 65536):  # before removal of the small particles inside large ones
        radius = np.full(n, 1e-3)
        radius[rng.choice(n, n // 1000, replace=False)] = 6e-3
        centre = fcc_bed(n, 1e-3, rng)
        # Large bodies displace small ones: drop the small ones inside a large one's sphere.
        big = np.flatnonzero(radius > 2e-3)
        keep = np.ones(n, dtype=bool)
        for k in big:
            inside = np.sum((centre - centre[k]) ** 2, axis=1) < (radius[k] + 1e-3) ** 2
            keep &= ~inside | (radius > 2e-3)
        centre, radius = centre[keep], radius[keep]
        m = len(radius)
        report("1 mm + 0.1 % 6 mm, default h", m, centre, radius, 1e-4)
        report("1 mm + 0.1 % 6 mm, h(r_max)", m, centre, radius, 1e-4, 2 * 6e-3 + 1e-4)

    n = 65536
    centre = fcc_bed(n, 2.5e-3, rng)
    moved = centre + rng.normal(scale=1e-5, size=centre.shape)
    active = np.ones(n, dtype=bool)
    needs_rebuild(moved, centre, active, active, skin)
    _, t = timed(lambda: needs_rebuild(moved, centre, active, active, skin), 50)
    print(f"needs_rebuild N = {n}: {t * 1e3:.3f} ms (no particle past skin/2, full sweep)")


if __name__ == "__main__":
    main()
