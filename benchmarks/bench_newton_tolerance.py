"""Work-precision of the midway-point Newton tolerance on settled beds, per shape class.

    .venv/bin/python benchmarks/bench_newton_tolerance.py [--particles 1500]
        [--shapes ellipsoid,cube,pebble] [--tolerances 1e-4,1e-6,1e-8,1e-10,1e-12]

A bed of each shape (benchmarks/bench_throughput.py: d_eq 5 mm, settled) is advanced one step;
then the contact geometry of that step is solved again from the previous step's history (the warm
start every production step has) at each tolerance. Reported per tolerance: the geometry time per
step (best of 7), Newton iterations per touching pair, and the error against a 1e-14 reference:
largest relative overlap error over touching pairs (the Hertz force error is 1.5 x that), largest
normal error (rad), and pairs whose touching flag differs. Runs on one thread.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from bench_throughput import bed, settle
from polysq_cli.engine.dispatch import PAIR_GEOMETRY
from polysq_cli.engine.step import advance


def solve(scene, hist, tol):
    """Geometry of every candidate pair from a copy of ``hist`` at tolerance ``tol``."""
    p, c, sh = scene.particles, scene.contacts, scene.shapes
    m = c.pair_i.size
    out = dict(touch=np.zeros(m, bool), overlap=np.zeros(m), normal=np.zeros((m, 3)),
               point=np.zeros((m, 3)), status=np.zeros(m, np.int64), iters=np.zeros(m, np.int64))
    h = hist.copy()
    t = time.perf_counter()
    for klass in np.unique(c.pair_class):
        rows = np.flatnonzero(c.pair_class == klass)
        PAIR_GEOMETRY[int(klass)](rows, c.pair_i, c.pair_j, scene.origin, scene.rot, p.shape_id,
                                  sh.semi_axes, sh.blockiness, sh.r_bound,
                                  np.full(p.n, np.nan), h, tol,
                                  scene.newton_max_iter, out["touch"], out["overlap"],
                                  out["normal"], out["point"], out["status"], out["iters"])
    out["seconds"] = time.perf_counter() - t
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=1500)
    ap.add_argument("--shapes", default="ellipsoid,cube,pebble")
    ap.add_argument("--tolerances", default="1e-4,1e-6,1e-8,1e-10,1e-12")
    args = ap.parse_args()
    numba.set_num_threads(1)
    tols = [float(t) for t in args.tolerances.split(",")]
    print(f"{'shape':10s} {'tol':>7s} {'us/step':>8s} {'iters/touch':>11s} {'max rel dOverlap':>16s} "
          f"{'max dNormal':>11s} {'flips':>5s}")
    for name in args.shapes.split(","):
        scene = bed(name, args.particles)
        settle(scene, 0.04)
        advance(scene, 3)
        rebuilds = scene.contacts.rebuilds
        hist = scene.contacts.hist.copy()
        advance(scene, 1)
        if scene.contacts.rebuilds != rebuilds:  # keep the pair list of the saved history
            hist = scene.contacts.hist.copy()
            advance(scene, 1)
        ref = solve(scene, hist, 1e-14)
        for tol in tols:
            runs = [solve(scene, hist, tol) for _ in range(7)]
            res = runs[-1]
            best = min(r["seconds"] for r in runs)
            both = ref["touch"] & res["touch"] & (ref["overlap"] > 0)
            rel = np.abs(res["overlap"][both] - ref["overlap"][both]) / ref["overlap"][both]
            dn = np.linalg.norm(res["normal"][both] - ref["normal"][both], axis=1)
            flips = int((ref["touch"] != res["touch"]).sum())
            touching = max(int(res["touch"].sum()), 1)
            print(f"{name:10s} {tol:7.0e} {best * 1e6:8.0f} {res['iters'].sum() / touching:11.2f} "
                  f"{rel.max() if rel.size else 0.0:16.2e} {dn.max() if dn.size else 0.0:11.2e} "
                  f"{flips:5d}", flush=True)


if __name__ == "__main__":
    main()
