"""Microseconds per contact evaluation for each pair class, cold and warm-started.

    .venv/bin/python benchmarks/bench_contact.py [--poses 20000] [--threads 1]

Poses: tests/reference/poses.py (random orientations, support gap from -2 % to +5 % of d_eq, so
about half overlap). "cold" solves without history; "warm" moves every body by a typical
time step's worth (2 um and 2 mrad, random) and solves with the history of the cold pass. Prints us/pair, mean Newton iterations over
touching pairs, touching fraction and failures.
"""

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402

from tests.reference.poses import PAIR_CLASSES, kernel_for, make_scene, run  # noqa: E402


def perturbed(scene, rng, shift=2e-6, angle=2e-3):
    """The scene after one step of small random motion."""
    out = dict(scene)
    n = scene["origin"].shape[0]
    out["origin"] = scene["origin"] + rng.normal(size=(n, 3)) * shift
    rot = scene["rot"].reshape(n, 3, 3).copy()
    w = rng.normal(size=(n, 3)) * angle
    for k in range(n):
        x, y, z = w[k]
        K = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
        th = np.linalg.norm(w[k])
        dR = np.eye(3) + np.sin(th) / th * K + (1 - np.cos(th)) / th**2 * K @ K
        rot[k] = dR @ rot[k]
    out["rot"] = rot.reshape(n, 9)
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--poses", type=int, default=20000)
    args = parser.parse_args()
    print(f"{'pair class':34s} {'cold us':>8s} {'warm us':>8s} {'it cold':>8s} {'it warm':>8s}"
          f" {'touch':>6s} {'fail':>5s}")
    for name, (si, sj) in PAIR_CLASSES.items():
        scene = make_scene(si, sj, args.poses, seed=1)
        kernel = kernel_for(si, sj)
        small = {k: (v[:64] if k == "rows" else v) for k, v in scene.items()}
        run(kernel, small)  # compile / load from cache
        t = time.perf_counter()
        cold = run(kernel, scene)
        t_cold = time.perf_counter() - t
        moved = perturbed(scene, np.random.default_rng(2))
        t = time.perf_counter()
        warm = run(kernel, moved, hist=cold["hist"])
        t_warm = time.perf_counter() - t
        touch = cold["touch"]
        it_c = cold["iters"][touch].mean() if touch.any() else 0.0
        it_w = warm["iters"][touch].mean() if touch.any() else 0.0
        print(f"{name:34s} {t_cold / args.poses * 1e6:8.2f} {t_warm / args.poses * 1e6:8.2f}"
              f" {it_c:8.2f} {it_w:8.2f} {touch.mean():6.3f}"
              f" {cold['failures'] + warm['failures']:5d}")


if __name__ == "__main__":
    main()
